"""The sim node's command schedule without ROS (robot/sim/setpoints.py): set-points and
skill tags applied in the period of their stamp, the latest stamp winning, stamp 0 as
a hold after a preemption, the bounds, and the hold after a quiet stream."""
from __future__ import annotations

import numpy as np
import pytest

from smach_introspection.robot import Pose
from smach_introspection.robot.sim.setpoints import (
    AHEAD,
    CLOSE,
    FULL,
    OPEN,
    Due,
    SetpointSchedule,
    StaleHold,
    apply,
    slot,
)


def _pose(x: float) -> Pose:
    return Pose(np.array([x, 0.0, 0.3]))


def test_a_set_point_is_due_in_the_first_period_at_or_after_its_stamp():
    schedule = SetpointSchedule()
    assert schedule.add_pose(1.02, _pose(0.2)) == ""
    assert schedule.take_due(1.00).pose is None
    assert schedule.take_due(1.01).pose is None
    assert schedule.take_due(1.02).pose.position[0] == 0.2
    assert schedule.take_due(1.03).pose is None  # applied once


def test_stamps_compare_to_the_microsecond():
    assert slot(9.01) == slot(9.0099999999)
    schedule = SetpointSchedule()
    schedule.add_pose(9.01, _pose(0.1))            # the replacement
    schedule.add_pose(9.0099999999, _pose(0.2))    # an older continuation, float noise apart
    due = schedule.take_due(9.01)
    assert due.pose.position[0] == 0.2 and due.superseded == 1  # equal stamps: the last to arrive


def test_the_latest_stamp_due_wins_and_the_rest_are_superseded():
    schedule = SetpointSchedule()
    schedule.add_pose(2.03, _pose(0.3))
    schedule.add_pose(2.01, _pose(0.1))
    schedule.add_pose(2.02, _pose(0.2))
    schedule.add_pose(2.05, _pose(0.5))
    assert schedule.scheduled == (4, 0)
    due = schedule.take_due(2.04)
    assert due.pose.position[0] == 0.3 and due.superseded == 2 and schedule.scheduled == (1, 0)
    assert schedule.take_due(2.05).pose.position[0] == 0.5


def test_stamp_zero_is_the_next_period_and_drops_the_scheduled():
    schedule = SetpointSchedule()
    schedule.add_pose(3.05, _pose(0.5))
    assert schedule.add_pose(0.0, _pose(0.0)) == ""
    assert schedule.take_due(3.00).pose.position[0] == 0.0
    assert schedule.take_due(3.10).pose is None  # the scheduled one went with the hold


def test_too_far_ahead_or_too_many_are_refused():
    schedule = SetpointSchedule(max_scheduled=2, max_ahead=10.0)
    assert schedule.add_pose(100.0, _pose(0.1)) == ""  # no period yet: no bound on the stamp
    schedule.take_due(1.0)
    assert schedule.add_pose(11.5, _pose(0.1)) == AHEAD
    assert schedule.add_pose(2.0, _pose(0.1)) == ""
    assert schedule.add_pose(2.0, _pose(0.1)) == FULL
    assert schedule.add_tag(2.0, "pick") and schedule.add_tag(0.0, "lift")
    assert not schedule.add_tag(2.0, "place")


def test_every_tag_is_applied_in_the_order_it_arrived():
    schedule = SetpointSchedule()
    schedule.add_tag(5.02, "pick")
    schedule.tag_now("home")
    schedule.add_tag(5.01, "")
    schedule.add_tag(0.0, "pre_pick")
    assert schedule.take_due(5.00).tags == ["home", "pre_pick"]
    assert schedule.take_due(5.02).tags == ["pick", ""]  # by arrival, not by stamp
    assert schedule.take_due(5.03).tags == []


def test_the_gripper_keeps_the_last_command_and_clear_drops_everything():
    schedule = SetpointSchedule()
    schedule.grip(CLOSE, 20.0)
    schedule.grip(OPEN)
    assert schedule.take_due(1.0).gripper == (OPEN, None)
    assert schedule.take_due(1.01).gripper is None
    with pytest.raises(ValueError, match="gripper command"):
        schedule.grip("squeeze")
    schedule.add_pose(1.05, _pose(0.1))
    schedule.add_pose(0.0, _pose(0.2))
    schedule.add_tag(1.05, "pick")
    schedule.tag_now("home")
    schedule.grip(CLOSE)
    schedule.clear()
    assert schedule.take_due(2.0) == Due()


def test_the_arm_holds_once_per_quiet_spell():
    hold = StaleHold(timeout=0.3)
    assert hold.due(10.0) is None  # never commanded: it holds already
    hold.commanded(1.0)
    assert hold.due(1.25) is None
    assert hold.due(1.31) == pytest.approx(0.31)
    assert hold.due(2.0) is None  # held already
    hold.commanded(2.0)
    assert not hold.holding
    hold.reset()
    assert hold.holding and hold.due(5.0) is None


class _Arm:
    def __init__(self, refuse: bool = False) -> None:
        self.calls: list[tuple] = []
        self.refuse = refuse

    def set_active_skill(self, skill):
        self.calls.append(("skill", skill))

    def open_gripper(self):
        self.calls.append(("open",))

    def close_gripper(self, force=None):
        self.calls.append(("close",) if force is None else ("close", force))

    def command_pose(self, pose):
        if self.refuse:
            raise ValueError("out of reach")
        self.calls.append(("pose", float(pose.position[0])))

    def hold(self):
        self.calls.append(("hold",))


def test_apply_sends_tags_gripper_then_the_pose_or_the_hold():
    arm, hold = _Arm(), StaleHold(timeout=0.3)
    applied = apply(arm, Due(pose=_pose(0.4), tags=["pick", ""], gripper=(CLOSE, 15.0)), hold, 1.0)
    assert applied.commanded and arm.calls == [("skill", "pick"), ("skill", ""), ("close", 15.0), ("pose", 0.4)]
    arm.calls.clear()
    assert apply(arm, Due(gripper=(CLOSE, None)), hold, 1.2).held_after is None
    assert arm.calls == [("close",)]
    arm.calls.clear()
    applied = apply(arm, Due(), hold, 1.5)
    assert applied.held_after == pytest.approx(0.5) and arm.calls == [("hold",)]
    refused = apply(_Arm(refuse=True), Due(pose=_pose(2.0)), hold, 1.6)
    assert refused.refused == "out of reach" and not refused.commanded
