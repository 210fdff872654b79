// At most `lines` log lines per second from one attacker-reachable path (the LCM input); what it
// suppresses is counted and named with the next line that goes out.
#pragma once

#include <cstdint>
#include <utility>

namespace allegro {

class LogBudget {
 public:
  explicit LogBudget(int lines) : lines_(lines) {}
  /// Whether a line may go out at `now_ns` (CLOCK_MONOTONIC); a refused one is counted.
  bool Allow(std::int64_t now_ns) {
    if (now_ns - window_start_ns_ >= 1'000'000'000) {
      window_start_ns_ = now_ns;
      used_ = 0;
    }
    if (used_ >= lines_) {
      ++suppressed_;
      return false;
    }
    ++used_;
    return true;
  }
  /// Lines suppressed since the last call (then reset), for "(n more not logged)".
  std::int64_t TakeSuppressed() { return std::exchange(suppressed_, 0); }

 private:
  int lines_;
  int used_{0};
  std::int64_t window_start_ns_{0};
  std::int64_t suppressed_{0};
};

}  // namespace allegro
