// armdb._core bindings: the trajectory kernels of cpp/traj.cpp (spline fits and samples,
// inverse dynamics, NSGA-II's population evaluation) and NSGA-II's variation and survival
// (cpp/nsga2.cpp) over numpy arrays, without the GIL.
#include <string>

#include "bind.h"
#include "bind_common.h"
#include "nsga2.h"
#include "traj.h"

namespace py = pybind11;
using namespace armdb::pyb;
namespace tj = armdb::traj;
namespace ns = armdb::nsga2;

namespace {

tj::Dynamics make_dynamics(Arr<double> origins, Arr<double> axes, Arr<double> mass, Arr<double> com,
                           Arr<double> inertia, Arr<double> gravity) {
  const int n = int(mass.shape(0));
  if (mass.ndim() != 1 || n < 1 || n > tj::MAX_JOINTS)
    throw std::invalid_argument("mass: need 1.." + std::to_string(tj::MAX_JOINTS) + " bodies");
  check_shape(origins, {n, 4, 4}, "origins");
  check_shape(axes, {n, 3}, "axes");
  check_shape(com, {n, 3}, "com");
  check_shape(inertia, {n, 3, 3}, "inertia");
  check_shape(gravity, {3}, "gravity");
  tj::Dynamics d;
  d.n = n;
  for (int i = 0; i < n; ++i) {
    const Isometry3d T = iso(origins.data() + 16 * i);
    d.R0.push_back(T.linear());
    d.p.push_back(T.translation());
    d.axis.emplace_back(axes.at(i, 0), axes.at(i, 1), axes.at(i, 2));
    d.mass.push_back(mass.at(i));
    d.com.emplace_back(com.at(i, 0), com.at(i, 1), com.at(i, 2));
    d.inertia.push_back(Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(inertia.data() + 9 * i));
  }
  d.gravity = Vector3d(gravity.at(0), gravity.at(1), gravity.at(2));
  d.finalize();
  return d;
}

tj::Limits make_limits(Arr<double> lim, int J) {
  check_shape(lim, {6, J}, "limits (velocity, acceleration, jerk, effort, lower, upper)");
  tj::Limits L;
  std::vector<double>* rows[6] = {&L.velocity, &L.acceleration, &L.jerk, &L.effort, &L.lower, &L.upper};
  for (int k = 0; k < 6; ++k) rows[k]->assign(lim.data() + k * J, lim.data() + (k + 1) * J);
  return L;
}

void check_sampling(int S, int stride) {
  if (S < 6 || S % 6 || stride < 1 || S % stride)
    throw std::invalid_argument("samples per span must be a positive multiple of 6 and of the torque stride");
}

py::array_t<double> rnea_batch(const tj::Dynamics& d, Arr<double> q, Arr<double> qd, Arr<double> qdd, bool with_gravity) {
  const int n = d.n;
  check_shape(q, {-1, n}, "q");
  const py::ssize_t N = q.shape(0);
  check_shape(qd, {N, n}, "qd");
  check_shape(qdd, {N, n}, "qdd");
  py::array_t<double> tau({N, py::ssize_t(n)});
  double* o = tau.mutable_data();
  {
    py::gil_scoped_release nogil;
    for (py::ssize_t i = 0; i < N; ++i) tj::rnea(d, q.data() + i * n, qd.data() + i * n, qdd.data() + i * n, with_gravity, o + i * n);
  }
  return tau;
}

py::tuple fit_batch(Arr<double> points, Arr<double> params) {
  check_shape(points, {-1, -1}, "points");
  const int f = int(points.shape(0)), J = int(points.shape(1));
  if (f < 2) throw std::invalid_argument("need at least 2 waypoints");
  check_shape(params, {-1, f}, "params");
  const py::ssize_t B = params.shape(0);
  py::array_t<double> knots({B, py::ssize_t(f + 12)}), ctrl({B, py::ssize_t(f + 6), py::ssize_t(J)});
  bool ok = true;
  {
    py::gil_scoped_release nogil;
    std::vector<double> work;
    for (py::ssize_t b = 0; b < B; ++b)
      ok &= tj::fit(points.data(), f, J, params.data() + b * f, knots.mutable_data(b), ctrl.mutable_data(b), work);
  }
  if (!ok) throw std::invalid_argument("a collocation system is singular (parameters must increase strictly)");
  return py::make_tuple(knots, ctrl);
}

py::tuple samples_batch(Arr<double> knots, Arr<double> ctrl, Arr<double> T, int S, const tj::Dynamics* dyn,
                        int stride) {
  check_sampling(S, stride);
  check_shape(ctrl, {-1, -1, -1}, "ctrl");
  const py::ssize_t B = ctrl.shape(0);
  const int n = int(ctrl.shape(1)), J = int(ctrl.shape(2)), ns = n - tj::DEGREE;
  if (ns < 1) throw std::invalid_argument("ctrl: need more than 5 control points");
  check_shape(knots, {B, n + tj::DEGREE + 1}, "knots");
  check_shape(T, {B}, "T");
  if (dyn != nullptr && dyn->n != J) throw std::invalid_argument("ctrl: one column per joint of the dynamics");
  const py::ssize_t M = py::ssize_t(ns) * S + 1, Mt = (M - 1) / stride + 1;
  py::array_t<double> u({B, M}), w({B, M});
  std::vector<py::array_t<double>> D;
  for (int d = 0; d < 4; ++d) D.emplace_back(std::vector<py::ssize_t>{B, M, py::ssize_t(J)});
  py::object tau = py::none();
  py::array_t<double> tau_arr;
  if (dyn != nullptr) tau = tau_arr = py::array_t<double>({B, Mt, py::ssize_t(J)});
  double* Dp[4];
  for (int d = 0; d < 4; ++d) Dp[d] = D[d].mutable_data();
  double* up = u.mutable_data();
  double* wp = w.mutable_data();
  double* tp = dyn != nullptr ? tau_arr.mutable_data() : nullptr;
  {
    py::gil_scoped_release nogil;
    std::vector<double> e(size_t(ns) * 6 * J), a(ns), h(ns), work;
    tj::Samples s;
    for (py::ssize_t b = 0; b < B; ++b) {
      tj::span_polynomials(knots.data(b), ctrl.data(b), n, J, e.data(), a.data(), h.data(), work);
      tj::sample(e.data(), a.data(), h.data(), ns, J, T.at(b), S, dyn, stride, s);
      std::copy(s.u.begin(), s.u.end(), up + b * M);
      std::copy(s.w.begin(), s.w.end(), wp + b * M);
      const std::vector<double>* src[4] = {&s.q, &s.qd, &s.qdd, &s.qddd};
      for (int d = 0; d < 4; ++d) std::copy(src[d]->begin(), src[d]->end(), Dp[d] + b * M * J);
      if (tp != nullptr) std::copy(s.tau.begin(), s.tau.end(), tp + b * Mt * J);
    }
  }
  return py::make_tuple(u, w, D[0], D[1], D[2], D[3], tau);
}

py::array_t<double> eval_at(Arr<double> knots, Arr<double> ctrl, Arr<double> u, int nder) {
  check_shape(ctrl, {-1, -1}, "ctrl");
  const int n = int(ctrl.shape(0)), J = int(ctrl.shape(1)), ns = n - tj::DEGREE;
  if (ns < 1) throw std::invalid_argument("ctrl: need more than 5 control points");
  check_shape(knots, {n + tj::DEGREE + 1}, "knots");
  check_shape(u, {-1}, "u");
  if (nder < 0 || nder > 3) throw std::invalid_argument("nder: 0..3");
  const py::ssize_t M = u.shape(0);
  py::array_t<double> D({py::ssize_t(nder + 1), M, py::ssize_t(J)});
  {
    py::gil_scoped_release nogil;
    std::vector<double> e(size_t(ns) * 6 * J), a(ns), h(ns), work;
    tj::span_polynomials(knots.data(), ctrl.data(), n, J, e.data(), a.data(), h.data(), work);
    tj::evaluate(e.data(), a.data(), h.data(), ns, J, u.data(), int(M), nder, D.mutable_data());
  }
  return D;
}

struct PowerForm {   // one spline's span polynomials
  int ns = 0, J = 0;
  std::vector<double> e, a, h, work;
  PowerForm(Arr<double>& knots, Arr<double>& ctrl) {
    check_shape(ctrl, {-1, -1}, "ctrl");
    const int n = int(ctrl.shape(0));
    J = int(ctrl.shape(1));
    ns = n - tj::DEGREE;
    if (ns < 1) throw std::invalid_argument("ctrl: need more than 5 control points");
    check_shape(knots, {n + tj::DEGREE + 1}, "knots");
    e.resize(size_t(ns) * 6 * J);
    a.resize(ns);
    h.resize(ns);
    tj::span_polynomials(knots.data(), ctrl.data(), n, J, e.data(), a.data(), h.data(), work);
  }
};

py::tuple power_form(Arr<double> knots, Arr<double> ctrl) {
  PowerForm pf(knots, ctrl);
  py::array_t<double> e({py::ssize_t(pf.ns), py::ssize_t(6), py::ssize_t(pf.J)}), a(pf.ns), h(pf.ns);
  std::copy(pf.e.begin(), pf.e.end(), e.mutable_data());
  std::copy(pf.a.begin(), pf.a.end(), a.mutable_data());
  std::copy(pf.h.begin(), pf.h.end(), h.mutable_data());
  return py::make_tuple(e, a, h);
}

py::tuple torque_bounds(const tj::Dynamics& dyn, Arr<double> effort, Arr<double> knots, Arr<double> ctrl,
                        Arr<double> u) {
  PowerForm pf(knots, ctrl);
  if (pf.J != dyn.n) throw std::invalid_argument("ctrl: one column per joint of the dynamics");
  check_shape(effort, {dyn.n}, "effort");
  check_shape(u, {-1}, "u");
  const py::ssize_t M = u.shape(0);
  py::array_t<double> g({M, py::ssize_t(dyn.n)}), s({M, py::ssize_t(dyn.n)});
  {
    py::gil_scoped_release nogil;
    for (py::ssize_t m = 0; m < M; ++m)
      tj::torque_bounds(dyn, effort.data(), pf.e.data(), pf.a.data(), pf.h.data(), pf.ns, u.at(m),
                        g.mutable_data(m), s.mutable_data(m));
  }
  return py::make_tuple(g, s);
}

double least_bound(const tj::Dynamics& dyn, Arr<double> effort, Arr<double> knots, Arr<double> ctrl,
                   Arr<double> lo, Arr<double> hi, Arr<int> joint, double xtol) {
  PowerForm pf(knots, ctrl);
  if (pf.J != dyn.n) throw std::invalid_argument("ctrl: one column per joint of the dynamics");
  check_shape(effort, {dyn.n}, "effort");
  const int K = int(lo.shape(0));
  check_shape(lo, {K}, "lo");
  check_shape(hi, {K}, "hi");
  check_shape(joint, {K}, "joint");
  for (int k = 0; k < K; ++k)
    if (joint.at(k) < 0 || joint.at(k) >= dyn.n) throw std::invalid_argument("joint index out of range");
  if (!(xtol > 0)) throw std::invalid_argument("xtol must be positive");
  py::gil_scoped_release nogil;
  return tj::least_torque_bound(dyn, effort.data(), pf.e.data(), pf.a.data(), pf.h.data(), pf.ns, lo.data(),
                                hi.data(), joint.data(), K, xtol);
}

py::tuple evaluate_population(const tj::Dynamics& dyn, Arr<double> limits, Arr<double> points, Arr<double> params,
                              Arr<double> T, int S, int stride, std::vector<int> objectives, double margin) {
  check_sampling(S, stride);
  check_shape(points, {-1, dyn.n}, "points");
  const int f = int(points.shape(0)), J = dyn.n, n = f + 6, ns = n - tj::DEGREE;
  if (f < 2) throw std::invalid_argument("need at least 2 waypoints");
  check_shape(params, {-1, f}, "params");
  const py::ssize_t B = params.shape(0);
  check_shape(T, {B}, "T");
  const tj::Limits lim = make_limits(limits, J);
  const int nobj = int(objectives.size());
  for (int o : objectives)
    if (o < tj::JERK || o > tj::WORK) throw std::invalid_argument("unknown objective code " + std::to_string(o));
  py::array_t<double> F({B, py::ssize_t(nobj)}), G({B, py::ssize_t(tj::N_CONSTRAINTS)});
  double* Fp = F.mutable_data();
  double* Gp = G.mutable_data();
  {
    py::gil_scoped_release nogil;
    std::vector<double> knots(f + 12), ctrl(size_t(n) * J), e(size_t(ns) * 6 * J), a(ns), h(ns), work;
    tj::Samples s;
    for (py::ssize_t b = 0; b < B; ++b) {
      double* Fb = Fp + b * nobj;
      double* Gb = Gp + b * tj::N_CONSTRAINTS;
      if (!tj::fit(points.data(), f, J, params.data() + b * f, knots.data(), ctrl.data(), work)) {
        std::fill(Fb, Fb + nobj, std::numeric_limits<double>::infinity());
        std::fill(Gb, Gb + tj::N_CONSTRAINTS, std::numeric_limits<double>::infinity());
        continue;
      }
      tj::span_polynomials(knots.data(), ctrl.data(), n, J, e.data(), a.data(), h.data(), work);
      tj::sample(e.data(), a.data(), h.data(), ns, J, T.at(b), S, &dyn, stride, s);
      tj::objectives(s, T.at(b), lim, objectives.data(), nobj, margin, stride, Fb, Gb);
    }
  }
  return py::make_tuple(F, G);
}

using State = py::array_t<uint64_t, py::array::c_style>;   // no forcecast: updated in place

ns::Rng rng_of(State& state) {
  if (state.ndim() != 1 || state.shape(0) != 4 || !state.writeable())
    throw std::invalid_argument("rng state: need a writeable uint64 array of 4");
  return ns::Rng{state.mutable_data()};
}

py::array_t<double> offspring(Arr<double> X, Arr<double> rank, Arr<double> crowd, Arr<double> CV, Arr<double> xl,
                              Arr<double> xu, int n, State state) {
  check_shape(X, {-1, -1}, "X");
  const int N = int(X.shape(0)), nv = int(X.shape(1));
  if (N < 1 || n < 0) throw std::invalid_argument("need a population and n >= 0");
  for (auto* a : {&rank, &crowd, &CV}) check_shape(*a, {N}, "rank, crowd and CV");
  check_shape(xl, {nv}, "xl");
  check_shape(xu, {nv}, "xu");
  ns::Rng rng = rng_of(state);
  std::vector<double> out(size_t(n) * nv);
  int made;
  {
    py::gil_scoped_release nogil;
    made = ns::offspring(X.data(), rank.data(), crowd.data(), CV.data(), N, nv, xl.data(), xu.data(), n, rng, out.data());
  }
  py::array_t<double> C({py::ssize_t(made), py::ssize_t(nv)});
  std::copy(out.begin(), out.begin() + size_t(made) * nv, C.mutable_data());
  return C;
}

py::tuple survive(Arr<double> F, Arr<double> CV, int n) {
  check_shape(F, {-1, -1}, "F");
  const int N = int(F.shape(0)), m = int(F.shape(1));
  check_shape(CV, {N}, "CV");
  if (n < 0 || n > N) throw std::invalid_argument("survivors: need 0 <= n <= len(F)");
  py::array_t<int64_t> idx(n);
  py::array_t<double> rank(n), crowd(n);
  std::vector<int> ii(n);
  {
    py::gil_scoped_release nogil;
    ns::survive(F.data(), CV.data(), N, m, n, ii.data(), rank.mutable_data(), crowd.mutable_data());
  }
  std::copy(ii.begin(), ii.end(), idx.mutable_data());
  return py::make_tuple(idx, rank, crowd);
}

py::array_t<int64_t> ranks(Arr<double> F) {
  check_shape(F, {-1, -1}, "F");
  const int N = int(F.shape(0));
  std::vector<int> r(N);
  ns::nondominated_ranks(F.data(), N, int(F.shape(1)), r.data());
  py::array_t<int64_t> out(N);
  std::copy(r.begin(), r.end(), out.mutable_data());
  return out;
}

py::array_t<double> crowding(Arr<double> F) {
  check_shape(F, {-1, -1}, "F");
  const int K = int(F.shape(0));
  std::vector<int> idx(K);
  for (int i = 0; i < K; ++i) idx[i] = i;
  py::array_t<double> d(K);
  ns::crowding(F.data(), int(F.shape(1)), idx.data(), K, d.mutable_data());
  return d;
}

}  // namespace

void bind_traj(py::module_& m) {
  py::class_<tj::Dynamics>(m, "Dynamics")
      .def(py::init(&make_dynamics), py::arg("origins"), py::arg("axes"), py::arg("mass"), py::arg("com"),
           py::arg("inertia"), py::arg("gravity"),
           "The inertial chain: joint origins (n, 4, 4), axes (n, 3), body masses (n,), coms (n, 3) and "
           "inertias about them (n, 3, 3) of the bodies moved by each joint, gravity (3,).")
      .def_property_readonly("n", [](const tj::Dynamics& d) { return d.n; });
  m.def("rnea", &rnea_batch, py::arg("dynamics"), py::arg("q"), py::arg("qd"), py::arg("qdd"), py::arg("with_gravity") = true,
     "Recursive Newton-Euler joint torques (N, n) of states (N, n).");
  m.def("spline_fit", &fit_batch, py::arg("points"), py::arg("params"),
        "Rest-to-rest quintic fits of waypoints (f, J) at parameters (B, f): knots (B, f + 12), ctrl (B, f + 6, J).");
  m.def("spline_samples", &samples_batch, py::arg("knots"), py::arg("ctrl"), py::arg("T"), py::arg("S"),
        py::arg("dynamics") = nullptr, py::arg("stride") = 1,
        "Timed samples of splines, S per span plus the end: (u, w, q, qd, qdd, qddd, tau or None).");
  m.def("spline_eval", &eval_at, py::arg("knots"), py::arg("ctrl"), py::arg("u"), py::arg("nder") = 3,
        "Parameter derivatives 0..nder (nder + 1, M, J) of one spline (knots (m,), ctrl (n, J)) at u (M,).");
  m.def("spline_power_form", &power_form, py::arg("knots"), py::arg("ctrl"),
        "Power form of one spline's nonempty spans: e (ns, 6, J), a (ns,), h (ns,) with "
        "C(a_s + h_s tau) = sum_k e[s, k] tau^k (bspline.span_polynomials).");
  m.def("torque_bounds", &torque_bounds, py::arg("dynamics"), py::arg("effort"), py::arg("knots"), py::arg("ctrl"),
        py::arg("u"), "Gravity torques g (M, J) and torque bounds s (M, J) (largest feasible 1/T^2) of a spline at u (M,).");
  m.def("least_torque_bound", &least_bound, py::arg("dynamics"), py::arg("effort"), py::arg("knots"),
        py::arg("ctrl"), py::arg("lo"), py::arg("hi"), py::arg("joint"), py::arg("xtol"),
        "The least torque bound of joint[k] met by golden-section searches in [lo[k], hi[k]] (brackets < xtol).");
  m.def("evaluate_population", &evaluate_population, py::arg("dynamics"), py::arg("limits"), py::arg("points"),
        py::arg("params"), py::arg("T"), py::arg("S"), py::arg("stride"), py::arg("objectives"),
        py::arg("margin"),
        "NSGA-II objectives F (B, n_obj) and constraints G (B, 5) of the fits of points at params (B, f) "
        "run over T (B,); objective codes 0 jerk, 1 energy, 2 time, 3 work.");
  m.def("nsga2_seed", [](uint64_t seed) {
    py::array_t<uint64_t> s(4);
    ns::seed_state(seed, s.mutable_data());
    return s;
  }, py::arg("seed"), "A xoshiro256** state (4 uint64) from a seed (splitmix64).");
  m.def("nsga2_offspring", &offspring, py::arg("X"), py::arg("rank"), py::arg("crowd"), py::arg("CV"),
        py::arg("xl"), py::arg("xu"), py::arg("n"), py::arg("state"),
        "NSGA-II offspring (<= n, nv) of the population X (N, nv): tournaments, SBX, polynomial mutation, "
        "duplicates dropped; advances the rng state in place.");
  m.def("nsga2_survive", &survive, py::arg("F"), py::arg("CV"), py::arg("n"),
        "The n survivors of F (N, m) with violations CV (N,): (indices, rank (inf = infeasible), crowding).");
  m.def("nondominated_ranks", &ranks, py::arg("F"), "Non-domination rank of each row of F (N, m), 0 = first front.");
  m.def("hypervolume_2d", [](Arr<double> F, std::array<double, 2> ref) {
    check_shape(F, {-1, 2}, "F");
    return ns::hypervolume_2d(F.data(), int(F.shape(0)), ref.data());
  }, py::arg("F"), py::arg("ref"), "Exact hypervolume of the points F (N, 2) (minimised) up to ref.");
  m.def("crowding_distance", &crowding, py::arg("F"), "Crowding distance of the rows of one front F (K, m).");
}
