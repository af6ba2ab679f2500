// The machine's hardware threads, asked once: std::thread::hardware_concurrency() reads
// /sys on every call (glibc), about 10 us, as much as a small batch's whole work.
#pragma once

#include <algorithm>
#include <thread>

namespace armdb {

inline int hardware_threads() {
  static const int n = int(std::max(1u, std::thread::hardware_concurrency()));
  return n;
}

}  // namespace armdb
