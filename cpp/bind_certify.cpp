// Bindings of the certified motion checks (certify.h): armdb._core.Certifier and
// pair_distance. Work runs without the GIL, edges and knot spans split over threads.
#include <algorithm>
#include <cmath>
#include <optional>

#include "bind.h"
#include "bind_common.h"
#include "builder.h"
#include "certify.h"
#include "shortcut.h"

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
               double cap, bool second_order) {
  const int n = c.chain.n;
  need(qa.ndim() == 2 && qa.shape(1) == n && qb.ndim() == 2 && qb.shape(1) == n && qa.shape(0) == qb.shape(0),
       "qa, qb must both have shape (E, dof)");
  CertSettings s = settings(tight, max_evals, cap);
  s.second_order = second_order;
  const int64_t E = qa.shape(0);
  std::vector<CertResult> res;
  {
    py::gil_scoped_release nogil;
    res = certify_edges(c, qa.data(), qb.data(), E, s, threads);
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

// A grid path validated as plan/validate.py's check_grid_path and path_collisions do with
// a certifying Checker, in one call: the polyline (exact start, the grid points, exact
// goal; an exact end within 1e-9 rad of its grid point is left out), its edges certified
// but those between grid points that `free5` lists (pairs (smaller id, larger id) of
// flat grid ids) and the end segments a certificate is given for, the vertices of the
// certified edges checked (FCL's self contact where an edge is certified, else also the
// certified pairs), and an edge marked when it is not certified or a vertex of it collides.
py::tuple check_grid_path(const Certifier& c, const PyChain& pc, const JointGrid& g, Arr<int64_t> path5,
                          Arr<double> q0, Arr<double> q1, Arr<int64_t> free5, std::optional<Arr<double>> start_cert,
                          std::optional<Arr<double>> goal_cert, int threads) {
  const int n = c.chain.n;
  need(int(g.values.size()) == n && pc.chain.n == n, "the grid and the chain must have the certifier's joints");
  need(path5.ndim() == 2 && path5.shape(1) == n && path5.shape(0) >= 1, "path5 must have shape (L >= 1, dof)");
  need(q0.ndim() == 1 && q0.shape(0) == n && q1.ndim() == 1 && q1.shape(0) == n, "q_start, q_goal must be (dof,)");
  need(free5.ndim() == 2 && free5.shape(1) == 2, "free5 must have shape (F, 2)");
  for (auto* cert : {&start_cert, &goal_cert})
    need(!*cert || ((*cert)->ndim() == 1 && (*cert)->shape(0) == 2), "an end certificate is (clearance, seen)");
  const int64_t L = path5.shape(0);
  const int64_t* P5 = path5.data();
  std::vector<double> qg(size_t(L) * n);
  std::vector<int64_t> ids(L, 0);
  for (int64_t i = 0; i < L; ++i)
    for (int j = 0; j < n; ++j) {
      const int64_t k = P5[i * n + j];
      need(k >= 0 && k < int64_t(g.values[j].size()), "path5 has an index off the grid");
      qg[size_t(i) * n + j] = g.values[j][size_t(k)];
      ids[i] = ids[i] * int64_t(g.values[j].size()) + k;
    }
  auto far = [&](const double* q, const double* x) {
    double d = 0.0;
    for (int j = 0; j < n; ++j) d = std::max(d, std::abs(q[j] - x[j]));
    return d > 1e-9;
  };
  const int off = far(q0.data(), qg.data()) ? 1 : 0;
  const bool tail = far(q1.data(), qg.data() + size_t(L - 1) * n);
  const int64_t M = off + L + (tail ? 1 : 0);
  py::array_t<double> qs_a({py::ssize_t(M), py::ssize_t(n)});
  double* qs = qs_a.mutable_data();
  if (off) std::copy_n(q0.data(), n, qs);
  std::copy(qg.begin(), qg.end(), qs + size_t(off) * n);
  if (tail) std::copy_n(q1.data(), n, qs + size_t(M - 1) * n);

  const int64_t E = M - 1;
  py::array_t<bool> edges_a(E), vert_a(M);
  py::array_t<double> certs_a({py::ssize_t(2), py::ssize_t(E)});
  bool* edges = edges_a.mutable_data();
  bool* vert = vert_a.mutable_data();
  double* certs = certs_a.mutable_data();
  std::fill(edges, edges + E, false);
  std::fill(vert, vert + M, false);
  std::fill(certs, certs + 2 * E, std::numeric_limits<double>::quiet_NaN());
  std::vector<std::pair<int64_t, int64_t>> known(size_t(free5.shape(0)));
  for (size_t k = 0; k < known.size(); ++k) known[k] = {free5.data()[2 * k], free5.data()[2 * k + 1]};
  std::sort(known.begin(), known.end());
  std::vector<uint8_t> todo(E, 1);
  for (int64_t i = 0; i + 1 < L; ++i) {
    const auto key = std::minmax(ids[i], ids[i + 1]);
    if (std::binary_search(known.begin(), known.end(), std::make_pair(key.first, key.second))) todo[i + off] = 0;
  }
  auto given = [&](int64_t e, const std::optional<Arr<double>>& cert) {
    todo[e] = 0;
    certs[e] = cert->data()[0];
    certs[E + e] = cert->data()[1];
  };
  if (off && start_cert) given(0, start_cert);
  if (tail && goal_cert) given(E - 1, goal_cert);

  int64_t n_checks = 0;
  {
    py::gil_scoped_release nogil;
    if (M < 2) {          // a single configuration: checked as collides checks it
      ChainData d;
      std::vector<Isometry3d> F, P;
      vert[0] = hits_self(pc.chain, *pc.shapes, qs, d) || c.violates(qs, F, P, false);
      n_checks = 1;
    } else {
      std::vector<int64_t> ev;
      for (int64_t e = 0; e < E; ++e)
        if (todo[e]) ev.push_back(e);
      std::vector<double> A(ev.size() * n), B(ev.size() * n);
      for (size_t i = 0; i < ev.size(); ++i) {
        std::copy_n(qs + size_t(ev[i]) * n, n, A.begin() + i * n);
        std::copy_n(qs + size_t(ev[i] + 1) * n, n, B.begin() + i * n);
      }
      const std::vector<CertResult> res = certify_edges(c, A.data(), B.data(), int64_t(ev.size()), CertSettings(),
                                                        threads);
      std::vector<uint8_t> touched(M, 0), ends(M, 0);
      for (size_t i = 0; i < ev.size(); ++i) {
        const int64_t e = ev[i];
        const bool ok = res[i].status == CERT_OK;
        edges[e] = !ok;
        certs[e] = res[i].clearance;
        certs[E + e] = res[i].seen;
        n_checks += res[i].evals;
        touched[e] = touched[e + 1] = 1;
        if (ok) ends[e] = ends[e + 1] = 1;
      }
      ChainData d;
      std::vector<Isometry3d> F, P;
      for (int64_t v = 0; v < M; ++v) {
        if (!touched[v]) continue;
        const double* x = qs + size_t(v) * n;
        vert[v] = hits_self(pc.chain, *pc.shapes, x, d) || (!ends[v] && c.violates(x, F, P, false));
        ++n_checks;
      }
      for (int64_t e = 0; e < E; ++e) edges[e] = edges[e] || vert[e] || vert[e + 1];
    }
  }
  return py::make_tuple(qs_a, off, py::cast(ids), edges_a, vert_a, certs_a, n_checks);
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

// plan/shortcut.py's passes 1-4 in one call (shortcut.h).
py::dict shortcut(const Certifier& c, Arr<double> P, Arr<double> certs, Arr<double> L, double l_goal, Arr<double> lo,
                  Arr<double> hi, double tcp_step, double split, double tcp_per_rad, double same_tol,
                  std::vector<double> cut_steps, double cut_min_gain, std::vector<double> relax_steps,
                  double relax_min_gain, int relax_rounds, double jac_eps, double jac_rcond, int threads,
                  bool densify) {
  const int n = c.chain.n;
  need(P.ndim() == 2 && P.shape(1) == n && P.shape(0) >= 2, "P must have shape (M >= 2, dof)");
  const py::ssize_t E = P.shape(0) - 1;
  need(certs.ndim() == 2 && certs.shape(0) == 2 && certs.shape(1) == E, "certs must have shape (2, M - 1)");
  need(L.ndim() == 1 && L.shape(0) == E, "L must have shape (M - 1,)");
  need(lo.ndim() == 1 && lo.shape(0) == n && hi.ndim() == 1 && hi.shape(0) == n, "lo, hi must be (dof,)");
  need(tcp_step > 0 && split >= 0 && relax_rounds >= 0 && jac_eps > 0, "tcp_step, jac_eps > 0; split, relax_rounds >= 0");
  for (double f : cut_steps) need(f > 0 && f <= 0.5, "cut steps must be in (0, 1/2]");
  ShortcutParams prm;
  prm.tcp_step = tcp_step, prm.split = split, prm.tcp_per_rad = tcp_per_rad, prm.same_tol = same_tol;
  prm.cut_steps = std::move(cut_steps), prm.cut_min_gain = cut_min_gain;
  prm.relax_steps = std::move(relax_steps), prm.relax_min_gain = relax_min_gain, prm.relax_rounds = relax_rounds;
  prm.jac_eps = jac_eps, prm.jac_rcond = jac_rcond, prm.threads = threads, prm.densify = densify;
  const std::vector<double> p(P.data(), P.data() + P.size()), cl(certs.data(), certs.data() + E),
      se(certs.data() + E, certs.data() + 2 * E), l(L.data(), L.data() + E);
  ShortcutResult r;
  {
    py::gil_scoped_release nogil;
    r = shortcut_passes(c, p, cl, se, l, l_goal, lo.data(), hi.data(), prm);
  }
  const py::ssize_t M = py::ssize_t(r.P.size()) / n, E2 = M - 1;
  py::array_t<double> P2({M, py::ssize_t(n)}), C2({py::ssize_t(2), E2}), L2(E2);
  std::copy(r.P.begin(), r.P.end(), P2.mutable_data());
  std::copy(r.clear.begin(), r.clear.end(), C2.mutable_data());
  std::copy(r.seen.begin(), r.seen.end(), C2.mutable_data() + E2);
  std::copy(r.L.begin(), r.L.end(), L2.mutable_data());
  py::list pieces;
  for (const auto& pc : r.pieces) {
    const py::ssize_t k = py::ssize_t(pc.clearance.size());
    py::array_t<double> qa(n), qb(n), cc({py::ssize_t(2), k});
    std::copy(pc.qa.begin(), pc.qa.end(), qa.mutable_data());
    std::copy(pc.qb.begin(), pc.qb.end(), qb.mutable_data());
    std::copy(pc.clearance.begin(), pc.clearance.end(), cc.mutable_data());
    std::copy(pc.seen.begin(), pc.seen.end(), cc.mutable_data() + k);
    pieces.append(py::make_tuple(qa, qb, cc));
  }
  py::dict d;
  d["P"] = P2, d["certs"] = C2, d["L"] = L2, d["cuts"] = r.cuts, d["moves"] = r.moves;
  d["n_edges"] = r.n_edges, d["evals"] = r.evals, d["pieces"] = pieces;
  return d;
}

// The world poses of the certifier's geometries at q (dof,).
std::vector<Isometry3d> posed_geoms(const Certifier& c, const Arr<double>& q) {
  need(q.ndim() == 1 && q.shape(0) == c.chain.n, "q must be (dof,)");
  std::vector<Isometry3d> F(c.chain.bodies()), P(c.chain.geoms.size());
  c.chain.fk(q.data(), F.data());
  for (size_t g = 0; g < P.size(); ++g) P[g] = F[c.chain.geoms[g].body] * c.chain.geoms[g].pose;
  return P;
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
        need(level >= 1 && level <= kFullLevel, "level 1 to 4");
        const auto P = posed_geoms(c, q);
        py::array_t<double> out(py::ssize_t(c.pairs.size()));
        for (size_t p = 0; p < c.pairs.size(); ++p) {
          bool fin;
          double upper;
          out.mutable_data()[p] = c.bound(int(p), P.data(), level, fin, upper);
        }
        return out;
      }, py::arg("q"), py::arg("level") = kFullLevel, "Per pair: the distance lower bound at q (m).")
      .def("vertex_uppers", [](const Certifier& c, Arr<double> q) {
        const auto P = posed_geoms(c, q);
        py::array_t<double> out(py::ssize_t(c.pairs.size()));
        for (size_t p = 0; p < c.pairs.size(); ++p) out.mutable_data()[p] = c.vertex_upper(int(p), P.data());
        return out;
      }, py::arg("q"),
         "Per pair at q: a mesh-primitive obstacle pair's upper bound of its distance from the mesh's hull "
         "vertices (m; inf for other pairs), what a clearance report takes before FCL's BVH.")
      .def("bvh_uppers", [](const Certifier& c, Arr<double> q, Arr<double> seed) {
        need(seed.ndim() == 1 && seed.shape(0) == py::ssize_t(c.pairs.size()), "seed must be (pairs,)");
        const auto P = posed_geoms(c, q);
        py::array_t<double> out(py::ssize_t(c.pairs.size()));
        for (size_t p = 0; p < c.pairs.size(); ++p)
          out.mutable_data()[p] = c.bvh_upper(int(p), P.data(), seed.data()[p]);
        return out;
      }, py::arg("q"), py::arg("seed"),
         "Per pair at q: the distance FCL finds (its BVH for a mesh) as an upper bound, where below the pair's "
         "seed (m; FCL's search pruned by it), else the seed.")
      .def("motion_bounds", [](const Certifier& c, Arr<double> qa, Arr<double> qb) {
        need(qa.ndim() == 1 && qa.shape(0) == c.chain.n && qb.ndim() == 1 && qb.shape(0) == c.chain.n,
             "qa, qb must be (dof,)");
        const auto b = c.motion_bounds(qa.data(), qb.data());
        py::array_t<double> out({py::ssize_t(b.size()), py::ssize_t(2)});
        for (size_t p = 0; p < b.size(); ++p) out.mutable_at(p, 0) = b[p][0], out.mutable_at(p, 1) = b[p][1];
        return out;
      }, py::arg("qa"), py::arg("qb"),
         "(pairs, 2): each pair's bound of how far its distance can change along the edge qa -> qb: by "
         "the global rates, and the one the certification uses (at most that: from the geometry's "
         "distances to the joint axes at the edge's ends).")
      .def("second_order_bounds", [](const Certifier& c, Arr<double> qa, Arr<double> qb) {
        need(qa.ndim() == 1 && qa.shape(0) == c.chain.n && qb.ndim() == 1 && qb.shape(0) == c.chain.n,
             "qa, qb must be (dof,)");
        const auto b = c.second_order_bounds(qa.data(), qb.data());
        py::array_t<double> out(py::ssize_t(b.size()));
        std::copy(b.begin(), b.end(), out.mutable_data());
        return out;
      }, py::arg("qa"), py::arg("qb"),
         "(pairs,): each pair's second-order lower bound of its distance along the edge qa -> qb (m; from "
         "each end's separating plane to the midpoint), -inf where the pair has none.")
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
      .def("check_grid_path", &check_grid_path, py::arg("chain"), py::arg("grid"), py::arg("path5"),
           py::arg("q_start"), py::arg("q_goal"), py::arg("free5"), py::arg("start_cert"), py::arg("goal_cert"),
           py::arg("threads") = 0,
           "plan/validate.py's check_grid_path with a certifying Checker in one call: (qs (M, dof), off, the grid "
           "points' flat ids (list), edges (M-1,) bool, vertices (M,) bool, certificates (2, M-1): clearance and seen "
           "of each edge certified or given (nan for the grid edges free5 lists), configurations evaluated).")
      .def("edges", &edges, py::arg("qa"), py::arg("qb"), py::arg("tight") = 0.0, py::arg("threads") = 0,
           py::arg("max_evals") = 100000, py::arg("cap") = std::numeric_limits<double>::infinity(),
           py::arg("second_order") = true,
           "Certify the straight edges qa[i] -> qb[i]: dict of arrays status (0 certified, 1 too close, 2 grazing, "
           "3 budget), fail_kind, fail_s, clearance (certified lower bound, obstacles; with tight > 0 within tight "
           "of min(seen, cap)), seen (the smallest arm-obstacle point distance found), evals. second_order: "
           "the second-order test where the first-order one leaves an interval uncovered.")
      .def("shortcut", &shortcut, py::arg("P"), py::arg("certs"), py::arg("L"), py::arg("l_goal"), py::arg("lo"),
           py::arg("hi"), py::arg("tcp_step"), py::arg("split"), py::arg("tcp_per_rad"), py::arg("same_tol"),
           py::arg("cut_steps"), py::arg("cut_min_gain"), py::arg("relax_steps"), py::arg("relax_min_gain"),
           py::arg("relax_rounds"), py::arg("jac_eps"), py::arg("jac_rcond"), py::arg("threads") = 0,
           py::arg("densify") = false,
           "plan/shortcut.py's passes 1-4 (greedy, corner cuts, relax, corner cuts) on the path P (M, dof) with "
           "its edges' certificates (2, M-1) and TCP lengths (M-1,): dict P, certs, L, cuts, moves, n_edges "
           "(edges certified), evals, pieces (greedy edges to the goal certified as pieces: (qa, qb, certs (2, k))). "
           "densify: then split edges longer than split into pieces (plan/shortcut.py's _densify).")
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
    r["gap_gjk"] = d.gap_gjk;
    return r;
  }, "Two posed primitives: FCL's distances (fcl_indep, fcl_libccd), the separating gaps along each solver's "
     "witness direction (gap_indep, gap_libccd) and along armdb's GJK's (gap_gjk), the level-1 bound (cheap), "
     "the certified bound (lower) and the distance between two points of the solids found (upper).");
}
