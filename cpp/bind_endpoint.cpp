// armdb._core bindings of Step 1's choice (endpoint.h): EndpointChecks, choose_endpoint and
// snap_endpoint, over the core's checks of a scene or a Python checker's.
#include <optional>

#include "bind.h"
#include "bind_common.h"
#include "endpoint.h"
#include "kinematics.h"

using namespace armdb;
using namespace armdb::pyb;

namespace {

// A Python object's checks: axis_distance, self_hits, obstacle_hits and collides over (m, n)
// arrays, edges_collide(qa, qb) over two, and `certified` (tests' stand-in checkers).
struct PyChecks final : EndpointChecks {
  py::object obj;
  PyChecks(py::object o, int dof) : obj(std::move(o)) {
    n = dof;
    certified = obj.attr("certified").cast<bool>();
  }
  py::array_t<double> rows(const double* q, int m, int repeat = 1) {
    py::array_t<double> a({py::ssize_t(m) * repeat, py::ssize_t(n)});
    for (int r = 0; r < m * repeat; ++r) std::copy_n(q + size_t(repeat > 1 ? 0 : r) * n, n, a.mutable_data() + size_t(r) * n);
    return a;
  }
  template <class T>
  void take(py::object result, int m, T* out, const char* name) {
    auto a = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(result);
    if (!a || a.ndim() != 1 || a.shape(0) != m)
      throw std::invalid_argument(std::string("checker.") + name + " must return one value per configuration");
    std::copy_n(a.data(), m, out);
  }
  void axis_distance(const double* q, int m, double* out) override {
    take(obj.attr("axis_distance")(rows(q, m)), m, out, "axis_distance");
  }
  void self_hits(const double* q, int m, uint8_t* out) override { take(obj.attr("self_hits")(rows(q, m)), m, out, "self_hits"); }
  void obstacle_hits(const double* q, int m, uint8_t* out) override {
    take(obj.attr("obstacle_hits")(rows(q, m)), m, out, "obstacle_hits");
  }
  void collides(const double* q, int m, uint8_t* out) override { take(obj.attr("collides")(rows(q, m)), m, out, "collides"); }
  void edges_collide(const double* q, const double* targets, int m, uint8_t* out) override {
    take(obj.attr("edges_collide")(rows(q, 1, m), rows(targets, m)), m, out, "edges_collide");
  }
};

template <class F>
auto with_checks(py::object checks, int n, F f) {
  if (py::isinstance<CoreChecks>(checks)) {
    auto& c = checks.cast<CoreChecks&>();
    if (c.n != n) throw std::invalid_argument("the checks are of a chain of another number of joints");
    return f(static_cast<EndpointChecks&>(c));
  }
  PyChecks c(checks, n);
  return f(static_cast<EndpointChecks&>(c));
}

const uint8_t* blocked_of(const JointGrid& g, const Arr<bool>& blocked) {
  std::vector<py::ssize_t> shape;
  for (const auto& v : g.values) shape.push_back(py::ssize_t(v.size()));
  check_shape(blocked, shape, "blocked");
  return reinterpret_cast<const uint8_t*>(blocked.data());
}

py::object cell_or_none(const std::vector<int64_t>& cell) {
  if (cell.empty()) return py::none();
  return to_numpy(std::vector<int64_t>(cell));
}

py::object cert_or_none(const EdgeCert& c) {
  if (!c.known) return py::none();
  py::array_t<double> a(2);
  a.mutable_data()[0] = c.clearance;
  a.mutable_data()[1] = c.seen;
  return a;
}

// The blocked map of an n-joint grid (null without a grid), its arguments checked.
const uint8_t* grid_blocked(const JointGrid* grid, const std::optional<Arr<bool>>& blocked, double step, int n) {
  if (!grid) return nullptr;
  if (int(grid->values.size()) != n) throw std::invalid_argument("the grid has another number of joints");
  if (!blocked) throw std::invalid_argument("a grid needs its blocked map");
  if (!(step > 0)) throw std::invalid_argument("step must be positive");
  return blocked_of(*grid, *blocked);
}

// choose_endpoint's result as Python gets it (m candidates).
py::tuple pick_tuple(EndpointPick&& p, int m) {
  py::array_t<bool> free(m);
  std::copy(p.free.begin(), p.free.end(), free.mutable_data());
  return py::make_tuple(p.index, cell_or_none(p.cell), free, to_numpy(std::move(p.dis)), to_numpy(std::move(p.order)),
                        cert_or_none(p.cert));
}

}  // namespace

void bind_endpoint(py::module_& m) {
  py::class_<CoreChecks>(m, "EndpointChecks",
                         "Step 1's checks of a scene on the core's geometry: FCL's self and floor contact, and the "
                         "certifier (certified), or FCL against the grown obstacles with edges sampled every "
                         "max_step rad (certifier None). Counts the configurations it evaluates (n_checks).")
      .def(py::init([](const PyChain& pc, const Obstacles& grown, const Certifier* cert, double max_step) {
             if (!(max_step > 0)) throw std::invalid_argument("max_step must be positive");
             return std::make_unique<CoreChecks>(pc.chain, *pc.shapes, grown, cert, max_step);
           }),
           py::arg("chain"), py::arg("grown"), py::arg("certifier"), py::arg("max_step"), py::keep_alive<1, 2>(),
           py::keep_alive<1, 3>(), py::keep_alive<1, 4>())
      .def_readonly("n_checks", &CoreChecks::n_checks)
      .def_readonly("certified", &CoreChecks::certified);

  m.def("choose_endpoint", [](py::object checks, const JointGrid* grid, std::optional<Arr<bool>> blocked, double step,
                              Arr<double> cands, Arr<double> lo, Arr<double> hi, std::optional<Arr<double>> prefer,
                              int max_snaps, int tries) {
    check_shape(cands, {-1, -1}, "candidates");
    const int m = int(cands.shape(0)), n = int(cands.shape(1));
    check_shape(lo, {n}, "lo");
    check_shape(hi, {n}, "hi");
    if (prefer) check_shape(*prefer, {n}, "prefer");
    const uint8_t* b = grid_blocked(grid, blocked, step, n);
    if (max_snaps < 1 || tries < 1) throw std::invalid_argument("max_snaps and tries must be >= 1");
    return pick_tuple(with_checks(checks, n, [&](EndpointChecks& c) {
      return choose_endpoint(grid, b, step, c, cands.data(), m, lo.data(), hi.data(), prefer ? prefer->data() : nullptr,
                             max_snaps, tries);
    }), m);
  }, py::arg("checks"), py::arg("grid"), py::arg("blocked"), py::arg("step"), py::arg("candidates"), py::arg("lo"),
     py::arg("hi"), py::arg("prefer"), py::arg("max_snaps"), py::arg("tries"),
     "Pass 1 of Step 1's choice (plan/ik.py's choose_configuration): (index or -1, its grid index or None, free "
     "(M,) bool: the candidates found free, Eq. (1) (M,), the ranking (M,): candidate indices, preferred first, "
     "the certificate (clearance, seen) of the segment from the chosen candidate to its grid point, or None where "
     "the core's certifier did not certify it). checks: EndpointChecks, or any object with "
     "axis_distance, self_hits, obstacle_hits, collides, edges_collide(qa, qb) and certified. grid None: no "
     "snapping.");

  m.def("choose_ik_endpoint", [](py::object checks, const YawPlanar& ik, Arr<double> p, int n_phi, std::vector<double> q5,
                                 const JointGrid* grid, std::optional<Arr<bool>> blocked, double step, Arr<double> lo,
                                 Arr<double> hi, std::optional<Arr<double>> prefer, int max_snaps, int tries) {
    check_shape(p, {3}, "p");
    check_shape(lo, {5}, "lo");
    check_shape(hi, {5}, "hi");
    if (prefer) check_shape(*prefer, {5}, "prefer");
    if (n_phi < 1 || max_snaps < 1 || tries < 1) throw std::invalid_argument("n_phi, max_snaps and tries must be >= 1");
    const uint8_t* b = grid_blocked(grid, blocked, step, 5);
    std::vector<double> rows;
    {
      py::gil_scoped_release nogil;
      rows = yaw_planar_ik(ik, Vector3d(p.at(0), p.at(1), p.at(2)), n_phi, q5, lo.data(), hi.data());
    }
    const int m = int(rows.size() / 5);
    py::array_t<double> cands({py::ssize_t(m), py::ssize_t(5)});
    std::copy(rows.begin(), rows.end(), cands.mutable_data());
    EndpointPick pk;
    if (m) pk = with_checks(checks, 5, [&](EndpointChecks& c) {
      return choose_endpoint(grid, b, step, c, rows.data(), m, lo.data(), hi.data(), prefer ? prefer->data() : nullptr,
                             max_snaps, tries);
    });
    py::object q_grid = py::none();
    if (!pk.cell.empty()) {
      py::array_t<double> qg(5);
      for (int j = 0; j < 5; ++j) qg.mutable_data()[j] = grid->values[size_t(j)][size_t(pk.cell[size_t(j)])];
      q_grid = qg;
    }
    return py::make_tuple(cands, pick_tuple(std::move(pk), m), q_grid);
  }, py::arg("checks"), py::arg("ik"), py::arg("p"), py::arg("n_phi"), py::arg("q5"), py::arg("grid"),
     py::arg("blocked"), py::arg("step"), py::arg("lo"), py::arg("hi"), py::arg("prefer"), py::arg("max_snaps"),
     py::arg("tries"),
     "YawPlanarIK.solve and choose_endpoint in one call: (candidates (M, 5), choose_endpoint's tuple (with M = 0: "
     "index -1 and empty arrays), the chosen grid point's joint angles or None).");

  m.def("other_rolls", [](py::object checks, const JointGrid& grid, Arr<bool> blocked, double step, Arr<double> cands,
                          Arr<int64_t> order, Arr<bool> free, std::vector<double> q5, int max_snaps, int tries) {
    const int n = int(grid.values.size());
    check_shape(cands, {-1, n}, "candidates");
    const int64_t m = cands.shape(0);
    check_shape(order, {int(m)}, "order");
    check_shape(free, {int(m)}, "free");
    if (!(step > 0) || max_snaps < 1 || tries < 1) throw std::invalid_argument("step > 0, max_snaps and tries >= 1");
    std::vector<int64_t> ord(order.data(), order.data() + m);
    for (int64_t i : ord)
      if (i < 0 || i >= m) throw std::invalid_argument("order has an index off the candidates");
    std::vector<uint8_t> fr(free.data(), free.data() + m);
    const uint8_t* b = blocked_of(grid, blocked);
    RollPick r = with_checks(checks, n, [&](EndpointChecks& c) {
      return other_rolls(grid, b, step, c, cands.data(), ord, fr, q5, max_snaps, tries);
    });
    py::object q = py::none();
    if (r.index >= 0) q = to_numpy(std::move(r.q));
    return py::make_tuple(r.index, q, cell_or_none(r.cell), cert_or_none(r.cert), r.rolled);
  }, py::arg("checks"), py::arg("grid"), py::arg("blocked"), py::arg("step"), py::arg("candidates"), py::arg("order"),
     py::arg("free"), py::arg("q5"), py::arg("max_snaps"), py::arg("tries"),
     "Pass 2 of Step 1's choice (plan/ik.py's choose_configuration): the candidates not free, in the ranking's "
     "order, each with the first roll value (its last joint from q5) it is free with, snapped: (candidate index "
     "or -1, it with that roll or None, its grid index or None, the segment's certificate or None, whether any "
     "candidate was free with a roll).");

  m.def("snap_endpoint", [](py::object checks, const JointGrid& grid, Arr<bool> blocked, double step, Arr<double> q,
                            int tries) {
    const int n = int(grid.values.size());
    check_shape(q, {n}, "q");
    if (!(step > 0) || tries < 1) throw std::invalid_argument("step must be positive and tries >= 1");
    const uint8_t* b = blocked_of(grid, blocked);
    EdgeCert cert;
    auto cell = with_checks(checks, n, [&](EndpointChecks& c) { return snap(grid, b, step, c, q.data(), tries, &cert); });
    return py::make_tuple(cell_or_none(cell), cert_or_none(cert));
  }, py::arg("checks"), py::arg("grid"), py::arg("blocked"), py::arg("step"), py::arg("q"), py::arg("tries"),
     "(the nearest free grid index whose straight segment from q is free (plan/ik.py's snap) or None, that "
     "segment's certificate (clearance, seen) or None where the core's certifier did not certify it).");
}
