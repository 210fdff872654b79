#include "hand_session.h"

#include <poll.h>
#include <time.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

#include "log.h"

namespace allegro {

namespace {

std::int64_t MonoMs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000 + ts.tv_nsec / 1'000'000;
}

can::Frame Encoded(const can::Message& m) {
  can::Frame f;
  if (can::Encode(m, &f) != can::Status::kOk) throw std::logic_error("codec refused a start-up frame");
  return f;
}

void MustSend(CanBus& socket, const can::Message& m, const char* what) {
  if (SendBlocking(socket, Encoded(m), 200) != TxResult::kOk) {
    throw std::runtime_error(std::string("CAN ") + socket.interface() + ": cannot send " + what + ": " +
                             std::strerror(socket.last_errno()));
  }
}

// waits for a reply whose payload holds type T; other frames are read and dropped
template <typename T>
std::optional<T> AwaitReply(CanBus& socket, int timeout_ms) {
  const std::int64_t end = MonoMs() + timeout_ms;
  for (;;) {
    can::Frame frame;
    std::uint32_t err = 0;
    RxResult r;
    while ((r = socket.Receive(&frame, &err)) != RxResult::kEmpty) {
      if (r != RxResult::kFrame) continue;
      can::Message m;
      if (can::Decode(frame, &m) != can::Status::kOk) continue;
      if (const T* v = std::get_if<T>(&m.payload)) return *v;
    }
    const std::int64_t left = end - MonoMs();
    if (left <= 0) return std::nullopt;
    pollfd p{socket.fd(), POLLIN, 0};
    ::poll(&p, 1, static_cast<int>(left));
  }
}

template <typename T>
std::optional<T> Request(CanBus& socket, const BusConfig& bus, std::uint8_t dev, can::RequestTarget target,
                         const char* what) {
  for (int attempt = 0; attempt <= bus.startup_retries; ++attempt) {
    MustSend(socket, {dev, can::Request{target, 0}}, what);
    if (auto reply = AwaitReply<T>(socket, bus.startup_reply_timeout_ms)) return reply;
    Log(LogLevel::kWarning, "no %s reply within %d ms (attempt %d of %d)", what, bus.startup_reply_timeout_ms,
        attempt + 1, bus.startup_retries + 1);
  }
  return std::nullopt;
}

}  // namespace

TxResult SendBlocking(CanBus& socket, const can::Frame& frame, int timeout_ms) {
  const std::int64_t end = MonoMs() + timeout_ms;
  for (;;) {
    const TxResult r = socket.Send(frame);
    if (r != TxResult::kBackpressure || MonoMs() >= end) return r;
    pollfd p{socket.fd(), POLLOUT, 0};
    ::poll(&p, 1, 1);  // ENOBUFS does not wake POLLOUT reliably: re-try every millisecond
  }
}

HandIdentity StartHandSession(CanBus& socket, const BusConfig& bus) {
  const auto dev = static_cast<std::uint8_t>(bus.device_id);
  // frames queued before we came (a previous session's stream) say nothing about now
  can::Frame frame;
  std::uint32_t err = 0;
  for (int i = 0; i < 10000 && socket.Receive(&frame, &err) != RxResult::kEmpty; ++i) {
  }
  MustSend(socket, {dev, can::ServoOff{}}, "Servo OFF");
  HandIdentity id;
  id.information = Request<can::Information>(socket, bus, dev, can::RequestTarget::kInformation, "information");
  id.serial = Request<can::Serial>(socket, bus, dev, can::RequestTarget::kSerial, "serial");
  if (id.information) {
    const int hw_major = id.information->hardware_version >> 8;
    Log(LogLevel::kInfo, "hand: hardware %d.%d, firmware %d.%d, %s hand, palm %d C, status 0x%02x, serial %s", hw_major,
        id.information->hardware_version & 0xFF, id.information->firmware_version >> 8,
        id.information->firmware_version & 0xFF, id.information->hand_lr == 0 ? "right" : "left",
        id.information->palm_temperature_c, id.information->status_bits, SerialText(id).c_str());
    if (bus.require_v4 && hw_major != 4) {
      // the torque scale (1200 counts per Nm-eq) and the PWM limits are V4 values
      throw HandMismatch("the hand reports hardware version " + std::to_string(hw_major) +
                         ", this firmware and its limits are for the V4 (bus.require_v4)");
    }
  } else {
    Log(LogLevel::kWarning, "no information reply: using the configured V4 torque scaling and limits");
  }
  can::SetPeriod period;
  period.position_ms = static_cast<std::uint16_t>(bus.position_period_ms);
  period.temperature_ms = static_cast<std::uint16_t>(bus.temperature_period_ms);
  MustSend(socket, {dev, period}, "Set Periodic Read");
  return id;
}

bool StopHandSession(CanBus& socket, const BusConfig& bus) {
  const auto dev = static_cast<std::uint8_t>(bus.device_id);
  bool ok = true;
  auto send = [&](const can::Message& m, const char* what) {
    if (SendBlocking(socket, Encoded(m), 100) != TxResult::kOk) {
      Log(LogLevel::kError, "shut-down: cannot send %s: %s", what, std::strerror(socket.last_errno()));
      ok = false;
    }
  };
  for (std::uint8_t f = 0; f < can::kNumFingers; ++f) send({dev, can::Torque{f, {0, 0, 0, 0}}}, "zero torque");
  send({dev, can::SetPeriod{}}, "Set Periodic Read 0");
  send({dev, can::ServoOff{}}, "Servo OFF");
  return ok;
}

std::string SerialText(const HandIdentity& id) {
  return id.serial ? "SAH040" + std::string(id.serial->view()) : std::string("unknown");
}

}  // namespace allegro
