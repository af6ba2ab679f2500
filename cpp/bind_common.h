// Shared by the pybind11 bindings of armdb._core (bind_*.cpp): numpy conversions, shape
// checks, the Python-side holder of a compiled chain, and threads over a batch.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "exact.h"
#include "geometry.h"
#include "kinematics.h"
#include "mesh.h"
#include "threads.h"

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

inline Isometry3d iso(const double* m) { return pose_of(m); }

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

// Run f(i) for i in [0, N) over `threads` threads (0 = hardware concurrency).
template <class F>
void parallel_for(int64_t N, int threads, F f) {
  int T = threads > 0 ? threads : hardware_threads();
  T = int(std::min<int64_t>(T, std::max<int64_t>(1, N / 64)));
  if (T <= 1) {
    for (int64_t i = 0; i < N; ++i) f(i);
    return;
  }
  std::atomic<int64_t> next{0};
  std::vector<std::thread> pool;
  for (int t = 0; t < T; ++t)
    pool.emplace_back([&] {
      for (int64_t i; (i = next.fetch_add(64)) < N;)
        for (int64_t j = i; j < std::min(N, i + 64); ++j) f(j);
    });
  for (auto& th : pool) th.join();
}

// parallel_for with one D (scratch) per thread: f(i, d).
template <class D, class F>
void parallel_for_data(int64_t N, int threads, F f) {
  int T = threads > 0 ? threads : hardware_threads();
  T = int(std::min<int64_t>(T, std::max<int64_t>(1, N / 64)));
  std::atomic<int64_t> next{0};
  auto work = [&] {
    D d;
    for (int64_t i; (i = next.fetch_add(64)) < N;)
      for (int64_t j = i; j < std::min(N, i + 64); ++j) f(j, d);
  };
  if (T <= 1) return work();
  std::vector<std::thread> pool;
  for (int t = 0; t < T; ++t) pool.emplace_back(work);
  for (auto& th : pool) th.join();
}

}  // namespace armdb::pyb
