// armdb._core bindings: the compiled chain (forward kinematics, TCP pose IK, geometry poses,
// contacts of geometry pairs).
#include <algorithm>
#include <cmath>
#include <tuple>
#include <vector>

#include <pybind11/complex.h>

#include "bind.h"
#include "bind_common.h"
#include "builder.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

namespace {

// (body, kind, pose 4x4, size 3, mesh or None): one geometry of a chain.
using GeomIn = std::tuple<int, int, Arr<double>, Arr<double>, std::shared_ptr<Mesh>>;
// (parent, origin 4x4, axis 3, prismatic, leader, multiplier, offset, reach): a mimic body.
using MimicIn = std::tuple<int, Arr<double>, Arr<double>, bool, int, double, double, double>;

std::vector<Geom> geoms_of(const std::vector<GeomIn>& in, const char* what) {
  std::vector<Geom> out;
  for (const auto& [body, kind, pose, size, mesh] : in) {
    check_shape(pose, {4, 4}, what);
    check_shape(size, {3}, what);
    if (kind < 0 || kind > 3) throw std::invalid_argument(std::string(what) + ": kind must be 0..3");
    if ((kind == MESH) != bool(mesh)) throw std::invalid_argument(std::string(what) + ": a mesh geometry needs its mesh");
    out.push_back({body, kind, iso(pose.data()), Vector3d(size.at(0), size.at(1), size.at(2)), 0.0, mesh});
  }
  return out;
}

PyChain make_chain(Arr<double> origins, Arr<double> axes, Arr<double> tool, std::vector<GeomIn> geoms,
                   std::vector<GeomIn> occ, std::vector<MimicIn> mimic, py::object self_pairs) {
  PyChain pc;
  const int n = int(origins.shape(0));
  check_shape(origins, {n, 4, 4}, "origins");
  check_shape(axes, {n, 3}, "axes");
  check_shape(tool, {4, 4}, "tool");
  pc.chain.n = n;
  for (int j = 0; j < n; ++j) {
    pc.chain.origins.push_back(iso(origins.data() + 16 * j));
    pc.chain.axes.emplace_back(axes.at(j, 0), axes.at(j, 1), axes.at(j, 2));
    pc.chain.axes.back().normalize();
  }
  for (const auto& [parent, origin, axis, prismatic, leader, mult, offset, reach] : mimic) {
    check_shape(origin, {4, 4}, "mimic origin");
    check_shape(axis, {3}, "mimic axis");
    pc.chain.mimic.push_back({parent, iso(origin.data()), Vector3d(axis.at(0), axis.at(1), axis.at(2)), prismatic,
                              leader, mult, offset, reach});
  }
  pc.chain.geoms = geoms_of(geoms, "geometry");
  pc.chain.occ = geoms_of(occ, "raster geometry");
  pc.chain.tool = iso(tool.data());
  pc.chain.finalize();
  pc.shapes = std::make_unique<ChainShapes>(pc.chain);
  if (!self_pairs.is_none()) {
    const auto pairs = self_pairs.cast<Arr<int64_t>>();
    const int64_t G = int64_t(pc.chain.geoms.size());
    pc.shapes->self_pairs.clear();
    if (pairs.size()) {
      check_shape(pairs, {-1, 2}, "self pairs");
      for (py::ssize_t i = 0; i < pairs.shape(0); ++i) {
        const int64_t a = pairs.at(i, 0), b = pairs.at(i, 1);
        if (a < 0 || b < 0 || a >= G || b >= G || a == b) throw std::invalid_argument("self pair index out of range");
        pc.shapes->self_pairs.emplace_back(int(a), int(b));
      }
    }
  }
  return pc;
}

}  // namespace

void bind_kinematics(py::module_& m) {
  py::class_<PyChain>(m, "Chain")
      .def(py::init(&make_chain), py::arg("origins"), py::arg("axes"), py::arg("tool"), py::arg("geoms"),
           py::arg("occ") = std::vector<GeomIn>{}, py::arg("mimic") = std::vector<MimicIn>{},
           py::arg("self_pairs") = py::none(),
           "geoms, occ: [(body, kind, pose, size, mesh or None)] (occ: what the database rasterizes, default "
           "geoms); mimic: [(parent, origin, axis, prismatic, leader, multiplier, offset, reach)]; self_pairs: "
           "(P, 2) geometry indices checked for self-collision (default: bodies neither equal nor parent and child).")
      .def_property_readonly("n_bodies", [](const PyChain& pc) { return pc.chain.bodies(); })
      .def_property_readonly("dof", [](const PyChain& pc) { return pc.chain.n; })
      .def("fk", [](const PyChain& pc, Arr<double> q) {
        const int n = pc.chain.n;
        if (q.ndim() != 2 || q.shape(1) != n) throw std::invalid_argument("q must have shape (N, dof)");
        const int64_t N = q.shape(0);
        const int B = pc.chain.bodies();
        py::array_t<double> out({py::ssize_t(N), py::ssize_t(B), py::ssize_t(4), py::ssize_t(4)});
        double* o = out.mutable_data();
        const double* Q = q.data();
        {
          py::gil_scoped_release nogil;
          std::vector<Isometry3d> F(B);
          for (int64_t i = 0; i < N; ++i) {
            pc.chain.fk(Q + i * n, F.data());
            for (int b = 0; b < B; ++b) put(F[b], o + (i * B + b) * 16);
          }
        }
        return out;
      }, "World frames (N, bodies, 4, 4) of the bodies (chain, then mimic) for joint angles q (N, dof), rad.")
      .def("tcp", [](const PyChain& pc, Arr<double> q) {
        const int n = pc.chain.n;
        if (q.ndim() != 2 || q.shape(1) != n) throw std::invalid_argument("q must have shape (N, dof)");
        const int64_t N = q.shape(0);
        py::array_t<double> out({py::ssize_t(N), py::ssize_t(3)});
        double* o = out.mutable_data();
        const double* Q = q.data();
        {
          py::gil_scoped_release nogil;
          std::vector<Isometry3d> F(pc.chain.bodies());
          for (int64_t i = 0; i < N; ++i) {
            const Vector3d p = tcp_point(pc.chain, Q + i * n, F.data());
            for (int a = 0; a < 3; ++a) o[3 * i + a] = p[a];
          }
        }
        return out;
      }, "TCP positions (N, 3) for joint angles q (N, dof), rad.")
      .def("tcp_lengths", [](const PyChain& pc, Arr<double> qa, Arr<double> qb, double step) {
        const int n = pc.chain.n;
        if (qa.ndim() != 2 || qa.shape(1) != n) throw std::invalid_argument("qa must have shape (E, dof)");
        check_shape(qb, {int(qa.shape(0)), n}, "qb");
        if (!(step > 0)) throw std::invalid_argument("step must be > 0");
        const int64_t E = qa.shape(0);
        py::array_t<double> out(E);
        double* o = out.mutable_data();
        const double *A = qa.data(), *B = qb.data();
        {
          py::gil_scoped_release nogil;
          std::vector<Isometry3d> F;
          std::vector<double> q;
          for (int64_t e = 0; e < E; ++e) o[e] = tcp_length(pc.chain, A + e * n, B + e * n, step, F, q);
        }
        return out;
      }, py::arg("qa"), py::arg("qb"), py::arg("step"),
         "TCP path lengths (E,) of the straight joint edges qa[i] -> qb[i] (both (E, dof), rad), each sampled at "
         "max(1, ceil(max_j |qb - qa| / step)) equal pieces (at most `step` rad apart per joint).")
      .def("tcp_ik", [](const PyChain& pc, Arr<double> p, Arr<double> seeds, Arr<double> lo, Arr<double> hi,
                        double tol, int iterations, py::object rotation, double w) {
        const int n = pc.chain.n;
        if (seeds.ndim() != 2 || seeds.shape(1) != n) throw std::invalid_argument("seeds must have shape (S, dof)");
        check_shape(p, {3}, "p");
        check_shape(lo, {n}, "lo");
        check_shape(hi, {n}, "hi");
        Eigen::Matrix3d R;
        const bool oriented = !rotation.is_none();
        if (oriented) {
          const auto r = rotation.cast<Arr<double>>();
          check_shape(r, {3, 3}, "rotation");
          for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b) R(a, b) = r.at(a, b);
        }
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
            E[i] = pose_ik(pc.chain, target, oriented ? &R : nullptr, w, lo.data(), hi.data(), Q + i * n,
                           iterations, tol);
        }
        return py::make_tuple(q, err);
      }, py::arg("p"), py::arg("seeds"), py::arg("lo"), py::arg("hi"), py::arg("tol"), py::arg("iterations"),
         py::arg("rotation") = py::none(), py::arg("w") = 0.1,
         "IK of the TCP from each seed (S, dof): position p, and orientation `rotation` (3x3) when given, its "
         "error weighted by w (m per rad). Returns (q (S, dof), error norm (S,)).")
      .def("geom_poses", [](const PyChain& pc, Arr<double> q) {
        const int n = pc.chain.n;
        if (q.ndim() != 2 || q.shape(1) != n) throw std::invalid_argument("q must have shape (N, dof)");
        const int64_t N = q.shape(0), G = int64_t(pc.chain.geoms.size());
        py::array_t<double> out({py::ssize_t(N), py::ssize_t(G), py::ssize_t(4), py::ssize_t(4)});
        double* o = out.mutable_data();
        ChainData d;
        for (int64_t i = 0; i < N; ++i) {
          geom_poses(pc.chain, q.data() + i * n, d);
          for (int64_t g = 0; g < G; ++g) put(d.P[g], o + (i * G + g) * 16);
        }
        return out;
      })
      .def("pair_contacts", [](const PyChain& pc, Arr<double> q, Arr<int64_t> pairs, int threads) {
        const int n = pc.chain.n;
        if (q.ndim() != 2 || q.shape(1) != n) throw std::invalid_argument("q must have shape (N, dof)");
        const int64_t G = int64_t(pc.chain.geoms.size());
        std::vector<std::pair<int, int>> ps;
        if (pairs.size()) {
          check_shape(pairs, {-1, 2}, "pairs");
          for (py::ssize_t i = 0; i < pairs.shape(0); ++i) {
            const int64_t a = pairs.at(i, 0), b = pairs.at(i, 1);
            if (a < 0 || b < 0 || a >= G || b >= G) throw std::invalid_argument("pair index out of range");
            ps.emplace_back(int(a), int(b));
          }
        }
        const int64_t N = q.shape(0), P = int64_t(ps.size());
        py::array_t<bool> out({py::ssize_t(N), py::ssize_t(P)});
        auto* o = reinterpret_cast<uint8_t*>(out.mutable_data());
        const double* Q = q.data();
        {
          py::gil_scoped_release nogil;
          parallel_for_data<ChainData>(N, threads, [&](int64_t i, ChainData& d) {
            pair_contacts(pc.chain, *pc.shapes, ps, Q + i * n, d, o + i * P);
          });
        }
        return out;
      }, py::arg("q"), py::arg("pairs"), py::arg("threads") = 0,
         "(N, P): is geometry pair p in contact (FCL, containment included) at configuration i?")
      .def("rest_reach", [](const PyChain& pc, int b) { return rest_reach(pc.chain, b); })
      .def("plane_halfwidth", [](const PyChain& pc) { return plane_halfwidth(pc.chain); })
      .def_property_readonly("self_pairs", [](const PyChain& pc) { return pc.shapes->self_pairs; });
  py::class_<YawPlanar>(m, "YawPlanarIK",
                        "Step 1's analytic IK of an arm of the shipped arm's shape (plan/ik.py's YawPlanarGeometry).")
      .def(py::init([](Arr<double> p1, Arr<double> ex, Arr<double> ey, Arr<double> ez, std::complex<double> p2,
                       double d, std::vector<std::complex<double>> c, Arr<double> s) {
             for (auto* a : {&p1, &ex, &ey, &ez, &s}) check_shape(*a, {3}, "YawPlanarIK: vectors");
             if (c.size() != 3) throw std::invalid_argument("YawPlanarIK: three link vectors");
             auto v3 = [](const Arr<double>& a) { return Vector3d(a.at(0), a.at(1), a.at(2)); };
             return YawPlanar{v3(p1), v3(ex), v3(ey), v3(ez), p2, d, {c[0], c[1], c[2]}, {s.at(0), s.at(1), s.at(2)}};
           }),
           py::arg("p1"), py::arg("ex"), py::arg("ey"), py::arg("ez"), py::arg("p2"), py::arg("d"), py::arg("c"),
           py::arg("s"))
      .def("solve", [](const YawPlanar& g, Arr<double> p, int n_phi, std::vector<double> q5, Arr<double> lo,
                       Arr<double> hi) {
        check_shape(p, {3}, "p");
        check_shape(lo, {5}, "lo");
        check_shape(hi, {5}, "hi");
        if (n_phi < 1) throw std::invalid_argument("YawPlanarIK.solve: n_phi must be >= 1");
        std::vector<double> rows;
        {
          py::gil_scoped_release nogil;
          rows = yaw_planar_ik(g, Vector3d(p.at(0), p.at(1), p.at(2)), n_phi, q5, lo.data(), hi.data());
        }
        py::array_t<double> out({py::ssize_t(rows.size() / 5), py::ssize_t(5)});
        std::copy(rows.begin(), rows.end(), out.mutable_data());
        return out;
      }, py::arg("p"), py::arg("n_phi"), py::arg("q5"), py::arg("lo"), py::arg("hi"),
         "Every branch (shoulder x elbow x n_phi approach pitches x q5 values) within [lo, hi], duplicates at 1e-7 "
         "rad dropped; (M, 5) rad.");
}
