// Python bindings of allegro_core: one allegro-fw control cycle exactly as the firmware runs it
// (controller.h Step: state machine, setpoint ramp, impedance law, gravity, torque limits), for
// native repeated closed-loop runs (tools/allegro_tools/sim/ablation.py). No second implementation of the
// law: everything below only converts arguments and calls the core.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "controller.h"
#include "firmware_config.h"
#include "lcm_command.h"
#include "setpoint_validation.h"

namespace py = pybind11;
using namespace allegro;

namespace {

JointVector ToJoints(const std::vector<double>& v, const char* what) {
  if (v.size() != static_cast<std::size_t>(kNumJoints)) {
    throw std::invalid_argument(std::string(what) + ": expected 16 values, got " + std::to_string(v.size()));
  }
  return Eigen::Map<const JointVector>(v.data());
}

// The firmware's loop and the admission of a setpoint its LCM thread makes (AdmitSetpoint, as
// lcm_input.cc LcmInput::HandleSetpoint), with the hand's clock supplied by the caller.
class Controller {
 public:
  explicit Controller(FirmwareConfig config) : config_(std::move(config)) { ResetController(state_); }

  // ValidateSetpoint against the configured limits; an accepted one is handed to the next Step.
  int Submit(std::int64_t session, std::int64_t sequence, const std::vector<double>& q_d_rad,
             std::optional<double> alpha_nm_per_rad, const std::vector<double>& gamma_or_k_q, int interpolation_cycles,
             std::int64_t receipt_ns) {
    SetpointRequest r;
    r.session = session;
    r.sequence = sequence;
    r.num_joints = static_cast<int>(q_d_rad.size());
    r.q_d_rad = std::span<const double>(q_d_rad);
    if (alpha_nm_per_rad) {
      r.stiffness_mode = kStiffnessAlphaGamma;
      r.alpha_nm_per_rad = *alpha_nm_per_rad;
      r.gamma = std::span<const double>(gamma_or_k_q);
      r.k_q_nm_per_rad = std::span<const double>(zeros_);
    } else {
      r.stiffness_mode = kStiffnessPerJoint;
      r.k_q_nm_per_rad = std::span<const double>(gamma_or_k_q);
      r.gamma = std::span<const double>(zeros_);
    }
    r.has_k_d = false;  // k_d = sqrt(k_q / c_f), as cdscms sends it
    r.k_d_nm_s_per_rad = std::span<const double>(zeros_);
    r.interpolation_cycles = interpolation_cycles;
    Setpoint sp;
    const RejectReason reason = AdmitSetpoint(config_.controller.setpoint_limits, IsActive(state_.state),
                                              state_.session, r, receipt_ns, admission_, sp);
    if (reason != RejectReason::kNone) return Reject(reason);
    pending_ = sp;
    return 0;
  }

  // One cycle: every finger fresh (the closed position cycle of a healthy bus).
  // `command`: an lcmt_allegro_control.COMMAND_*, as allegro-fw takes it off LCM; 0 = none
  py::dict StepCycle(const std::vector<double>& q_rad, std::int64_t now_ns, int command) {
    const Command c = command == 0 ? Command::kNone : CommandFromLcm(static_cast<std::int8_t>(command));
    if (command != 0 && (c == Command::kNone || command != static_cast<std::int8_t>(command))) {
      throw std::invalid_argument("command " + std::to_string(command) +
                                  " is not an lcmt_allegro_control COMMAND_* (nor 0, none)");
    }
    CycleInput in;
    in.now_mono_ns = now_ns;
    in.q_rad = ToJoints(q_rad, "q_rad");
    in.fresh_fingers = kAllFingersMask;
    in.all_fingers_seen = true;
    in.command = c;
    in.setpoint = pending_ ? &*pending_ : nullptr;
    const CycleOutput out = Step(config_.controller, state_, in);
    pending_.reset();
    if (out.setpoint_reject != RejectReason::kNone) Reject(out.setpoint_reject);  // its session ended
    py::dict d;
    d["pwm"] = Eigen::Matrix<int, kNumJoints, 1>(out.pwm.cast<int>());
    d["tau_nm"] = JointVector(state_.tau_cmd_nm);
    d["send_torque"] = out.send_torque;
    d["servo_on"] = out.servo_on;
    d["servo_off"] = out.servo_off;
    d["setpoint_accepted"] = out.setpoint_accepted;
    d["setpoint_reject"] = static_cast<int>(out.setpoint_reject);
    d["command_refused"] = out.command_refused;
    d["fault_latched"] = out.fault_latched;
    d["entered_hold"] = out.entered_hold;
    return d;
  }

  int Reject(RejectReason r) {
    ++rejected_;
    last_reject_ = r;
    return static_cast<int>(r);
  }

  FirmwareConfig config_;
  ControllerState state_;
  std::optional<Setpoint> pending_;
  SetpointAdmission admission_;
  std::int64_t rejected_{0};  // by Submit and by Step, as SetpointRejects counts allegro-fw's
  RejectReason last_reject_{RejectReason::kNone};
  std::vector<double> zeros_ = std::vector<double>(kNumJoints, 0.0);
};

}  // namespace

PYBIND11_MODULE(allegro_core_py, m) {
  m.doc() = "allegro-fw's control core (firmware/src/core/controller.h) for native closed-loop runs";
  m.attr("NUM_JOINTS") = kNumJoints;
  m.def("reject_reason_name", [](int r) { return std::string(RejectReasonName(static_cast<RejectReason>(r))); });

  py::class_<Controller>(m, "Controller")
      .def_static(
          "from_file", [](const std::string& path) { return Controller(ReadFirmwareConfig(path)); }, py::arg("path"),
          "Reads an allegro-fw configuration file (and the model file it names).")
      .def_static(
          "from_text",
          [](const std::string& text, const std::string& base_dir) {
            return Controller(ParseFirmwareConfig(text, "<text>", base_dir));
          },
          py::arg("toml_text"), py::arg("base_dir"),
          "Parses configuration text; relative model paths are relative to base_dir.")
      .def("submit_setpoint", &Controller::Submit, py::arg("session"), py::arg("sequence"), py::arg("q_d_rad"),
           py::arg("alpha_nm_per_rad"), py::arg("gamma_or_k_q"), py::arg("interpolation_cycles"), py::arg("receipt_ns"),
           "Validates a setpoint as allegro-fw's LCM side does (session: the current arm session, see "
           "`session`; alpha given: k_q = alpha * gamma; None: gamma_or_k_q is k_q [Nm/rad]); 0 = accepted "
           "for the next step, else the firmware's RejectReason (reject_reason_name).")
      .def("step", &Controller::StepCycle, py::arg("q_rad"), py::arg("now_ns"), py::arg("command") = 0,
           "One control cycle with every finger fresh: returns pwm (sent on the bus), tau_nm (commanded) and flags.")
      .def_property_readonly("state", [](const Controller& c) { return static_cast<int>(c.state_.state); })
      .def_property_readonly(
          "session", [](const Controller& c) { return c.state_.session; },
          "the arm session a setpoint must name (lcmt_allegro_status.session); 0 = none")
      .def_property_readonly("fault_flags", [](const Controller& c) { return c.state_.fault_flags; })
      .def_property_readonly("cycles", [](const Controller& c) { return c.state_.cycles; })
      .def_property_readonly("qdot_rad_per_s",  // the filtered velocity the law used (ALLEGRO_STATE's qdot)
                             [](const Controller& c) { return JointVector(c.state_.velocity.qdot_rad_per_s); })
      .def_property_readonly("q_ref_rad",
                             [](const Controller& c) { return JointVector(c.state_.interpolator.current.q_rad); })
      .def_property_readonly(
          "k_q_nm_per_rad",
          [](const Controller& c) { return JointVector(c.state_.interpolator.current.k_q_nm_per_rad); })
      .def_property_readonly("tau_g_nm", [](const Controller& c) { return JointVector(c.state_.tau_g_nm); })
      .def_property_readonly("setpoints_rejected", [](const Controller& c) { return c.rejected_; })
      .def_property_readonly("last_reject_reason",
                             [](const Controller& c) {
                               const RejectReason r = c.last_reject_;
                               return std::string(r == RejectReason::kNone ? "" : RejectReasonName(r));
                             })
      .def_property_readonly("last_reject_code",
                             [](const Controller& c) {  // lcmt_allegro_status.REJECT_*
                               const RejectReason r = c.last_reject_;
                               return static_cast<int>(r);
                             })
      .def_property_readonly("setpoint_timeouts", [](const Controller& c) { return c.state_.setpoint_timeouts; })
      .def_property_readonly("pwm_per_nm", [](const Controller& c) { return c.config_.controller.torque.pwm_per_nm; })
      .def_property_readonly("period_s", [](const Controller& c) { return c.config_.controller.torque.period_s; })
      .def_property_readonly("c_f",
                             [](const Controller& c) { return JointVector(c.config_.controller.setpoint_limits.c_f); })
      .def_property_readonly("gravity_compensation",
                             [](const Controller& c) { return c.config_.controller.gravity_compensation; });
}
