// Certified motion (conservative advancement): a straight joint-space edge or a quintic
// B-spline is accepted only when balls of certified clearance cover it.
//
// Motion bound. For geometry g on body b and joint j <= b, rate(g, j) bounds the distance
// of any point of g from joint j's axis over all configurations, so a joint move of
// |dq_j| moves every point of g by at most sum_j |dq_j| rate(g, j). A pair (g vs an
// obstacle, g vs the floor, g vs a non-adjacent body's geometry) gets the rates of the
// joints that move them apart. On an interval [s0, s1] of a path whose joint speeds are
// bounded by w_j, the pair's distance changes at most L = sum_j w_j rate_j per unit s, and
// the interval is covered when (d(s0) - c) + (d(s1) - c) >= L (s1 - s0), c the clearance
// required; then d >= (d(s0) + d(s1) - L (s1 - s0)) / 2 >= c on all of it. Where g is on the
// chain and that does not cover the interval, L is also bounded from its ends
// (Certifier::local_motion): g's bounding sphere's distance r_j to joint j's axis there,
// grown on the way by the joints after j, sum_j w_j r_j + (s1 - s0) / 2 sum_j w_j
// sum_{k > j} w_k rate_k; the smaller bound is used.
//
// Second order. On a straight edge (joint speeds dq constant) an interval not covered so
// is tried from each end e toward its midpoint, h = (s1 - s0) / 2 away: the separating
// plane at e (the direction v of e's bound for the pair, before its refinement and after;
// the floor's -z) moves with the
// geometry's velocity field x' = w x x + c there (the joints that move it relative to the
// other side), and every point's acceleration is bounded by M (below). Then for t in
// [0, h] the gap along v is at least phi(t) - M t^2 / 2, phi(t) = -supp(B, -v) -
// supp(A, v + t v x w) - t v.c, which is concave in t: its minimum on [0, h] is at t = 0
// or t = h. Near a grazing minimum the gap changes to second order only, so intervals of
// length ~ sqrt(gap / M) are covered where the first-order test needs ~ gap / L.
// M: |x''| <= sum_k w_k (2 W_k D_k + sum_{j >= k} w_j min(D_j, rate_j)), D_k bounding the
// point's distance from joint k's origin over the interval, W_k = sum_{j < k} w_j.
//
// Distance lower bounds. Every distance is a separating-plane certificate: for a unit
// direction v, d(A, B) >= min_B v.x - max_A v.x, computed from the exact support
// functions of the primitives, so it never exceeds the true distance (FCL 0.7's GJK
// distances overestimate by up to millimetres; tests/test_certify.py measures it). The
// cheap level uses the centre-to-centre direction (exact for pairs with a sphere, whose
// distance is computed analytically); the full level takes FCL's witness points for v.
// Only uncovered pairs are refined, and only uncovered intervals bisected.
#pragma once
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <limits>
#include <vector>

#include "exact.h"

namespace armdb {

enum PairKind { PAIR_OBSTACLE = 0, PAIR_SELF = 1, PAIR_FLOOR = 2 };
enum CertStatus { CERT_OK = 0, CERT_TOO_CLOSE = 1, CERT_GRAZING = 2, CERT_BUDGET = 3 };

struct CertPair {
  int kind;      // PairKind
  int a, b;      // geometry a; obstacle index (obstacle), geometry (self), unused (floor)
  double clear;  // clearance required
  bool hull = false;  // a mesh of the pair has a convex hull: Certifier::bound's level 3 is the hulls'
};

constexpr double kDistanceTol = 1e-9;   // m, subtracted from every distance bound (rounding)
constexpr int kFullLevel = 4;           // Certifier::bound's last level

struct CertSettings {
  double tol = kDistanceTol;
  double min_motion = 1e-7;   // m: an interval still uncovered when it moves a pair less than this fails
  int max_depth = 48;         // bisection levels below a top-level interval
  int64_t max_evals = 100000; // configurations per edge, or per trajectory
  double tight = 0.0;         // > 0: refine obstacle pairs until the bound is within this of `seen`
  double cap = std::numeric_limits<double>::infinity();  // ... or of this (a distance known elsewhere)
  bool second_order = true;   // straight edges: the second-order test where the first-order one fails
};

struct CertResult {
  int status = CERT_OK;
  int fail_kind = -1;         // PairKind of the first failure
  double fail_s = std::numeric_limits<double>::quiet_NaN();
  double clearance = std::numeric_limits<double>::infinity();  // certified lower bound, obstacles
  double seen = std::numeric_limits<double>::infinity();       // smallest arm-obstacle point distance found
  double seen_hull = std::numeric_limits<double>::infinity();  // smallest hull distance GJK found (mesh pairs)
  int64_t evals = 0;
  std::vector<double> fails;  // every failing parameter (trajectories), increasing
};

struct CertScratch;
struct CertNode;

// A quintic (or any degree) clamped B-spline over u in [0, 1]: knots (m), control points
// (m - p - 1) x n, row-major.
struct SplineData {
  int p = 5, n_ctrl = 0, dof = 0;
  std::vector<double> knots, ctrl;
  std::vector<double> dpow;   // per span: p coefficients x dof of C'(a + h tau), tau in [0, 1]
  void prepare();             // dpow from knots and ctrl, once before certifying
};

// What a certification needs, built once per scene: the chain, its geometry shapes, the
// real obstacles, the pairs to keep apart and their motion rates.
struct Certifier {
  Chain chain;
  ChainShapes shapes;
  Obstacles obs;
  double margin;                 // clearance required from obstacles
  std::vector<CertPair> pairs;
  std::vector<double> geom_rate; // geoms x n: rate(g, j), 0 for joints that do not move g
  std::vector<double> rate;      // pairs x n
  // The local motion bound: pair p's moving geometry (-1: the global rates alone) and the
  // factor of joint 1's term (the floor: its axis' tilt).
  std::vector<int> pair_geom;
  std::vector<double> pair_j0;
  // The second-order test: the first joint that moves pair p's geometry relative to the
  // other side (-1: no test for the pair: off the chain, a plane or a cloud, a mesh without hull).
  std::vector<int> pair_first;

  Certifier(const Chain& chain, const ChainShapes& shapes, const Obstacles& obstacles, double margin);
  Certifier(Certifier&& o) noexcept;
  ~Certifier();
  CertResult edge(const double* qa, const double* qb, const CertSettings& s, CertScratch& w) const;
  // Pair p's motion bound on [a, b] (ds long; w the joints' speed bounds there): by the
  // global rates, sum_j w_j rate_j ds; and (inf where p's geometry is off the chain) from
  // its bounding sphere's distances to the joint axes at a and b.
  double global_motion(int p, const double* w, double ds) const;
  double local_motion(int p, const double* w, const CertNode& a, const CertNode& b, double ds) const;
  // Per pair: (the global rates' bound, the bound used) on the whole edge qa -> qb.
  std::vector<std::array<double, 2>> motion_bounds(const double* qa, const double* qb) const;
  // Pair p's second-order lower bound of its distance on the interval of length h from node
  // e (an edge's configuration; sign * dq its joints' speeds toward the interval, per unit
  // s); -inf where the pair has no test or its solids' hulls meet at e.
  double second_order(int p, CertNode& e, const double* dq, double sign, double h) const;
  // Per pair: the second-order lower bound on the whole edge qa -> qb (from each end to the
  // midpoint), -inf where there is none.
  std::vector<double> second_order_bounds(const double* qa, const double* qb) const;
  // The spline's knot spans [first, last) (knot indices), every failure collected.
  CertResult spline(const SplineData& sp, int first, int last, const CertSettings& s, CertScratch& w) const;
  // Whether the configuration q cannot be certified: some pair is not provably at least its
  // clearance apart (obstacles: the margin; self and floor: contact). obstacles_only: the
  // obstacle pairs alone; below: the pairs of geometry on bodies below it alone (as
  // hits_self's). An edge between two configurations that pass never fails at its ends.
  bool violates(const double* q, std::vector<Eigen::Isometry3d>& F, std::vector<Eigen::Isometry3d>& P,
                bool obstacles_only, int below = std::numeric_limits<int>::max()) const;
  // Lower bound of the smallest obstacle distance at q (0 at contact, inf without obstacles).
  double clearance(const double* q, std::vector<Eigen::Isometry3d>& F, std::vector<Eigen::Isometry3d>& P) const;
  // Lower bound of pair p's distance at the world geometry poses P: level 1 (cheap: centre
  // and face directions, capsules; exact with a sphere), then GJK_INDEP's witness direction,
  // then GJK_LIBCCD's (levels 2 and 3; final; two primitives: armdb's GJK first at level 2,
  // final where its gap is within kHullTight of its distance). A pair with a mesh that has
  // a convex hull takes each mesh as its outer polytope (Mesh::outer, a few dozen vertices holding the
  // hull; the hull where it has none) at level 1 and in armdb's GJK at level 2, its hulls at
  // level 3: GJK between the hulls (a hull holds its mesh, so the gap bounds the mesh too),
  // armdb's GJK on the supports and where it is not tight FCL's GJK_LIBCCD (final for an
  // obstacle pair whose gap reaches GJK's hull distance); level 4 (final) is the mesh's BVH with GJK_INDEP (for the
  // closest points found, and the triangle distance of two of the arm's meshes). A floor
  // pair is exact at level 1, or at level 2 after the outer polytope's lowest vertex.
  // `final` is set when no higher level can do better. `done`: the levels already computed
  // (their bound is the caller's to keep; only the levels after it are computed). `upper` is
  // set to the distance between two points of the pair's solids found on the way (inf: none).
  // `hull_upper`, when given, is lowered to GJK's distance of the pair's hulls where a hull
  // level runs (the distance of two points of the hulls: what a hull bound can reach).
  // `dir`, when given, is set to the unit direction (a toward b) of the gap that gave the
  // bound, where it came from a primitive's projection or GJK (else left as it is).
  double bound(int p, const Eigen::Isometry3d* P, int level, bool& final, double& upper, int done = 0,
               double* hull_upper = nullptr, Eigen::Vector3d* dir = nullptr) const;
  // Obstacle pair p of a mesh and a sphere, box or cylinder at the world geometry poses P:
  // the smallest distance from a vertex of the mesh's hull (a point of the mesh) to the
  // primitive, less the grown margins: an upper bound of the pair's distance; inf for other
  // pairs.
  double vertex_upper(int p, const Eigen::Isometry3d* P) const;
  // Pair p's distance as FCL finds it (its BVH for a mesh, GJK_INDEP) at P, as an upper
  // bound: the distance of its witness points less the grown margins where that is below
  // `seed` (an upper bound known already, which prunes FCL's search), else seed (and for the
  // floor, half-spaces and point clouds).
  double bvh_upper(int p, const Eigen::Isometry3d* P, double seed) const;

  // Scratch kept for later calls (one per thread that used it), so that a call allocates
  // nothing once warm.
  std::unique_ptr<CertScratch> acquire(int depth) const;
  void release(std::unique_ptr<CertScratch> w) const;

 private:
  mutable std::mutex pool_mutex_;
  mutable std::vector<std::unique_ptr<CertScratch>> pool_;
};

// One evaluated configuration of a bisection: its geometry poses and per-pair bounds.
struct CertNode {
  double s = 0.0;
  bool failed = false;
  bool ready = false;            // its arrays are allocated (CertScratch::node)
  uint32_t gen = 0;
  std::vector<double> q;
  std::vector<Eigen::Isometry3d> P;
  std::vector<Eigen::Vector3d> axis_o, axis_u;   // joint j's axis here: a point, its direction (world)
  std::vector<double> bnd;
  std::vector<uint32_t> stamp;   // bnd[p] is valid when stamp[p] == gen
  std::vector<uint8_t> level;    // the bound level computed (Certifier::bound)
  std::vector<uint8_t> final;    // no higher level can do better
  std::vector<Eigen::Vector3d> plane;   // per pair: the second-order test's direction here
  std::vector<double> plane_gap;        // ... the gap along it (-inf: none)
  std::vector<double> plane_b;          // ... and the other side's least extent along it
  std::vector<uint32_t> plane_stamp;    // valid when == gen
  double seen = 0.0;             // the smallest obstacle pair's `upper` found here (CertResult::seen)
  double seen_hull = 0.0;        // ... and hull distance, of pair hull_p (CertResult::seen_hull)
  int hull_p = -1;
};

// Work buffers of one thread: reused by every edge and span it certifies. A node's and a
// depth's arrays are allocated the first time they are used (most certifications stay a
// few levels deep of the 48 allowed).
struct CertScratch {
  std::vector<CertNode> nodes;            // two ends + one midpoint per depth; never resized
  std::vector<std::vector<int>> lists;    // pairs still to cover, per depth
  std::vector<int> all;
  std::vector<Eigen::Isometry3d> F, P;
  std::vector<double> w;
  std::vector<double> dq;                 // an edge's qb - qa
  // nodes 0 and 1 hold the ends of the last edge certified with this scratch (bounds at
  // distance tolerance ends_tol): Certifier::edge takes an end it meets again from them.
  // forget() drops them (certify_tasks, at each run's start: a call's results and counts
  // depend on its own edges alone).
  bool ends_valid = false;
  double ends_tol = 0.0;
  void forget();
  CertScratch(const Certifier& c, int depth);
  CertNode& node(size_t i) {
    CertNode& nd = nodes[i];
    if (!nd.ready) make(nd);
    return nd;
  }
  int* list(int depth) {
    auto& l = lists[size_t(depth)];
    if (l.size() != n_pairs_) l.resize(n_pairs_);
    return l.data();
  }

 private:
  void make(CertNode& nd) const;
  size_t n_pairs_, n_geoms_;
  int n_joints_;
};

// Run f(i, scratch) for i in [0, N) on up to `threads` threads (0 = all cores), one
// scratch per thread, at least `per_thread` tasks per thread started, in runs of `run`
// consecutive tasks, each on one scratch that forgets (CertScratch::forget) at its start.
void certify_tasks(const Certifier& c, const CertSettings& s, int64_t N, int threads, int64_t per_thread,
                   const std::function<void(int64_t, CertScratch&)>& f, int64_t run = 1);

// Certify the straight edges qa[i] -> qb[i] (E rows of the chain's n joints each) on up
// to `threads` threads: up to 16 edges on one thread, all in one run, else in runs of 8
// consecutive edges (certify_tasks). A run's edges share their ends (Certifier::edge), and
// runs balance edges whose costs differ a hundredfold; the results and counts are the same
// on any number of threads.
std::vector<CertResult> certify_edges(const Certifier& c, const double* qa, const double* qb, int64_t E,
                                      const CertSettings& s, int threads);

// Distances of two posed primitives, for tests: FCL's and the certified bounds.
struct PairDistance {
  double fcl_indep, fcl_libccd;      // FCL's distances, GJK solvers GST_INDEP and GST_LIBCCD
  double gap_indep, gap_libccd;      // separating gaps along each solver's witness direction
  double gap_gjk;                    // the gap along armdb's GJK's closest direction
  double cheap, lower;               // level-1 bound; the best certified bound
  double upper;                      // the distance between two points of the solids found
};
PairDistance pair_distance(int ka, const Eigen::Isometry3d& Ta, const Eigen::Vector3d& sa, int kb,
                           const Eigen::Isometry3d& Tb, const Eigen::Vector3d& sb);

}  // namespace armdb
