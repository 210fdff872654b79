// Bounded fuzz test of allegro-fw's LCM input: every handler RunFirmware subscribes (plain and
// signed setpoints and commands) gets the crash packets of the review and tens of thousands of
// mutated and random packets through LcmInputProbe. A handler that throws terminates the test
// (the handlers are noexcept); what is malformed must be counted on its channel; a genuine
// message must still get through afterwards. Deterministic (fixed seed), no wall-clock bounds.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "allegro_lcm/lcmt_allegro_control.hpp"
#include "allegro_lcm/lcmt_allegro_setpoint.hpp"
#include "allegro_lcm/lcmt_signed_setpoint.hpp"
#include "channels.h"
#include "joint_vector.h"
#include "lcm_input.h"
#include "lcm_untrusted.h"
#include "setpoint_auth.h"

namespace allegro {
namespace {

using Bytes = std::vector<std::uint8_t>;

// the operator's commands, as the protocol numbers them
constexpr std::int8_t kArm = allegro_lcm::lcmt_allegro_control::COMMAND_ARM;
constexpr std::int8_t kHold = allegro_lcm::lcmt_allegro_control::COMMAND_HOLD;
constexpr std::int8_t kDisarm = allegro_lcm::lcmt_allegro_control::COMMAND_DISARM;
constexpr std::int8_t kClearFault = allegro_lcm::lcmt_allegro_control::COMMAND_CLEAR_FAULT;

std::int64_t WallUsNow() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

// the public test key of protocol/vectors/auth.json: key id 1 (bytes 0..31), the planner's; key
// id 2 (bytes 32..63) the operator's (auth.command_key_ids = {2})
constexpr std::uint32_t kPlanner = 1;
constexpr std::uint32_t kOperator = 2;
auth::Key TestKey(std::uint32_t id = kPlanner) {
  auth::Key k{id, {}};
  for (std::uint8_t i = 0; i < 32; ++i) k.secret.push_back(static_cast<std::uint8_t>(32 * (id - 1) + i));
  return k;
}
std::vector<auth::Key> TestKeys() { return {TestKey(kPlanner), TestKey(kOperator)}; }

template <typename T>
Bytes Encode(const T& msg) {
  Bytes b(static_cast<std::size_t>(msg.getEncodedSize()));
  EXPECT_EQ(msg.encode(b.data(), 0, static_cast<int>(b.size())), static_cast<int>(b.size()));
  return b;
}

Bytes Setpoint(std::int64_t sequence) {
  allegro_lcm::lcmt_allegro_setpoint m;
  m.utime = WallUsNow();
  m.sequence = sequence;
  m.session = LcmInputProbe::kSession;
  m.sender = "fuzz";
  m.num_joints = kNumJoints;
  m.q_d_rad.assign(kNumJoints, 0.0);
  m.stiffness_mode = allegro_lcm::lcmt_allegro_setpoint::STIFFNESS_PER_JOINT;
  m.k_q_nm_per_rad.assign(kNumJoints, 1.0);
  m.alpha_nm_per_rad = 0.0;
  m.gamma.assign(kNumJoints, 0.0);
  m.has_k_d = false;
  m.k_d_nm_s_per_rad.assign(kNumJoints, 0.0);
  m.interpolation_cycles = 0;
  return Encode(m);
}

Bytes Control(std::int8_t command, std::int64_t sequence) {
  allegro_lcm::lcmt_allegro_control m;
  m.utime = WallUsNow();
  m.sequence = sequence;
  m.sender = "fuzz";
  m.command = command;
  return Encode(m);
}

// the hand the probes are configured as (auth.hand_id), and another one sharing the keys
constexpr const char* kHand = "right-0001";
constexpr const char* kOtherHand = "left-0002";

bool IsControl(const Bytes& payload) {
  return LoadBigEndian64(payload.data()) == static_cast<std::uint64_t>(allegro_lcm::lcmt_allegro_control::getHash());
}

// what a signer binds a message to: by its payload's type, the setpoint or the command binding
// for hand `hand` (a test replays it elsewhere by passing another one)
auth::Binding BindingFor(const Bytes& payload, const std::string& hand = kHand) {
  return IsControl(payload) ? auth::Binding{auth::Purpose::kCommand, channels::kControlSigned, hand,
                                            static_cast<std::uint64_t>(allegro_lcm::lcmt_allegro_control::getHash())}
                            : auth::Binding{auth::Purpose::kSetpoint, channels::kSetpointSigned, hand,
                                            static_cast<std::uint64_t>(allegro_lcm::lcmt_allegro_setpoint::getHash())};
}

// signed with the planner's key, or with the operator's for a command; for `binding` (default:
// the one of the payload's type, for kHand)
Bytes Sign(const Bytes& payload, std::int64_t sequence, std::uint32_t key_id = 0,
           const std::optional<auth::Binding>& binding = std::nullopt) {
  if (key_id == 0) key_id = IsControl(payload) ? kOperator : kPlanner;
  const auth::Binding b = binding.value_or(BindingFor(payload));
  allegro_lcm::lcmt_signed_setpoint env;
  env.version = auth::kVersion;
  env.key_id = static_cast<std::int32_t>(key_id);
  env.sequence = sequence;
  env.utime = WallUsNow();
  env.payload_size = static_cast<std::int32_t>(payload.size());
  env.payload = payload;
  EXPECT_TRUE(auth::ComputeMac(TestKey(key_id).secret, b, auth::kVersion, key_id, env.sequence, env.utime, payload,
                               std::span<std::uint8_t, auth::kMacBytes>(env.hmac, auth::kMacBytes)));
  return Encode(env);
}

// the big-endian int32 / int16 at `offset`, as an attacker sets a length field
void PutI32(Bytes& b, std::size_t offset, std::int32_t v) {
  for (int i = 0; i < 4; ++i)
    b[offset + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(static_cast<std::uint32_t>(v) >> (24 - 8 * i));
}
void PutI16(Bytes& b, std::size_t offset, std::int16_t v) {
  b[offset] = static_cast<std::uint8_t>(static_cast<std::uint16_t>(v) >> 8);
  b[offset + 1] = static_cast<std::uint8_t>(static_cast<std::uint16_t>(v));
}

// offsets in an lcmt_allegro_setpoint encoding (fingerprint, utime, session, sequence) and an
// lcmt_allegro_control one (fingerprint, utime, sequence) of the sender's int32 length (the .lcm's field order)
constexpr std::size_t kSetpointSenderLenOffset = 8 + 8 + 8 + 8;
constexpr std::size_t kControlSenderLenOffset = 8 + 8 + 8;
std::size_t NumJointsOffset(const std::string& sender) { return kSetpointSenderLenOffset + 4 + sender.size() + 1; }
// lcmt_signed_setpoint: fingerprint, version, key_id, sequence, utime, then payload_size
constexpr std::size_t kPayloadSizeOffset = 8 + 1 + 4 + 8 + 8;

FirmwareConfig Config(bool network, const std::string& hand = kHand) {
  FirmwareConfig c;
  c.auth.required = network;
  c.auth.hand_id = hand;
  c.auth.window_ms = kMaxAuthWindowMs;  // a loaded machine signs and verifies far apart
  c.auth.command_key_ids = {kOperator};
  return c;
}

const std::int64_t& Malformed(const LcmInputProbe::Counts& c, LcmInputChannel ch) {
  return c.malformed[static_cast<std::size_t>(ch)];
}

TEST(LcmInputFuzz, ReviewCrashPacketsAreCountedNotFatal) {
  LcmInputProbe local(Config(false), {}, /*armed=*/true);
  // the demonstrated crash: ALLEGRO_SETPOINT of 90 bytes with num_joints = -1
  Bytes sp = Setpoint(1);
  PutI16(sp, NumJointsOffset("fuzz"), -1);
  sp.resize(90);
  ASSERT_TRUE(local.Deliver(channels::kSetpoint, sp));
  EXPECT_EQ(Malformed(local.counts(), LcmInputChannel::kSetpoint), 1);
  // sender_len 0 and -1 on both plain channels
  for (const std::int32_t len : {0, -1, INT32_MIN}) {
    Bytes s = Setpoint(2);
    PutI32(s, kSetpointSenderLenOffset, len);
    Bytes c = Control(kHold, 2);
    PutI32(c, kControlSenderLenOffset, len);
    ASSERT_TRUE(local.Deliver(channels::kSetpoint, s));
    ASSERT_TRUE(local.Deliver(channels::kControl, c));
  }
  EXPECT_EQ(Malformed(local.counts(), LcmInputChannel::kSetpoint), 4);
  EXPECT_EQ(Malformed(local.counts(), LcmInputChannel::kControl), 3);
  EXPECT_EQ(local.counts().setpoints_handed_over, 0);
  // and the input still works
  ASSERT_TRUE(local.Deliver(channels::kSetpoint, Setpoint(3)));
  EXPECT_EQ(local.counts().setpoints_handed_over, 1);

  LcmInputProbe network(Config(true), TestKeys(), /*armed=*/true);
  // payload_size -1, and 2^31 - 1 (which lcm-gen would allocate and zero before its bounds check)
  for (const std::int32_t size : {-1, INT32_MAX, INT32_MIN, 1 << 20}) {
    Bytes e = Sign(Setpoint(10), 10);
    PutI32(e, kPayloadSizeOffset, size);
    Bytes c = Sign(Control(kArm, 10), 10);
    PutI32(c, kPayloadSizeOffset, size);
    ASSERT_TRUE(network.Deliver(channels::kSetpointSigned, e));
    ASSERT_TRUE(network.Deliver(channels::kControlSigned, c));
  }
  EXPECT_EQ(Malformed(network.counts(), LcmInputChannel::kSignedSetpoint), 4);
  EXPECT_EQ(Malformed(network.counts(), LcmInputChannel::kSignedControl), 4);
  ASSERT_TRUE(network.Deliver(channels::kSetpointSigned, Sign(Setpoint(11), 11)));
  EXPECT_EQ(network.counts().setpoints_handed_over, 1);
}

// One mutation of a valid packet: flips, overwritten bytes, interesting int values at any
// offset, truncation, extension, or random bytes behind the right fingerprint.
Bytes Mutate(const Bytes& seed, std::mt19937_64& rng) {
  Bytes b = seed;
  auto pick = [&](std::size_t n) { return static_cast<std::size_t>(rng() % std::max<std::size_t>(n, 1)); };
  static constexpr std::int32_t kInteresting[] = {0, -1, 1, INT32_MIN, INT32_MAX, 0x7fff, -0x8000, 0xffff, 4096, 4097};
  const int rounds = 1 + static_cast<int>(rng() % 4);
  for (int r = 0; r < rounds; ++r) {
    switch (rng() % 6) {
      case 0:
        if (!b.empty()) b[pick(b.size())] ^= static_cast<std::uint8_t>(1u << (rng() % 8));
        break;
      case 1:
        if (!b.empty()) b[pick(b.size())] = static_cast<std::uint8_t>(rng());
        break;
      case 2:
        if (b.size() >= 4) PutI32(b, pick(b.size() - 3), kInteresting[pick(std::size(kInteresting))]);
        break;
      case 3: b.resize(pick(b.size() + 1)); break;
      case 4:
        for (std::size_t n = pick(64); n > 0; --n) b.push_back(static_cast<std::uint8_t>(rng()));
        break;
      case 5: {
        b.resize(std::min<std::size_t>(b.size(), 8) + pick(700));
        for (std::size_t i = 8; i < b.size(); ++i) b[i] = static_cast<std::uint8_t>(rng());
        break;
      }
    }
  }
  return b;
}

void FuzzChannels(bool network, int iterations_per_channel) {
  LcmInputProbe probe(Config(network), network ? TestKeys() : std::vector<auth::Key>{},
                      /*armed=*/true);
  std::mt19937_64 rng(0x5eedu + (network ? 1u : 0u));
  std::int64_t seq = 1000;
  struct Seed {
    std::string channel;
    LcmInputChannel which;
    Bytes bytes;
  };
  std::vector<Seed> seeds = {{channels::kSetpoint, LcmInputChannel::kSetpoint, Setpoint(seq)},
                             {channels::kControl, LcmInputChannel::kControl, Control(kHold, seq)}};
  if (network) {
    seeds.push_back({channels::kSetpointSigned, LcmInputChannel::kSignedSetpoint, Sign(Setpoint(seq), seq)});
    seeds.push_back({channels::kControlSigned, LcmInputChannel::kSignedControl, Sign(Control(kArm, seq), seq)});
  }
  ASSERT_EQ(probe.Channels().size(), seeds.size());
  std::int64_t delivered_malformed_candidates = 0;
  for (const Seed& s : seeds) {
    for (int i = 0; i < iterations_per_channel; ++i) {
      const Bytes b = Mutate(s.bytes, rng);
      if (b == s.bytes) continue;  // only altered packets: the seed itself is genuine
      ASSERT_TRUE(probe.Deliver(s.channel, b));
      // a packet whose own length bookkeeping cannot be right is certainly malformed
      delivered_malformed_candidates += b.size() < kLcmFingerprintBytes;
      probe.TakeCommands();
    }
  }
  const LcmInputProbe::Counts c = probe.counts();
  std::int64_t malformed = 0;
  for (const Seed& s : seeds) {
    // every channel saw malformed packets and counted them on itself
    EXPECT_GT(Malformed(c, s.which), iterations_per_channel / 10) << s.channel;
    malformed += Malformed(c, s.which);
  }
  EXPECT_GE(malformed, delivered_malformed_candidates);
  if (network) {
    // nothing unsigned or altered got through: the one seed was never re-sent unaltered with a
    // new sequence, so every accepted signed setpoint would be a forgery
    EXPECT_EQ(c.setpoints_handed_over, 0);
  }
  // the input is still in working order: a genuine setpoint and command get through
  // (a mutated plain setpoint may have been admitted with any sequence: INT64_MAX follows all)
  const Bytes sp = network ? Sign(Setpoint(INT64_MAX), 1'000'000) : Setpoint(INT64_MAX);
  const Bytes cmd = network ? Sign(Control(kHold, 1'000'000), 1'000'000) : Control(kHold, 1'000'000);
  const std::int64_t before = c.setpoints_handed_over;
  probe.TakeCommands();
  ASSERT_TRUE(probe.Deliver(network ? channels::kSetpointSigned : channels::kSetpoint, sp));
  ASSERT_TRUE(probe.Deliver(network ? channels::kControlSigned : channels::kControl, cmd));
  EXPECT_EQ(probe.counts().setpoints_handed_over, before + 1);
  EXPECT_EQ(probe.TakeCommands(), 1);
}

TEST(LcmInputFuzz, LocalModeHandlersSurviveMutatedPackets) { FuzzChannels(false, 100'000); }

TEST(LcmInputFuzz, NetworkModeHandlersSurviveMutatedPackets) { FuzzChannels(true, 100'000); }

TEST(LcmInputFuzz, SenderNameCannotForgeALogLine) {
  LcmInputProbe local(Config(false), {}, true);
  allegro_lcm::lcmt_allegro_control m;
  m.utime = WallUsNow();
  m.sequence = 1;
  m.sender = "ctl\n<0>allegro-fw: FAULT latched: forged\r";
  m.command = allegro_lcm::lcmt_allegro_control::COMMAND_HOLD;
  ::testing::internal::CaptureStderr();
  ASSERT_TRUE(local.Deliver(channels::kControl, Encode(m)));
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  EXPECT_NE(err.find("ctl?<0>allegro-fw"), std::string::npos) << err;
  EXPECT_EQ(err.rfind("<5>allegro-fw: command hold", 0), 0u) << err;
}

// the protocol's commands reach the loop; any other number is logged and dropped, not queued
TEST(LcmInputFuzz, OnlyTheProtocolsCommandsAreHandedOver) {
  LcmInputProbe local(Config(false), {}, true);
  std::int64_t sequence = 1;
  for (const std::int8_t cmd : {kArm, kHold, kDisarm, kClearFault}) {
    ASSERT_TRUE(local.Deliver(channels::kControl, Control(cmd, sequence++)));
  }
  EXPECT_EQ(local.TakeCommands(), 4);
  for (const std::int8_t cmd : {std::int8_t{0}, std::int8_t{5}, std::int8_t{-1}, std::int8_t{127}}) {
    ASSERT_TRUE(local.Deliver(channels::kControl, Control(cmd, sequence++)));
  }
  EXPECT_EQ(local.TakeCommands(), 0);
  EXPECT_EQ(local.counts().commands_handed_over, 4);
  EXPECT_EQ(local.counts().malformed[static_cast<std::size_t>(LcmInputChannel::kControl)], 0);
}

TEST(LcmInputFuzz, UnsubscribedChannelIsNotDelivered) {
  LcmInputProbe local(Config(false), {}, true);
  EXPECT_FALSE(local.Deliver(channels::kSetpointSigned, Setpoint(1)));
}

}  // namespace
}  // namespace allegro

namespace allegro {
namespace {

// Network mode, the command channel: only fresh, genuinely signed commands reach the loop.
TEST(LcmInputCommands, NetworkModeRefusesUnsignedAndReplayedCommands) {
  LcmInputProbe network(Config(true), TestKeys(), /*armed=*/true);
  for (const std::int8_t cmd : {kArm, kHold, kDisarm, kClearFault}) {
    ASSERT_TRUE(network.Deliver(channels::kControl, Control(cmd, 1)));
  }
  EXPECT_EQ(network.TakeCommands(), 0) << "unsigned hold / disarm must not be taken in network mode";
  const Bytes disarm = Sign(Control(kDisarm, 5), 5);
  ASSERT_TRUE(network.Deliver(channels::kControlSigned, disarm));
  EXPECT_EQ(network.TakeCommands(), 1);
  ASSERT_TRUE(network.Deliver(channels::kControlSigned, disarm));  // the captured disarm, replayed
  EXPECT_EQ(network.TakeCommands(), 0);
}

TEST(LcmInputCommands, KeysHaveRolesAndSignedMessagesStayOnTheirChannel) {
  LcmInputProbe network(Config(true), TestKeys(), /*armed=*/true);
  // the planner's key cannot arm, the operator's cannot stream setpoints
  ASSERT_TRUE(network.Deliver(channels::kControlSigned, Sign(Control(kArm, 10), 10, kPlanner)));
  EXPECT_EQ(network.TakeCommands(), 0);
  ASSERT_TRUE(network.Deliver(channels::kSetpointSigned, Sign(Setpoint(10), 10, kOperator)));
  EXPECT_EQ(network.counts().setpoints_handed_over, 0);
  // a command signed by the planner's key (same key, same verifier before roles) replayed onto
  // the setpoint channel with a high sequence: refused by its payload type before the verifier,
  // so the planner's next setpoint with a lower sequence still gets through
  ASSERT_TRUE(network.Deliver(channels::kSetpointSigned, Sign(Control(kArm, 1'000'000), 1'000'000, kPlanner)));
  ASSERT_TRUE(network.Deliver(channels::kSetpointSigned, Sign(Setpoint(20), 20, kPlanner)));
  EXPECT_EQ(network.counts().setpoints_handed_over, 1);
  // and a signed setpoint replayed onto the command channel is no command
  ASSERT_TRUE(network.Deliver(channels::kControlSigned, Sign(Setpoint(21), 2'000'000, kOperator)));
  ASSERT_TRUE(network.Deliver(channels::kControlSigned, Sign(Control(kHold, 30), 30)));
  EXPECT_EQ(network.TakeCommands(), 1);
}

TEST(LcmInputCommands, AFloodCannotDropAGenuineSignedArm) {
  LcmInputProbe network(Config(true), TestKeys(), /*armed=*/false);
  // far more than the 16-entry queue: unsigned holds and disarms, forged and replayed signed ones
  const Bytes replayed = Sign(Control(kDisarm, 7), 7);
  ASSERT_TRUE(network.Deliver(channels::kControlSigned, replayed));
  ASSERT_EQ(network.TakeCommands(), 1);
  for (int i = 0; i < 1000; ++i) {
    network.Deliver(channels::kControl, Control(i % 2 == 0 ? kHold : kDisarm, 100 + i));
    Bytes forged = Sign(Control(kDisarm, 100 + i), 100 + i);
    forged[forged.size() - 1] ^= 1;  // a MAC bit
    network.Deliver(channels::kControlSigned, forged);
    network.Deliver(channels::kControlSigned, replayed);
  }
  ASSERT_TRUE(network.Deliver(channels::kControlSigned, Sign(Control(kArm, 5000), 5000)));
  EXPECT_EQ(network.counts().commands_dropped, 0);
  EXPECT_EQ(network.TakeCommands(), 1) << "exactly the genuine ARM is queued";
}

// Envelope v2: what a signature was made for is part of it. Every replay below carries a genuine
// MAC of the right key and a fresh sequence; each is refused (counted with its numeric reason)
// and none consumes the sequence the genuine sender uses next.
TEST(LcmInputEnvelopeV2, SignedArmReplayedOntoTheSetpointChannelIsRefused) {
  LcmInputProbe network(Config(true), TestKeys(), /*armed=*/true);
  // a genuine signed ARM, captured from the command channel
  const Bytes arm = Sign(Control(kArm, 50), 50);
  ASSERT_TRUE(network.Deliver(channels::kControlSigned, arm));
  EXPECT_EQ(network.TakeCommands(), 1);
  // replayed onto the setpoint channel: not a setpoint (payload type), no hand-over, counted
  ASSERT_TRUE(network.Deliver(channels::kSetpointSigned, arm));
  EXPECT_EQ(network.counts().setpoints_handed_over, 0);
  EXPECT_EQ(network.counts().auth_rejected_setpoint, 1);
  EXPECT_EQ(network.counts().auth_last_rejection, allegro_lcm::lcmt_signed_setpoint::REJECT_PAYLOAD_TYPE);
  // a setpoint payload the planner's key signed with the command purpose: its MAC fails here
  const Bytes sp = Setpoint(60);
  auth::Binding as_command = BindingFor(sp);
  as_command.purpose = auth::Purpose::kCommand;
  ASSERT_TRUE(network.Deliver(channels::kSetpointSigned, Sign(sp, 60, kPlanner, as_command)));
  EXPECT_EQ(network.counts().auth_last_rejection, allegro_lcm::lcmt_signed_setpoint::VERDICT_BAD_MAC);
  // the setpoint purpose but the other channel
  auth::Binding other_channel = BindingFor(sp);
  other_channel.channel = channels::kControlSigned;
  ASSERT_TRUE(network.Deliver(channels::kSetpointSigned, Sign(sp, 61, kPlanner, other_channel)));
  EXPECT_EQ(network.counts().auth_rejected_setpoint, 3);
  EXPECT_EQ(network.counts().setpoints_handed_over, 0);
  // the planner's genuine setpoint with a lower sequence still gets through
  ASSERT_TRUE(network.Deliver(channels::kSetpointSigned, Sign(sp, 55)));
  EXPECT_EQ(network.counts().setpoints_handed_over, 1);
}

TEST(LcmInputEnvelopeV2, CrossTypeReplayOntoTheCommandChannelIsRefused) {
  LcmInputProbe network(Config(true), TestKeys(), /*armed=*/true);
  const Bytes hold = Control(kHold, 70);
  // a command payload the operator's key signed with the setpoint purpose and channel
  auth::Binding as_setpoint = BindingFor(Setpoint(1));
  as_setpoint.payload_type = static_cast<std::uint64_t>(allegro_lcm::lcmt_allegro_control::getHash());
  ASSERT_TRUE(network.Deliver(channels::kControlSigned, Sign(hold, 70, kOperator, as_setpoint)));
  // a command signed with the setpoint type's fingerprint in its binding
  auth::Binding wrong_type = BindingFor(hold);
  wrong_type.payload_type = static_cast<std::uint64_t>(allegro_lcm::lcmt_allegro_setpoint::getHash());
  ASSERT_TRUE(network.Deliver(channels::kControlSigned, Sign(hold, 71, kOperator, wrong_type)));
  EXPECT_EQ(network.TakeCommands(), 0);
  EXPECT_EQ(network.counts().auth_rejected_control, 2);
  EXPECT_EQ(network.counts().auth_last_rejection, allegro_lcm::lcmt_signed_setpoint::VERDICT_BAD_MAC);
  ASSERT_TRUE(network.Deliver(channels::kControlSigned, Sign(hold, 65)));
  EXPECT_EQ(network.TakeCommands(), 1);
}

TEST(LcmInputEnvelopeV2, AMessageSignedForHandAIsRefusedByHandB) {
  LcmInputProbe hand_a(Config(true, kHand), TestKeys(), /*armed=*/true);
  LcmInputProbe hand_b(Config(true, kOtherHand), TestKeys(), /*armed=*/true);
  const Bytes arm = Sign(Control(kArm, 80), 80);
  const Bytes sp = Sign(Setpoint(81), 81);
  for (LcmInputProbe* p : {&hand_a, &hand_b}) {
    ASSERT_TRUE(p->Deliver(channels::kControlSigned, arm));
    ASSERT_TRUE(p->Deliver(channels::kSetpointSigned, sp));
  }
  EXPECT_EQ(hand_a.TakeCommands(), 1);
  EXPECT_EQ(hand_a.counts().setpoints_handed_over, 1);
  EXPECT_EQ(hand_b.TakeCommands(), 0) << "same key file, other hand: the ARM for hand A must not arm hand B";
  EXPECT_EQ(hand_b.counts().setpoints_handed_over, 0);
  EXPECT_EQ(hand_b.counts().auth_rejected_control, 1);
  EXPECT_EQ(hand_b.counts().auth_rejected_setpoint, 1);
  EXPECT_EQ(hand_b.counts().auth_last_rejection, allegro_lcm::lcmt_signed_setpoint::VERDICT_BAD_MAC);
  // hand B takes what was signed for it
  const Bytes for_b = Setpoint(82);
  ASSERT_TRUE(hand_b.Deliver(channels::kSetpointSigned, Sign(for_b, 82, kPlanner, BindingFor(for_b, kOtherHand))));
  EXPECT_EQ(hand_b.counts().setpoints_handed_over, 1);
}

TEST(LcmInputEnvelopeV2, AVersionOneEnvelopeIsRefused) {
  LcmInputProbe network(Config(true), TestKeys(), /*armed=*/true);
  // a version-1 envelope, signed in the version-1 layout: tag | version | key_id | sequence |
  // utime | payload_size | payload
  const Bytes payload = Setpoint(90);
  allegro_lcm::lcmt_signed_setpoint env;
  env.version = 1;
  env.key_id = static_cast<std::int32_t>(kPlanner);
  env.sequence = 90;
  env.utime = WallUsNow();
  env.payload_size = static_cast<std::int32_t>(payload.size());
  env.payload = payload;
  Bytes v1_input;
  for (const char ch : std::string_view("ALLEGRO-SETPOINT-AUTH")) v1_input.push_back(static_cast<std::uint8_t>(ch));
  v1_input.push_back(1);
  auto put = [&v1_input](std::uint64_t v, int bytes) {
    for (int i = bytes - 1; i >= 0; --i) v1_input.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  };
  put(kPlanner, 4);
  put(static_cast<std::uint64_t>(env.sequence), 8);
  put(static_cast<std::uint64_t>(env.utime), 8);
  put(payload.size(), 4);
  v1_input.insert(v1_input.end(), payload.begin(), payload.end());
  ASSERT_TRUE(auth::HmacSha256(TestKey(kPlanner).secret, v1_input,
                               std::span<std::uint8_t, auth::kMacBytes>(env.hmac, auth::kMacBytes)));
  ASSERT_TRUE(network.Deliver(channels::kSetpointSigned, Encode(env)));
  EXPECT_EQ(network.counts().setpoints_handed_over, 0);
  EXPECT_EQ(network.counts().auth_last_rejection, allegro_lcm::lcmt_signed_setpoint::VERDICT_BAD_VERSION);
}

TEST(LcmInputEnvelopeV2, UnsignedCommandsAreCountedInNetworkMode) {
  LcmInputProbe network(Config(true), TestKeys(), /*armed=*/true);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(network.Deliver(channels::kControl, Control(kDisarm, 100 + i)));
  EXPECT_EQ(network.TakeCommands(), 0);
  EXPECT_EQ(network.counts().auth_rejected_control, 3);
  EXPECT_EQ(network.counts().auth_last_rejection, allegro_lcm::lcmt_signed_setpoint::REJECT_UNSIGNED);
}

}  // namespace
}  // namespace allegro
