// Shared by the pybind11 bindings of armdb._core (bind_*.cpp): numpy conversions, shape
// checks, and the Python-side holder of a compiled chain.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "exact.h"
#include "geometry.h"
#include "kinematics.h"

namespace armdb::pyb {

namespace py = pybind11;
using Eigen::Isometry3d;
using Eigen::Vector3d;

template <class T>
using Arr = py::array_t<T, py::array::c_style | py::array::forcecast>;

template <class T>
py::array_t<T> to_numpy(std::vector<T>&& v) {
  auto* p = new std::vector<T>(std::move(v));
  py::capsule owner(p, [](void* x) { delete static_cast<std::vector<T>*>(x); });
  return py::array_t<T>({py::ssize_t(p->size())}, {py::ssize_t(sizeof(T))}, p->data(), owner);
}

inline Isometry3d iso(const double* m) {
  Isometry3d T = Isometry3d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) T.matrix()(r, c) = m[r * 4 + c];
  return T;
}

inline void put(const Isometry3d& T, double* m) {
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m[r * 4 + c] = T.matrix()(r, c);
}

inline void check_shape(const py::array& a, std::vector<py::ssize_t> shape, const char* what) {
  if (a.ndim() != py::ssize_t(shape.size())) throw std::invalid_argument(std::string(what) + ": wrong number of dimensions");
  for (size_t i = 0; i < shape.size(); ++i)
    if (shape[i] >= 0 && a.shape(i) != shape[i]) throw std::invalid_argument(std::string(what) + ": wrong shape");
}

struct PyChain {
  Chain chain;
  std::unique_ptr<ChainShapes> shapes;
};

inline VoxelGrid make_vox(Arr<double> origin, double edge, std::array<int, 3> shape, bool morton) {
  VoxelGrid v;
  v.origin = Vector3d(origin.at(0), origin.at(1), origin.at(2));
  v.edge = edge;
  for (int i = 0; i < 3; ++i) {
    if (shape[i] < 1) throw std::invalid_argument("voxel grid shape must be positive");
    v.shape[i] = shape[i];
  }
  v.morton = morton;
  v.finalize();
  return v;
}

}  // namespace armdb::pyb
