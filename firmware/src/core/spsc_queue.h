// Bounded lock-free single-producer/single-consumer queue for operator commands (LCM thread ->
// loop): unlike setpoints, every command counts (clear-fault then arm must both arrive).
#pragma once

#include <array>
#include <atomic>
#include <cstddef>

namespace allegro {

template <typename T, std::size_t N>
class SpscQueue {
  static_assert(N >= 2 && (N & (N - 1)) == 0, "capacity must be a power of two");

 public:
  /// Producer: false (value dropped) when full.
  bool Push(const T& value) {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    if (head - tail_.load(std::memory_order_acquire) == N) return false;
    items_[head & (N - 1)] = value;
    head_.store(head + 1, std::memory_order_release);
    return true;
  }
  /// Consumer: false when empty. Wait-free, no allocation.
  bool Pop(T& out) {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    if (head_.load(std::memory_order_acquire) == tail) return false;
    out = items_[tail & (N - 1)];
    tail_.store(tail + 1, std::memory_order_release);
    return true;
  }

 private:
  std::array<T, N> items_{};
  std::atomic<std::size_t> head_{0};
  std::atomic<std::size_t> tail_{0};
};

}  // namespace allegro
