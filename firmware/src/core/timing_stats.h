// Min / mean / max / p99 of a window of samples (cycle compute time, cycle period), computed
// without allocation so the loop can summarise its own window at the status rate.
#pragma once

#include <array>
#include <cstddef>

namespace allegro {

struct TimingSummary {
  float min_us{0.0f};
  float mean_us{0.0f};
  float max_us{0.0f};
  float p99_us{0.0f};
  std::size_t count{0};
};

/// Fixed-capacity window; samples beyond the capacity still count in min/mean/max, and the p99
/// is taken over the first kCapacity of them (the status window at 10 Hz holds ~33 cycles).
class TimingWindow {
 public:
  static constexpr std::size_t kCapacity = 512;
  void Add(float value_us);
  /// Summarises the window and clears it. An empty window gives all zeros.
  TimingSummary TakeSummary();

 private:
  std::array<float, kCapacity> samples_{};
  std::size_t stored_{0};
  std::size_t count_{0};
  double sum_{0.0};
  float min_{0.0f};
  float max_{0.0f};
};

}  // namespace allegro
