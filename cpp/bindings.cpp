// pybind11 module armdb._core: plain functions over numpy arrays. Work runs without the
// GIL; batched calls split over threads.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <atomic>
#include <stdexcept>
#include <thread>

#include "builder.h"
#include "chunks.h"
#include "exact.h"
#include "geometry.h"
#include "kinematics.h"
#include "search.h"

namespace py = pybind11;
using namespace armdb;
using Eigen::Isometry3d;
using Eigen::Vector3d;

namespace {

template <class T>
using Arr = py::array_t<T, py::array::c_style | py::array::forcecast>;

template <class T>
py::array_t<T> to_numpy(std::vector<T>&& v) {
  auto* p = new std::vector<T>(std::move(v));
  py::capsule owner(p, [](void* x) { delete static_cast<std::vector<T>*>(x); });
  return py::array_t<T>({py::ssize_t(p->size())}, {py::ssize_t(sizeof(T))}, p->data(), owner);
}

Isometry3d iso(const double* m) {
  Isometry3d T = Isometry3d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) T.matrix()(r, c) = m[r * 4 + c];
  return T;
}

void put(const Isometry3d& T, double* m) {
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m[r * 4 + c] = T.matrix()(r, c);
}

void check_shape(const py::array& a, std::vector<py::ssize_t> shape, const char* what) {
  if (a.ndim() != py::ssize_t(shape.size())) throw std::invalid_argument(std::string(what) + ": wrong number of dimensions");
  for (size_t i = 0; i < shape.size(); ++i)
    if (shape[i] >= 0 && a.shape(i) != shape[i]) throw std::invalid_argument(std::string(what) + ": wrong shape");
}

// Row bounds [a[i], b[i]) for ChunkCache: two 1-D arrays of one length.
void check_rows(const Arr<int64_t>& a, const Arr<int64_t>& b) {
  if (a.ndim() != 1 || b.ndim() != 1 || a.size() != b.size()) throw std::invalid_argument("a, b: 1-D, same length");
}

struct PyChain {
  Chain chain;
  std::unique_ptr<ChainShapes> shapes;
};

PyChain make_chain(Arr<double> origins, Arr<double> axes, Arr<int> body, Arr<int> kind, Arr<double> pose,
                   Arr<double> size, Arr<double> tool) {
  PyChain pc;
  const int n = int(origins.shape(0));
  check_shape(origins, {n, 4, 4}, "origins");
  check_shape(axes, {n, 3}, "axes");
  const int m = int(body.shape(0));
  check_shape(kind, {m}, "kind");
  check_shape(pose, {m, 4, 4}, "pose");
  check_shape(size, {m, 3}, "size");
  check_shape(tool, {4, 4}, "tool");
  pc.chain.n = n;
  for (int j = 0; j < n; ++j) {
    pc.chain.origins.push_back(iso(origins.data() + 16 * j));
    pc.chain.axes.emplace_back(axes.at(j, 0), axes.at(j, 1), axes.at(j, 2));
    pc.chain.axes.back().normalize();
  }
  for (int g = 0; g < m; ++g) {
    if (body.at(g) < 0 || body.at(g) > n) throw std::invalid_argument("geometry body index out of range");
    if (kind.at(g) < 0 || kind.at(g) > 2) throw std::invalid_argument("geometry kind must be 0, 1 or 2");
    pc.chain.geoms.push_back({body.at(g), kind.at(g), iso(pose.data() + 16 * g),
                              Vector3d(size.at(g, 0), size.at(g, 1), size.at(g, 2)), 0.0});
  }
  pc.chain.tool = iso(tool.data());
  pc.chain.finalize();
  pc.shapes = std::make_unique<ChainShapes>(pc.chain);
  return pc;
}

Obstacles make_obstacles(Arr<int> kind, Arr<double> pose, Arr<double> size) {
  Obstacles o;
  const int k = int(kind.shape(0));
  check_shape(pose, {k, 4, 4}, "obstacle pose");
  check_shape(size, {k, 3}, "obstacle size");
  for (int i = 0; i < k; ++i)
    o.add(kind.at(i), iso(pose.data() + 16 * i), Vector3d(size.at(i, 0), size.at(i, 1), size.at(i, 2)));
  return o;
}

JointGrid make_grid(const std::vector<Arr<double>>& values) {
  JointGrid g;
  for (const auto& v : values) g.values.emplace_back(v.data(), v.data() + v.size());
  return g;
}

VoxelGrid make_vox(Arr<double> origin, double edge, std::array<int, 3> shape, bool morton) {
  VoxelGrid v;
  v.origin = Vector3d(origin.at(0), origin.at(1), origin.at(2));
  v.edge = edge;
  for (int i = 0; i < 3; ++i) {
    if (shape[i] < 1) throw std::invalid_argument("voxel grid shape must be positive");
    v.shape[i] = shape[i];
  }
  v.morton = morton;
  v.finalize();
  return v;
}

// Run f(i) for i in [0, N) over `threads` threads (0 = hardware concurrency).
template <class F>
void parallel_for(int64_t N, int threads, F f) {
  int T = threads > 0 ? threads : int(std::max(1u, std::thread::hardware_concurrency()));
  T = int(std::min<int64_t>(T, std::max<int64_t>(1, N / 64)));
  if (T <= 1) {
    for (int64_t i = 0; i < N; ++i) f(i);
    return;
  }
  std::atomic<int64_t> next{0};
  std::vector<std::thread> pool;
  for (int t = 0; t < T; ++t)
    pool.emplace_back([&] {
      for (int64_t i; (i = next.fetch_add(64)) < N;)
        for (int64_t j = i; j < std::min(N, i + 64); ++j) f(j);
    });
  for (auto& th : pool) th.join();
}

template <class R, class F>
py::array_t<R> batch(const PyChain& pc, Arr<double> q, int threads, F f) {
  const int n = pc.chain.n;
  if (q.ndim() != 2 || q.shape(1) != n) throw std::invalid_argument("q must have shape (N, " + std::to_string(n) + ")");
  const int64_t N = q.shape(0);
  py::array_t<R> out(N);
  R* o = out.mutable_data();
  const double* Q = q.data();
  {
    py::gil_scoped_release nogil;
    parallel_for(N, threads, [&](int64_t i) { o[i] = f(Q + i * n); });
  }
  return out;
}

py::dict csr_dict(CSR&& c, const char* prefix) {
  py::dict d;
  d[(std::string(prefix) + "_indptr").c_str()] = to_numpy(std::move(c.indptr));
  d[(std::string(prefix) + "_ids").c_str()] = to_numpy(std::move(c.ids));
  return d;
}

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
  for (const auto& x : {w, wg}) {
    if (K < 1 || int(x.size()) != m) throw std::invalid_argument("wrist index has the wrong length");
    for (int i = 0; i < m; ++i)
      if (x[i] < 0 || x[i] >= dims[i]) throw std::invalid_argument("wrist index out of range");
  }
  return {K, WristGrid(dims)};
}

}  // namespace

void bind_certify(py::module_& m);   // bind_certify.cpp

PYBIND11_MODULE(_core, m) {
  m.doc() = "armdb C++ core: kinematics, exact geometry (analytic + FCL), database builders";
  bind_certify(m);

  py::class_<PyChain>(m, "Chain")
      .def(py::init(&make_chain), py::arg("origins"), py::arg("axes"), py::arg("body"), py::arg("kind"),
           py::arg("pose"), py::arg("size"), py::arg("tool"))
      .def_property_readonly("dof", [](const PyChain& pc) { return pc.chain.n; })
      .def("fk", [](const PyChain& pc, Arr<double> q) {
        const int n = pc.chain.n;
        if (q.ndim() != 2 || q.shape(1) != n) throw std::invalid_argument("q must have shape (N, dof)");
        const int64_t N = q.shape(0);
        py::array_t<double> out({py::ssize_t(N), py::ssize_t(n + 1), py::ssize_t(4), py::ssize_t(4)});
        double* o = out.mutable_data();
        const double* Q = q.data();
        {
          py::gil_scoped_release nogil;
          std::vector<Isometry3d> F(n + 1);
          for (int64_t i = 0; i < N; ++i) {
            pc.chain.fk(Q + i * n, F.data());
            for (int b = 0; b <= n; ++b) put(F[b], o + (i * (n + 1) + b) * 16);
          }
        }
        return out;
      }, "World frames (N, dof+1, 4, 4) of the bodies for joint angles q (N, dof), rad.")
      .def("position_ik", [](const PyChain& pc, Arr<double> p, Arr<double> seeds, Arr<double> lo, Arr<double> hi,
                             double tol, int iterations) {
        const int n = pc.chain.n;
        if (seeds.ndim() != 2 || seeds.shape(1) != n) throw std::invalid_argument("seeds must have shape (S, dof)");
        check_shape(p, {3}, "p");
        check_shape(lo, {n}, "lo");
        check_shape(hi, {n}, "hi");
        const int64_t S = seeds.shape(0);
        py::array_t<double> q({py::ssize_t(S), py::ssize_t(n)});
        py::array_t<double> err(S);
        std::copy(seeds.data(), seeds.data() + S * n, q.mutable_data());
        double* Q = q.mutable_data();
        double* E = err.mutable_data();
        const Vector3d target(p.data()[0], p.data()[1], p.data()[2]);
        {
          py::gil_scoped_release nogil;
          for (int64_t i = 0; i < S; ++i)
            E[i] = position_ik(pc.chain, target, lo.data(), hi.data(), Q + i * n, iterations, tol);
        }
        return py::make_tuple(q, err);
      }, py::arg("p"), py::arg("seeds"), py::arg("lo"), py::arg("hi"), py::arg("tol"), py::arg("iterations"),
         "Position IK of the TCP from each seed (S, dof): (q (S, dof), |p - TCP(q)| (S,)).")
      .def("geom_poses", [](const PyChain& pc, Arr<double> q) {
        const int n = pc.chain.n;
        if (q.ndim() != 2 || q.shape(1) != n) throw std::invalid_argument("q must have shape (N, dof)");
        const int64_t N = q.shape(0), G = int64_t(pc.chain.geoms.size());
        py::array_t<double> out({py::ssize_t(N), py::ssize_t(G), py::ssize_t(4), py::ssize_t(4)});
        double* o = out.mutable_data();
        std::vector<Isometry3d> P;
        for (int64_t i = 0; i < N; ++i) {
          geom_poses(pc.chain, q.data() + i * n, P);
          for (int64_t g = 0; g < G; ++g) put(P[g], o + (i * G + g) * 16);
        }
        return out;
      })
      .def("rest_reach", [](const PyChain& pc, int b) { return rest_reach(pc.chain, b); })
      .def("plane_halfwidth", [](const PyChain& pc) { return plane_halfwidth(pc.chain); })
      .def_property_readonly("self_pairs", [](const PyChain& pc) { return pc.shapes->self_pairs; });

  py::class_<Obstacles>(m, "Obstacles")
      .def(py::init(&make_obstacles), py::arg("kind"), py::arg("pose"), py::arg("size"))
      .def("__len__", [](const Obstacles& o) { return o.kind.size(); });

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

  m.def("astar3", [](Arr<double> cost, Arr<bool> allowed, int64_t s, int64_t g, double e2, Arr<int64_t> forbidden)
            -> py::object {
    if (cost.ndim() != 3) throw std::invalid_argument("cost must be 3-D");
    check_shape(allowed, {cost.shape(0), cost.shape(1), cost.shape(2)}, "allowed");
    const int n[3] = {int(cost.shape(0)), int(cost.shape(1)), int(cost.shape(2))};
    if (s < 0 || g < 0 || s >= cost.size() || g >= cost.size()) throw std::invalid_argument("start/goal id out of range");
    const EdgeSet fe = edge_set(forbidden);
    std::vector<int64_t> path;
    {
      py::gil_scoped_release nogil;
      path = astar3(cost.data(), reinterpret_cast<const uint8_t*>(allowed.data()), n, s, g, e2, fe);
    }
    if (path.empty()) return py::none();
    return to_numpy(std::move(path));
  }, py::arg("cost"), py::arg("allowed"), py::arg("start"), py::arg("goal"), py::arg("e2"), py::arg("forbidden"),
     "F-optimal 26-connected path (flat ids) on a 3-D grid: entering v costs cost[v] + e2 * step length; None if none.");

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

  m.def("check_obstacles", [](const PyChain& pc, const Obstacles& obs, Arr<double> q, int threads) {
    return batch<bool>(pc, q, threads, [&](const double* x) { return hits_obstacles(pc.chain, *pc.shapes, obs, x); });
  }, py::arg("chain"), py::arg("obstacles"), py::arg("q"), py::arg("threads") = 0,
     "FCL: does any moving link touch an obstacle, per configuration.");
  m.def("check_all", [](const PyChain& pc, const Obstacles& obs, Arr<double> q, int threads) {
    return batch<bool>(pc, q, threads, [&](const double* x) {
      return hits_self(pc.chain, *pc.shapes, x) || hits_obstacles(pc.chain, *pc.shapes, obs, x);
    });
  }, py::arg("chain"), py::arg("obstacles"), py::arg("q"), py::arg("threads") = 0,
     "check_self or check_obstacles, in one pass.");
  m.def("check_self", [](const PyChain& pc, Arr<double> q, int threads) {
    return batch<bool>(pc, q, threads, [&](const double* x) { return hits_self(pc.chain, *pc.shapes, x); });
  }, py::arg("chain"), py::arg("q"), py::arg("threads") = 0,
     "FCL: contact between non-adjacent bodies, or a moving body below z = 0, per configuration.");
  m.def("clearance", [](const PyChain& pc, const Obstacles& obs, Arr<double> q, int threads) {
    return batch<double>(pc, q, threads, [&](const double* x) { return min_clearance(pc.chain, *pc.shapes, obs, x); });
  }, py::arg("chain"), py::arg("obstacles"), py::arg("q"), py::arg("threads") = 0);
  m.def("axis_distance", [](const PyChain& pc, const Obstacles& obs, Arr<double> q, int threads) {
    return batch<double>(pc, q, threads, [&](const double* x) { return axis_distance_sum(pc.chain, obs, x); });
  }, py::arg("chain"), py::arg("obstacles"), py::arg("q"), py::arg("threads") = 0,
     "Eq. (1): sum over links and obstacles of the link-axis to obstacle distance.");

  m.def("raster_task", [](const PyChain& pc, std::vector<Arr<double>> values, Arr<double> origin, double edge,
                          std::array<int, 3> shape, int i1, bool morton) {
    const JointGrid g = make_grid(values);
    const VoxelGrid vg = make_vox(origin, edge, shape, morton);
    if (int(g.values.size()) != pc.chain.n) throw std::invalid_argument("one value array per joint is needed");
    if (i1 < 0 || i1 >= int(g.values[0].size())) throw std::invalid_argument("q1 index out of range");
    TaskResult r;
    {
      py::gil_scoped_release nogil;
      r = raster_task(pc.chain, *pc.shapes, g, vg, i1);
    }
    py::dict d = csr_dict(std::move(r.layer23), "layer23");
    for (auto item : csr_dict(std::move(r.layer45), "layer45")) d[item.first] = item.second;
    d["self"] = to_numpy(std::move(r.self));
    return d;
  }, py::arg("chain"), py::arg("values"), py::arg("origin"), py::arg("edge"), py::arg("shape"), py::arg("i1"),
     py::arg("morton") = false, "Configuration-centric build of the configurations with q1 index i1: local CSRs over all voxels.");

  m.def("voxel_task", [](const PyChain& pc, std::vector<Arr<double>> values, Arr<double> origin, double edge,
                         std::array<int, 3> shape, Arr<int64_t> voxels, int scheme, int q1_lo, int q1_hi,
                         bool morton) {
    const JointGrid g = make_grid(values);
    const VoxelGrid vg = make_vox(origin, edge, shape, morton);
    if (int(g.values.size()) != pc.chain.n) throw std::invalid_argument("one value array per joint is needed");
    if (scheme < 0 || scheme > 2) throw std::invalid_argument("scheme must be 0 (1-23-45), 1 (1-234-5) or 2 (brute)");
    std::vector<int64_t> vox(voxels.data(), voxels.data() + voxels.size());
    for (auto v : vox)
      if (v < 0 || v >= vg.size()) throw std::invalid_argument("voxel id out of range");
    q1_hi = std::min(q1_hi, int(g.values[0].size()));
    VoxelSets r;
    {
      py::gil_scoped_release nogil;
      r = voxel_task(pc.chain, *pc.shapes, g, vg, vox, scheme, std::max(0, q1_lo), q1_hi);
    }
    py::dict d = csr_dict(std::move(r.layer23), "layer23");
    for (auto item : csr_dict(std::move(r.layer45), "layer45")) d[item.first] = item.second;
    return d;
  }, py::arg("chain"), py::arg("values"), py::arg("origin"), py::arg("edge"), py::arg("shape"), py::arg("voxels"),
     py::arg("scheme"), py::arg("q1_lo") = 0, py::arg("q1_hi") = 1 << 30, py::arg("morton") = false,
     "Voxel-centric collision sets of the given voxels (rows in the order given; ids that are no voxel: empty).");

  m.def("merge_csr", [](std::vector<std::pair<Arr<int64_t>, Arr<uint32_t>>> parts) {
    std::vector<CSR> cs(parts.size());
    for (size_t i = 0; i < parts.size(); ++i) {
      cs[i].indptr.assign(parts[i].first.data(), parts[i].first.data() + parts[i].first.size());
      cs[i].ids.assign(parts[i].second.data(), parts[i].second.data() + parts[i].second.size());
      if (i && cs[i].indptr.size() != cs[0].indptr.size()) throw std::invalid_argument("CSR parts differ in rows");
      if (cs[i].indptr.empty() || cs[i].indptr.back() != int64_t(cs[i].ids.size())) throw std::invalid_argument("malformed CSR part");
    }
    CSR out;
    {
      py::gil_scoped_release nogil;
      std::vector<const CSR*> ptrs;
      for (auto& c : cs) ptrs.push_back(&c);
      out = merge_csr(ptrs);
    }
    return py::make_tuple(to_numpy(std::move(out.indptr)), to_numpy(std::move(out.ids)));
  }, "Concatenate CSR parts row by row, in order.");

  m.def("voxelize", [](int kind, Arr<double> pose, Arr<double> size, Arr<double> origin, double edge,
                       std::array<int, 3> shape, bool morton) {
    check_shape(pose, {4, 4}, "pose");
    auto ids = voxelize(kind, iso(pose.data()), Vector3d(size.at(0), size.at(1), size.at(2)),
                        make_vox(origin, edge, shape, morton));
    return to_numpy(std::move(ids));
  }, py::arg("kind"), py::arg("pose"), py::arg("size"), py::arg("origin"), py::arg("edge"), py::arg("shape"),
     py::arg("morton") = false, "Sorted ids of the voxels (closed boxes) a posed primitive meets.");

  m.def("meets_box", [](int kind, Arr<double> pose, Arr<double> size, Arr<double> lo, Arr<double> hi) {
    return meets_box(kind, iso(pose.data()), Vector3d(size.at(0), size.at(1), size.at(2)),
                     Vector3d(lo.at(0), lo.at(1), lo.at(2)), Vector3d(hi.at(0), hi.at(1), hi.at(2)));
  }, "Analytic: does the posed primitive meet the closed axis-aligned box [lo, hi]?");
  m.def("fcl_collide", [](int k1, Arr<double> p1, Arr<double> s1, int k2, Arr<double> p2, Arr<double> s2) {
    auto a = make_shape(k1, Vector3d(s1.at(0), s1.at(1), s1.at(2)));
    auto b = make_shape(k2, Vector3d(s2.at(0), s2.at(1), s2.at(2)));
    return fcl_collide(a.get(), iso(p1.data()), b.get(), iso(p2.data()));
  }, "FCL (its own GJK solver): do two posed primitives touch?");
  m.def("fcl_distance", [](int k1, Arr<double> p1, Arr<double> s1, int k2, Arr<double> p2, Arr<double> s2) {
    auto a = make_shape(k1, Vector3d(s1.at(0), s1.at(1), s1.at(2)));
    auto b = make_shape(k2, Vector3d(s2.at(0), s2.at(1), s2.at(2)));
    return fcl_distance(a.get(), iso(p1.data()), b.get(), iso(p2.data()));
  });

  py::class_<ChunkCache>(m, "ChunkCache",
                         "Decoded chunks of a 1-D uint32 dataset, kept; decodes chunks stored with the "
                         "filters shuffle, deflate, fletcher32.")
      .def(py::init<int64_t, int64_t>(), py::arg("n"), py::arg("chunk"))
      .def_property_readonly("n_chunks", &ChunkCache::n_chunks)
      .def_property_readonly("chunk", &ChunkCache::chunk)
      .def("missing", [](const ChunkCache& c, Arr<int64_t> a, Arr<int64_t> b) {
        check_rows(a, b);
        return to_numpy(c.missing(a.data(), b.data(), size_t(a.size())));
      }, "Chunks the rows [a, b) touch that are not decoded yet.")
      .def("decode", [](ChunkCache& c, std::vector<int64_t> ks, std::vector<py::bytes> raws, int threads) {
        std::vector<std::pair<const uint8_t*, size_t>> raw;
        for (auto& b : raws) {          // raws keeps the bytes alive while the GIL is released
          char* p;
          Py_ssize_t n;
          if (PyBytes_AsStringAndSize(b.ptr(), &p, &n) != 0) throw py::error_already_set();
          raw.emplace_back(reinterpret_cast<const uint8_t*>(p), size_t(n));
        }
        std::vector<std::string> why;
        std::vector<int64_t> failed;
        {
          py::gil_scoped_release nogil;
          failed = c.decode(ks, raw, threads, &why);
        }
        return py::make_tuple(to_numpy(std::move(failed)), why);
      }, py::arg("chunks"), py::arg("raw"), py::arg("threads") = 2,
      "Decode chunks from their stored bytes; returns (failed chunks, reasons).")
      .def("put", [](ChunkCache& c, int64_t k, Arr<uint32_t> v) {
        if (v.ndim() != 1) throw std::invalid_argument("v: 1-D");
        c.put(k, v.data(), v.size());
      }, "Chunk k, decoded elsewhere (libhdf5).")
      .def("gather", [](const ChunkCache& c, Arr<int64_t> a, Arr<int64_t> b) {
        check_rows(a, b);
        int64_t total = 0;
        for (py::ssize_t i = 0; i < a.size(); ++i) total += std::max<int64_t>(0, b.data()[i] - a.data()[i]);
        py::array_t<uint32_t> out(total);
        c.gather(a.data(), b.data(), size_t(a.size()), out.mutable_data());
        return out;
      }, "The rows' elements [a[i], b[i]), concatenated.")
      .def("loaded", [](const ChunkCache& c) { return to_numpy(c.loaded()); })
      .def("mark", [](const ChunkCache& c, Arr<int64_t> a, Arr<int64_t> b, py::array out, int64_t span) {
        check_rows(a, b);
        if (!out.dtype().is(py::dtype::of<bool>()) || !(out.flags() & py::array::c_style) || !out.writeable())
          throw std::invalid_argument("out: a writeable C-contiguous bool array");
        auto* o = static_cast<uint8_t*>(out.mutable_data());
        py::gil_scoped_release nogil;
        return c.mark(a.data(), b.data(), size_t(a.size()), o, int64_t(out.size()), span);
      }, py::arg("a"), py::arg("b"), py::arg("out"), py::arg("span") = 1,
      "Set out[id*span : id*span+span] for every id of the rows [a, b); False if an id is out of range.")
      .def_property_readonly("nbytes", &ChunkCache::nbytes)
      .def("retain", [](ChunkCache& c, Arr<int64_t> a, Arr<int64_t> b) {
        check_rows(a, b);
        c.retain(a.data(), b.data(), size_t(a.size()));
      }, "Drop the decoded chunks the rows [a, b) do not touch.");
  m.def("fletcher32", [](py::bytes b) {
    std::string s = b;
    return fletcher32(reinterpret_cast<const uint8_t*>(s.data()), s.size());
  }, "HDF5's Fletcher-32 checksum of the bytes.");
}
