// Allegro Hand V4 CAN codec (see can_codec.h and protocol/allegro_v4_can.md).
#include "can_codec.h"

#include <cstring>
#include <type_traits>

namespace allegro::can {
namespace {

// Little-endian field access (the V4 wire order), independent of the host byte order.
constexpr void PutU16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v & 0xFFu);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
constexpr void PutI16(std::uint8_t* p, std::int16_t v) { PutU16(p, static_cast<std::uint16_t>(v)); }
constexpr void PutU32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>((v >> (8 * i)) & 0xFFu);
}
constexpr std::uint16_t GetU16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
constexpr std::int16_t GetI16(const std::uint8_t* p) { return static_cast<std::int16_t>(GetU16(p)); }
constexpr std::uint32_t GetU32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

constexpr bool Printable(std::uint8_t c) { return c >= 0x20 && c <= 0x7E; }

constexpr std::uint8_t kConfigStoreDeviceId = 0x01;
constexpr std::uint8_t kConfigStoreBaud = 0x02;

// One row of the V4 message table.
enum class Kind : std::uint8_t {
  kNone,
  kServoOn,
  kServoOff,
  kTorque,
  kSetPeriod,
  kConfig,
  kInformation,
  kSerial,
  kPosition,
  kImu,
  kTemperature,
  kStatus,
  kSetPosition
};
struct Entry {
  Kind kind;
  std::uint8_t finger;
  std::uint8_t dlc;      // the data frame's DLC
  std::uint8_t dlc_alt;  // a second allowed DLC (Set Period: 6 drivers, 8 manual), else == dlc
  bool requestable;      // the hand answers a remote frame of this ID
};

constexpr Entry Lookup(std::uint16_t m) {
  if (m == msg::kServoOn) return {Kind::kServoOn, 0, 0, 0, false};
  if (m == msg::kServoOff) return {Kind::kServoOff, 0, 0, 0, false};
  if (m >= msg::kTorque && m < msg::kTorque + kNumFingers)
    return {Kind::kTorque, static_cast<std::uint8_t>(m - msg::kTorque), 8, 8, false};
  if (m == msg::kConfig) return {Kind::kConfig, 0, 6, 6, false};
  if (m == msg::kSetPeriod) return {Kind::kSetPeriod, 0, 6, 8, false};
  if (m >= msg::kSetPosition && m < msg::kSetPosition + kNumFingers)
    return {Kind::kSetPosition, static_cast<std::uint8_t>(m - msg::kSetPosition), 8, 8, false};
  if (m == msg::kStatus) return {Kind::kStatus, 0, 1, 1, true};
  if (m >= msg::kPosition && m < msg::kPosition + kNumFingers)
    return {Kind::kPosition, static_cast<std::uint8_t>(m - msg::kPosition), 8, 8, true};
  if (m == msg::kImu) return {Kind::kImu, 0, 8, 8, true};
  if (m >= msg::kTemperature && m < msg::kTemperature + kNumFingers)
    return {Kind::kTemperature, static_cast<std::uint8_t>(m - msg::kTemperature), 4, 4, true};
  if (m == msg::kInformation) return {Kind::kInformation, 0, 7, 7, true};
  if (m == msg::kSerial) return {Kind::kSerial, 0, 8, 8, true};
  return {Kind::kNone, 0, 0, 0, false};
}

constexpr RequestTarget TargetOf(Kind kind) {
  switch (kind) {
    case Kind::kStatus: return RequestTarget::kStatus;
    case Kind::kPosition: return RequestTarget::kPosition;
    case Kind::kImu: return RequestTarget::kImu;
    case Kind::kTemperature: return RequestTarget::kTemperature;
    case Kind::kSerial: return RequestTarget::kSerial;
    default: return RequestTarget::kInformation;
  }
}

constexpr std::uint16_t RequestMsg(const Request& r) {
  switch (r.target) {
    case RequestTarget::kStatus: return msg::kStatus;
    case RequestTarget::kPosition: return static_cast<std::uint16_t>(msg::kPosition + r.finger);
    case RequestTarget::kImu: return msg::kImu;
    case RequestTarget::kTemperature: return static_cast<std::uint16_t>(msg::kTemperature + r.finger);
    case RequestTarget::kInformation: return msg::kInformation;
    case RequestTarget::kSerial: return msg::kSerial;
  }
  return msg::kInformation;
}

constexpr bool PerFinger(RequestTarget t) { return t == RequestTarget::kPosition || t == RequestTarget::kTemperature; }

// Builds the data frame of `payload`; returns kInvalidArgument for out-of-range fields.
struct Encoder {
  std::uint8_t device_id;
  Frame* f;

  Status Data(std::uint16_t m, std::uint8_t dlc) const {
    f->id = MakeCanId(m, device_id);
    f->dlc = dlc;
    return Status::kOk;
  }
  Status operator()(const ServoOn&) const { return Data(msg::kServoOn, 0); }
  Status operator()(const ServoOff&) const { return Data(msg::kServoOff, 0); }
  Status operator()(const Torque& t) const {
    if (t.finger >= kNumFingers) return Status::kInvalidArgument;
    for (int j = 0; j < 4; ++j) PutI16(&f->data[2 * j], t.pwm[j]);
    return Data(static_cast<std::uint16_t>(msg::kTorque + t.finger), 8);
  }
  Status operator()(const SetPeriod& p) const {
    PutU16(&f->data[0], p.position_ms);
    PutU16(&f->data[2], p.imu_ms);
    PutU16(&f->data[4], p.temperature_ms);
    if (p.has_status) PutU16(&f->data[6], p.status_ms);
    return Data(msg::kSetPeriod, p.has_status ? 8 : 6);
  }
  Status operator()(const Config& c) const {
    if (c.new_device_id >= kNumDeviceIds) return Status::kInvalidArgument;
    f->data[0] = static_cast<std::uint8_t>((c.store_device_id ? kConfigStoreDeviceId : 0) |
                                           (c.store_baud ? kConfigStoreBaud : 0));
    f->data[1] = c.new_device_id;
    PutU32(&f->data[2], c.rs485_baud);
    return Data(msg::kConfig, 6);
  }
  Status operator()(const Request& r) const {
    if (PerFinger(r.target) ? r.finger >= kNumFingers : r.finger != 0) return Status::kInvalidArgument;
    f->id = MakeCanId(RequestMsg(r), device_id);
    f->dlc = 0;
    f->rtr = true;
    return Status::kOk;
  }
  Status operator()(const Information& i) const {
    PutU16(&f->data[0], i.hardware_version);
    PutU16(&f->data[2], i.firmware_version);
    f->data[4] = i.hand_lr;
    f->data[5] = static_cast<std::uint8_t>(i.palm_temperature_c);
    f->data[6] = i.status_bits;
    return Data(msg::kInformation, 7);
  }
  Status operator()(const Serial& s) const {
    if (s.length > 8) return Status::kInvalidArgument;
    for (std::size_t k = 0; k < 8; ++k) {
      const auto c = static_cast<std::uint8_t>(s.chars[k]);
      if (k < s.length ? !Printable(c) : c != 0) return Status::kInvalidArgument;
      f->data[k] = c;
    }
    return Data(msg::kSerial, 8);
  }
  Status operator()(const Position& p) const {
    if (p.finger >= kNumFingers) return Status::kInvalidArgument;
    for (int j = 0; j < 4; ++j) PutI16(&f->data[2 * j], p.counts[j]);
    return Data(static_cast<std::uint16_t>(msg::kPosition + p.finger), 8);
  }
  Status operator()(const Imu& i) const {
    for (int j = 0; j < 4; ++j) PutI16(&f->data[2 * j], i.quat_raw_wxyz[j]);
    return Data(msg::kImu, 8);
  }
  Status operator()(const Temperature& t) const {
    if (t.finger >= kNumFingers) return Status::kInvalidArgument;
    for (int j = 0; j < 4; ++j) f->data[j] = static_cast<std::uint8_t>(t.temperature_c[j]);
    return Data(static_cast<std::uint16_t>(msg::kTemperature + t.finger), 4);
  }
  Status operator()(const HandStatus& s) const {
    f->data[0] = s.status_bits;
    return Data(msg::kStatus, 1);
  }
};

struct Namer {
  std::string_view operator()(const ServoOn&) const { return "servo_on"; }
  std::string_view operator()(const ServoOff&) const { return "servo_off"; }
  std::string_view operator()(const Torque&) const { return "torque"; }
  std::string_view operator()(const SetPeriod&) const { return "set_period"; }
  std::string_view operator()(const Config&) const { return "config"; }
  std::string_view operator()(const Request&) const { return "request"; }
  std::string_view operator()(const Information&) const { return "information"; }
  std::string_view operator()(const Serial&) const { return "serial"; }
  std::string_view operator()(const Position&) const { return "position"; }
  std::string_view operator()(const Imu&) const { return "imu"; }
  std::string_view operator()(const Temperature&) const { return "temperature"; }
  std::string_view operator()(const HandStatus&) const { return "status"; }
};

constexpr bool FingerJointOk(int finger, int joint) {
  return finger >= 0 && finger < kNumFingers && joint >= 0 && joint < kJointsPerFinger;
}

}  // namespace

Status FromSocketCan(const ::can_frame& in, Frame* out) {
  if ((in.can_id & CAN_ERR_FLAG) != 0 || in.len > 8) return Status::kMalformedFrame;
  Frame f;
  f.extended = (in.can_id & CAN_EFF_FLAG) != 0;
  f.rtr = (in.can_id & CAN_RTR_FLAG) != 0;
  f.id = in.can_id & (f.extended ? CAN_EFF_MASK : CAN_SFF_MASK);
  f.dlc = in.len;
  if (!f.rtr) std::memcpy(f.data.data(), in.data, in.len);
  *out = f;
  return Status::kOk;
}

void ToSocketCan(const Frame& in, ::can_frame* out) {
  std::memset(out, 0, sizeof(*out));
  out->can_id = in.extended ? ((in.id & CAN_EFF_MASK) | CAN_EFF_FLAG) : (in.id & CAN_SFF_MASK);
  if (in.rtr) out->can_id |= CAN_RTR_FLAG;
  out->len = in.dlc;
  if (!in.rtr) std::memcpy(out->data, in.data.data(), in.dlc <= 8 ? in.dlc : 8);
}

std::string_view MessageName(const Message& message) { return std::visit(Namer{}, message.payload); }

Status Encode(const Message& message, Frame* out) {
  if (message.device_id >= kNumDeviceIds) return Status::kInvalidArgument;
  Frame f;
  const Status s = std::visit(Encoder{message.device_id, &f}, message.payload);
  if (s == Status::kOk) *out = f;
  return s;
}

Status Decode(const Frame& frame, Message* out) {
  if (frame.dlc > 8 || frame.id > (frame.extended ? CAN_EFF_MASK : kMaxStandardId)) return Status::kMalformedFrame;
  if (frame.extended) return Status::kExtendedId;
  const std::uint16_t m = MsgOf(frame.id);
  const Entry e = Lookup(m);
  if (e.kind == Kind::kSetPosition) return Status::kUnsupportedMsg;
  if (e.kind == Kind::kNone) return Status::kUnknownId;

  Message result;
  result.device_id = DeviceOf(frame.id);
  if (frame.rtr) {
    if (!e.requestable) return Status::kUnexpectedRtr;
    if (frame.dlc != 0) return Status::kWrongDlc;
    result.payload = Request{TargetOf(e.kind), e.finger};
    *out = result;
    return Status::kOk;
  }
  if (frame.dlc != e.dlc && frame.dlc != e.dlc_alt) return Status::kWrongDlc;

  const std::uint8_t* d = frame.data.data();
  switch (e.kind) {
    case Kind::kServoOn: result.payload = ServoOn{}; break;
    case Kind::kServoOff: result.payload = ServoOff{}; break;
    case Kind::kTorque:
      result.payload = Torque{e.finger, {GetI16(d), GetI16(d + 2), GetI16(d + 4), GetI16(d + 6)}};
      break;
    case Kind::kPosition:
      result.payload = Position{e.finger, {GetI16(d), GetI16(d + 2), GetI16(d + 4), GetI16(d + 6)}};
      break;
    case Kind::kImu: result.payload = Imu{{GetI16(d), GetI16(d + 2), GetI16(d + 4), GetI16(d + 6)}}; break;
    case Kind::kTemperature:
      result.payload = Temperature{e.finger,
                                   {static_cast<std::int8_t>(d[0]), static_cast<std::int8_t>(d[1]),
                                    static_cast<std::int8_t>(d[2]), static_cast<std::int8_t>(d[3])}};
      break;
    case Kind::kStatus: result.payload = HandStatus{d[0]}; break;
    case Kind::kSetPeriod: {
      SetPeriod p;
      p.position_ms = GetU16(d);
      p.imu_ms = GetU16(d + 2);
      p.temperature_ms = GetU16(d + 4);
      p.has_status = frame.dlc == 8;
      p.status_ms = p.has_status ? GetU16(d + 6) : 0;
      result.payload = p;
      break;
    }
    case Kind::kConfig: {
      if ((d[0] & ~(kConfigStoreDeviceId | kConfigStoreBaud)) != 0 || d[1] >= kNumDeviceIds)
        return Status::kInvalidField;
      result.payload = Config{(d[0] & kConfigStoreDeviceId) != 0, (d[0] & kConfigStoreBaud) != 0, d[1], GetU32(d + 2)};
      break;
    }
    case Kind::kInformation:
      result.payload = Information{GetU16(d), GetU16(d + 2), d[4], static_cast<std::int8_t>(d[5]), d[6]};
      break;
    case Kind::kSerial: {
      // Printable ASCII, then only NUL padding.
      Serial s;
      std::uint8_t n = 8;
      while (n > 0 && d[n - 1] == 0) --n;
      for (std::uint8_t k = 0; k < n; ++k) {
        if (!Printable(d[k])) return Status::kInvalidField;
        s.chars[k] = static_cast<char>(d[k]);
      }
      s.length = n;
      result.payload = s;
      break;
    }
    case Kind::kNone:
    case Kind::kSetPosition: return Status::kUnknownId;  // handled above
  }
  *out = result;
  return Status::kOk;
}

Status RadToCounts(double q_rad, std::int16_t* out) {
  if (!std::isfinite(q_rad)) return Status::kInvalidArgument;
  const double x = q_rad / kRadPerCount;
  // std::round rounds ties away from zero, as Python's scaling._round_half_away.
  const double r = std::round(x);
  if (r < kInt16Min || r > kInt16Max) return Status::kInvalidArgument;
  *out = static_cast<std::int16_t>(r);
  return Status::kOk;
}

Status TauToPwm(double tau_nm, int finger, int joint, double pwm_per_nm, std::int16_t* out) {
  if (!FingerJointOk(finger, joint) || !std::isfinite(tau_nm) || !std::isfinite(pwm_per_nm) || pwm_per_nm <= 0.0)
    return Status::kInvalidArgument;
  const double limit = kPwmLimits[static_cast<std::size_t>(finger)][static_cast<std::size_t>(joint)];
  double pwm = tau_nm * pwm_per_nm;
  pwm = pwm < -limit ? -limit : (pwm > limit ? limit : pwm);
  *out = static_cast<std::int16_t>(std::round(pwm));  // ties away from zero, as Python
  return Status::kOk;
}

Status EncodeTorquePwm(std::uint8_t device_id, int finger, const std::array<std::int32_t, 4>& pwm, Frame* out) {
  if (!FingerJointOk(finger, 0)) return Status::kInvalidArgument;
  Torque t{static_cast<std::uint8_t>(finger), {}};
  for (int j = 0; j < 4; ++j) t.pwm[j] = ClampPwm(pwm[j], finger, j);
  return Encode(Message{device_id, t}, out);
}

Status EncodeTorqueNm(std::uint8_t device_id, int finger, const std::array<double, 4>& tau_nm, double pwm_per_nm,
                      Frame* out) {
  if (!FingerJointOk(finger, 0)) return Status::kInvalidArgument;
  Torque t{static_cast<std::uint8_t>(finger), {}};
  for (int j = 0; j < 4; ++j) {
    const Status s = TauToPwm(tau_nm[j], finger, j, pwm_per_nm, &t.pwm[j]);
    if (s != Status::kOk) return s;
  }
  return Encode(Message{device_id, t}, out);
}

}  // namespace allegro::can
