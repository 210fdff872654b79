// can_probe: receive frames on a SocketCAN interface and print each one, decoded by allegro_codec,
// as a JSON line - the C++ half of the rig test tests/rig/test_vcan_codecs.py, which sends the
// vectors of protocol/vectors/ on vcan0 and compares what this prints with them.
//
//   can_probe INTERFACE COUNT [TIMEOUT_S]
//
// stdout: {"ready": true} once the socket is bound (the sender waits for it), then per frame
// {"frame": {"id", "extended", "rtr", "dlc", "data", "cansend"}, "device_id", "message",
// "fields", "derived"} with fields named as in the vectors (derived: q_rad of positions, tau_nm
// of torques), or {"frame": ..., "error": "<status name>"}.
// Exit 0 after COUNT frames; 1 with a reason on stderr if no frame comes for TIMEOUT_S
// (default 120: the rig's guest is slow) or the socket fails; 2 for a usage error.
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <nlohmann/json.hpp>
#include <string>
#include <type_traits>

#include "can_codec.h"

namespace allegro::can {
namespace {

using nlohmann::json;

template <typename T, std::size_t N>
json Ints(const std::array<T, N>& a) {
  json out = json::array();
  for (const T v : a) out.push_back(static_cast<int>(v));
  return out;
}

// The payload's fields under the names protocol/vectors/can_messages.json uses.
json Fields(const Payload& payload) {
  return std::visit(
      [](const auto& p) -> json {
        using T = std::decay_t<decltype(p)>;
        if constexpr (std::is_same_v<T, ServoOn> || std::is_same_v<T, ServoOff>) {
          return json::object();
        } else if constexpr (std::is_same_v<T, Torque>) {
          return {{"finger", p.finger}, {"pwm", Ints(p.pwm)}};
        } else if constexpr (std::is_same_v<T, Position>) {
          return {{"finger", p.finger}, {"counts", Ints(p.counts)}};
        } else if constexpr (std::is_same_v<T, Temperature>) {
          return {{"finger", p.finger}, {"temperature_c", Ints(p.temperature_c)}};
        } else if constexpr (std::is_same_v<T, Imu>) {
          return {{"quat_raw", Ints(p.quat_raw_wxyz)}};
        } else if constexpr (std::is_same_v<T, HandStatus>) {
          return {{"status_bits", p.status_bits}};
        } else if constexpr (std::is_same_v<T, SetPeriod>) {
          return {{"position_ms", p.position_ms},
                  {"imu_ms", p.imu_ms},
                  {"temperature_ms", p.temperature_ms},
                  {"status_ms", p.has_status ? json(p.status_ms) : json(nullptr)}};
        } else if constexpr (std::is_same_v<T, Config>) {
          return {{"store_device_id", p.store_device_id},
                  {"store_baud", p.store_baud},
                  {"new_device_id", p.new_device_id},
                  {"rs485_baud", p.rs485_baud}};
        } else if constexpr (std::is_same_v<T, Request>) {
          const bool per_finger = p.target == RequestTarget::kPosition || p.target == RequestTarget::kTemperature;
          return {{"target", std::string(RequestTargetName(p.target))},
                  {"finger", per_finger ? json(p.finger) : json(nullptr)}};
        } else if constexpr (std::is_same_v<T, Information>) {
          return {{"hardware_version", p.hardware_version},
                  {"firmware_version", p.firmware_version},
                  {"hand_lr", p.hand_lr},
                  {"palm_temperature_c", static_cast<int>(p.palm_temperature_c)},
                  {"status_bits", p.status_bits}};
        } else {
          static_assert(std::is_same_v<T, Serial>);
          return {{"serial", std::string(p.view())}};
        }
      },
      payload);
}

json FrameJson(const ::can_frame& raw) {
  const bool extended = (raw.can_id & CAN_EFF_FLAG) != 0;
  const bool rtr = (raw.can_id & CAN_RTR_FLAG) != 0;
  const std::uint32_t id = raw.can_id & (extended ? CAN_EFF_MASK : CAN_SFF_MASK);
  char ident[16];
  std::snprintf(ident, sizeof ident, extended ? "%08X" : "%03X", id);
  std::string data, cansend = std::string(ident) + "#";
  if (rtr) {
    cansend += 'R';
    if (raw.len) cansend += std::to_string(raw.len);
  } else {
    for (std::size_t k = 0; k < raw.len && k < 8; ++k) {
      char hex[3];
      std::snprintf(hex, sizeof hex, "%02X", raw.data[k]);
      data += hex;
    }
    cansend += data;
  }
  char id_text[16];
  std::snprintf(id_text, sizeof id_text, "0x%03X", id);
  return {{"id", id_text},  {"extended", extended}, {"rtr", rtr},
          {"dlc", raw.len}, {"data", data},         {"cansend", cansend}};
}

int Fail(const char* what) {
  std::fprintf(stderr, "can_probe: %s: %s\n", what, std::strerror(errno));
  return 1;
}

int Run(const char* interface, long count, long timeout_s) {
  const int fd = ::socket(PF_CAN, SOCK_RAW, CAN_RAW);
  if (fd < 0) return Fail("socket(PF_CAN) (does this kernel have CAN? run through allegro-rig)");
  // Room for a burst of the whole vector set, so a slow start of the reader loses nothing.
  const int rcvbuf = 4 << 20;
  ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  const timeval tv{timeout_s, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(::if_nametoindex(interface));
  if (addr.can_ifindex == 0) return Fail(interface);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) return Fail("bind");
  std::printf("{\"ready\": true}\n");
  std::fflush(stdout);
  for (long n = 0; n < count; ++n) {
    ::can_frame raw{};
    const ssize_t got = ::read(fd, &raw, sizeof raw);
    if (got < 0) {
      if (errno == EAGAIN) {
        std::fprintf(stderr, "can_probe: no frame for %ld s after %ld of %ld\n", timeout_s, n, count);
        return 1;
      }
      return Fail("read");
    }
    json line = {{"frame", FrameJson(raw)}};
    Frame frame;
    Message message;
    Status status = FromSocketCan(raw, &frame);
    if (status == Status::kOk) status = Decode(frame, &message);
    if (status == Status::kOk) {
      line["device_id"] = message.device_id;
      line["message"] = std::string(MessageName(message));
      line["fields"] = Fields(message.payload);
      if (const auto* p = std::get_if<Position>(&message.payload)) {
        line["derived"] = {{"q_rad", PositionRad(*p)}};
      } else if (const auto* t = std::get_if<Torque>(&message.payload)) {
        json tau = json::array();
        for (const std::int16_t pwm : t->pwm) tau.push_back(PwmToTau(pwm));
        line["derived"] = {{"tau_nm", tau}};
      }
    } else {
      line["error"] = std::string(StatusName(status));
    }
    std::printf("%s\n", line.dump().c_str());
    std::fflush(stdout);
  }
  ::close(fd);
  return 0;
}

}  // namespace
}  // namespace allegro::can

int main(int argc, char** argv) {
  if (argc < 3 || argc > 4) {
    std::fprintf(stderr, "usage: can_probe INTERFACE COUNT [TIMEOUT_S]\n");
    return 2;
  }
  const long count = std::strtol(argv[2], nullptr, 10);
  const long timeout_s = argc == 4 ? std::strtol(argv[3], nullptr, 10) : 120;
  if (count < 1 || timeout_s < 1) {
    std::fprintf(stderr, "can_probe: COUNT and TIMEOUT_S must be positive integers\n");
    return 2;
  }
  return allegro::can::Run(argv[1], count, timeout_s);
}
