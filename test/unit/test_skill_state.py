"""SkillState streams its path by the frames' clock: set-points of periods the task
missed are skipped (at most MAX_CATCH_UP), so a late task keeps the path's timing."""
from __future__ import annotations

import numpy as np

import smach_introspection.core as smach
from kinematic_arm import GOAL, PERIOD, KinematicArm, line_dmp, make_skill
from smach_introspection.skills.skill_state import MAX_CATCH_UP


class LateArm(KinematicArm):
    """A KinematicArm whose ``step()`` number k comes ``late[k]`` periods late (the
    frames between were missed), and which keeps every commanded position."""

    def __init__(self, seed: int, late: dict[int, int]) -> None:
        super().__init__(seed)
        self.late, self.steps, self.commanded = late, 0, []

    def command_pose(self, pose, twist=None):
        self.commanded.append(pose.position.copy())
        super().command_pose(pose, twist)

    def step(self):
        self.t += PERIOD * self.late.get(self.steps, 0)
        self.steps += 1
        return super().step()


def _commands(late: dict[int, int]) -> np.ndarray:
    arm = LateArm(0, late)
    assert make_skill(arm, line_dmp()).execute(smach.UserData()) == "succeeded"
    return np.array(arm.commanded)


def test_missed_periods_skip_their_set_points_up_to_the_limit():
    on_time = _commands({})
    # step 10 (after set-point 10) misses one period: set-point 11 is skipped; step 30
    # (after set-point 31) misses ten: only MAX_CATCH_UP are skipped
    late = _commands({10: 1, 30: 10})
    kept = [*range(0, 11), *range(12, 32), *range(32 + MAX_CATCH_UP, len(on_time))]
    np.testing.assert_array_equal(late, on_time[kept])


def test_on_time_frames_stream_every_set_point():
    on_time = _commands({})
    duration, converge = 1.0, 0.1  # make_skill's
    assert len(on_time) == round((duration + converge) / PERIOD) + 1  # + the goal itself
    np.testing.assert_allclose(on_time[-1], GOAL)
