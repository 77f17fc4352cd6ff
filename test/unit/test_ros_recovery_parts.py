"""The ROS-free parts of the live recovery path: the kinesthetic demo stream assembled
into arrays (ros/demonstration.py), re-entry choices (ros/teacher.py), the runner's
settings, and the reach_back task. Messages are plain genpy objects: no master."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import smach_introspection.core as smach

from smach_introspection.msg import KinestheticDemo  # generated: make msgs
from smach_introspection.robot import Pose
from smach_introspection.ros.demonstration import DemoAssembler, DemoError, demo_messages, detour_path
from smach_introspection.ros.teacher import choose_reentry
from smach_introspection.tasks.episode import Reentry
from smach_introspection.tasks.plugin import TaskPlugin

START = Pose([0.4, 0.0, 0.45], [1.0, 0.0, 0.0, 0.0])
GOAL = Pose([0.52, 0.0, 0.33], [1.0, 0.0, 0.0, 0.0])


def _demo(demo_id="d1"):
    times, positions, quaternions = detour_path(START, GOAL, clearance=0.05, duration=2.0)
    messages = demo_messages(demo_id, times, positions, quaternions, t0=100.0)
    return messages, (times, positions, quaternions)


def test_a_demo_stream_becomes_the_arrays_a_dmp_is_fitted_on():
    messages, (times, positions, quaternions) = _demo()
    assert [m.phase for m in messages[:2]] == [KinestheticDemo.START, KinestheticDemo.SAMPLE]
    assert messages[-1].phase == KinestheticDemo.STOP
    assembler = DemoAssembler("d1")
    other = demo_messages("someone-else", [0.0, 0.1], positions[:2], quaternions[:2], t0=99.0)
    done = [assembler.add(m) for m in other[:1] + messages + other[1:]]
    assert done[-1] and assembler.ignored == 2 and done.count(True) == 2
    t, p, q = assembler.arrays()
    assert t[0] == 0.0 and t[-1] == pytest.approx(times[-1], abs=1e-6)
    assert np.allclose(p, positions, atol=1e-9)
    assert np.allclose(np.abs(np.sum(q * quaternions, axis=1)), 1.0)
    # the detour rises over the way and ends on the goal
    assert p[:, 2].max() >= max(START.position[2], GOAL.position[2]) + 0.05 - 1e-6
    assert np.allclose(p[-1], GOAL.position) and np.allclose(p[0], START.position)


@pytest.mark.parametrize("mangle, message", [
    (lambda ms: ms[1:], "SAMPLE before START"),
    (lambda ms: ms[:1] + ms[:1] + ms[1:], "second START"),
    (lambda ms: ms[:3] + ms[2:3] + ms[3:], "does not follow"),
    (lambda ms: ms[:1] + ms[-1:], "at least 10 needed"),
])
def test_a_malformed_demo_stream_is_an_error(mangle, message):
    messages, _ = _demo()
    assembler = DemoAssembler("d1")
    with pytest.raises(DemoError, match=message):
        for m in mangle(messages):
            assembler.add(m)


def test_bad_poses_phases_and_incomplete_demos_are_errors():
    messages, _ = _demo()
    assembler = DemoAssembler("d1")
    assembler.add(messages[0])
    bad = messages[1]
    bad.pose.position.x = float("nan")
    with pytest.raises(DemoError, match="non-finite"):
        assembler.add(bad)
    with pytest.raises(DemoError, match="not complete"):
        assembler.arrays()
    odd = demo_messages("d2", [0.0, 0.1], [START.position] * 2, [START.orientation] * 2, 1.0)[0]
    odd.phase = 7
    with pytest.raises(DemoError, match="unknown phase"):
        DemoAssembler("d2").add(odd)
    zero = demo_messages("d3", [0.0, 0.1], [START.position] * 2, [START.orientation] * 2, 1.0)[0]
    zero.pose.orientation.x = zero.pose.orientation.w = 0.0
    with pytest.raises(DemoError, match="all zero"):
        DemoAssembler("d3").add(zero)
    done = DemoAssembler("d1")
    for m in _demo()[0]:
        done.add(m)
    with pytest.raises(DemoError, match="after its STOP"):
        done.add(_demo()[0][0])
    with pytest.raises(ValueError):
        DemoAssembler("")


def test_reentry_choices():
    candidates = ["REACH", "BACK"]
    assert choose_reentry(None, "tool_collision", "BACK", candidates) == "BACK"
    assert choose_reentry({}, "x", "LIFT", candidates) == "BACK"          # the last candidate
    assert choose_reentry({"x": "REACH"}, "x", "BACK", candidates) == "REACH"
    assert choose_reentry({"x": "REACH", "x/BACK": "BACK"}, "x", "BACK", candidates) == "BACK"
    with pytest.raises(ValueError, match="not one of"):
        choose_reentry({"x": "PICK"}, "x", "BACK", candidates)
    with pytest.raises(ValueError, match="no behaviour"):
        choose_reentry(None, "x", "BACK", [])


def test_task_runner_settings_are_checked():
    from smach_introspection.ros.task_runner_node import TaskRunnerSettings

    assert TaskRunnerSettings(models="m", detectors="gradient, loglik").detector_names() == (
        "gradient", "loglik")
    assert TaskRunnerSettings(models="m").detector_names() is None
    for kwargs, message in (({}, "~models"), ({"task": "juggle"}, "~task"),
                            ({"runs": 0}, "~runs"), ({"max_reverse_attempts": True}, "~max_reverse"),
                            ({"stale_after": 0}, "~stale_after"), ({"pause": -1}, "~pause"),
                            ({"task": "my.module"}, "~task"),
                            ({"task": "my.module:"}, "~task"), ({"seed": -2}, "~seed"),
                            ({"results": 3}, "~results")):
        with pytest.raises(ValueError, match=message):
            TaskRunnerSettings(**{"models": "m", **kwargs} if kwargs else {})


def test_the_runner_names_the_known_tasks_and_checks_the_skills_folder(tmp_path):
    from smach_introspection.ros.live_tasks import load_live_skills
    from smach_introspection.ros.task_runner_node import TaskRunnerSettings
    from smach_introspection.tasks.registry import load_task

    with pytest.raises(ValueError, match="~task: unknown task 'juggle': give one of assembly, kitting, reach_back"):
        TaskRunnerSettings(models="m", task="juggle")
    with pytest.raises(ValueError, match="~skills: no skills directory ''"):
        load_live_skills(load_task("kitting"), "")
    with pytest.raises(ValueError, match="~skills: no DMP of skill 'home'"):
        load_live_skills(load_task("kitting"), str(tmp_path))
    # reach_back makes its DMPs in code: no folder needed
    assert sorted(load_live_skills(load_task("reach_back"), "")) == ["back", "reach"]


@dataclasses.dataclass(frozen=True)
class CountedRun:
    completed: bool
    robot: str
    world: str


class CountingEpisode:
    """An episode of one's own (``tasks.episode.Episode``): its end says which robot ran
    in which world."""

    starts = ()
    reentry = Reentry()

    def __init__(self, robot, world):
        self.robot, self.world = robot, world

    def begin(self, machine):
        machine.userdata.begun = True

    def finish(self, machine, outcome):
        return CountedRun(outcome == "done" and machine.userdata.begun, self.robot, self.world.namespace)


class UsersWorld:
    """A world as a user's ROS client would give it: made under a namespace."""

    def __init__(self, namespace, timeout):
        self.namespace, self.timeout, self.closed = namespace, timeout, False
        self.home_pose = START

    def close(self):
        self.closed = True


class UsersTask(TaskPlugin):
    """A task of one's own as a user's module has it (``~task: module:UsersTask``)."""

    name = "users_task"
    skills = ("nothing",)
    durations = {"nothing": 1.0}
    ros_world_factory = f"{__name__}:UsersWorld"

    def build(self, robot, world, dmps, durations=None):
        assert set(dmps) == {"nothing"} and world.namespace == "/cell"
        machine = smach.StateMachine(outcomes=["done"])
        with machine:
            smach.StateMachine.add("NOTHING", smach.CBState(lambda ud: "done", outcomes=["done"]),
                                   transitions={"done": "done"})
        return machine

    def demonstrations(self, world, durations=None):
        return {}

    def episode(self, world, robot=None, durations=None):
        return CountingEpisode(robot, world)


class NoWorldTask(UsersTask):
    ros_world_factory = None

    def build(self, robot, world, dmps, durations=None):
        assert world is None
        return super().build(robot, UsersWorld("/cell", 1.0), dmps)


def test_a_task_of_ones_own_is_named_by_module_and_attribute_and_gets_its_world():
    from smach_introspection.dmp import CartesianDMP
    from smach_introspection.ros.live_tasks import build_live_task
    from smach_introspection.ros.task_runner_node import TaskRunnerSettings
    from smach_introspection.tasks.registry import load_task

    name = f"{__name__}:UsersTask"
    assert TaskRunnerSettings(models="m", task=name).task == name
    task = build_live_task(load_task(name), "arm", {"nothing": CartesianDMP()}, "/cell", 7.0)
    assert task.task.name == "users_task" and task.world.timeout == 7.0
    assert task.home is START
    task.episode.begin(task.machine)
    assert task.machine.execute() == "done"
    assert task.episode.finish(task.machine, "done") == CountedRun(True, "arm", "/cell")
    task.close()
    assert task.world.closed
    bare = build_live_task(NoWorldTask(), "arm", {"nothing": CartesianDMP()}, "/cell", 7.0)
    assert bare.world is None and bare.home is None and bare.close is None


def test_a_world_factory_that_cannot_be_loaded_is_a_clear_error():
    from smach_introspection.ros.live_tasks import world_factory
    from smach_introspection.tasks.plugin import TaskError

    for reference, message in ((f"{__name__}:NoSuchWorld", "cannot load its ros_world_factory"),
                               ("no_such_package_xyz.world:make", "cannot load"),
                               (f"{__name__}:START", "is not callable"),
                               ("nocolon", "must be module:attr")):
        task = UsersTask()
        task.ros_world_factory = reference
        with pytest.raises(TaskError, match=message):
            world_factory(task)


def test_the_kitting_world_over_ros_is_what_the_kitting_plugin_names():
    from smach_introspection.ros import kitting_world
    from smach_introspection.ros.live_tasks import world_factory
    from smach_introspection.tasks.registry import load_task

    assert world_factory(load_task("kitting")) is kitting_world.connect
    assert world_factory(load_task("reach_back")) is None


def test_reach_back_is_a_plugin_that_needs_no_world():
    from smach_introspection.tasks import reach_back
    from smach_introspection.tasks.registry import load_task

    task = load_task("reach_back")
    assert isinstance(task, reach_back.ReachBackTask) and task.skills == ("reach", "back")
    demos = task.demonstrations(UsersWorld("/cell", 1.0))
    assert np.allclose(demos["reach"].positions[-1], START.position + reach_back.REACH_OFFSET)
    assert np.allclose(demos["back"].positions[-1], START.position)
    with pytest.raises(ValueError, match="home_pose"):
        task.demonstrations(None)


def test_reach_back_runs_in_the_simulator_and_starts_from_rest():
    from smach_introspection.robot.sim import SimConfig, SimRobot
    from smach_introspection.tasks import reach_back

    robot = SimRobot(SimConfig.from_yaml(None, seed=3))
    try:
        home = reach_back.measure_home(robot)
        task = reach_back.build_task(robot, home)
        assert task.execute() == "succeeded"
        # the plug-in builds the same machine, its home measured on the arm
        plugin = reach_back.ReachBackTask()
        again = plugin.build(robot, None, plugin.load_skills(""))
        assert again.execute() == "succeeded"
        assert np.linalg.norm(again.get_children()["BACK"].last_goal.position - home.position) < 0.01
        assert np.linalg.norm(robot.read().pose.position - home.position) < 0.01
        reach = task.get_children()["REACH"]
        assert np.allclose(reach.last_goal.position, home.position + reach_back.REACH_OFFSET)
    finally:
        robot.close()
