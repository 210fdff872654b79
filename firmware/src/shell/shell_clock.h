// The two clocks of the shell: CLOCK_MONOTONIC for the loop's deadlines and receipt times,
// CLOCK_REALTIME for message time stamps (utime) and the authentication window. No allocation.
#pragma once

#include <time.h>

#include <cstdint>

namespace allegro {

inline std::int64_t MonoNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

inline std::int64_t WallUs() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

}  // namespace allegro
