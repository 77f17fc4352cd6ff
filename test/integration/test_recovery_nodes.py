"""The live path of recovery (issue #6): sim, multimodal, introspection, diagnosis and
redis nodes, the task runner node and a simulated human on a rostest master
(test/rostest/recovery.test, driven by test/rostest/recovery_nodes_test.py).

The module fixture records, in process and seeded, executions of the task the runner
runs (tasks/reach_back.py: the same SkillStates on the same simulator, so the models
describe exactly what the live task does) — nominal ones and ones with a human or a
static tool collision in ``reach`` — and trains them with ``smach-introspection train``
(the options of test_introspection_nodes.py). The rostest then checks that a human
collision is detected, diagnosed and reversed, and that a static tool in the way of
every ``reach`` of a run makes it fail twice, asks for a demonstration, learns it from
the kinesthetic topic and finishes the task with it. The in-process parts (teacher,
robot client) are in test_ros_task_parts.py.

The recordings run on two processes (``RECORD_JOBS``), 43 s instead of 78 s.

The sim runs in lockstep with the task's robot client and the introspection node
(``~lockstep``, ros/lockstep.py): it waits for them before each period. Before, paced
by the wall clock alone, it ran ahead of them on a loaded machine: the test was left
out of ``make test`` after a fresh-clone CI run failed it with the sim 217 steps late
and a flag 2.5 s after the push (6 of 7 runs passed). In lockstep it passed with six
busy loops on the two cores. The monitor holds one period past the diagnosis window
(``SkillMonitorState.hold`` in skills/monitor.py, with ros/live.py's ServiceDiagnoser):
in lockstep the window's last grid sample, made from the frame after it, was otherwise
tagged with the next skill (3 of 6 windows refused).

Since skills start from the set-point (``robot.interface.motion_start``) a nominal
``reach`` is no longer flagged for its start; before, 5 of 11 runs passed (after the
sim node's fix below): the gradient detector flagged a nominal ``reach``, most often one
re-entered after a reverse execution, where the live arm jolted (1-18 N in one period).
A skill that started from the measured pose commanded that pose's noise as a step.

Found and fixed with ``RECOVERY_TEST_DUMP`` (test/rostest/recovery_nodes_test.py): the
sim node compared stamps as floats, and a continuation stamped "frame time + a period"
(9.0100000001) won over the set-point stamped with the next frame's time (9.01) that
replaces it, every few periods; before the fix none of 8 runs passed. Tried, and worse
by measurement (kept out):

- the skill's path by the frames' clock (set-points of missed periods skipped): the
  recorder's late frames (``LATE``) then no longer jolt the recorded arm (a 45 N jolt at
  peak speed in every recorded reach before, 2-6 N after), the models learn a smoother
  arm, and the live one's jolts are flagged: 1 of 3 runs passed;
- dropping a set-point stamped before the one applied (the arm then stalls a period
  instead of stepping back): 0 of 2.

Ruled out in session 7: a late set-point holding the arm (set-points are stamped, with
a continuation), the tag reaching the sim or the multimodal node in another period
than the first set-point (tags are stamped: ``SkillTag``), reach re-entered after a
reverse execution missing from the training data (``interrupt_and_return``), and
windows less than 0.5 s into a skill refused by the diagnosis node
(``Classify.skill_start``). What was left was the task process's lateness itself on
a loaded machine (its set-points for a period arrived after the arm used the
continuation), which lockstep removes.
"""
from __future__ import annotations

import json
import multiprocessing
import re
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from integration.collision_plans import collision_plan
from integration.training import record_and_train

pytestmark = pytest.mark.integration

NOMINAL_RUNS = 8  # x 3 executions of the task each (the third after a reverse execution)
RUNS_PER_CLASS = 20
MIN_WINDOWS = 15
LATE = 0.05  # share of frames the task process misses over ROS (see Recorder)
RECORD_JOBS = 2
TRAIN_ARGS = ["--window", "0.5", "--channels", "wrench+twist", "--set", "n_iter=100",
              "--set", "covariance_type=diag", "--seed", "0"]


def record_run(seed: int, plan=(), reach_only: bool = False, repeats: int = 2):
    """``repeats`` executions of the reach_back task (``reach_only``: one of its REACH
    state alone) in a fresh cell, home measured as the runner does. Returns
    ({skill: [(times, raw) per execution]}, [(label, onset)]). Two in a row: the live
    task runs REACH after BACK and after a recovery's move back too, where the arm
    rests a little differently than at the start."""
    from smach_introspection.features.raw import frame_vector
    from smach_introspection.robot import RobotWrapper
    from smach_introspection.robot.extrapolation import extrapolate_pose
    from smach_introspection.robot.sim import SimConfig, SimRobot
    from smach_introspection.robot.sim.anomalies import AnomalyInjector
    from smach_introspection.robot.sim.human import SimulatedHuman
    from smach_introspection.tasks.kitting.scene import KittingScene
    from smach_introspection.tasks import reach_back

    class Recorder(RobotWrapper):
        """Drives the arm as ros/robot_client.py does — the sim node's command topic is a
        pose stream (no velocity feed-forward), hold = the last set-point again, and now
        and then (``LATE``) a frame the task process missed: the arm goes on for a period
        with the set-point's continuation at its velocity, and the skill goes on from the
        newer frame — and keeps every tagged frame (the multimodal node sees them all)."""

        def __init__(self, robot, rng):
            super().__init__(robot)
            self.rows: dict[str, list[tuple[list, list]]] = {}
            self.rng, self.before, self.last, self.tag = rng, None, None, ""

        def command_pose(self, pose, twist=None):
            self.before, self.last = self.last, pose
            self.inner.command_pose(pose)

        @property
        def setpoint(self):
            return self.last  # the client's: the last pose it sent

        def hold(self):
            self.before = None  # the client's hold drops the continuation
            self.inner.command_pose(self.last if self.last is not None else self.inner.read().pose)

        def step(self):
            frame = self._keep(self.inner.step())
            if self.rng.random() < LATE:
                if self.before is not None:
                    self.inner.command_pose(extrapolate_pose(self.before, self.last, 1.0))
                frame = self._keep(self.inner.step())
            return frame

        def _keep(self, frame):
            if frame.skill:
                if frame.skill != self.tag:
                    self.rows.setdefault(frame.skill, []).append(([], []))
                times, raw = self.rows[frame.skill][-1]
                times.append(frame.time)
                raw.append(frame_vector(frame))
            self.tag = frame.skill
            return frame

    robot = SimRobot(SimConfig.from_yaml(None, seed=seed), scene=KittingScene())  # the sim node's cell
    try:
        injector = AnomalyInjector(robot, SimulatedHuman(robot.cell), plan=list(plan))
        recorder = Recorder(robot, np.random.default_rng(seed))
        home = reach_back.measure_home(recorder)
        task = reach_back.build_task(recorder, home)
        if reach_only:
            task.get_children()["REACH"].execute(task.userdata)
        else:
            for k in range(repeats):
                if k == 2:
                    interrupt_and_return(recorder, home, recorder.rng)
                task.execute()
        segments = {s: [(np.array(t), np.array(r)) for t, r in runs]
                    for s, runs in recorder.rows.items()}
        return segments, [(a.label, a.time) for a in injector.log]
    finally:
        robot.close()


def interrupt_and_return(robot, home, rng, pause: float = 0.5, after: float = 0.5,
                         return_speed: float = 0.15) -> None:
    """What the live task does around a reverse execution, untagged: part of reach
    (0.3-1.2 s of its path), a hold for the diagnosis window and RECOVER's pause, and
    the manager's move back to reach's start (a minimum-jerk line at ``return_speed``,
    at least 0.5 s). The arm then rests a little differently than after BACK, and the
    re-entered REACH must be in the training data (without it, the models flagged
    every re-entered REACH 0.25-0.6 s in)."""
    from smach_introspection.dmp.interpolation import minimum_jerk
    from smach_introspection.robot import Pose, motion_start
    from smach_introspection.tasks import reach_back

    period = robot.control_period
    offset = np.asarray(reach_back.REACH_OFFSET, float)
    start = motion_start(robot)
    for k in range(1, int(rng.uniform(0.3, 1.2) / period) + 1):
        u = float(minimum_jerk(np.array([k * period / reach_back.DURATION]))[0])
        robot.command_pose(Pose(start.position + u * offset, start.orientation))
        robot.step()
    robot.hold()
    for _ in range(int(round((after + pause) / period))):
        robot.step()
    here = motion_start(robot).position
    distance = float(np.linalg.norm(home.position - here))
    steps = max(1, int(np.ceil(max(0.5, distance / return_speed) / period)))
    u = minimum_jerk(np.arange(1, steps + 1) / steps)
    for k in range(steps):
        robot.command_pose(Pose(here + u[k] * (home.position - here), home.orientation))
        robot.step()
    robot.hold()


def _recorded(job: tuple) -> tuple:
    seed, plan, reach_only, repeats = job
    return record_run(seed, plan, reach_only=reach_only, repeats=repeats)


def record_dataset(root: Path) -> dict:
    from smach_introspection.features.raw import RAW_CHANNELS
    from smach_introspection.dataset import Anomaly, DatasetInfo, DatasetWriter

    writer = DatasetWriter(root, DatasetInfo("recovery-nodes-test", 100.0, RAW_CHANNELS,
                                             source="test_recovery_nodes.py"))
    jobs = [(100 + i, (), False, 3) for i in range(NOMINAL_RUNS)]
    rng = np.random.default_rng(0)   # the plans drawn here, in order: the same whatever the jobs
    labels = []
    for label, base in (("human_collision", 200), ("tool_collision", 300)):
        for i in range(RUNS_PER_CLASS):
            jobs.append((base + i, (collision_plan(label, rng, static_tool=True),), True, 2))
            labels.append((label, i))
    # spawned, not forked: this process may have rospy's threads (and their locks)
    with ProcessPoolExecutor(RECORD_JOBS, mp_context=multiprocessing.get_context("spawn")) as pool:
        results = list(pool.map(_recorded, jobs))
    for i, (segments, _) in enumerate(results[:NOMINAL_RUNS]):
        for skill, runs in segments.items():
            for k, (times, raw) in enumerate(runs):
                writer.write(skill, "nominal", f"run{i}_{k}_{skill}", times, raw)
    counts = {"human_collision": 0, "tool_collision": 0}
    for (label, i), (segments, truth) in zip(labels, results[NOMINAL_RUNS:]):
        if truth and "reach" in segments:
            times, raw = segments["reach"][0]
            writer.write("reach", "anomalous", f"{label}{i}", times, raw,
                         [Anomaly(truth[0][0], truth[0][1])])
            counts[label] += 1
    return counts


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("recovery_nodes")
    record_and_train(root, record_dataset, TRAIN_ARGS, MIN_WINDOWS)
    return root / "models", root


@pytest.mark.timeout(300)
def test_recovery_rostest(trained, rostest, ros_env, record_property):
    models, root = trained
    store = root / "store"
    started = time.monotonic()
    out = rostest("smach_introspection", "recovery.test", f"models:={models}", f"store:={store}",
                  timeout=240)
    wall = time.monotonic() - started
    assert out.returncode == 0, out.stdout[-8000:]
    assert "* RESULT: SUCCESS" in out.stdout, out.stdout[-4000:]
    logs = sorted(Path(ros_env["ROS_HOME"], "log").glob("*/recovery_nodes-*-stdout.log"),
                  key=lambda p: p.stat().st_mtime)
    lines = re.findall(r"recovery test: (.*)", logs[-1].read_text()) if logs else []
    for line in lines:
        print(line)
    record_property("rostest_log", " | ".join(lines))
    # what was learned is kept: the taught behaviour and its exploring node
    graph = json.loads((store / "graph.json").read_text())
    assert "REACH_TOOL_COLLISION" in json.dumps(graph)
    assert list((store / "taught").glob("*.taught.json"))
    print(f"rostest {wall:.1f} s")
