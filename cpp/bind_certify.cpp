// Bindings of the certified motion checks (certify.h): armdb._core.Certifier and
// pair_distance. Work runs without the GIL, edges and knot spans split over threads.
#include <algorithm>
#include <cmath>

#include "bind.h"
#include "bind_common.h"
#include "certify.h"

using namespace armdb;
using namespace armdb::pyb;

namespace {

void need(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(what);
}

CertSettings settings(double tight, int64_t max_evals, double cap = std::numeric_limits<double>::infinity()) {
  CertSettings s;
  need(tight >= 0 && max_evals > 0, "tight must be >= 0 and max_evals > 0");
  s.tight = tight;
  s.max_evals = max_evals;
  s.cap = cap;
  return s;
}

py::array_t<double> matrix(const std::vector<double>& v, py::ssize_t cols) {
  py::array_t<double> a({py::ssize_t(v.size()) / std::max<py::ssize_t>(cols, 1), cols});
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

template <class R, class F>
py::array_t<R> per_config(const Certifier& c, const Arr<double>& q, int threads, F f) {
  const int n = c.chain.n;
  need(q.ndim() == 2 && q.shape(1) == n, "q must have shape (N, dof)");
  const int64_t N = q.shape(0);
  py::array_t<R> out(N);
  R* o = out.mutable_data();
  const double* Q = q.data();
  {
    py::gil_scoped_release nogil;
    certify_tasks(c, CertSettings(), N, threads, 64, [&](int64_t i, CertScratch& w) { o[i] = f(Q + i * n, w); });
  }
  return out;
}

py::dict edges(const Certifier& c, Arr<double> qa, Arr<double> qb, double tight, int threads, int64_t max_evals,
               double cap) {
  const int n = c.chain.n;
  need(qa.ndim() == 2 && qa.shape(1) == n && qb.ndim() == 2 && qb.shape(1) == n && qa.shape(0) == qb.shape(0),
       "qa, qb must both have shape (E, dof)");
  const CertSettings s = settings(tight, max_evals, cap);
  const int64_t E = qa.shape(0);
  std::vector<CertResult> res(E);
  {
    py::gil_scoped_release nogil;
    const double *A = qa.data(), *B = qb.data();
    // a thread costs tens of microseconds to start, as much as a few edges
    certify_tasks(c, s, E, threads, 16, [&](int64_t i, CertScratch& w) { res[i] = c.edge(A + i * n, B + i * n, s, w); });
  }
  py::array_t<int8_t> status(E), kind(E);
  py::array_t<double> fail_s(E), clear(E), seen(E);
  py::array_t<int64_t> evals(E);
  for (int64_t i = 0; i < E; ++i) {
    status.mutable_data()[i] = int8_t(res[i].status);
    kind.mutable_data()[i] = int8_t(res[i].fail_kind);
    fail_s.mutable_data()[i] = res[i].fail_s;
    clear.mutable_data()[i] = res[i].clearance;
    seen.mutable_data()[i] = res[i].seen;
    evals.mutable_data()[i] = res[i].evals;
  }
  py::dict d;
  d["status"] = status, d["fail_kind"] = kind, d["fail_s"] = fail_s, d["clearance"] = clear, d["seen"] = seen;
  d["evals"] = evals;
  return d;
}

py::dict spline(const Certifier& c, Arr<double> knots, Arr<double> ctrl, double tight, int threads, int64_t max_evals) {
  SplineData sp;
  sp.dof = c.chain.n;
  need(ctrl.ndim() == 2 && ctrl.shape(1) == sp.dof, "ctrl must have shape (n_ctrl, dof)");
  sp.n_ctrl = int(ctrl.shape(0));
  need(knots.ndim() == 1 && knots.shape(0) == sp.n_ctrl + sp.p + 1 && sp.n_ctrl > sp.p,
       "knots must have n_ctrl + 6 entries (quintic)");
  sp.knots.assign(knots.data(), knots.data() + knots.size());
  sp.ctrl.assign(ctrl.data(), ctrl.data() + ctrl.size());
  for (size_t i = 1; i < sp.knots.size(); ++i) need(sp.knots[i] >= sp.knots[i - 1], "knots must not decrease");
  sp.prepare();
  const CertSettings s = settings(tight, max_evals);
  const int spans = sp.n_ctrl - sp.p;
  std::vector<CertResult> res(spans);
  {
    py::gil_scoped_release nogil;
    certify_tasks(c, s, spans, threads, 2, [&](int64_t i, CertScratch& w) {
      res[i] = c.spline(sp, sp.p + int(i), sp.p + int(i) + 1, s, w);
    });
  }
  CertResult all;
  for (const auto& r : res) {       // spans in order: the first failure comes first
    if (all.status == CERT_OK && r.status != CERT_OK) all.status = r.status, all.fail_kind = r.fail_kind, all.fail_s = r.fail_s;
    all.clearance = std::min(all.clearance, r.clearance);
    all.seen = std::min(all.seen, r.seen);
    all.evals += r.evals;
    for (double u : r.fails)
      if (all.fails.empty() || all.fails.back() != u) all.fails.push_back(u);
  }
  py::dict d;
  d["status"] = all.status, d["fail_kind"] = all.fail_kind, d["fail_u"] = all.fail_s;
  d["clearance"] = all.clearance, d["seen"] = all.seen, d["evals"] = all.evals;
  py::array_t<double> fails(py::ssize_t(all.fails.size()));
  std::copy(all.fails.begin(), all.fails.end(), fails.mutable_data());
  d["fails"] = fails;
  return d;
}

}  // namespace

void bind_certify(py::module_& m) {
  py::class_<Certifier>(m, "Certifier",
                        "Certified (conservative-advancement) checks of edges and quintic B-splines against the "
                        "real obstacles with `margin` clearance, self-collision and the floor.")
      .def(py::init([](const PyChain& pc, const Obstacles& obs, double margin) {
             need(margin >= 0 && std::isfinite(margin), "margin must be a finite number >= 0");
             return Certifier(pc.chain, *pc.shapes, obs, margin);
           }),
           py::arg("chain"), py::arg("obstacles"), py::arg("margin"))
      .def_readonly("margin", &Certifier::margin)
      .def_property_readonly("geom_rates", [](const Certifier& c) { return matrix(c.geom_rate, c.chain.n); },
                             "(geoms, dof): bound of any point's distance from each joint's axis (m per rad)")
      .def_property_readonly("pair_rates", [](const Certifier& c) { return matrix(c.rate, c.chain.n); })
      .def_property_readonly("pairs", [](const Certifier& c) {
        py::array_t<int> a({py::ssize_t(c.pairs.size()), py::ssize_t(3)});
        for (size_t p = 0; p < c.pairs.size(); ++p) {
          a.mutable_at(p, 0) = c.pairs[p].kind, a.mutable_at(p, 1) = c.pairs[p].a, a.mutable_at(p, 2) = c.pairs[p].b;
        }
        return a;
      }, "(pairs, 3): kind (0 obstacle, 1 self, 2 floor), geometry, obstacle or second geometry")
      .def("bounds", [](const Certifier& c, Arr<double> q, int level) {
        need(q.ndim() == 1 && q.shape(0) == c.chain.n && level >= 1 && level <= kFullLevel, "q (dof,), level 1 to 4");
        std::vector<Isometry3d> F(c.chain.bodies()), P(c.chain.geoms.size());
        c.chain.fk(q.data(), F.data());
        for (size_t g = 0; g < P.size(); ++g) P[g] = F[c.chain.geoms[g].body] * c.chain.geoms[g].pose;
        py::array_t<double> out(py::ssize_t(c.pairs.size()));
        for (size_t p = 0; p < c.pairs.size(); ++p) {
          bool fin;
          double upper;
          out.mutable_data()[p] = c.bound(int(p), P.data(), level, fin, upper);
        }
        return out;
      }, py::arg("q"), py::arg("level") = kFullLevel, "Per pair: the distance lower bound at q (m).")
      .def("violates", [](const Certifier& c, Arr<double> q, bool obstacles_only, int threads) {
        return per_config<bool>(c, q, threads, [&](const double* x, CertScratch& w) {
          return c.violates(x, w.F, w.P, obstacles_only);
        });
      }, py::arg("q"), py::arg("obstacles_only") = false, py::arg("threads") = 0,
         "Per configuration: some pair is not provably its clearance apart (obstacles: the margin; self, floor: "
         "contact); obstacles_only: the obstacle pairs alone.")
      .def("clearance", [](const Certifier& c, Arr<double> q, int threads) {
        return per_config<double>(c, q, threads, [&](const double* x, CertScratch& w) { return c.clearance(x, w.F, w.P); });
      }, py::arg("q"), py::arg("threads") = 0,
         "Per configuration: a lower bound of the smallest obstacle distance (m; 0 at contact).")
      .def("edges", &edges, py::arg("qa"), py::arg("qb"), py::arg("tight") = 0.0, py::arg("threads") = 0,
           py::arg("max_evals") = 100000, py::arg("cap") = std::numeric_limits<double>::infinity(),
           "Certify the straight edges qa[i] -> qb[i]: dict of arrays status (0 certified, 1 too close, 2 grazing, "
           "3 budget), fail_kind, fail_s, clearance (certified lower bound, obstacles; with tight > 0 within tight "
           "of min(seen, cap)), seen (the smallest arm-obstacle point distance found), evals.")
      .def("spline", &spline, py::arg("knots"), py::arg("ctrl"), py::arg("tight") = 0.0, py::arg("threads") = 0,
           py::arg("max_evals") = 100000,
           "Certify a quintic B-spline over u in [0, 1]: dict status, fail_kind, fail_u, fails (every failing "
           "parameter), clearance, seen, evals.");

  m.def("pair_distance", [](int ka, Arr<double> pa, Arr<double> sa, int kb, Arr<double> pb, Arr<double> sb) {
    need(pa.size() == 16 && pb.size() == 16 && sa.size() == 3 && sb.size() == 3, "poses (4, 4), sizes (3,)");
    const auto d = pair_distance(ka, iso(pa.data()), Vector3d(sa.data()[0], sa.data()[1], sa.data()[2]), kb,
                                 iso(pb.data()), Vector3d(sb.data()[0], sb.data()[1], sb.data()[2]));
    py::dict r;
    r["fcl_indep"] = d.fcl_indep, r["fcl_libccd"] = d.fcl_libccd, r["gap_indep"] = d.gap_indep;
    r["gap_libccd"] = d.gap_libccd, r["cheap"] = d.cheap, r["lower"] = d.lower, r["upper"] = d.upper;
    return r;
  }, "Two posed primitives: FCL's distances (fcl_indep, fcl_libccd), the separating gaps along each solver's "
     "witness direction (gap_*), the level-1 bound (cheap), the certified bound (lower) and the distance between "
     "two points of the solids found (upper).");
}
