"""One kitting run: its episode (tasks/kitting/episode.py, shared by the recovery
experiment and the task runner node), its anomalies (``kitting/sim.kitting_injector``,
shared by the recovery experiment and the sim node) and the kitting skills read back
from their folder."""
from __future__ import annotations

import numpy as np
import pytest

from smach_introspection.robot.sim import SimConfig, SimRobot
import smach_introspection.core as smach
from smach_introspection.tasks.episode import PlainEpisode, TaskRun
from smach_introspection.tasks.kitting import REENTRY_KEYS, REENTRY_TARGETS, SKILLS
from smach_introspection.tasks.kitting.plugin import KittingTask
from smach_introspection.tasks.kitting.episode import HandOvers, KittingEpisode, KittingRun
from smach_introspection.tasks.kitting.anomalies import WALL_COLLISION
from smach_introspection.tasks.kitting.scene import KittingScene, SimKittingWorld
from smach_introspection.tasks.kitting.sim import kitting_injector
from smach_introspection.tasks.reach_back import skill_dmp


def _machine():
    machine = smach.StateMachine(outcomes=["succeeded", "failed"])
    ud = machine.userdata
    ud.placed, ud.object, ud.slot, ud.counted = 3, "an object", 2, "an object"
    return machine


def test_a_kitting_run_starts_with_nothing_placed_after_the_world_is_read_again():
    machine, calls = _machine(), []
    episode = KittingEpisode(object(), lambda: HandOvers(4, 0, 0),
                             refresh=lambda: calls.append(machine.userdata.placed))
    episode.begin(machine)
    ud = machine.userdata
    assert calls == [3]       # the world is read before the userdata starts afresh
    assert (ud.placed, ud.object, ud.slot, ud.counted) == (0, None, 0, None)


@pytest.mark.parametrize("outcome, placed, handed, completed", [
    ("succeeded", 4, HandOvers(4, 0, 1), True),
    ("succeeded", 3, HandOvers(4, 1, 0), True),     # the one taken back needs no place
    ("succeeded", 3, HandOvers(4, 0, 0), False),    # one missing from the box
    ("failed", 4, HandOvers(4, 0, 0), False),
    ("error", 4, HandOvers(4, 0, 0), False),
])
def test_a_kitting_run_completes_with_every_object_the_human_left_in_the_box(outcome, placed, handed,
                                                                              completed):
    machine = _machine()
    machine.userdata.placed = placed
    end = KittingEpisode(object(), lambda: handed).finish(machine, outcome)
    assert end == KittingRun(placed, handed.objects, handed.taken_back, handed.returned, completed)


def test_a_kitting_episode_begins_at_each_object_and_reenters_through_the_kitting_hook():
    episode = KittingEpisode(object(), lambda: HandOvers(1, 0, 0))
    assert episode.starts == ("NEXT_OBJECT",)
    assert episode.reentry.keys == REENTRY_KEYS and dict(episode.reentry.targets) == REENTRY_TARGETS
    ud = smach.UserData()
    ud.object = None
    assert episode.reentry.hook(ud, "PICK") == "PICK"   # no object yet: nothing to redirect


def test_a_plain_task_completes_when_it_succeeds():
    plain = PlainEpisode()
    assert plain.starts == () and plain.reentry.hook is None
    assert plain.finish(_machine(), "succeeded") == TaskRun(True)
    assert plain.finish(_machine(), "failed") == TaskRun(False)


@pytest.fixture(scope="module")
def robot():
    with SimRobot(SimConfig(seed=1), scene=KittingScene()) as r:
        yield r


def test_the_injector_has_the_lid_and_a_schedule_as_asked(robot):
    human = SimKittingWorld(robot.cell)
    injector = kitting_injector(robot, human, seed=1, labels=("tool_collision",), anomaly_rate=0.5, lid=True)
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
    # the lid among the random labels: raised at random where KITTING_ANOMALIES says, not planned
    drawn = kitting_injector(robot, human, seed=1, labels=("wall_collision",), anomaly_rate=1.0)
    try:
        assert not drawn._plans and drawn.schedule.labels == ("wall_collision",)
        assert drawn.schedule.persistent == ("wall_collision",) and drawn.schedule.obstacle_skills == ("pre_place",)
        assert drawn.schedule.draw("pick", 0, carrying=False, obstacle=False).label == "wall_collision"
    finally:
        drawn.remove()


def test_the_kitting_simulation_builds_its_scene_world_injector_and_teacher():
    from smach_introspection.tasks.registry import load_task

    sim = load_task("kitting").simulation()
    robot, world = sim.make(2, objects=2)
    try:
        assert isinstance(robot.cell.scene, KittingScene) and world.cell is robot.cell
        assert set(robot.cell.fixtures) == {"box"} and len(world.specs) == 2
        assert world.hand_overs() == HandOvers(2, 0, 0)
        injector = sim.injector(robot, world, 2, ("object_slip",), 0.3, persistent=True)
        assert WALL_COLLISION in injector.effects and injector.human is world.human
        assert set(sim.anomalies.labels) <= set(injector.effects)
        teacher = sim.teacher(world, injector)
        assert teacher.human is world.human and teacher.injector is injector
        # the kitting human prefers kitting's re-entries
        assert world.human.reentry.lookup("object_slip", "LIFT") == {"pre_pick": 0.85, "home": 0.15}
        machine = _machine()
        machine.userdata.placed = 1
        world.taken_back.append(world.specs[1].name)   # as the human's take-away counts it
        assert sim.episode(world, robot).finish(machine, "succeeded") == KittingRun(1, 2, 1, 0, True)
    finally:
        robot.close()


@pytest.mark.parametrize("labels, anomaly_rate, message", [
    (("nonsense",), 0.2, "random anomalies must be of .*wall_collision"),
    (("object_slip",), 1.5, "anomaly_rate must be in"),
])
def test_the_injector_refuses_what_cannot_be(robot, labels, anomaly_rate, message):
    with pytest.raises(ValueError, match=message):
        kitting_injector(robot, SimKittingWorld(robot.cell), 1, labels, anomaly_rate)


def test_the_skills_come_back_from_their_folder(tmp_path):
    for i, name in enumerate(SKILLS):
        skill_dmp((0.01 * (i + 1), 0.0, 0.0), duration=0.5).save(tmp_path / f"{name}.json")
    skills = KittingTask().load_skills(tmp_path)
    assert sorted(skills) == sorted(SKILLS)
    _, positions, *_ = skills["pick"].rollout(t_end=0.5, dt=0.01)
    assert np.linalg.norm(positions[-1] - positions[0]) == pytest.approx(0.01 * (SKILLS.index("pick") + 1), abs=2e-3)


def test_a_missing_or_broken_skill_is_named(tmp_path):
    with pytest.raises(ValueError, match="no skills directory"):
        KittingTask().load_skills(tmp_path / "nowhere")
    for name in SKILLS[:-1]:
        skill_dmp((0.02, 0.0, 0.0), duration=0.5).save(tmp_path / f"{name}.json")
    with pytest.raises(ValueError, match=f"no DMP of skill '{SKILLS[-1]}'"):
        KittingTask().load_skills(tmp_path)
    (tmp_path / f"{SKILLS[-1]}.json").write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match=f"{SKILLS[-1]}.json: not a DMP"):
        KittingTask().load_skills(tmp_path)
