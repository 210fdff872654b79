"""The Foxglove layout of a recorded (or live) run, built with foxglove-sdk's layout types.

    python -m allegro_tools.log.foxglove_layout          # rewrite tools/foxglove/allegro-cdscms.json
    python -m allegro_tools.log.foxglove_layout --check  # exit 1 if the committed file is stale

Panels: a 3D view in the palm frame (the hand's meshes on its frames from the measured angles, the stiffness ellipsoids initial / target / current, the
planner's object estimate and the simulator's true object), theta1 / theta2 and alpha / PCR per
iteration, joint tracking (reference against measured angle of each finger's first joints), the
firmware state over time and its latest status. Topics are the recorder's mirrors
(`mirrors.topic`) of the default channels.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import foxglove.layouts as fl

from allegro_protocol import channels
from allegro_protocol.generated_file import write_or_check

from . import mirrors

LAYOUT_PATH = Path(__file__).resolve().parents[2] / "foxglove" / "allegro-cdscms.json"
STEP = mirrors.topic(channels.STEP, "step_report")
STATE = mirrors.topic(channels.STATE, "joint_states")
STATUS = mirrors.topic(channels.STATUS, "message")
ELLIPSOIDS = mirrors.topic(channels.STEP, "stiffness_ellipsoids")
OBJECT_ESTIMATE = mirrors.topic(channels.STEP, "object_pose")
OBJECT_TRUTH = mirrors.topic(channels.SIM_TRUTH, "object_pose")
HAND = mirrors.topic(channels.STATE, "hand")
TRACKED_JOINTS = (1, 2, 5, 13)   # index_1, index_2, middle_1, thumb_1: the joints that move most in a grasp


def _per_iteration(title: str, fields: tuple[str, ...]) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=f"{STEP}.{f}", label=f) for f in fields],
        x_axis_val="custom", x_axis_path=fl.PlotXAxisPath(value=f"{STEP}.iteration"), x_axis_label="iteration",
        show_legend=True))


def layout() -> fl.Layout:
    scene = fl.ThreeDeePanel(title="palm frame: the hand, stiffness ellipsoids, object estimate and truth",
                             config=fl.ThreeDeeConfig(follow_tf=mirrors.PALM_FRAME,
                                                      # the hand's 21 frames as small axes without labels
                                                      scene=fl.BaseRendererSceneSettings(transforms=fl.BaseRendererTransforms(
                                                          show_label=False, axis_size=0.01)),
                                                      topics={
        HAND: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
        ELLIPSOIDS: fl.BaseRendererSceneUpdateTopicSettings(visible=True),
        OBJECT_ESTIMATE: fl.BaseRendererPoseTopicSettings(visible=True, type="axis", axis_scale=0.05),
        OBJECT_TRUTH: fl.BaseRendererPoseTopicSettings(visible=True, type="arrow", color="#1f77b4")}))
    tracking = fl.PlotPanel(title="joint tracking [rad]", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value=f"{STATE}.{f}[{j}]", label=f"{mirrors.JOINT_NAMES[j]} {f}")
        for j in TRACKED_JOINTS for f in ("q_ref_rad", "q_rad")], show_legend=True))
    state = fl.StateTransitionsPanel(title="firmware state", config=fl.StateTransitionsConfig(
        paths=[fl.StateTransitionsSeries(value=f"{STATUS}.state_name", label="state")]))
    status = fl.RawMessagesPanel(title="firmware status and faults", config=fl.RawMessagesConfig(topic_path=STATUS))
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=_per_iteration("theta1 / theta2 [deg] per iteration", ("theta1_deg", "theta2_deg"))),
        fl.SplitItem(content=_per_iteration("alpha [Nm/rad] and PCR per iteration", ("alpha_nm_per_rad", "pcr"))),
        fl.SplitItem(content=tracking),
        fl.SplitItem(proportion=0.5, content=state),
    ])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1.2, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=2, content=scene), fl.SplitItem(content=status)])),
        fl.SplitItem(content=right)]))


def text() -> str:
    return json.dumps(json.loads(layout().to_json()), indent=1) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m allegro_tools.log.foxglove_layout", description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the committed layout differs")
    return write_or_check(LAYOUT_PATH, text(), ap.parse_args(argv).check, "python -m allegro_tools.log.foxglove_layout")


if __name__ == "__main__":
    raise SystemExit(main())
