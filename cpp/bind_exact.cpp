// armdb._core bindings: obstacle sets and the exact checks of batches of configurations (FCL),
// split over threads without the GIL.
#include <memory>
#include <tuple>
#include <vector>

#include "bind.h"
#include "bind_common.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

namespace {

// (mesh, pose 4x4, margin): one mesh obstacle.
using MeshObstacle = std::tuple<std::shared_ptr<Mesh>, Arr<double>, double>;

Obstacles make_obstacles(Arr<int> kind, Arr<double> pose, Arr<double> size, std::vector<MeshObstacle> meshes) {
  Obstacles o;
  const int k = int(kind.shape(0));
  check_shape(pose, {k, 4, 4}, "obstacle pose");
  check_shape(size, {k, 3}, "obstacle size");
  for (int i = 0; i < k; ++i) {
    if (kind.at(i) < 0 || kind.at(i) > 2) throw std::invalid_argument("obstacle kind must be 0, 1 or 2 (meshes: meshes=)");
    o.add(kind.at(i), iso(pose.data() + 16 * i), Vector3d(size.at(i, 0), size.at(i, 1), size.at(i, 2)));
  }
  for (auto& [mesh, T, margin] : meshes) {
    check_shape(T, {4, 4}, "mesh obstacle pose");
    if (!mesh) throw std::invalid_argument("mesh obstacle without a mesh");
    o.add_mesh(mesh, iso(T.data()), margin);
  }
  return o;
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
    parallel_for_data<ChainData>(N, threads, [&](int64_t i, ChainData& d) { o[i] = f(Q + i * n, d); });
  }
  return out;
}

}  // namespace

void bind_exact(py::module_& m) {
  py::class_<Obstacles>(m, "Obstacles")
      .def(py::init(&make_obstacles), py::arg("kind"), py::arg("pose"), py::arg("size"),
           py::arg("meshes") = std::vector<MeshObstacle>{},
           "Primitives (kind 0-2, pose, size), then meshes [(Mesh, pose, margin)].")
      .def("__len__", [](const Obstacles& o) { return o.kind.size(); });

  m.def("check_obstacles", [](const PyChain& pc, const Obstacles& obs, Arr<double> q, int threads) {
    return batch<bool>(pc, q, threads, [&](const double* x, ChainData& d) { return hits_obstacles(pc.chain, *pc.shapes, obs, x, d); });
  }, py::arg("chain"), py::arg("obstacles"), py::arg("q"), py::arg("threads") = 0,
     "FCL: does any moving link touch an obstacle, per configuration.");
  m.def("check_all", [](const PyChain& pc, const Obstacles& obs, Arr<double> q, int threads) {
    return batch<bool>(pc, q, threads, [&](const double* x, ChainData& d) {
      return hits_self(pc.chain, *pc.shapes, x, d) || hits_obstacles(pc.chain, *pc.shapes, obs, x, d);
    });
  }, py::arg("chain"), py::arg("obstacles"), py::arg("q"), py::arg("threads") = 0,
     "check_self or check_obstacles, in one pass.");
  m.def("check_self", [](const PyChain& pc, Arr<double> q, int threads) {
    return batch<bool>(pc, q, threads, [&](const double* x, ChainData& d) { return hits_self(pc.chain, *pc.shapes, x, d); });
  }, py::arg("chain"), py::arg("q"), py::arg("threads") = 0,
     "FCL: contact between non-adjacent bodies, or a moving body below z = 0, per configuration.");
  m.def("axis_distance", [](const PyChain& pc, const Obstacles& obs, Arr<double> q, int threads) {
    return batch<double>(pc, q, threads, [&](const double* x, ChainData& d) { return axis_distance_sum(pc.chain, obs, x, d); });
  }, py::arg("chain"), py::arg("obstacles"), py::arg("q"), py::arg("threads") = 0,
     "Eq. (1): sum over links and obstacles of the link-axis to obstacle distance.");
}
