// armdb._core bindings: tests on single posed primitives (voxelization, box contact, FCL pairs).

#include <algorithm>
#include <optional>

#include "bind.h"
#include "bind_common.h"
#include "builder.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

void bind_geometry(py::module_& m) {
  m.def("voxelize", [](int kind, Arr<double> pose, Arr<double> size, const VoxelGrid& vg) {
    check_shape(pose, {4, 4}, "pose");
    if (kind != SPHERE && kind != BOX && kind != CYLINDER && kind != PLANE)
      throw std::invalid_argument("primitive kind must be 0, 1, 2 or 4 (a half-space)");
    auto ids = voxelize(kind, iso(pose.data()), Vector3d(size.at(0), size.at(1), size.at(2)), vg);
    return to_numpy(std::move(ids));
  }, py::arg("kind"), py::arg("pose"), py::arg("size"), py::arg("grid"),
     "Sorted ids of the voxels (closed boxes) of grid a posed primitive or half-space meets.");

  m.def("voxelize_turned", [](Arr<int> kinds, Arr<double> poses, Arr<double> sizes, Arr<double> turns,
                              Arr<double> origin, double edge, std::array<int, 3> shape, bool morton,
                              std::optional<Arr<int32_t>> columns) {
    const py::ssize_t m = kinds.size(), n = turns.ndim() == 3 ? turns.shape(0) : 0;
    check_shape(poses, {m, 4, 4}, "poses");
    check_shape(sizes, {m, 3}, "sizes");
    check_shape(turns, {n, 4, 4}, "turns");
    const VoxelGrid vg = make_vox(origin, edge, shape, morton);
    const int32_t* cols = nullptr;
    if (columns) {
      check_shape(*columns, {py::ssize_t(shape[0]) * shape[1], 2}, "columns");
      cols = columns->data();
    }
    std::vector<int64_t> indptr(1, 0), ids;
    {
      py::gil_scoped_release nogil;
      for (py::ssize_t t = 0; t < n; ++t) {
        const std::vector<int64_t> one = voxelize_all(kinds.data(), poses.data(), sizes.data(), size_t(m),
                                                      iso(turns.data() + 16 * t), vg, cols);
        ids.insert(ids.end(), one.begin(), one.end());
        indptr.push_back(int64_t(ids.size()));
      }
    }
    return py::make_tuple(to_numpy(std::move(indptr)), to_numpy(std::move(ids)));
  }, py::arg("kinds"), py::arg("poses"), py::arg("sizes"), py::arg("turns"), py::arg("origin"), py::arg("edge"),
     py::arg("shape"), py::arg("morton") = false, py::arg("columns") = py::none(),
     "Per turn W_t (n, 4, 4): the sorted ids of the voxels the primitives posed W_t * pose meet, as a CSR "
     "(indptr (n + 1), ids); with columns (shape[0] * shape[1], 2) int32, only those within each voxel "
     "column's k range [lo, hi] (column i * shape[1] + j).");

  m.def("meets_box", [](int kind, Arr<double> pose, Arr<double> size, Arr<double> lo, Arr<double> hi) {
    return meets_box(kind, iso(pose.data()), Vector3d(size.at(0), size.at(1), size.at(2)),
                     Vector3d(lo.at(0), lo.at(1), lo.at(2)), Vector3d(hi.at(0), hi.at(1), hi.at(2)));
  }, "Analytic: does the posed primitive meet the closed axis-aligned box [lo, hi]?");
  m.def("fcl_collide", [](int k1, Arr<double> p1, Arr<double> s1, int k2, Arr<double> p2, Arr<double> s2) {
    auto a = make_shape(k1, Vector3d(s1.at(0), s1.at(1), s1.at(2)));
    auto b = make_shape(k2, Vector3d(s2.at(0), s2.at(1), s2.at(2)));
    return fcl_collide(a.get(), iso(p1.data()), b.get(), iso(p2.data()));
  }, "FCL (its own GJK solver): do two posed primitives touch?");
  m.def("fcl_distance", [](int k1, Arr<double> p1, Arr<double> s1, int k2, Arr<double> p2, Arr<double> s2) {
    auto a = make_shape(k1, Vector3d(s1.at(0), s1.at(1), s1.at(2)));
    auto b = make_shape(k2, Vector3d(s2.at(0), s2.at(1), s2.at(2)));
    return fcl_distance(a.get(), iso(p1.data()), b.get(), iso(p2.data()));
  });
}
