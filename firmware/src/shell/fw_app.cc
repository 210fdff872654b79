#include "fw_app.h"

#include <pthread.h>
#include <semaphore.h>
#include <signal.h>
#include <sys/signalfd.h>
#include <systemd/sd-daemon.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <stdexcept>
#include <thread>
#include <utility>

#include "can_socket.h"
#include "control_loop.h"
#include "hand_session.h"
#include "lcm_input.h"
#include "log.h"
#include "realtime.h"
#include "shell_shared.h"
#include "status_publisher.h"

namespace allegro {

namespace {
// LCM keeps 30 unhandled messages per subscription by default and drops the rest before any
// handler sees them, uncounted: a burst while this process is held up (a loaded CPU) lost
// commands - a DISARM among them - without a trace (measured in the rig: 500 packets during a 1 s
// stop of allegro-fw, 31 counted). 512 is 1.5 s of a planner streaming at the loop's 333 Hz; what
// arrives beyond it while the thread is held up is a flood, which the refusal counters show.
constexpr int kLcmQueueMessages = 512;
}  // namespace

std::vector<auth::Key> PrepareAuth(const FirmwareConfig& config, const RouteProbe& probe) {
  const AuthConfig& a = config.auth;
  if (auth::LcmUrlReachesNetwork(config.lcm.url) && !a.required) {
    throw std::runtime_error("lcm.url " + config.lcm.url +
                             " reaches other machines (ttl > 0): set auth.required = true and auth.key_file, so "
                             "that only authenticated setpoints move the hand");
  }
  // ttl=0 keeps what LCM sends on this machine, not what it receives: the group is joined on the
  // interface its route picks, and with a route via the LAN any host there can publish to it
  if (const std::optional<std::string> group = UdpmGroup(config.lcm.url); group && !a.required) {
    const RouteInfo route = probe(*group);
    if (!route.via_loopback) {
      throw std::runtime_error(
          "lcm.url " + config.lcm.url + ": multicast group " + *group +
          (route.found ? " routes via " + route.source + ", not lo" : " has no route (" + route.source + ")") +
          ", so other hosts could command the hand without auth: route it via lo (`ip route "
          "replace " +
          *group +
          "/32 dev lo`, which allegro-can-setup does) or set "
          "auth.required = true");
    }
  }
  if (!a.required) return {};
  std::vector<auth::Key> keys;
  std::string text, error;
  if (!auth::ReadKeyFile(a.key_file, &text, &error)) throw std::runtime_error("auth.key_file " + error);
  if (!auth::ParseKeyFile(text, &keys, &error)) throw std::runtime_error("auth.key_file " + a.key_file + ": " + error);
  std::unique_ptr<auth::Verifier> setpoints, commands;
  if (!MakeVerifiers(config, keys, &setpoints, &commands, &error)) {
    throw std::runtime_error("auth.key_file " + a.key_file + ": " + error);
  }
  std::unique_ptr<auth::Signer> state_signer, status_signer;
  if (!MakeFeedbackSigners(config, keys, &state_signer, &status_signer, &error)) {
    throw std::runtime_error("auth.key_file " + a.key_file + ": " + error);
  }
  return keys;
}

int RunFirmware(const AppOptions& options) {
  const FirmwareConfig& config = options.config;

  // SIGINT/SIGTERM are taken from a signalfd by the loop; blocked before any thread starts so
  // that no thread is interrupted mid-write
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  const int signal_fd = signalfd(-1, &signals, SFD_CLOEXEC | SFD_NONBLOCK);
  if (signal_fd < 0) {
    Log(LogLevel::kError, "signalfd: %s", std::strerror(errno));
    return exit_code::kInternal;
  }

  auto shared = std::make_unique<ShellShared>();

  lcm::LCM lcm(config.lcm.url);
  if (!lcm.good()) {
    Log(LogLevel::kError, "cannot open LCM at '%s' (udpm needs a multicast route: ip route add 224.0.0.0/4 dev lo)",
        config.lcm.url.c_str());
    return exit_code::kLcm;
  }
  std::unique_ptr<auth::Verifier> setpoint_verifier, control_verifier;
  std::string error;
  if (!MakeVerifiers(config, options.auth_keys, &setpoint_verifier, &control_verifier, &error)) {
    Log(LogLevel::kError, "%s: %s", config.auth.key_file.c_str(), error.c_str());
    return exit_code::kUsage;
  }
  LcmInput input(config, *shared, std::move(setpoint_verifier), std::move(control_verifier));
  for (const LcmInput::Route& r : input.Routes()) {
    lcm::Subscription* sub = lcm.subscribe(r.channel, r.handler, &input);
    if (sub == nullptr || sub->setQueueCapacity(kLcmQueueMessages) != 0) {
      Log(LogLevel::kError, "cannot subscribe to LCM channel '%s' with a queue of %d messages", r.channel.c_str(),
          kLcmQueueMessages);
      return exit_code::kLcm;
    }
  }
  if (config.auth.required) {
    Log(LogLevel::kNotice,
        "auth: only signed setpoints (%s) and signed commands (%s) for hand '%s' are accepted; %zu key(s), window %d "
        "ms",
        config.auth.signed_setpoint_channel.c_str(), config.auth.signed_control_channel.c_str(),
        config.auth.hand_id.c_str(), options.auth_keys.size(), config.auth.window_ms);
  }
  std::unique_ptr<auth::Signer> state_signer, status_signer;
  if (!MakeFeedbackSigners(config, options.auth_keys, &state_signer, &status_signer, &error)) {
    Log(LogLevel::kError, "%s: %s", config.auth.key_file.c_str(), error.c_str());
    return exit_code::kUsage;
  }
  if (state_signer) {
    Log(LogLevel::kNotice, "auth: state and status signed with key %lld (%s, %s)",
        static_cast<long long>(config.auth.feedback_key_id), config.auth.signed_state_channel.c_str(),
        config.auth.signed_status_channel.c_str());
  }
  StatusPublisher publisher(config, *shared, lcm, std::move(state_signer), std::move(status_signer));
  std::thread lcm_thread([&] {
    while (!shared->stop.load()) lcm.handleTimeout(100);
  });
  std::thread publisher_thread([&] { publisher.Run(); });
  auto stop_threads = [&] {
    shared->stop = true;
    sem_post(&shared->wake_publisher);
    lcm_thread.join();
    publisher_thread.join();
  };

  std::unique_ptr<CanSocket> socket;
  try {
    socket = std::make_unique<CanSocket>(options.can_interface, static_cast<std::uint8_t>(config.bus.device_id));
  } catch (const std::exception& e) {
    Log(LogLevel::kError, "%s", e.what());
    stop_threads();
    return exit_code::kCan;
  }
  Log(LogLevel::kInfo, "CAN %s open for device %d; config %s; model %s (%.4f kg on the joints); LCM %s",
      options.can_interface.c_str(), config.bus.device_id, config.path.empty() ? "(built-in)" : config.path.c_str(),
      config.model_file.c_str(), config.controller.model.TotalMass(), config.lcm.url.c_str());

  // the loop, memory locking and the real-time set-up come first: the hand is told to stream
  // (Set Periodic Read, the last start-up frame) only when the loop can take the stream at once.
  // mlockall can take seconds on a large or slow machine; before, frames piled up meanwhile and
  // ran as a burst of stale cycles (or were dropped by the socket).
  auto loop = std::make_unique<ControlLoop>(config, options.arm_at_start, *shared, *socket);
  const RealtimeReport rt =
      ApplyRealtime(config.realtime, {lcm_thread.native_handle(), publisher_thread.native_handle()});
  for (const std::string& g : rt.granted) Log(LogLevel::kInfo, "real-time: granted %s", g.c_str());
  for (const std::string& r : rt.refused) Log(LogLevel::kWarning, "real-time: NOT granted %s", r.c_str());
  Log(rt.kernel_preempt_rt ? LogLevel::kInfo : LogLevel::kWarning, "real-time: kernel %s PREEMPT_RT",
      rt.kernel_preempt_rt ? "is" : "is not");
  if (config.realtime.require && !rt.refused.empty()) {
    stop_threads();
    return exit_code::kRealtime;
  }

  try {
    StartHandSession(*socket, config.bus);
  } catch (const HandMismatch& e) {
    Log(LogLevel::kError, "%s", e.what());
    StopHandSession(*socket, config.bus);
    stop_threads();
    return exit_code::kHandMismatch;
  } catch (const std::exception& e) {
    Log(LogLevel::kError, "start-up: %s", e.what());
    stop_threads();
    return exit_code::kCan;
  }
  shared->fw_state = static_cast<std::int8_t>(FwState::kIdle);
  Log(LogLevel::kNotice, "running: idle (servo off) until armed%s",
      options.arm_at_start ? " (--arm: arming on the first positions)" : "");
  // Type=notify: the unit counts as started only now, with the hand session up (no-op without
  // NOTIFY_SOCKET)
  sd_notify(0, "READY=1\nSTATUS=idle");

  loop->Run(signal_fd);

  signalfd_siginfo si{};
  const ssize_t got = ::read(signal_fd, &si, sizeof(si));
  Log(LogLevel::kNotice, "%s: shutting down", got == sizeof(si) ? strsignal(static_cast<int>(si.ssi_signo)) : "signal");
  sd_notify(0, "STOPPING=1\nSTATUS=shutting down");
  loop->EnterShutdown();
  const bool clean = StopHandSession(*socket, config.bus);
  const ControllerState& c = loop->controller();
  Log(LogLevel::kInfo,
      "stopped after %lld cycles (%lld missed), %lld setpoints accepted, %lld watchdog holds, %lld Servo ON/OFF "
      "resent",
      static_cast<long long>(c.cycles), static_cast<long long>(c.missed_cycles),
      static_cast<long long>(c.setpoints_accepted), static_cast<long long>(c.setpoint_timeouts),
      static_cast<long long>(c.servo_resends));
  stop_threads();
  ::close(signal_fd);
  return clean ? exit_code::kOk : exit_code::kCan;
}

}  // namespace allegro
