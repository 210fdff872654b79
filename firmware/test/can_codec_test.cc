// allegro_codec against the shared vectors protocol/vectors/can_*.json (the same files the Python
// codec is tested with): every valid vector both directions byte for byte, every invalid frame
// with its error code, and the scaling helpers.
#include "can_codec.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

namespace allegro::can {
namespace {

using nlohmann::json;

json Load(const std::string& name) {
  const std::string path = std::string(ALLEGRO_VECTOR_DIR) + "/" + name;
  std::ifstream in(path);
  if (!in) ADD_FAILURE() << "cannot open " << path;
  json doc = json::parse(in);
  EXPECT_EQ(doc.at("format").get<std::string>(), "allegro-v4-can-vectors/1") << path;
  return doc;
}

// JSON numbers, or the strings "nan", "inf", "-inf" for non-finite values.
double Num(const json& j) {
  if (j.is_string()) {
    const auto s = j.get<std::string>();
    if (s == "nan") return std::numeric_limits<double>::quiet_NaN();
    if (s == "inf") return std::numeric_limits<double>::infinity();
    if (s == "-inf") return -std::numeric_limits<double>::infinity();
    ADD_FAILURE() << "bad number string " << s;
  }
  return j.get<double>();
}

struct WireFrame {
  Frame frame;
  std::size_t data_len;  // may exceed 8 in malformed vectors
};

WireFrame ParseFrame(const json& j) {
  WireFrame w;
  w.frame.id = static_cast<std::uint32_t>(std::stoul(j.at("id").get<std::string>(), nullptr, 16));
  w.frame.extended = j.at("extended").get<bool>();
  w.frame.rtr = j.at("rtr").get<bool>();
  w.frame.dlc = j.at("dlc").get<std::uint8_t>();
  const auto hex = j.at("data").get<std::string>();
  w.data_len = hex.size() / 2;
  for (std::size_t k = 0; k < w.data_len && k < 8; ++k)
    w.frame.data[k] = static_cast<std::uint8_t>(std::stoul(hex.substr(2 * k, 2), nullptr, 16));
  return w;
}

template <typename T, std::size_t N>
std::array<T, N> Arr(const json& j) {
  std::array<T, N> a{};
  EXPECT_EQ(j.size(), N);
  for (std::size_t k = 0; k < N && k < j.size(); ++k) a[k] = j[k].get<T>();
  return a;
}

RequestTarget Target(const std::string& s) {
  for (auto t : {RequestTarget::kStatus, RequestTarget::kPosition, RequestTarget::kImu, RequestTarget::kTemperature,
                 RequestTarget::kInformation, RequestTarget::kSerial})
    if (RequestTargetName(t) == s) return t;
  ADD_FAILURE() << "unknown request target " << s;
  return RequestTarget::kInformation;
}

// The typed message a vector's "fields" describe.
Message FromFields(const json& v) {
  Message m;
  m.device_id = v.at("device_id").get<std::uint8_t>();
  const auto name = v.at("message").get<std::string>();
  const json& f = v.at("fields");
  if (name == "servo_on") {
    m.payload = ServoOn{};
  } else if (name == "servo_off") {
    m.payload = ServoOff{};
  } else if (name == "torque") {
    m.payload = Torque{f.at("finger").get<std::uint8_t>(), Arr<std::int16_t, 4>(f.at("pwm"))};
  } else if (name == "position") {
    m.payload = Position{f.at("finger").get<std::uint8_t>(), Arr<std::int16_t, 4>(f.at("counts"))};
  } else if (name == "temperature") {
    m.payload = Temperature{f.at("finger").get<std::uint8_t>(), Arr<std::int8_t, 4>(f.at("temperature_c"))};
  } else if (name == "imu") {
    m.payload = Imu{Arr<std::int16_t, 4>(f.at("quat_raw"))};
  } else if (name == "status") {
    m.payload = HandStatus{f.at("status_bits").get<std::uint8_t>()};
  } else if (name == "set_period") {
    SetPeriod p;
    p.position_ms = f.at("position_ms").get<std::uint16_t>();
    p.imu_ms = f.at("imu_ms").get<std::uint16_t>();
    p.temperature_ms = f.at("temperature_ms").get<std::uint16_t>();
    p.has_status = !f.at("status_ms").is_null();
    p.status_ms = p.has_status ? f.at("status_ms").get<std::uint16_t>() : 0;
    m.payload = p;
  } else if (name == "config") {
    m.payload = Config{f.at("store_device_id").get<bool>(), f.at("store_baud").get<bool>(),
                       f.at("new_device_id").get<std::uint8_t>(), f.at("rs485_baud").get<std::uint32_t>()};
  } else if (name == "request") {
    const json& finger = f.at("finger");
    m.payload = Request{Target(f.at("target").get<std::string>()),
                        finger.is_null() ? std::uint8_t{0} : finger.get<std::uint8_t>()};
  } else if (name == "information") {
    m.payload = Information{f.at("hardware_version").get<std::uint16_t>(),
                            f.at("firmware_version").get<std::uint16_t>(), f.at("hand_lr").get<std::uint8_t>(),
                            f.at("palm_temperature_c").get<std::int8_t>(), f.at("status_bits").get<std::uint8_t>()};
  } else if (name == "serial") {
    Serial s;
    const auto text = f.at("serial").get<std::string>();
    for (std::size_t k = 0; k < text.size() && k < 8; ++k) s.chars[k] = text[k];
    s.length = static_cast<std::uint8_t>(text.size());
    m.payload = s;
  } else {
    ADD_FAILURE() << "unknown message " << name;
  }
  return m;
}

TEST(CanCodecVectors, EncodeEveryMessageByteForByte) {
  const json doc = Load("can_messages.json");
  ASSERT_GT(doc.at("vectors").size(), 100u);
  for (const json& v : doc.at("vectors")) {
    SCOPED_TRACE(v.at("name").get<std::string>());
    const Message m = FromFields(v);
    const Frame want = ParseFrame(v.at("frame")).frame;
    Frame got;
    ASSERT_EQ(Encode(m, &got), Status::kOk);
    EXPECT_EQ(got, want);
    EXPECT_EQ(MessageName(m), v.at("message").get<std::string>());
  }
}

TEST(CanCodecVectors, DecodeEveryMessageFieldForField) {
  const json doc = Load("can_messages.json");
  for (const json& v : doc.at("vectors")) {
    SCOPED_TRACE(v.at("name").get<std::string>());
    Message got;
    ASSERT_EQ(Decode(ParseFrame(v.at("frame")).frame, &got), Status::kOk);
    EXPECT_EQ(got, FromFields(v));
    if (const auto* p = std::get_if<Position>(&got.payload)) {
      const auto q = PositionRad(*p);
      const json& want = v.at("derived").at("q_rad");
      for (std::size_t j = 0; j < 4; ++j) EXPECT_EQ(q[j], want[j].get<double>()) << "joint " << j;  // bitwise
    }
    if (const auto* t = std::get_if<Torque>(&got.payload)) {
      const json& want = v.at("derived").at("tau_nm");
      for (std::size_t j = 0; j < 4; ++j) EXPECT_EQ(PwmToTau(t->pwm[j]), want[j].get<double>()) << "joint " << j;
    }
  }
}

TEST(CanCodecVectors, SocketCanRoundTrip) {
  const json doc = Load("can_messages.json");
  for (const json& v : doc.at("vectors")) {
    SCOPED_TRACE(v.at("name").get<std::string>());
    const Frame f = ParseFrame(v.at("frame")).frame;
    ::can_frame raw;
    ToSocketCan(f, &raw);
    EXPECT_EQ(raw.can_id & CAN_EFF_FLAG, 0u);
    EXPECT_EQ((raw.can_id & CAN_RTR_FLAG) != 0, f.rtr);
    Frame back;
    ASSERT_EQ(FromSocketCan(raw, &back), Status::kOk);
    EXPECT_EQ(back, f);
  }
}

TEST(CanCodecVectors, InvalidFramesGiveTheirErrorCode) {
  const json doc = Load("can_invalid.json");
  ASSERT_GT(doc.at("frames").size(), 20u);
  for (const json& v : doc.at("frames")) {
    SCOPED_TRACE(v.at("name").get<std::string>());
    const WireFrame w = ParseFrame(v.at("frame"));
    Message out;
    out.device_id = 3;
    out.payload = HandStatus{0xAB};
    const Message before = out;
    const Status s = w.data_len > 8 ? Status::kMalformedFrame : Decode(w.frame, &out);
    EXPECT_EQ(StatusName(s), v.at("error").get<std::string>());
    EXPECT_EQ(out, before) << "a rejected frame must leave the output untouched";
  }
}

TEST(CanCodecVectors, TorquePwmClampsAtPerJointLimits) {
  const json doc = Load("can_encode_helpers.json");
  for (std::size_t f = 0; f < 4; ++f)
    for (std::size_t j = 0; j < 4; ++j) EXPECT_EQ(kPwmLimits[f][j], doc.at("pwm_limits")[f][j].get<int>());
  EXPECT_EQ(kRadPerCount, doc.at("rad_per_count").get<double>());
  ASSERT_FALSE(doc.at("torque_pwm").empty());
  for (const json& v : doc.at("torque_pwm")) {
    SCOPED_TRACE(v.at("name").get<std::string>());
    Frame got;
    ASSERT_EQ(EncodeTorquePwm(v.at("device_id").get<std::uint8_t>(), v.at("finger").get<int>(),
                              Arr<std::int32_t, 4>(v.at("pwm_request")), &got),
              Status::kOk);
    EXPECT_EQ(got, ParseFrame(v.at("frame")).frame);
  }
}

TEST(CanCodecVectors, TorqueNmTruncatesAndClamps) {
  const json doc = Load("can_encode_helpers.json");
  ASSERT_FALSE(doc.at("torque_nm").empty());
  for (const json& v : doc.at("torque_nm")) {
    SCOPED_TRACE(v.at("name").get<std::string>());
    std::array<double, 4> tau{};
    for (std::size_t j = 0; j < 4; ++j) tau[j] = Num(v.at("tau_nm")[j]);
    Frame got;
    ASSERT_EQ(EncodeTorqueNm(v.at("device_id").get<std::uint8_t>(), v.at("finger").get<int>(), tau,
                             v.at("pwm_per_nm").get<double>(), &got),
              Status::kOk);
    EXPECT_EQ(got, ParseFrame(v.at("frame")).frame);
  }
  ASSERT_FALSE(doc.at("torque_nm_invalid").empty());
  for (const json& v : doc.at("torque_nm_invalid")) {
    SCOPED_TRACE(v.at("name").get<std::string>());
    std::array<double, 4> tau{};
    for (std::size_t j = 0; j < 4; ++j) tau[j] = Num(v.at("tau_nm")[j]);
    Frame got;
    got.id = 0x123;
    EXPECT_EQ(StatusName(EncodeTorqueNm(0, v.at("finger").get<int>(), tau, v.at("pwm_per_nm").get<double>(), &got)),
              v.at("error").get<std::string>());
    EXPECT_EQ(got.id, 0x123u);
  }
}

TEST(CanCodecVectors, PositionScaling) {
  const json doc = Load("can_encode_helpers.json");
  ASSERT_FALSE(doc.at("counts_to_rad").empty());
  for (const json& v : doc.at("counts_to_rad"))
    EXPECT_EQ(CountsToRad(v.at("count").get<std::int16_t>()), v.at("q_rad").get<double>()) << v.dump();
  ASSERT_FALSE(doc.at("rad_to_counts").empty());
  for (const json& v : doc.at("rad_to_counts")) {
    std::int16_t c = 0;
    ASSERT_EQ(RadToCounts(v.at("q_rad").get<double>(), &c), Status::kOk) << v.dump();
    EXPECT_EQ(c, v.at("count").get<std::int16_t>()) << v.dump();
  }
  ASSERT_FALSE(doc.at("rad_to_counts_invalid").empty());
  for (const json& v : doc.at("rad_to_counts_invalid")) {
    std::int16_t c = 7;
    EXPECT_EQ(StatusName(RadToCounts(Num(v.at("q_rad")), &c)), v.at("error").get<std::string>()) << v.dump();
    EXPECT_EQ(c, 7);
  }
}

TEST(CanCodecVectors, DecodeSweepEveryMessageId) {
  // Every 9-bit message ID x data DLC 0..8 (3 payload patterns) x remote DLC 0..8: the outcome of
  // the spec's rules (can_decode_sweep.json, the same file the Python test uses).
  const json doc = Load("can_decode_sweep.json");
  const json& cases = doc.at("cases");
  ASSERT_EQ(cases.size(), 36u);
  int checked = 0;
  for (std::uint16_t m = 0; m <= kMaxMsgId; ++m) {
    char key[8];
    std::snprintf(key, sizeof key, "0x%03X", m);
    std::vector<std::string> row;
    if (doc.at("outcomes").contains(key)) {
      std::istringstream words(doc.at("outcomes").at(key).get<std::string>());
      for (std::string w; words >> w;) row.push_back(w);
    } else {
      row.assign(cases.size(), "unknown_id");
    }
    ASSERT_EQ(row.size(), cases.size()) << key;
    for (std::size_t c = 0; c < cases.size(); ++c) {
      const json& k = cases[c];
      Frame f;
      f.id = MakeCanId(m, static_cast<std::uint8_t>(m & 3));
      f.rtr = k.at("rtr").get<bool>();
      f.dlc = k.at("dlc").get<std::uint8_t>();
      if (!f.rtr) {
        const auto hex = doc.at("patterns").at(k.at("pattern").get<std::string>()).get<std::string>();
        for (std::size_t b = 0; b < f.dlc; ++b)
          f.data[b] = static_cast<std::uint8_t>(std::stoul(hex.substr(2 * b, 2), nullptr, 16));
      }
      Message msg;
      const Status s = Decode(f, &msg);
      const std::string got{s == Status::kOk ? MessageName(msg) : StatusName(s)};
      EXPECT_EQ(got, row[c]) << key << " case " << c;
      if (s == Status::kOk) {
        EXPECT_EQ(msg.device_id, m & 3);
        Frame back;
        ASSERT_EQ(Encode(msg, &back), Status::kOk);
        EXPECT_EQ(back, f) << key << " case " << c;
      }
      ++checked;
    }
  }
  EXPECT_EQ(checked, 512 * 36);
}

// ------------------------------------------------------------------------ beyond the vectors
TEST(CanCodec, IdComposition) {
  for (std::uint16_t m = 0; m <= kMaxMsgId; ++m)
    for (std::uint8_t d = 0; d < 4; ++d) {
      const std::uint32_t id = MakeCanId(m, d);
      EXPECT_LE(id, kMaxStandardId);
      EXPECT_EQ(MsgOf(id), m);
      EXPECT_EQ(DeviceOf(id), d);
    }
  static_assert(MakeCanId(msg::kPosition + 1, 0) == 0x084);
  static_assert(MakeCanId(msg::kSetPeriod, 0) == 0x204);
}

TEST(CanCodec, EncodeRejectsOutOfRangeFields) {
  Frame f;
  f.id = 0x555;
  EXPECT_EQ(Encode(Message{4, ServoOn{}}, &f), Status::kInvalidArgument);
  EXPECT_EQ(Encode(Message{0, Torque{4, {}}}, &f), Status::kInvalidArgument);
  EXPECT_EQ(Encode(Message{0, Position{7, {}}}, &f), Status::kInvalidArgument);
  EXPECT_EQ(Encode(Message{0, Temperature{4, {}}}, &f), Status::kInvalidArgument);
  EXPECT_EQ(Encode(Message{0, Config{true, false, 4, 0}}, &f), Status::kInvalidArgument);
  EXPECT_EQ(Encode(Message{0, Request{RequestTarget::kPosition, 4}}, &f), Status::kInvalidArgument);
  EXPECT_EQ(Encode(Message{0, Request{RequestTarget::kImu, 1}}, &f), Status::kInvalidArgument);
  Serial s;
  s.chars = {'A', '\x01'};
  s.length = 2;
  EXPECT_EQ(Encode(Message{0, s}, &f), Status::kInvalidArgument);
  EXPECT_EQ(f.id, 0x555u);
}

TEST(CanCodec, DecodeEncodeIsIdentityOnEveryValidStandardFrameShape) {
  // Exhaustive over every 11-bit ID, data/remote, every DLC, with a fixed pattern payload:
  // whatever decodes must re-encode to the same frame; the rest must give a non-OK status.
  int ok = 0;
  for (std::uint32_t id = 0; id <= kMaxStandardId; ++id)
    for (int rtr = 0; rtr < 2; ++rtr)
      for (std::uint8_t dlc = 0; dlc <= 8; ++dlc) {
        Frame f;
        f.id = id;
        f.rtr = rtr != 0;
        f.dlc = dlc;
        if (!f.rtr)
          for (std::uint8_t k = 0; k < dlc; ++k) f.data[k] = static_cast<std::uint8_t>(0x41 + 3 * k);
        Message m;
        if (Decode(f, &m) != Status::kOk) continue;
        ++ok;
        Frame back;
        ASSERT_EQ(Encode(m, &back), Status::kOk) << std::hex << id;
        EXPECT_EQ(back, f) << std::hex << id;
      }
  // Per device: data frames servo on/off 2, torque 4, set period 2 (DLC 6 and 8), information,
  // serial, imu, status 4, position 4, temperature 4 (config: the pattern's flag byte 0x41 is
  // invalid) = 20; requests: status, imu, information, serial, position 4, temperature 4 = 12.
  EXPECT_EQ(ok, 4 * (20 + 12));
}

TEST(CanCodec, FromSocketCanRejectsErrorFramesAndLongDlc) {
  ::can_frame raw{};
  raw.can_id = CAN_ERR_FLAG | 0x004;
  raw.len = 8;
  Frame f;
  EXPECT_EQ(FromSocketCan(raw, &f), Status::kMalformedFrame);
  raw.can_id = 0x084;
  raw.len = 9;
  EXPECT_EQ(FromSocketCan(raw, &f), Status::kMalformedFrame);
  raw.can_id = 0x084 | CAN_EFF_FLAG;
  raw.len = 8;
  ASSERT_EQ(FromSocketCan(raw, &f), Status::kOk);
  EXPECT_TRUE(f.extended);
  Message m;
  EXPECT_EQ(Decode(f, &m), Status::kExtendedId);
}

TEST(CanCodec, StatusNamesAreDistinct) {
  for (int a = 0; a <= static_cast<int>(Status::kInvalidArgument); ++a)
    for (int b = a + 1; b <= static_cast<int>(Status::kInvalidArgument); ++b)
      EXPECT_NE(StatusName(static_cast<Status>(a)), StatusName(static_cast<Status>(b)));
}

}  // namespace
}  // namespace allegro::can
