// armdb._core bindings: the grid searches (surrogate counts, A* over joints 1-3, wrist
// clearance maps and matching, grid RRT).
#include <algorithm>
#include <utility>

#include <optional>

#include "bind.h"
#include "bind_common.h"
#include "search.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

namespace {

EdgeSet edge_set(const Arr<int64_t>& pairs) {
  EdgeSet e;
  if (pairs.size() == 0) return e;
  check_shape(pairs, {-1, 2}, "forbidden edges");
  for (py::ssize_t i = 0; i < pairs.shape(0); ++i) {
    const int64_t a = pairs.at(i, 0), b = pairs.at(i, 1);
    if (a < 0 || b < 0 || a >= (int64_t(1) << 32) || b >= (int64_t(1) << 32))
      throw std::invalid_argument("forbidden edges: ids must be in [0, 2**32)");
    e.add(a, b);
  }
  return e;
}

// Both wrist indices (start, goal) within the wrist grid dims, of a path of K >= 1 points.
void check_wrist(int K, const std::vector<int>& dims, const std::vector<int>& w, const std::vector<int>& wg) {
  const int m = int(dims.size());
  for (const auto& x : {w, wg}) {
    if (K < 1 || int(x.size()) != m) throw std::invalid_argument("wrist index has the wrong length");
    for (int i = 0; i < m; ++i)
      if (x[i] < 0 || x[i] >= dims[i]) throw std::invalid_argument("wrist index out of range");
  }
}

// (K, wrist grid) of stacked wrist maps; checks dist, the cell ids and both wrist indices.
std::pair<int, WristGrid> wrist_shape(const Arr<bool>& maps, const Arr<double>& dist, const Arr<int64_t>& cell,
                                      const std::vector<int>& w, const std::vector<int>& wg) {
  if (maps.ndim() < 1) throw std::invalid_argument("maps must be (K, wrist grid...)");
  const int K = int(maps.shape(0)), m = int(maps.ndim()) - 1;
  std::vector<int> dims(m);
  std::vector<py::ssize_t> full{K};
  for (int i = 0; i < m; ++i) full.push_back(dims[i] = int(maps.shape(i + 1)));
  if (dist.ndim() != maps.ndim() || !std::equal(full.begin(), full.end(), dist.shape()))
    throw std::invalid_argument("dist must have the shape of maps");
  check_shape(cell, {K}, "cell ids");
  check_wrist(K, dims, w, wg);
  return {K, WristGrid(dims)};
}

// (shape, the wrist grid of its axes after the first) of a (K, wrist grid...) array.
template <class T>
std::pair<std::vector<py::ssize_t>, WristGrid> slices_of(const Arr<T>& a) {
  std::vector<py::ssize_t> shape(a.shape(), a.shape() + a.ndim());
  WristGrid grid(std::vector<int>(shape.begin() + 1, shape.end()));
  return {std::move(shape), std::move(grid)};
}

}  // namespace

void bind_search(py::module_& m) {
  m.def("point_counts", [](Arr<bool> blocked, py::object base) {
    if (blocked.ndim() < 4) throw std::invalid_argument("blocked must have at least 4 dimensions");
    std::vector<py::ssize_t> shape3(blocked.shape(), blocked.shape() + 3);
    const int64_t n123 = shape3[0] * shape3[1] * shape3[2], n45 = n123 ? blocked.size() / n123 : 0;
    Arr<bool> b0;
    const uint8_t* zb = nullptr;
    if (!base.is_none()) {
      b0 = base.cast<Arr<bool>>();
      check_shape(b0, std::vector<py::ssize_t>(blocked.shape(), blocked.shape() + blocked.ndim()), "base");
      zb = reinterpret_cast<const uint8_t*>(b0.data());
    }
    py::array_t<int32_t> count(shape3);
    py::array_t<bool> dead(shape3);
    {
      py::gil_scoped_release nogil;
      point_counts(reinterpret_cast<const uint8_t*>(blocked.data()), zb, n123, n45, count.mutable_data(),
                   reinterpret_cast<uint8_t*>(dead.mutable_data()));
    }
    return py::make_tuple(count, dead);
  }, py::arg("blocked"), py::arg("base") = py::none(),
     "(count, dead) over the first three axes: blocked pairs not in base, and points with every pair blocked.");

  m.def("wrist_obstacles", [](Arr<bool> points) {
    if (points.ndim() < 2) throw std::invalid_argument("points must be (K, wrist grid...) with at least one wrist joint");
    const auto [shape, grid] = slices_of(points);
    py::array_t<bool> out(shape);
    {
      py::gil_scoped_release nogil;
      wrist_obstacles(reinterpret_cast<const uint8_t*>(points.data()), int(shape[0]), grid,
                      reinterpret_cast<uint8_t*>(out.mutable_data()));
    }
    return out;
  }, py::arg("points"),
     "(K, wrist grid...) Step 3's obstacles of each path point's wrist map: the corners of the cells where at least "
     "half of the 2^m corners collide (Eq. (5)), the cells of the neighbouring points OR-ed in but at the ends, and the "
     "colliding points themselves.");

  m.def("astar_points", [](Arr<int32_t> sur, std::optional<Arr<bool>> dead, std::array<int64_t, 3> start,
                           std::array<int64_t, 3> goal, double e1, double e2, int64_t qnum, int64_t n45,
                           Arr<int64_t> excluded, Arr<int64_t> forbidden) -> py::object {
    if (sur.ndim() != 3) throw std::invalid_argument("the surrogate values must be 3-D");
    const int n[3] = {int(sur.shape(0)), int(sur.shape(1)), int(sur.shape(2))};
    if (dead) check_shape(*dead, {sur.shape(0), sur.shape(1), sur.shape(2)}, "dead");
    auto flat = [&](const std::array<int64_t, 3>& x) {
      for (int a = 0; a < 3; ++a)
        if (x[a] < 0 || x[a] >= n[a]) throw std::invalid_argument("start/goal index out of range");
      return (x[0] * n[1] + x[1]) * n[2] + x[2];
    };
    const int64_t s = flat(start), g = flat(goal), N = sur.size();
    const EdgeSet fe = edge_set(forbidden);
    std::vector<double> cost(N);
    std::vector<uint8_t> ok(N);
    const int32_t* v = sur.data();
    const uint8_t* d = dead ? reinterpret_cast<const uint8_t*>(dead->data()) : nullptr;
    for (int64_t i = 0; i < N; ++i) {
      cost[i] = e1 * double(v[i]);
      ok[i] = v[i] <= qnum && (d ? !d[i] : v[i] < n45);
    }
    for (py::ssize_t k = 0; k < excluded.size(); ++k) {
      const int64_t x = excluded.data()[k];
      if (x < 0 || x >= N) throw std::invalid_argument("excluded point out of range");
      ok[x] = 0;
    }
    ok[s] = ok[g] = 1;
    std::vector<int64_t> path;
    {
      py::gil_scoped_release nogil;
      path = s == g ? std::vector<int64_t>{s} : astar3(cost.data(), ok.data(), n, s, g, e2, fe);
    }
    if (path.empty()) return py::none();
    py::array_t<int64_t> out({py::ssize_t(path.size()), py::ssize_t(3)});
    for (size_t k = 0; k < path.size(); ++k) {
      out.mutable_at(k, 0) = path[k] / (int64_t(n[1]) * n[2]);
      out.mutable_at(k, 1) = path[k] / n[2] % n[1];
      out.mutable_at(k, 2) = path[k] % n[2];
    }
    return out;
  }, py::arg("surrogate"), py::arg("dead"), py::arg("start"), py::arg("goal"), py::arg("e1"), py::arg("e2"),
     py::arg("qnum"), py::arg("n45"), py::arg("excluded"), py::arg("forbidden"),
     "plan/astar.py's search_joints123 (method astar) in one call: the points with value <= qnum and a free wrist "
     "pair (not dead; without dead: value < n45), not excluded, allowed, start and goal always; entering a point "
     "costs e1 * its value + e2 * the step length. The path (K, 3) of grid indices, or None.");

  m.def("slice_edt", [](Arr<bool> obstacle) {
    if (obstacle.ndim() < 1) throw std::invalid_argument("obstacle must be (K, wrist grid...)");
    const auto [shape, grid] = slices_of(obstacle);
    py::array_t<double> dist(shape);
    {
      py::gil_scoped_release nogil;
      slice_edt(reinterpret_cast<const uint8_t*>(obstacle.data()), int(shape[0]), grid, dist.mutable_data());
    }
    return dist;
  }, py::arg("obstacle"),
     "(K, wrist grid...) Euclidean distance (grid units) to the nearest True of the same slice; inf if it has none.");

  m.def("wrist_greedy", [](Arr<bool> maps, Arr<double> dist, std::vector<int> w, std::vector<int> wg, double cap,
                           Arr<int64_t> cell, Arr<int64_t> forbidden) -> py::object {
    const auto [K, grid] = wrist_shape(maps, dist, cell, w, wg);
    const EdgeSet fe = edge_set(forbidden);
    std::vector<int> out;
    bool ok;
    {
      py::gil_scoped_release nogil;
      ok = wrist_greedy(reinterpret_cast<const uint8_t*>(maps.data()), dist.data(), K, grid, w.data(), wg.data(),
                        cap, cell.data(), fe, out);
    }
    if (!ok) return py::none();
    py::array_t<int64_t> a({py::ssize_t(K), py::ssize_t(w.size())});
    std::copy(out.begin(), out.end(), a.mutable_data());
    return std::move(a);
  }, py::arg("maps"), py::arg("dist"), py::arg("w_start"), py::arg("w_goal"), py::arg("cap"), py::arg("cell_ids"),
     py::arg("forbidden"), "Greedy wrist matching: (K, m) wrist indices, or None at a dead end.");

  m.def("wrist_greedy_path", [](Arr<bool> blocked, Arr<int64_t> path3, std::vector<int> w, std::vector<int> wg,
                                double cap, Arr<int64_t> forbidden) -> py::object {
    if (blocked.ndim() < 4) throw std::invalid_argument("blocked must have 3 + wrist joints axes");
    check_shape(path3, {-1, 3}, "path3");
    const int K = int(path3.shape(0)), m = int(blocked.ndim()) - 3;
    std::vector<int> dims(m);
    for (int i = 0; i < m; ++i) dims[i] = int(blocked.shape(i + 3));
    const WristGrid grid(dims);
    check_wrist(K, dims, w, wg);
    const int64_t n1 = blocked.shape(1), n2 = blocked.shape(2), M = grid.size;
    std::vector<int64_t> cell(K);
    for (int k = 0; k < K; ++k) {
      const int64_t* x = path3.data() + 3 * k;
      for (int a = 0; a < 3; ++a)
        if (x[a] < 0 || x[a] >= blocked.shape(a)) throw std::invalid_argument("path3 has a point off the grid");
      cell[k] = (x[0] * n1 + x[1]) * n2 + x[2];
    }
    const EdgeSet fe = edge_set(forbidden);
    std::vector<int> out;
    bool ok;
    {
      py::gil_scoped_release nogil;
      const uint8_t* b = reinterpret_cast<const uint8_t*>(blocked.data());
      std::vector<uint8_t> maps(size_t(K) * M), obst(size_t(K) * M);
      for (int k = 0; k < K; ++k) std::copy_n(b + cell[k] * M, M, maps.begin() + size_t(k) * M);
      std::vector<double> dist(size_t(K) * M);
      wrist_obstacles(maps.data(), K, grid, obst.data());
      slice_edt(obst.data(), K, grid, dist.data());
      ok = wrist_greedy(maps.data(), dist.data(), K, grid, w.data(), wg.data(), cap, cell.data(), fe, out);
    }
    if (!ok) return py::none();
    py::array_t<int64_t> a({py::ssize_t(K), py::ssize_t(3 + m)});
    for (int k = 0; k < K; ++k) {
      for (int j = 0; j < 3; ++j) a.mutable_at(k, j) = path3.at(k, j);
      for (int j = 0; j < m; ++j) a.mutable_at(k, 3 + j) = out[size_t(k) * m + j];
    }
    return std::move(a);
  }, py::arg("blocked"), py::arg("path3"), py::arg("w_start"), py::arg("w_goal"), py::arg("cap"), py::arg("forbidden"),
     "plan/wrist.py's match_wrist, greedy, in one call: the wrist maps of the path's points (blocked[path3]), their "
     "obstacles and clearance maps, then the greedy matching. The full grid path (K, 3 + m), or None at a dead end.");

  m.def("wrist_dp", [](Arr<bool> maps, Arr<double> dist, std::vector<int> w, std::vector<int> wg, double cap,
                       Arr<int64_t> cell, Arr<int64_t> forbidden, double pause_cost) {
    const auto [K, grid] = wrist_shape(maps, dist, cell, w, wg);
    const EdgeSet fe = edge_set(forbidden);
    std::vector<int> out;
    int kmax = 0;
    bool ok;
    {
      py::gil_scoped_release nogil;
      ok = wrist_dp(reinterpret_cast<const uint8_t*>(maps.data()), dist.data(), K, grid, w.data(), wg.data(), cap,
                    cell.data(), fe, pause_cost, out, kmax);
    }
    py::object seq = py::none();
    if (ok) {
      const py::ssize_t width = py::ssize_t(w.size()) + 1;
      py::array_t<int64_t> a({py::ssize_t(out.size()) / width, width});
      std::copy(out.begin(), out.end(), a.mutable_data());
      seq = std::move(a);
    }
    return py::make_tuple(seq, kmax);
  }, py::arg("maps"), py::arg("dist"), py::arg("w_start"), py::arg("w_goal"), py::arg("cap"), py::arg("cell_ids"),
     py::arg("forbidden"), py::arg("pause_cost"),
     "Wrist matching over the stacked maps: ((L, 1 + m) states (k, wrist...) or None, largest reachable k).");

  m.def("rrt_grid", [](Arr<bool> blocked, std::vector<int64_t> start, std::vector<int64_t> goal, uint64_t seed,
                       int64_t iterations, double goal_bias, bool axis_steps, Arr<int64_t> forbidden,
                       bool kd_tree) {
    const int d = int(blocked.ndim());
    std::vector<int64_t> dims(blocked.shape(), blocked.shape() + d);
    if (int(start.size()) != d || int(goal.size()) != d) throw std::invalid_argument("start/goal must have one index per joint");
    for (int i = 0; i < d; ++i)
      if (start[i] < 0 || start[i] >= dims[i] || goal[i] < 0 || goal[i] >= dims[i])
        throw std::invalid_argument("start/goal index out of range");
    const EdgeSet fe = edge_set(forbidden);
    RrtResult r;
    {
      py::gil_scoped_release nogil;
      r = rrt_grid(reinterpret_cast<const uint8_t*>(blocked.data()), dims, start, goal, seed, iterations, goal_bias,
                   axis_steps, fe, kd_tree);
    }
    py::object path = r.path.empty() ? py::object(py::none()) : py::object(to_numpy(std::move(r.path)));
    return py::make_tuple(path, r.iterations, r.nodes);
  }, py::arg("blocked"), py::arg("start"), py::arg("goal"), py::arg("seed"), py::arg("iterations"),
     py::arg("goal_bias"), py::arg("axis_steps"), py::arg("forbidden"), py::arg("kd_tree") = true,
     "Grid RRT: (flat ids start..goal or None, iterations used, tree size). kd_tree=False: linear-scan "
     "nearest neighbour (same results).");
}
