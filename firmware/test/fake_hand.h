// A fake Allegro Hand V4 behind the CanBus interface, for native tests of the control loop and
// the hand session (as libfranka tests its control loop against a mock robot server). It answers
// like the V4 of protocol/allegro_v4_can.md, every frame through the C++ codec: RTR Information
// and RTR Serial get their replies, Set Periodic Read starts (or, all zero, stops) a stream of
// the four position frames every position period from a thread of its own, Servo ON / OFF switch
// its servo bit. Everything the firmware sends is kept, decoded, for the test to inspect.
// Test code: it locks and allocates freely (the loop's real bus, CanSocket, does neither).
#pragma once

#include <poll.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <variant>
#include <vector>

#include "can_bus.h"
#include "can_codec.h"

namespace allegro::testing {

class FakeHand final : public CanBus {
 public:
  struct Options {
    std::uint8_t device_id{0};
    std::uint16_t hardware_version{0x0400};  ///< high byte 4: a V4
    bool answer_information{true};
    bool answer_serial{true};
    std::string serial{"R1234"};
  };

  explicit FakeHand(Options options) : options_(std::move(options)) {
    event_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    streamer_ = std::thread([this] { Stream(); });
  }
  FakeHand() : FakeHand(Options{}) {}
  ~FakeHand() override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      quit_ = true;
    }
    stream_changed_.notify_all();
    streamer_.join();
    ::close(event_fd_);
  }
  FakeHand(const FakeHand&) = delete;
  FakeHand& operator=(const FakeHand&) = delete;

  // ------------------------------------------------------------------ the firmware's side
  int fd() const override { return event_fd_; }
  const std::string& interface() const override { return name_; }
  RxResult Receive(can::Frame* frame, std::uint32_t* error_class) override {
    std::lock_guard<std::mutex> lock(mutex_);
    if (rx_.empty()) {
      std::uint64_t n = 0;
      (void)!::read(event_fd_, &n, sizeof(n));  // not readable again until the next frame
      return RxResult::kEmpty;
    }
    const Rx r = rx_.front();
    rx_.pop_front();
    if (r.error_class != 0) {
      *error_class = r.error_class;
      return RxResult::kErrorFrame;
    }
    *frame = r.frame;
    return RxResult::kFrame;
  }
  TxResult Send(const can::Frame& frame) override {
    std::unique_lock<std::mutex> lock(mutex_);
    can::Message m;
    const bool decoded = can::Decode(frame, &m) == can::Status::kOk;
    if (refuse_sends_ || (decoded && refuse_next_ > 0 && refuse_match_(m))) {
      if (!refuse_sends_) --refuse_next_;
      last_errno_ = ENOBUFS;
      return TxResult::kBackpressure;
    }
    if (!decoded) {
      undecodable_sent_++;
    } else {
      sent_.push_back(m);
      if (m.device_id == options_.device_id) React(m);
    }
    lock.unlock();
    changed_.notify_all();
    return TxResult::kOk;
  }
  std::uint32_t rx_dropped() const override { return 0; }
  int last_errno() const override { return last_errno_; }

  // ------------------------------------------------------------------ the test's side
  /// The angles the hand reports from now on [rad], joint 4 * finger + j.
  void SetAngles(const std::array<double, 16>& q_rad) {
    std::lock_guard<std::mutex> lock(mutex_);
    q_rad_ = q_rad;
  }
  /// The hand goes silent (a cut cable) or streams again at the requested period.
  void SetSilent(bool silent) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      silent_ = silent;
    }
    stream_changed_.notify_all();
  }
  /// Every send is refused with back-pressure (ENOBUFS: no ACK on the bus) from now on.
  void RefuseSends(bool refuse) {
    std::lock_guard<std::mutex> lock(mutex_);
    refuse_sends_ = refuse;
  }
  /// The next `count` sends of a message that `match` selects are refused with back-pressure
  /// (a full transmit queue at that moment); every other frame goes out.
  void RefuseNext(std::function<bool(const can::Message&)> match, int count) {
    std::lock_guard<std::mutex> lock(mutex_);
    refuse_match_ = std::move(match);
    refuse_next_ = count;
  }
  /// An error frame of `error_class` (CAN_ERR_*), received next.
  void InjectErrorFrame(std::uint32_t error_class) { Push({can::Frame{}, error_class}); }

  /// What the firmware has sent, decoded, in order.
  std::vector<can::Message> Sent() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return {sent_.begin(), sent_.end()};
  }
  bool streaming() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return position_period_ms_ > 0;
  }
  bool servo_on() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return servo_on_;
  }
  int undecodable_sent() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return undecodable_sent_;
  }
  /// Waits until `done(sent messages)` holds; false if it did not within `guard` (a hang guard
  /// for a broken firmware, never a bound a correct one has to beat on a busy machine).
  bool WaitUntil(const std::function<bool(const std::vector<can::Message>&)>& done,
                 std::chrono::seconds guard = std::chrono::seconds(60)) {
    std::unique_lock<std::mutex> lock(mutex_);
    const auto end = std::chrono::steady_clock::now() + guard;
    for (;;) {
      const std::vector<can::Message> sent(sent_.begin(), sent_.end());
      if (done(sent)) return true;
      if (changed_.wait_until(lock, end) == std::cv_status::timeout) {
        return done(std::vector<can::Message>(sent_.begin(), sent_.end()));
      }
    }
  }

 private:
  struct Rx {
    can::Frame frame;
    std::uint32_t error_class{0};
  };

  void Push(const Rx& r) {
    std::lock_guard<std::mutex> lock(mutex_);
    PushLocked(r);
  }
  void PushLocked(const Rx& r) {
    rx_.push_back(r);
    const std::uint64_t one = 1;
    (void)!::write(event_fd_, &one, sizeof(one));
  }
  void Reply(const can::Message& m) {
    can::Frame f;
    if (can::Encode(m, &f) == can::Status::kOk) PushLocked({f, 0});
  }

  // the V4's answers (mutex_ held)
  void React(const can::Message& m) {
    if (const auto* r = std::get_if<can::Request>(&m.payload)) {
      if (r->target == can::RequestTarget::kInformation && options_.answer_information) {
        can::Information info;
        info.hardware_version = options_.hardware_version;
        info.firmware_version = 0x0402;
        info.status_bits = servo_on_ ? can::kStatusServoOn : 0;
        Reply({options_.device_id, info});
      } else if (r->target == can::RequestTarget::kSerial && options_.answer_serial) {
        can::Serial s;
        for (std::size_t i = 0; i < options_.serial.size() && i < s.chars.size(); ++i) s.chars[i] = options_.serial[i];
        s.length = static_cast<std::uint8_t>(std::min(options_.serial.size(), s.chars.size()));
        Reply({options_.device_id, s});
      }
    } else if (const auto* p = std::get_if<can::SetPeriod>(&m.payload)) {
      position_period_ms_ = p->position_ms;
      stream_changed_.notify_all();
    } else if (std::holds_alternative<can::ServoOn>(m.payload)) {
      servo_on_ = true;
    } else if (std::holds_alternative<can::ServoOff>(m.payload)) {
      servo_on_ = false;
    }
  }

  // the hand's own clock: four position frames every position period while streaming
  void Stream() {
    std::unique_lock<std::mutex> lock(mutex_);
    auto next = std::chrono::steady_clock::now();
    while (!quit_) {
      if (position_period_ms_ == 0 || silent_) {
        stream_changed_.wait(lock);
        next = std::chrono::steady_clock::now();
        continue;
      }
      for (std::uint8_t f = 0; f < can::kNumFingers; ++f) {
        can::Position p;
        p.finger = f;
        for (std::size_t j = 0; j < 4; ++j) can::RadToCounts(q_rad_[4 * f + j], &p.counts[j]);
        Reply({options_.device_id, p});
      }
      // no catch-up burst after a stall of this thread: the next set one period from now
      next = std::max(next + std::chrono::milliseconds(position_period_ms_), std::chrono::steady_clock::now());
      stream_changed_.wait_until(lock, next, [&] { return quit_ || position_period_ms_ == 0 || silent_; });
    }
  }

  const Options options_;
  const std::string name_{"fake-v4"};
  int event_fd_{-1};
  mutable std::mutex mutex_;
  std::condition_variable changed_;         // a frame sent (WaitUntil)
  std::condition_variable stream_changed_;  // period, silence or quit changed (Stream)
  std::deque<Rx> rx_;
  std::deque<can::Message> sent_;
  std::array<double, 16> q_rad_{};
  std::uint16_t position_period_ms_{0};
  bool servo_on_{false};
  bool silent_{false};
  bool refuse_sends_{false};
  std::function<bool(const can::Message&)> refuse_match_;
  int refuse_next_{0};
  bool quit_{false};
  int undecodable_sent_{0};
  int last_errno_{0};
  std::thread streamer_;
};

}  // namespace allegro::testing
