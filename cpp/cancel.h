// Cancellation of long C++ work from Python: the caller owns a Cancel, sets it from another
// thread (a signal handler's flag, a watcher), and the work polls it at its loop heads and
// unwinds with Cancelled. Polling is one relaxed atomic load.
#pragma once
#include <atomic>
#include <chrono>
#include <exception>
#include <thread>

namespace armdb {

struct Cancelled : std::exception {
  const char* what() const noexcept override { return "cancelled"; }
};

struct Cancel {
  std::atomic<bool> set{false};
  // Test hook: the first poll waits here until the flag is set, so that a test can
  // interrupt a task that is certainly inside its work loop.
  std::atomic<bool> hold{false};
};

inline void poll(const Cancel* c) {
  if (c == nullptr) return;
  if (c->hold.load(std::memory_order_relaxed))
    while (!c->set.load(std::memory_order_relaxed)) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  if (c->set.load(std::memory_order_relaxed)) throw Cancelled();
}

}  // namespace armdb
