"""One kitting run's anomalies (``kitting_sim.kitting_injector``, shared by the recovery
experiment and the sim node) and the kitting skills read back from their folder."""
from __future__ import annotations

import numpy as np
import pytest

from smach_introspection.robot.sim import SimConfig, SimRobot
from smach_introspection.robot.sim.anomalies import WALL_COLLISION
from smach_introspection.robot.sim.human import SimulatedHuman
from smach_introspection.tasks.kitting import SKILLS, load_kitting_skills
from smach_introspection.tasks.kitting_sim import kitting_injector
from smach_introspection.tasks.reach_back import skill_dmp


@pytest.fixture(scope="module")
def robot():
    with SimRobot(SimConfig(seed=1)) as r:
        yield r


def test_the_injector_has_the_lid_and_a_schedule_as_asked(robot):
    human = SimulatedHuman(robot.cell)
    injector = kitting_injector(robot, human, seed=1, labels=("tool_collision",), rate=0.5, lid=True)
    try:
        assert [p.label for p in injector._plans] == [WALL_COLLISION]
        assert injector.schedule is not None and injector.schedule.labels == ("tool_collision",)
    finally:
        injector.remove()
    quiet = kitting_injector(robot, human, seed=1)
    try:
        assert quiet.schedule is None and not quiet._plans
    finally:
        quiet.remove()


@pytest.mark.parametrize("labels, rate, message", [
    (("wall_collision",), 0.2, "lid=True"),
    (("nonsense",), 0.2, "random anomalies must be"),
    (("object_slip",), 1.5, "rate must be in"),
])
def test_the_injector_refuses_what_cannot_be(robot, labels, rate, message):
    with pytest.raises(ValueError, match=message):
        kitting_injector(robot, SimulatedHuman(robot.cell), 1, labels, rate)


def test_the_skills_come_back_from_their_folder(tmp_path):
    for i, name in enumerate(SKILLS):
        skill_dmp((0.01 * (i + 1), 0.0, 0.0), duration=0.5).save(tmp_path / f"{name}.json")
    skills = load_kitting_skills(tmp_path)
    assert sorted(skills) == sorted(SKILLS)
    _, positions, *_ = skills["pick"].rollout(t_end=0.5, dt=0.01)
    assert np.linalg.norm(positions[-1] - positions[0]) == pytest.approx(0.01 * (SKILLS.index("pick") + 1), abs=2e-3)


def test_a_missing_or_broken_skill_is_named(tmp_path):
    with pytest.raises(ValueError, match="no skills directory"):
        load_kitting_skills(tmp_path / "nowhere")
    for name in SKILLS[:-1]:
        skill_dmp((0.02, 0.0, 0.0), duration=0.5).save(tmp_path / f"{name}.json")
    with pytest.raises(ValueError, match=f"no DMP of skill '{SKILLS[-1]}'"):
        load_kitting_skills(tmp_path)
    (tmp_path / f"{SKILLS[-1]}.json").write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match=f"{SKILLS[-1]}.json: not a DMP"):
        load_kitting_skills(tmp_path)
