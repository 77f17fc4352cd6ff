"""Where a motion starts (robot.interface.motion_start): at the controller's set-point
while the arm is there, so that the sensors' noise is not commanded as a step."""
from __future__ import annotations

import numpy as np
import pytest

from smach_introspection.dmp import CartesianDMP
from smach_introspection.robot import Pose, motion_start
from smach_introspection.robot.interface import AT_SETPOINT
from smach_introspection.robot.sim import SimConfig, SimRobot, motion
from smach_introspection.skills import SkillState

from kinematic_arm import Q, KinematicArm


class HeldArm(KinematicArm):
    """A kinematic arm whose controller reports the set-point it holds."""

    def __init__(self, setpoint: Pose | None) -> None:
        super().__init__(0)
        self.held = setpoint

    @property
    def setpoint(self) -> Pose | None:
        return self.held


def _near(position, dx) -> Pose:
    return Pose(np.asarray(position, dtype=float) + np.array([dx, 0.0, 0.0]), Q)


def test_an_arm_without_a_setpoint_starts_where_it_is_measured():
    arm = HeldArm(None)
    assert motion_start(arm) is arm.read().pose


def test_an_arm_at_its_setpoint_starts_there():
    arm = HeldArm(None)
    arm.held = _near(arm.read().pose.position, 0.5 * AT_SETPOINT[0])
    assert motion_start(arm) is arm.held


@pytest.mark.parametrize("away", ["position", "orientation"])
def test_an_arm_moved_off_its_setpoint_starts_where_it_is(away):
    """A person moved it in gravity compensation, or it was blocked: going back to the
    old set-point first would be a jump."""
    arm = HeldArm(None)
    here = arm.read().pose
    if away == "position":
        arm.held = _near(here.position, 2 * AT_SETPOINT[0])
    else:
        half = AT_SETPOINT[1]          # a rotation of 2 * AT_SETPOINT[1] about z
        arm.held = Pose(here.position.copy(), np.array([0.0, 0.0, np.sin(half), np.cos(half)]))
    assert motion_start(arm) is here


def test_a_skill_on_the_simulated_arm_starts_without_a_jolt():
    """The measured pose has 0.1 mm and 1 mrad of noise: a skill that started from it
    stepped the set-point by that much, 0.1-0.3 rad/s in the first period."""
    with SimRobot(SimConfig(seed=5)) as robot:
        home = robot.cell.home_pose
        below = motion.offset(home, -0.08)
        t = np.linspace(0.0, 1.0, 51)
        s = (10 * t ** 3 - 15 * t ** 4 + 6 * t ** 5)[:, None]
        down = CartesianDMP().fit(t, home.position + s * (below.position - home.position),
                                  np.tile(home.orientation, (51, 1)))
        first_speeds = []
        for k in range(6):
            goal = below if k % 2 == 0 else home
            skill = SkillState("move", robot, down, lambda ud, g=goal: g, duration=0.8)
            original = robot.step
            frames = []

            def step():
                frames.append(original())
                return frames[-1]

            robot.step = step
            try:
                assert skill.execute(None) == "succeeded"
            finally:
                del robot.step
            first_speeds.append(float(np.linalg.norm(frames[0].twist.angular)))
        # the angular-velocity sensor's own noise is 5 mrad/s per axis
        assert max(first_speeds) < 0.04, first_speeds
