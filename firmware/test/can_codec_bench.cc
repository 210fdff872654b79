// Throughput of allegro_codec on the control loop's traffic: per 3 ms cycle the firmware decodes
// 4 position frames and encodes 4 torque frames. Not a test (no timed assertions): `make bench`
// or run build/firmware/can_codec_bench directly. Prints ns per operation.
#include <chrono>
#include <cstdio>

#include "can_codec.h"

namespace {

using Clock = std::chrono::steady_clock;

template <typename F>
double NsPerOp(long n, F&& f) {
  const auto t0 = Clock::now();
  for (long i = 0; i < n; ++i) f(i);
  const auto t1 = Clock::now();
  return std::chrono::duration<double, std::nano>(t1 - t0).count() / static_cast<double>(n);
}

}  // namespace

int main() {
  using namespace allegro::can;
  constexpr long kN = 5'000'000;
  Frame position;
  position.id = MakeCanId(msg::kPosition + 1, 0);
  position.dlc = 8;
  position.data = {0x00, 0x10, 0xFF, 0x7F, 0x00, 0x80, 0x00, 0x00};
  volatile std::int64_t sink = 0;  // keeps the optimiser from dropping the work

  const double decode_ns = NsPerOp(kN, [&](long i) {
    position.data[0] = static_cast<std::uint8_t>(i);
    Message m;
    if (Decode(position, &m) == Status::kOk) sink = sink + std::get<Position>(m.payload).counts[0];
  });
  const double encode_ns = NsPerOp(kN, [&](long i) {
    Frame f;
    const std::array<double, 4> tau{0.1, -0.2, 1e-3 * static_cast<double>(i & 1023), 0.0};
    if (EncodeTorqueNm(0, static_cast<int>(i & 3), tau, kDefaultPwmPerNm, &f) == Status::kOk) sink = sink + f.data[4];
  });
  const double cycle_us = (4 * decode_ns + 4 * encode_ns) / 1000.0;
  std::printf("decode position frame   %7.1f ns\n", decode_ns);
  std::printf("encode torque frame (Nm) %6.1f ns\n", encode_ns);
  std::printf("one 3 ms cycle (4 + 4)   %6.3f us  (%.4f %% of the period)\n", cycle_us, cycle_us / 3000.0 * 100.0);
  return 0;
}
