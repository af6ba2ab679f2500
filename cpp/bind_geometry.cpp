// armdb._core bindings: tests on single posed primitives (voxelization, box contact, FCL pairs).

#include "bind.h"
#include "bind_common.h"
#include "builder.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

void bind_geometry(py::module_& m) {
  m.def("voxelize", [](int kind, Arr<double> pose, Arr<double> size, const VoxelGrid& vg) {
    check_shape(pose, {4, 4}, "pose");
    if (kind < 0 || kind > 2) throw std::invalid_argument("primitive kind must be 0, 1 or 2");
    auto ids = voxelize(kind, iso(pose.data()), Vector3d(size.at(0), size.at(1), size.at(2)), vg);
    return to_numpy(std::move(ids));
  }, py::arg("kind"), py::arg("pose"), py::arg("size"), py::arg("grid"),
     "Sorted ids of the voxels (closed boxes) of grid a posed primitive meets.");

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
