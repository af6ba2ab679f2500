// Grid searches of the online planners: Step 2's A* over joints 1-3, Step 3's greedy wrist
// matching, and the RRT baseline over the full joint grid. Plain data in, plain data out;
// the Python modules armdb.plan.{astar,wrist,rrt} document the rules.
#pragma once
#include <cstdint>
#include <unordered_set>
#include <vector>

namespace armdb {

// Undirected edges between flat grid ids.
class EdgeSet {
 public:
  void add(int64_t a, int64_t b) { s_.insert(key(a, b)); }
  bool has(int64_t a, int64_t b) const { return !s_.empty() && s_.count(key(a, b)); }
  bool empty() const { return s_.empty(); }

 private:
  static uint64_t key(int64_t a, int64_t b) {
    if (a > b) std::swap(a, b);
    return (uint64_t(a) << 32) ^ uint64_t(b);
  }
  std::unordered_set<uint64_t> s_;
};

// Step 2's values per (q1,q2,q3) point of a grid of n123 points x n45 wrist pairs:
// count[i] = pairs blocked and not in base (base may be null), dead[i] = every pair blocked.
void point_counts(const uint8_t* blocked, const uint8_t* base, int64_t n123, int64_t n45, int32_t* count,
                  uint8_t* dead);

// A* on the 26-connected grid of shape n[0..2]: entering point v costs cost[v] plus
// e2 * (step length 1, sqrt 2 or sqrt 3); heuristic e2 * octile distance + the smallest
// cost that may be paid times the Chebyshev distance (consistent).
// allowed[v] = 0 points are never entered (start and goal are always allowed).
// Returns the F-optimal path of flat ids from s to g, or an empty vector.
std::vector<int64_t> astar3(const double* cost, const uint8_t* allowed, const int n[3], int64_t s, int64_t g,
                            double e2, const EdgeSet& forbidden);

// The wrist joints' grid (joints 4.. of the arm; two for the paper's arm): C-order flat
// ids and the 3^m unit offsets in lexicographic order (the centre one, index 3^m / 2,
// is "stay").
struct WristGrid {
  std::vector<int> dims;
  std::vector<int64_t> stride;
  int64_t size = 1;
  std::vector<int> offsets;  // n_offsets() x m
  explicit WristGrid(const std::vector<int>& dims);
  int n_offsets() const { return dims.empty() ? 1 : int(offsets.size() / dims.size()); }
  bool step(const int* x, int o, int* y) const;  // y = x + offset o; false when off the grid
  int64_t flat(const int* x) const;
  void coords(int64_t f, int* x) const;
};

// Step 3's obstacles of each of K slices of the wrist grid (armdb.plan.wrist.clearance_maps):
// the cells between 2^m neighbouring points collide when at least max(1, 2^(m-1)) of their
// corners do (Eq. (5): 2 of 4 for m = 2); the cells of slices k-1 and k+1 are OR-ed into
// slice k's except at the first and last slice; obstacle[k, x] = x is a corner of a
// colliding cell of slice k, or points[k, x].
void wrist_obstacles(const uint8_t* points, int K, const WristGrid& wg, uint8_t* obstacle);

// Exact Euclidean distance transform of each of K slices of the wrist grid (Step 3's
// clearance maps, armdb.plan.wrist.clearance_maps): dist[k, x] = the distance (grid units)
// from x to the nearest obstacle point of slice k, +inf when slice k has none. Separable
// (Felzenszwalb-Huttenlocher, one lower envelope of parabolas per grid line and axis) in
// integer squared distances; the result is the correctly rounded square root of those.
void slice_edt(const uint8_t* obstacle, int K, const WristGrid& wg, double* dist);

// Greedy wrist matching (armdb.plan.wrist.match_greedy): maps (K, *dims) colliding points,
// dist (K, *dims) clearance; cell (K) flat (q1,q2,q3) ids for the forbidden full-grid edges
// (ids cell * wg.size + wrist flat id). Writes K wrist indices (m each); false on a dead end.
bool wrist_greedy(const uint8_t* maps, const double* dist, int K, const WristGrid& wg, const int* w0, const int* goal,
                  double cap, const int64_t* cell, const EdgeSet& forbidden, std::vector<int>& out);

// The stacked-maps fallback (armdb.plan.wrist.match_dp): shortest path over states
// (k, wrist) from (0, w0) to (K-1, goal); a move advances one point with the wrist moving
// at most one step in each joint (cost: the next state's clearance penalty
// max(0, cap - min(dist, cap)), + 1e-3 if the wrist moves, + 1e-6) or stays at the point
// while the wrist moves so (pause_cost + penalty). Both states must be free. Writes
// (k, wrist...) tuples; on failure returns false and sets kmax, the largest k with a
// reachable state.
bool wrist_dp(const uint8_t* maps, const double* dist, int K, const WristGrid& wg, const int* w0, const int* goal,
              double cap, const int64_t* cell, const EdgeSet& forbidden, double pause_cost, std::vector<int>& out,
              int& kmax);

struct RrtResult {
  std::vector<int64_t> path;  // flat ids, start to goal; empty when not found
  int64_t iterations = 0;
  int64_t nodes = 0;
};

// The RRT baseline (armdb.plan.rrt) on a grid of shape dims with blocked flags.
// axis_steps: one step along the joint with the largest difference, else along all.
// kd_tree: nearest neighbour by KD-trees (else a linear scan; same answers, ties included).
RrtResult rrt_grid(const uint8_t* blocked, const std::vector<int64_t>& dims, const std::vector<int64_t>& start,
                   const std::vector<int64_t>& goal, uint64_t seed, int64_t iterations, double goal_bias,
                   bool axis_steps, const EdgeSet& forbidden, bool kd_tree = true);

}  // namespace armdb
