// armdb._core bindings: obstacle sets and the exact checks of batches of configurations (FCL),
// split over threads without the GIL.
#include <cmath>
#include <memory>
#include <tuple>
#include <vector>

#include "bind.h"
#include "bind_common.h"
#include "points.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

namespace {

// (mesh, pose 4x4, margin): one mesh obstacle; (cloud, pose 4x4, ball radius): one point cloud.
using MeshObstacle = std::tuple<std::shared_ptr<Mesh>, Arr<double>, double>;
using CloudObstacle = std::tuple<std::shared_ptr<PointCloud>, Arr<double>, double>;

Obstacles make_obstacles(Arr<int> kind, Arr<double> pose, Arr<double> size, std::vector<MeshObstacle> meshes,
                         std::vector<CloudObstacle> clouds) {
  Obstacles o;
  const int k = int(kind.shape(0));
  check_shape(pose, {k, 4, 4}, "obstacle pose");
  check_shape(size, {k, 3}, "obstacle size");
  for (int i = 0; i < k; ++i) {
    const int c = kind.at(i);
    if (c != SPHERE && c != BOX && c != CYLINDER && c != PLANE)
      throw std::invalid_argument("obstacle kind must be 0, 1, 2 or 4 (meshes: meshes=, points: clouds=)");
    o.add(c, iso(pose.data() + 16 * i), Vector3d(size.at(i, 0), size.at(i, 1), size.at(i, 2)));
  }
  for (auto& [mesh, T, margin] : meshes) {
    check_shape(T, {4, 4}, "mesh obstacle pose");
    if (!mesh) throw std::invalid_argument("mesh obstacle without a mesh");
    o.add_mesh(mesh, iso(T.data()), margin);
  }
  for (auto& [cloud, T, r] : clouds) {
    check_shape(T, {4, 4}, "point cloud pose");
    if (!cloud) throw std::invalid_argument("point cloud obstacle without a cloud");
    if (!(r >= 0) || !std::isfinite(r)) throw std::invalid_argument("point radius must be finite and >= 0");
    o.add_points(cloud, iso(T.data()), r);
  }
  return o;
}

// Do obstacle i of A and obstacle j of B touch? (Any kinds; two half-spaces meet unless
// they face away from each other with a gap between.)
bool obstacles_touch(const Obstacles& A, size_t i, const Obstacles& B, size_t j) {
  auto solid = [](const Obstacles& O, size_t k) {
    return Solid{O.shape[k].get(), O.mesh[k].get(), &O.pose[k], O.margin[k], O.kind[k], &O.size[k]};
  };
  auto is_solid = [](int kind) { return kind != PLANE && kind != POINTS; };
  if (is_solid(A.kind[i])) return touches_obstacle(solid(A, i), B, j);
  if (is_solid(B.kind[j])) return touches_obstacle(solid(B, j), A, i);
  if (A.kind[i] == POINTS && B.kind[j] == POINTS)
    return A.cloud[i]->meets_cloud(*B.cloud[j], A.inv[i] * B.pose[j], A.size[i][0], B.size[j][0]);
  if (A.kind[i] == POINTS || B.kind[j] == POINTS) {
    const Obstacles& P = A.kind[i] == POINTS ? A : B;
    const Obstacles& H = A.kind[i] == POINTS ? B : A;
    const size_t p = A.kind[i] == POINTS ? i : j, h = A.kind[i] == POINTS ? j : i;
    const Vector3d n = plane_normal(H.pose[h]);
    const double low = n.dot(P.pose[p].translation()) + P.cloud[p]->lowest_along(P.pose[p].linear().transpose() * n);
    return low - P.size[p][0] <= plane_offset(H.pose[h]) + kTouchTol;
  }
  const Vector3d n1 = plane_normal(A.pose[i]), n2 = plane_normal(B.pose[j]);
  if (n1.dot(n2) > -1.0 + 1e-12) return true;
  return -plane_offset(B.pose[j]) <= plane_offset(A.pose[i]) + kTouchTol;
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
           py::arg("meshes") = std::vector<MeshObstacle>{}, py::arg("clouds") = std::vector<CloudObstacle>{},
           "Primitives and half-spaces (kind 0-2 or 4, pose, size), then meshes [(Mesh, pose, margin)], then "
           "point clouds [(PointCloud, pose, ball radius)].")
      .def("__len__", [](const Obstacles& o) { return o.kind.size(); })
      .def_property_readonly("kinds", [](const Obstacles& o) { return o.kind; });
  m.def("obstacles_touch", [](const Obstacles& a, size_t i, const Obstacles& b, size_t j) {
    if (i >= a.kind.size() || j >= b.kind.size()) throw std::invalid_argument("obstacle index out of range");
    return obstacles_touch(a, i, b, j);
  }, py::arg("a"), py::arg("i"), py::arg("b"), py::arg("j"),
     "Exact contact (closed sets) of obstacle i of a and obstacle j of b, any kinds.");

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
