// Allegro Hand V4 CAN codec: typed messages <-> classic CAN frames, and the unit conversions
// (position counts <-> rad, torque <-> PWM duty). The wire format is specified in
// protocol/allegro_v4_can.md and pinned by protocol/vectors/*.json, which this codec and the
// Python one (protocol/python/allegro_protocol) are both tested against, byte for byte.
//
// Real-time safe: pure functions on fixed-size values; no allocation, no exceptions, no I/O.
// Every failure is a Status whose name (StatusName) equals the Python DecodeError.code.
#pragma once

#include <linux/can.h>

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <string_view>
#include <variant>

namespace allegro::can {

// ------------------------------------------------------------------------------ bus constants
inline constexpr std::uint32_t kBitrateBps = 1'000'000;
inline constexpr int kNumDeviceIds = 4;  ///< 2-bit device (hand) ID field
inline constexpr int kNumFingers = 4;    ///< 0 index, 1 middle, 2 ring, 3 thumb
inline constexpr int kJointsPerFinger = 4;
inline constexpr std::uint32_t kMaxStandardId = 0x7FF;
inline constexpr std::uint32_t kMaxMsgId = 0x1FF;

/// 9-bit message IDs of the V4 table. Per-finger messages: base + finger.
namespace msg {
inline constexpr std::uint16_t kServoOn = 0x040;
inline constexpr std::uint16_t kServoOff = 0x041;
inline constexpr std::uint16_t kTorque = 0x060;  // + finger
inline constexpr std::uint16_t kConfig = 0x068;
inline constexpr std::uint16_t kSetPeriod = 0x081;
inline constexpr std::uint16_t kSetPosition = 0x0E0;  // + finger; "not implemented yet" in V4: rejected
inline constexpr std::uint16_t kStatus = 0x010;
inline constexpr std::uint16_t kPosition = 0x020;  // + finger
inline constexpr std::uint16_t kImu = 0x030;
inline constexpr std::uint16_t kTemperature = 0x038;  // + finger
inline constexpr std::uint16_t kInformation = 0x080;
inline constexpr std::uint16_t kSerial = 0x088;
}  // namespace msg

/// 11-bit CAN ID = (msg << 2) | device_id.
constexpr std::uint32_t MakeCanId(std::uint16_t msg_id, std::uint8_t device_id) {
  return (static_cast<std::uint32_t>(msg_id & kMaxMsgId) << 2) | (device_id & 0x3u);
}
constexpr std::uint16_t MsgOf(std::uint32_t can_id) {
  return static_cast<std::uint16_t>((can_id & kMaxStandardId) >> 2);
}
constexpr std::uint8_t DeviceOf(std::uint32_t can_id) { return static_cast<std::uint8_t>(can_id & 0x3u); }

// ------------------------------------------------------------------------------ status codes
/// Result of every codec function. Names are stable and shared with Python (errors.py).
enum class Status : std::uint8_t {
  kOk = 0,
  kExtendedId,       ///< "extended_id": 29-bit frame; the V4 uses standard 11-bit IDs only
  kUnknownId,        ///< "unknown_id": message ID not in the V4 table
  kUnsupportedMsg,   ///< "unsupported_msg": in the manual, not implemented by V4 (Set Position)
  kWrongDlc,         ///< "wrong_dlc": DLC not allowed for this message (remote frames: DLC 0)
  kUnexpectedRtr,    ///< "unexpected_rtr": remote frame for a command that cannot be requested
  kInvalidField,     ///< "invalid_field": a payload field outside its defined values
  kMalformedFrame,   ///< "malformed_frame": not a valid classic CAN frame (DLC > 8, error/FD frame)
  kInvalidArgument,  ///< "invalid_argument": encoder input out of range (finger, device, NaN...)
};

/// Stable snake_case name of `status` (equals Python's DecodeError.code).
constexpr std::string_view StatusName(Status status) {
  switch (status) {
    case Status::kOk: return "ok";
    case Status::kExtendedId: return "extended_id";
    case Status::kUnknownId: return "unknown_id";
    case Status::kUnsupportedMsg: return "unsupported_msg";
    case Status::kWrongDlc: return "wrong_dlc";
    case Status::kUnexpectedRtr: return "unexpected_rtr";
    case Status::kInvalidField: return "invalid_field";
    case Status::kMalformedFrame: return "malformed_frame";
    case Status::kInvalidArgument: return "invalid_argument";
  }
  return "unknown_status";
}

// ------------------------------------------------------------------------------ frame
/// One classic CAN frame. For remote frames `data` is unused (zero) and `dlc` is the RTR DLC.
struct Frame {
  std::uint32_t id{0};  ///< 11-bit (or 29-bit if `extended`) identifier, without flag bits
  std::uint8_t dlc{0};  ///< 0..8
  bool rtr{false};
  bool extended{false};
  std::array<std::uint8_t, 8> data{};

  friend constexpr bool operator==(const Frame&, const Frame&) = default;
};

/// Frame <-> Linux `struct can_frame` (the SocketCAN boundary). FromSocketCan rejects error
/// frames and DLC > 8 with kMalformedFrame; ToSocketCan sets CAN_EFF_FLAG / CAN_RTR_FLAG.
Status FromSocketCan(const ::can_frame& in, Frame* out);
void ToSocketCan(const Frame& in, ::can_frame* out);

// ------------------------------------------------------------------------------ messages
struct ServoOn {
  friend constexpr bool operator==(const ServoOn&, const ServoOn&) = default;
};
struct ServoOff {
  friend constexpr bool operator==(const ServoOff&, const ServoOff&) = default;
};
/// Host -> hand: PWM duty [counts] of joints 0..3 of `finger`, exactly as on the wire.
struct Torque {
  std::uint8_t finger{0};
  std::array<std::int16_t, 4> pwm{};
  friend constexpr bool operator==(const Torque&, const Torque&) = default;
};
/// Host -> hand: report periods [ms], 0 = off. has_status false = DLC 6 (drivers), true = DLC 8.
struct SetPeriod {
  std::uint16_t position_ms{0};
  std::uint16_t imu_ms{0};
  std::uint16_t temperature_ms{0};
  bool has_status{false};
  std::uint16_t status_ms{0};
  friend constexpr bool operator==(const SetPeriod&, const SetPeriod&) = default;
};
/// Host -> hand (manual layout, DLC 6). WRITES NON-VOLATILE MEMORY; never sent routinely.
struct Config {
  bool store_device_id{false};
  bool store_baud{false};
  std::uint8_t new_device_id{0};
  std::uint32_t rs485_baud{0};
  friend constexpr bool operator==(const Config&, const Config&) = default;
};
/// What a remote frame (RTR, DLC 0) asks the hand for.
enum class RequestTarget : std::uint8_t { kStatus, kPosition, kImu, kTemperature, kInformation, kSerial };
/// Stable name of `target` ("status", "position", ...), equal to Python's Request.target.
constexpr std::string_view RequestTargetName(RequestTarget target) {
  switch (target) {
    case RequestTarget::kStatus: return "status";
    case RequestTarget::kPosition: return "position";
    case RequestTarget::kImu: return "imu";
    case RequestTarget::kTemperature: return "temperature";
    case RequestTarget::kInformation: return "information";
    case RequestTarget::kSerial: return "serial";
  }
  return "unknown_target";
}
struct Request {
  RequestTarget target{RequestTarget::kInformation};
  std::uint8_t finger{0};  ///< for kPosition / kTemperature; 0 otherwise
  friend constexpr bool operator==(const Request&, const Request&) = default;
};
/// Hand -> host, DLC 7.
struct Information {
  std::uint16_t hardware_version{0};  ///< high byte 4 on a V4 hand
  std::uint16_t firmware_version{0};
  std::uint8_t hand_lr{0};  ///< 0 right, otherwise left
  std::int8_t palm_temperature_c{0};
  std::uint8_t status_bits{0};  ///< kStatus* bits
  friend constexpr bool operator==(const Information&, const Information&) = default;
};
/// Hand -> host, DLC 8: up to 8 printable ASCII chars, NUL-padded.
struct Serial {
  std::array<char, 8> chars{};  ///< NUL-padded
  std::uint8_t length{0};
  constexpr std::string_view view() const { return {chars.data(), length}; }
  friend constexpr bool operator==(const Serial&, const Serial&) = default;
};
/// Hand -> host: joint angles of `finger` [counts]; PositionRad converts.
struct Position {
  std::uint8_t finger{0};
  std::array<std::int16_t, 4> counts{};
  friend constexpr bool operator==(const Position&, const Position&) = default;
};
/// Hand -> host: raw quaternion W, X, Y, Z (scale unknown; not converted).
struct Imu {
  std::array<std::int16_t, 4> quat_raw_wxyz{};
  friend constexpr bool operator==(const Imu&, const Imu&) = default;
};
/// Hand -> host, DLC 4: joint temperatures of `finger` [deg C].
struct Temperature {
  std::uint8_t finger{0};
  std::array<std::int8_t, 4> temperature_c{};
  friend constexpr bool operator==(const Temperature&, const Temperature&) = default;
};
/// Hand -> host, DLC 1: status bits (same as Information::status_bits).
struct HandStatus {
  std::uint8_t status_bits{0};
  friend constexpr bool operator==(const HandStatus&, const HandStatus&) = default;
};

// Status bits (Information byte 6 / Status byte 0), manual p.15.
inline constexpr std::uint8_t kStatusServoOn = 0x01;               ///< S: motor drivers engaged
inline constexpr std::uint8_t kStatusTemperatureFault = 0x02;      ///< F1: a joint in high-temp fault
inline constexpr std::uint8_t kStatusTemperatureThrottle = 0x04;   ///< F2 (R1/R2: "internal comm fault")
inline constexpr std::uint8_t kStatusCommTimeout = 0x08;           ///< F3: a joint comm timeout
inline constexpr std::uint8_t kStatusPalmTemperatureFault = 0x10;  ///< F4: palm high-temp fault

using Payload = std::variant<ServoOn, ServoOff, Torque, SetPeriod, Config, Request, Information, Serial, Position, Imu,
                             Temperature, HandStatus>;

/// A decoded (or to-be-encoded) message of hand `device_id` (0..3).
struct Message {
  std::uint8_t device_id{0};
  Payload payload{ServoOn{}};
  friend constexpr bool operator==(const Message&, const Message&) = default;
};

/// Stable message name ("torque", "position", "request", ...), equal to Python's Message.name.
std::string_view MessageName(const Message& message);

/// Frame of `message`, exactly its fields (no clamping). kInvalidArgument if a field is out of
/// range (device_id > 3, finger > 3, serial not printable). `*out` untouched on error.
Status Encode(const Message& message, Frame* out);

/// Message carried by `frame`. Checks in this order: DLC <= 8, extended ID, message ID, remote
/// flag, DLC, field values. `*out` untouched on error.
Status Decode(const Frame& frame, Message* out);

// ------------------------------------------------------------------------------ scaling
inline constexpr std::int16_t kInt16Min = -32768;
inline constexpr std::int16_t kInt16Max = 32767;
/// angle [rad] = count * 333.3 / 65536 * pi / 180 (every V4 driver). Evaluated left to right
/// exactly like Python's RAD_PER_COUNT, so both agree bitwise.
inline constexpr double kRadPerCount = 333.3 / 65536.0 * std::numbers::pi / 180.0;
inline constexpr double kDefaultPwmPerNm = 1200.0;  ///< vendor tau_cov_const
inline constexpr int kPwmLimitGlobal = 1200;        ///< V4 at 12 V
/// Effective per-joint |PWM| limit [counts]: rows finger (index, middle, ring, thumb), cols joint.
inline constexpr std::array<std::array<std::int16_t, 4>, 4> kPwmLimits{{
    {375, 675, 450, 285},
    {375, 675, 450, 285},
    {375, 675, 450, 285},
    {525, 405, 270, 270},
}};

constexpr double CountsToRad(std::int16_t count) { return static_cast<double>(count) * kRadPerCount; }

/// Nearest count (ties away from zero); kInvalidArgument if not finite or outside int16.
Status RadToCounts(double q_rad, std::int16_t* out);

/// PWM [counts] clamped to +-kPwmLimits[finger][joint]. finger/joint must be 0..3.
constexpr std::int16_t ClampPwm(std::int32_t pwm, int finger, int joint) {
  const std::int32_t limit = kPwmLimits[static_cast<std::size_t>(finger)][static_cast<std::size_t>(joint)];
  return static_cast<std::int16_t>(pwm < -limit ? -limit : (pwm > limit ? limit : pwm));
}

/// PWM for torque `tau_nm` [Nm-equivalent]: round(clamp(tau * pwm_per_nm, +-limit)), ties away
/// from zero (allegro_v4_can.md D11). kInvalidArgument if tau or pwm_per_nm not finite, pwm_per_nm <= 0, or
/// finger/joint out of range.
Status TauToPwm(double tau_nm, int finger, int joint, double pwm_per_nm, std::int16_t* out);

constexpr double PwmToTau(std::int16_t pwm, double pwm_per_nm = kDefaultPwmPerNm) {
  return static_cast<double>(pwm) / pwm_per_nm;
}

// ------------------------------------------------------------------------------ helpers
/// Set Torque frame of `finger` from PWM requests, each clamped to its per-joint limit.
Status EncodeTorquePwm(std::uint8_t device_id, int finger, const std::array<std::int32_t, 4>& pwm, Frame* out);
/// Set Torque frame of `finger` from torques [Nm-equivalent] (TauToPwm per joint).
Status EncodeTorqueNm(std::uint8_t device_id, int finger, const std::array<double, 4>& tau_nm, double pwm_per_nm,
                      Frame* out);
/// Angles [rad] of a Position message.
constexpr std::array<double, 4> PositionRad(const Position& position) {
  return {CountsToRad(position.counts[0]), CountsToRad(position.counts[1]), CountsToRad(position.counts[2]),
          CountsToRad(position.counts[3])};
}

}  // namespace allegro::can
