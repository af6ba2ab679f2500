// armdb._core bindings: the database build tasks, their cancellation, and CSR merging.

#include "bind.h"
#include "bind_common.h"
#include "builder.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

namespace {

JointGrid make_grid(const std::vector<Arr<double>>& values) {
  JointGrid g;
  for (const auto& v : values) {
    if (v.ndim() != 1 || v.size() < 1) throw std::invalid_argument("joint grid: one non-empty 1-D array per joint");
    g.values.emplace_back(v.data(), v.data() + v.size());
  }
  return g;
}

// A task's q1 index and q2 index range [lo, hi) (hi < 0: to the end), checked.
void check_slice(const PyChain& pc, const JointGrid& g, int i1, std::array<int, 2>& q2) {
  if (int(g.values.size()) != pc.chain.n) throw std::invalid_argument("one value array per joint is needed");
  if (i1 < 0 || i1 >= int(g.values[0].size())) throw std::invalid_argument("q1 index out of range");
  const int n2 = g.values.size() > 1 ? int(g.values[1].size()) : 1;
  if (q2[1] < 0) q2[1] = n2;
  if (q2[0] < 0 || q2[0] > q2[1] || q2[1] > n2) throw std::invalid_argument("q2 index range out of range");
}

py::dict csr_dict(CSR&& c, const char* prefix) {
  py::dict d;
  d[(std::string(prefix) + "_indptr").c_str()] = to_numpy(std::move(c.indptr));
  d[(std::string(prefix) + "_ids").c_str()] = to_numpy(std::move(c.ids));
  return d;
}

// The CSR's non-empty rows only: _rows (uint32 row indices) and _starts (int64 offsets),
// a small fraction of the dense indptr when a task meets few voxels.
void put_compact(py::dict& d, CSR&& c, const char* prefix) {
  std::vector<uint32_t> rows;
  std::vector<int64_t> starts;
  for (size_t r = 0; r + 1 < c.indptr.size(); ++r)
    if (c.indptr[r + 1] > c.indptr[r]) {
      rows.push_back(uint32_t(r));
      starts.push_back(c.indptr[r]);
    }
  std::vector<int64_t>().swap(c.indptr);
  const std::string p(prefix);
  d[(p + "_rows").c_str()] = to_numpy(std::move(rows));
  d[(p + "_starts").c_str()] = to_numpy(std::move(starts));
  d[(p + "_ids").c_str()] = to_numpy(std::move(c.ids));
}

}  // namespace

void bind_grids(py::module_& m) {
  py::class_<JointGrid>(m, "JointGrid", "Joint values (rad) per joint; configuration ids C-order, q1 slowest.")
      .def(py::init(&make_grid), py::arg("values"))
      .def_property_readonly("shape", [](const JointGrid& g) {
        std::vector<size_t> s;
        for (const auto& v : g.values) s.push_back(v.size());
        return s;
      })
      .def_property_readonly("size", &JointGrid::size)
      .def("free_near", [](const JointGrid& g, Arr<double> q, double step, int radius, Arr<bool> blocked) {
        const int n = int(g.values.size());
        check_shape(q, {n}, "free_near: q");
        std::vector<py::ssize_t> shape;
        for (const auto& v : g.values) shape.push_back(py::ssize_t(v.size()));
        check_shape(blocked, shape, "free_near: blocked");
        if (!(step > 0) || radius < 0) throw std::invalid_argument("free_near: step must be positive, radius >= 0");
        auto v = g.free_near(q.data(), step, radius, reinterpret_cast<const uint8_t*>(blocked.data()));
        const py::ssize_t rows = py::ssize_t(v.size()) / n;
        return to_numpy(std::move(v)).reshape({rows, py::ssize_t(n)});
      }, py::arg("q"), py::arg("step"), py::arg("radius"), py::arg("blocked"),
      "The free grid indices (K, n) in the floor/ceil box around q grown by radius cells, nearest first "
      "(squared distances within 1e-12 rad^2 tie, in C order).");
  py::class_<VoxelGrid>(m, "VoxelGrid", "Cubic voxels of edge `edge` from `origin`; x-major or Morton ids.")
      .def(py::init([](Arr<double> origin, double edge, std::array<int, 3> shape, bool morton) {
        check_shape(origin, {3}, "voxel grid origin");
        if (!(edge > 0)) throw std::invalid_argument("voxel edge must be positive");
        return make_vox(origin, edge, shape, morton);
      }), py::arg("origin"), py::arg("edge"), py::arg("shape"), py::arg("morton") = false)
      .def_property_readonly("size", &VoxelGrid::size)
      .def_readonly("edge", &VoxelGrid::edge)
      .def_readonly("morton", &VoxelGrid::morton);
}

void bind_builder(py::module_& m) {
  py::register_exception<Cancelled>(m, "Cancelled");
  py::class_<Cancel>(m, "Cancel", "A flag that running build tasks poll; set() makes them raise Cancelled.")
      .def(py::init<>())
      .def("set", [](Cancel& c) { c.set.store(true); })
      .def_property_readonly("is_set", [](const Cancel& c) { return c.set.load(); })
      .def_property("hold", [](const Cancel& c) { return c.hold.load(); }, [](Cancel& c, bool v) { c.hold.store(v); },
                    "Test hook: a task's first poll waits until the flag is set.");

  m.def("raster_task", [](const PyChain& pc, const JointGrid& g, const VoxelGrid& vg, int i1, std::array<int, 2> q2,
                          bool self, const Cancel* cancel, bool compact) {
    check_slice(pc, g, i1, q2);
    TaskResult r;
    {
      py::gil_scoped_release nogil;
      r = raster_task(pc.chain, *pc.shapes, g, vg, i1, q2[0], q2[1], self, cancel);
    }
    py::dict d;
    if (compact) {
      d["n_rows"] = vg.size();
      put_compact(d, std::move(r.layer23), "layer23");
      put_compact(d, std::move(r.layer45), "layer45");
    } else {
      d = csr_dict(std::move(r.layer23), "layer23");
      for (auto item : csr_dict(std::move(r.layer45), "layer45")) d[item.first] = item.second;
    }
    d["self"] = to_numpy(std::move(r.self));
    return d;
  }, py::arg("chain"), py::arg("grid"), py::arg("voxels"), py::arg("i1"), py::arg("q2") = std::array<int, 2>{0, -1},
     py::arg("self") = true, py::arg("cancel") = nullptr, py::arg("compact") = false,
     "Configuration-centric build of the configurations with q1 index i1 and q2 index in q2 = [lo, hi) "
     "(hi -1: all): local CSRs over all voxels (full-grid ids), and their SCQD flags when self. compact: "
     "each CSR as its non-empty rows (_rows, _starts) and n_rows instead of the dense _indptr.");

  m.def("self_task", [](const PyChain& pc, const JointGrid& g, int i1, std::array<int, 2> q2, const Cancel* cancel) {
    check_slice(pc, g, i1, q2);
    std::vector<uint8_t> out;
    {
      py::gil_scoped_release nogil;
      out = self_task(pc.chain, *pc.shapes, g, i1, q2[0], q2[1], cancel);
    }
    return to_numpy(std::move(out));
  }, py::arg("chain"), py::arg("grid"), py::arg("i1"), py::arg("q2") = std::array<int, 2>{0, -1},
     py::arg("cancel") = nullptr, "SCQD flags (uint8, C order) of the configurations with q1 index i1, q2 in [lo, hi).");

  m.def("voxel_task", [](const PyChain& pc, const JointGrid& g, const VoxelGrid& vg, Arr<int64_t> voxels, int scheme,
                         int q1_lo, int q1_hi, const Cancel* cancel) {
    if (int(g.values.size()) != pc.chain.n) throw std::invalid_argument("one value array per joint is needed");
    if (scheme < 0 || scheme > 2) throw std::invalid_argument("scheme must be 0 (1-23-45), 1 (1-234-5) or 2 (brute)");
    std::vector<int64_t> vox(voxels.data(), voxels.data() + voxels.size());
    for (auto v : vox)
      if (v < 0 || v >= vg.size()) throw std::invalid_argument("voxel id out of range");
    q1_hi = std::min(q1_hi, int(g.values[0].size()));
    VoxelSets r;
    {
      py::gil_scoped_release nogil;
      r = voxel_task(pc.chain, g, vg, vox, scheme, std::max(0, q1_lo), q1_hi, cancel);
    }
    py::dict d = csr_dict(std::move(r.layer23), "layer23");
    for (auto item : csr_dict(std::move(r.layer45), "layer45")) d[item.first] = item.second;
    return d;
  }, py::arg("chain"), py::arg("grid"), py::arg("voxels"), py::arg("voxel_ids"), py::arg("scheme"),
     py::arg("q1_lo") = 0, py::arg("q1_hi") = 1 << 30, py::arg("cancel") = nullptr,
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
}
