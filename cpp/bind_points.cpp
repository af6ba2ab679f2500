// armdb._core bindings of point clouds (points.h): the cloud, its voxels, contact and distance.
#include <cmath>
#include <stdexcept>

#include "bind.h"
#include "bind_common.h"
#include "points.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

namespace {

std::shared_ptr<PointCloud> make_cloud(Arr<double> pts) {
  if (pts.ndim() != 2 || pts.shape(1) != 3) throw std::invalid_argument("points: need shape (N, 3)");
  std::vector<Vector3d> v(pts.shape(0));
  const double* p = pts.data();
  for (py::ssize_t i = 0; i < pts.shape(0); ++i) v[i] = Vector3d(p[3 * i], p[3 * i + 1], p[3 * i + 2]);
  py::gil_scoped_release nogil;
  return std::make_shared<PointCloud>(std::move(v));
}

Isometry3d pose_arg(const Arr<double>& a) {
  check_shape(a, {4, 4}, "pose");
  return iso(a.data());
}

SolidRef primitive(int kind, const Arr<double>& size) {
  if (kind != SPHERE && kind != BOX && kind != CYLINDER && kind != PLANE)
    throw std::invalid_argument("kind must be 0, 1, 2 or 4");
  return {kind, Vector3d(size.at(0), size.at(1), size.at(2))};
}

}  // namespace

void bind_points(py::module_& m) {
  m.def("voxelize_points", [](Arr<double> pts, Arr<double> pose, double r, const VoxelGrid& g) {
    if (pts.ndim() != 2 || pts.shape(1) != 3) throw std::invalid_argument("points: need shape (N, 3)");
    const Isometry3d T = pose_arg(pose);
    if (!(r >= 0) || !std::isfinite(r)) throw std::invalid_argument("point radius must be finite and >= 0");
    std::vector<int64_t> ids;
    {
      py::gil_scoped_release nogil;
      std::vector<uint8_t> mark;
      rasterize_balls(pts.data(), size_t(pts.shape(0)), T, r, g, mark, ids);
    }
    return to_numpy(std::move(ids));
  }, py::arg("points"), py::arg("pose"), py::arg("radius"), py::arg("grid"),
     "Sorted ids of the voxels (closed boxes) of grid the balls about the points (N, 3) posed by pose meet; "
     "the points must be finite (no cloud is built).");

  py::class_<PointCloud, std::shared_ptr<PointCloud>>(
      m, "PointCloud", "Points (N, 3) in the cloud's frame; every point is the centre of a ball of a radius given per call.")
      .def(py::init(&make_cloud), py::arg("points"))
      .def("__len__", &PointCloud::size)
      .def_property_readonly("bounds", [](const PointCloud& c) {
        return py::make_tuple(std::vector<double>{c.lo()[0], c.lo()[1], c.lo()[2]},
                              std::vector<double>{c.hi()[0], c.hi()[1], c.hi()[2]});
      })
      .def("meets", [](const PointCloud& c, int kind, Arr<double> size, Arr<double> pose, double r) {
        return c.meets(primitive(kind, size), pose_arg(pose), r);
      }, py::arg("kind"), py::arg("size"), py::arg("pose"), py::arg("radius"),
         "Does some ball meet the primitive posed (in the cloud's frame) by pose?")
      .def("distance", [](const PointCloud& c, int kind, Arr<double> size, Arr<double> pose, double r) {
        return c.distance(primitive(kind, size), pose_arg(pose), r);
      }, py::arg("kind"), py::arg("size"), py::arg("pose"), py::arg("radius"),
         "Smallest distance between the posed primitive and a ball (0 at contact).");
}
