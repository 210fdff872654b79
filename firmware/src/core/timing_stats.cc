#include "timing_stats.h"

#include <algorithm>
#include <cmath>

namespace allegro {

void TimingWindow::Add(float value_us) {
  if (count_ == 0) {
    min_ = max_ = value_us;
  } else {
    min_ = std::min(min_, value_us);
    max_ = std::max(max_, value_us);
  }
  ++count_;
  sum_ += value_us;
  if (stored_ < kCapacity) samples_[stored_++] = value_us;
}

TimingSummary TimingWindow::TakeSummary() {
  TimingSummary s;
  if (count_ > 0) {
    s.count = count_;
    s.min_us = min_;
    s.max_us = max_;
    s.mean_us = static_cast<float>(sum_ / static_cast<double>(count_));
    // nearest-rank p99: the smallest sample with at least 99 % of the samples at or below it
    const auto rank = static_cast<std::size_t>(std::ceil(0.99 * static_cast<double>(stored_)));
    const std::size_t k = rank == 0 ? 0 : rank - 1;
    std::nth_element(samples_.begin(), samples_.begin() + static_cast<std::ptrdiff_t>(k),
                     samples_.begin() + static_cast<std::ptrdiff_t>(stored_));
    s.p99_us = samples_[k];
  }
  stored_ = 0;
  count_ = 0;
  sum_ = 0.0;
  return s;
}

}  // namespace allegro
