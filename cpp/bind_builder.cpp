// armdb._core bindings: the database build tasks and CSR merging.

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

py::dict csr_dict(CSR&& c, const char* prefix) {
  py::dict d;
  d[(std::string(prefix) + "_indptr").c_str()] = to_numpy(std::move(c.indptr));
  d[(std::string(prefix) + "_ids").c_str()] = to_numpy(std::move(c.ids));
  return d;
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
      .def_property_readonly("size", &JointGrid::size);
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
  m.def("raster_task", [](const PyChain& pc, const JointGrid& g, const VoxelGrid& vg, int i1) {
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
  }, py::arg("chain"), py::arg("grid"), py::arg("voxels"), py::arg("i1"),
     "Configuration-centric build of the configurations with q1 index i1: local CSRs over all voxels.");

  m.def("voxel_task", [](const PyChain& pc, const JointGrid& g, const VoxelGrid& vg, Arr<int64_t> voxels, int scheme,
                         int q1_lo, int q1_hi) {
    if (int(g.values.size()) != pc.chain.n) throw std::invalid_argument("one value array per joint is needed");
    if (scheme < 0 || scheme > 2) throw std::invalid_argument("scheme must be 0 (1-23-45), 1 (1-234-5) or 2 (brute)");
    std::vector<int64_t> vox(voxels.data(), voxels.data() + voxels.size());
    for (auto v : vox)
      if (v < 0 || v >= vg.size()) throw std::invalid_argument("voxel id out of range");
    q1_hi = std::min(q1_hi, int(g.values[0].size()));
    VoxelSets r;
    {
      py::gil_scoped_release nogil;
      r = voxel_task(pc.chain, g, vg, vox, scheme, std::max(0, q1_lo), q1_hi);
    }
    py::dict d = csr_dict(std::move(r.layer23), "layer23");
    for (auto item : csr_dict(std::move(r.layer45), "layer45")) d[item.first] = item.second;
    return d;
  }, py::arg("chain"), py::arg("grid"), py::arg("voxels"), py::arg("voxel_ids"), py::arg("scheme"),
     py::arg("q1_lo") = 0, py::arg("q1_hi") = 1 << 30,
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
