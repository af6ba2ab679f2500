// armdb._core bindings: obstacle sets and the exact checks of batches of configurations (FCL),
// split over threads without the GIL.
#include <algorithm>
#include <atomic>
#include <thread>

#include "bind.h"
#include "bind_common.h"

namespace py = pybind11;
using namespace armdb;
using namespace armdb::pyb;

namespace {

Obstacles make_obstacles(Arr<int> kind, Arr<double> pose, Arr<double> size) {
  Obstacles o;
  const int k = int(kind.shape(0));
  check_shape(pose, {k, 4, 4}, "obstacle pose");
  check_shape(size, {k, 3}, "obstacle size");
  for (int i = 0; i < k; ++i)
    o.add(kind.at(i), iso(pose.data() + 16 * i), Vector3d(size.at(i, 0), size.at(i, 1), size.at(i, 2)));
  return o;
}

// Run f(i) for i in [0, N) over `threads` threads (0 = hardware concurrency).
template <class F>
void parallel_for(int64_t N, int threads, F f) {
  int T = threads > 0 ? threads : int(std::max(1u, std::thread::hardware_concurrency()));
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

template <class R, class F>
py::array_t<R> batch(const PyChain& pc, Arr<double> q, int threads, F f) {
  const int n = pc.chain.n;
  if (q.ndim() != 2 || q.shape(1) != n) throw std::invalid_argument("q must have shape (N, " + std::to_string(n) + ")");
  const int64_t N = q.shape(0);
  py::array_t<R> out(N);
  R* o = out.mutable_data();
  const double* Q = q.data();
  {
    py::gil_scoped_release nogil;
    parallel_for(N, threads, [&](int64_t i) { o[i] = f(Q + i * n); });
  }
  return out;
}

}  // namespace

void bind_exact(py::module_& m) {
  py::class_<Obstacles>(m, "Obstacles")
      .def(py::init(&make_obstacles), py::arg("kind"), py::arg("pose"), py::arg("size"))
      .def("__len__", [](const Obstacles& o) { return o.kind.size(); });

  m.def("check_obstacles", [](const PyChain& pc, const Obstacles& obs, Arr<double> q, int threads) {
    return batch<bool>(pc, q, threads, [&](const double* x) { return hits_obstacles(pc.chain, *pc.shapes, obs, x); });
  }, py::arg("chain"), py::arg("obstacles"), py::arg("q"), py::arg("threads") = 0,
     "FCL: does any moving link touch an obstacle, per configuration.");
  m.def("check_all", [](const PyChain& pc, const Obstacles& obs, Arr<double> q, int threads) {
    return batch<bool>(pc, q, threads, [&](const double* x) {
      return hits_self(pc.chain, *pc.shapes, x) || hits_obstacles(pc.chain, *pc.shapes, obs, x);
    });
  }, py::arg("chain"), py::arg("obstacles"), py::arg("q"), py::arg("threads") = 0,
     "check_self or check_obstacles, in one pass.");
  m.def("check_self", [](const PyChain& pc, Arr<double> q, int threads) {
    return batch<bool>(pc, q, threads, [&](const double* x) { return hits_self(pc.chain, *pc.shapes, x); });
  }, py::arg("chain"), py::arg("q"), py::arg("threads") = 0,
     "FCL: contact between non-adjacent bodies, or a moving body below z = 0, per configuration.");
  m.def("axis_distance", [](const PyChain& pc, const Obstacles& obs, Arr<double> q, int threads) {
    return batch<double>(pc, q, threads, [&](const double* x) { return axis_distance_sum(pc.chain, obs, x); });
  }, py::arg("chain"), py::arg("obstacles"), py::arg("q"), py::arg("threads") = 0,
     "Eq. (1): sum over links and obstacles of the link-axis to obstacle distance.");
}
