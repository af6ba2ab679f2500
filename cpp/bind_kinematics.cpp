// armdb._core bindings: the compiled chain (forward kinematics, position IK, geometry poses).
#include <vector>

#include "bind.h"
#include "bind_common.h"
#include "builder.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

namespace {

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

}  // namespace

void bind_kinematics(py::module_& m) {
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
}
