"""The generic simulated cell with a tiny scene of the tests' own (``table_scene.py``):
the scene is built into the cell (fixtures, objects, home), the generic effects work on
it through the task's numbers (``TaskProfile``), and a task's own effect, with a label
of its own, is injected and logged like the generic ones — real pybullet physics."""
from __future__ import annotations

import numpy as np
import pytest

from smach_introspection.robot.sim import SimConfig, SimRobot, SimScene, motion
from smach_introspection.robot.sim.anomalies import AnomalyInjector, Effect, Planned, TaskProfile
from smach_introspection.robot.sim.human import SimulatedHuman
from smach_introspection.robot.sim.injections import check_request
from table_scene import BLOCK, TableScene, table_robot

DURATIONS = {"reach": 1.0, "close": 1.0}


class Nudge(Effect):
    """A task's own accidental effect: a sideways force on the hand's link for 0.2 s."""

    carrying = False

    def start(self) -> bool:
        inj = self.injector
        force = float(self.option("force", lambda: float(inj.rng.uniform(5.0, 10.0))))
        self.until = inj.world.time + 0.2
        inj.world.apply_force(inj.robot.body_id, inj.robot.link_index("panda_hand"), [0.0, force, 0.0], 0.2)
        inj.record(self, inj.world.time)
        return True

    def step(self) -> bool:
        return self.injector.world.time < self.until - 1e-9


class Post(Effect):
    """A task's own persistent effect: a post standing next to the block."""

    persistent = True

    def start(self) -> bool:
        inj = self.injector
        c = inj.world.client
        shape = inj.box_shape([0.02, 0.02, 0.15])
        body = c.createMultiBody(0.0, shape, -1, [0.45, 0.0, 0.15])
        self.params.update(height=0.3)
        inj.place_obstacle(self, _Post(inj.world, body))
        return True


class _Post:
    name = "post"

    def __init__(self, world, body: int) -> None:
        self.world, self.body = world, body

    @property
    def aabb(self):
        low, high = self.world.client.getAABB(self.body)
        return np.asarray(low), np.asarray(high)

    def params(self) -> dict:
        return {"height": 0.3}

    def remove(self) -> None:
        self.world.remove_body(self.body)


PROFILE = TaskProfile(durations=DURATIONS, skills={"nudge": ("reach",), "human_collision": ("reach",)},
                      windows={"nudge": (0.2, 0.3), "human_collision": (0.2, 0.3)},
                      approach=("reach",), closing=("close",), obstacle_skills=("reach",),
                      effects={"nudge": Nudge, "post": Post})


def test_the_scene_is_built_into_the_cell():
    with table_robot(seed=2, objects=3) as robot:
        cell, scene = robot.cell, robot.cell.scene
        assert isinstance(scene, TableScene) and len(cell.specs) == 3
        assert set(cell.fixtures) == {BLOCK} and cell.fixtures[BLOCK] != robot.body_id
        body = scene.put(0)
        assert cell.objects == {body: cell.specs[0]} and scene.waiting_object() == body
        robot.run(0.3)
        assert cell.object_pose(body).position[2] == pytest.approx(cell.specs[0].height / 2, abs=2e-3)
        cell.remove_object(body)
        assert cell.objects == {} and scene.waiting_object() is None
        with pytest.raises(ValueError, match="already has a fixture"):
            cell.add_fixture(BLOCK, [("b", np.zeros(3), np.ones(3) * 0.01)])
    with SimRobot(SimConfig(seed=2)) as bare:          # the empty table
        assert bare.cell.specs == () and bare.cell.fixtures == {} and bare.cell.carried_hang() == 0.0


def test_a_scene_gives_its_own_home():
    class Low(SimScene):
        home_joints = np.array([0.0, -0.3, 0.0, -2.6, 0.0, 2.3, 0.785])

    with SimRobot(SimConfig(seed=1), scene=Low()) as robot, table_robot(seed=1) as ready:
        assert robot.cell.home_pose.position[2] < ready.cell.home_pose.position[2] - 0.05
        assert np.linalg.norm(robot.read().pose.position - robot.cell.home_pose.position) < 2e-3

    class Broken(SimScene):
        home_joints = np.zeros(3)

    with pytest.raises(ValueError, match="7 finite joint angles"):
        SimRobot(SimConfig(seed=1), scene=Broken())


def test_a_task_defined_effect_is_injected_and_logged():
    with table_robot(seed=4) as robot:
        human = SimulatedHuman(robot.cell)
        injector = AnomalyInjector(robot, human, plan=[Planned("nudge", "reach", at=0.3, params={"force": 8.0})],
                                   task=PROFILE)
        assert injector.effects["nudge"] is Nudge and "nudge" in PROFILE.labels
        robot.set_active_skill("reach")
        start = robot.now()
        frames = motion.wait(robot, 0.8)
        (entry,) = injector.log
        assert (entry.label, entry.skill, entry.skill_index) == ("nudge", "reach", 0)
        assert entry.time == pytest.approx(start + 0.3, abs=1e-6) and entry.params == {"force": 8.0}
        # the arm feels it: the external torques rise while it pushes, not before
        torque = np.array([np.linalg.norm(f.external_torques) for f in frames])
        times = np.array([f.time for f in frames])
        pushed = (times > entry.time) & (times < entry.time + 0.2)
        assert torque[times <= entry.time].max() < 0.5 * torque[pushed].max()
        assert entry.as_label() == {"label": "nudge", "time": entry.time}
        # the injector's labels are the generic ones and the task's
        assert check_request("nudge", 1.0, 0.0, 0.0, "", injector.effects)[0] == 1.0
        with pytest.raises(ValueError, match="unknown anomaly label 'jam'; known: .*nudge, post"):
            injector.inject("jam")


def test_a_task_defined_obstacle_stays_and_every_contact_is_logged():
    with table_robot(seed=4) as robot:
        injector = AnomalyInjector(robot, SimulatedHuman(robot.cell), task=PROFILE)
        post = injector.raise_obstacle()
        assert injector.obstacle is post and injector.events[0][0] == "post_raised"
        # while it stands, the skills where it is met draw nothing, and it is not drawn again
        schedule = PROFILE.schedule(3, 1.0, labels=["nudge", "human_collision"])
        assert all(schedule.draw("reach", i, False, obstacle=True) is None for i in range(10))
        assert {schedule.draw("reach", i, False, obstacle=False).label for i in range(40)} == {
            "nudge", "human_collision"}
        start = robot.read().pose
        target = start.position.copy()
        target[2] = 0.2
        robot.set_active_skill("reach")
        motion.move_linear(robot, type(start)(target, start.orientation), 1.5)
        motion.move_linear(robot, type(start)([0.45, 0.0, 0.2], start.orientation), 1.5)
        hits = [e for e in injector.log if e.label == "post"]
        assert len(hits) == 1 and hits[0].skill == "reach" and hits[0].params["hit"] == 1
        injector.remove_obstacle()
        assert injector.obstacle is None and injector.events[-1][0] == "post_removed"


def test_no_object_takes_the_scene_s_waiting_object_away():
    with table_robot(seed=5) as robot:
        scene = robot.cell.scene
        human = SimulatedHuman(robot.cell)
        gone = []
        human.on_take_away.append(lambda name, body: gone.append((name, body)))
        body = scene.put(0)
        robot.run(0.3)
        injector = AnomalyInjector(robot, human, task=PROFILE)
        assert injector.inject("no_object")
        assert gone == [(robot.cell.specs[0].name, body)] and human.taken_away == [robot.cell.specs[0].name]
        assert body not in robot.cell.objects and scene.waiting_object() is None
        assert not AnomalyInjector(robot, human, task=PROFILE).inject("no_object")  # nothing waits
        with pytest.raises(ValueError, match="closing"):
            AnomalyInjector(robot, human, plan=[Planned("no_object", "reach", at=0.1)],
                            task=TaskProfile(durations=DURATIONS))


def test_a_task_s_effects_cannot_replace_generic_ones():
    with pytest.raises(ValueError, match="labels of their own"):
        TaskProfile(effects={"object_slip": Nudge})
    with pytest.raises(TypeError, match="Effect subclass"):
        TaskProfile(effects={"nudge": object})
