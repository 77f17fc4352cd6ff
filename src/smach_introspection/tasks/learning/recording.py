"""Whole-task demonstrations (step 1 of ``tasks.task_learning``): a task's nominal run
(``TaskPlugin.nominal_run``: its scripted per-skill paths with the gripper's actions)
chained into one continuous trajectory per demonstration, streamed to the simulated arm
and recorded with the true skill of every frame (kept for the evaluation only), and
their ``.npz`` files."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from smach_introspection.dmp.quaternion import quat_make_continuous
from smach_introspection.robot import Pose, Robot

from ..demonstrations import Demonstration, move_to
from ..plugin import TaskPlugin

SIGNALS: dict[str, int] = {"position": 3, "velocity": 3, "gripper": 1, "orientation": 4}


@dataclass(frozen=True)
class DemoConfig:
    """How the whole-task demonstrations are recorded (lengths m, durations s)."""

    n_demos: int = 6
    n_objects: int = 2
    seed: int = 0
    #: each skill's duration is the task's nominal one times U(1 - j, 1 + j)
    duration_jitter: float = 0.15
    #: the first Home starts this far (uniform direction in the horizontal plane) from home
    start_offset: float = 0.12
    grasp_time: float = 0.6     # s the hand stays still while the fingers close (as SkillState)
    release_time: float = 0.4   # s while they open
    object_timeout: float = 20.0  # s the arm waits for the world between two skills at most

    def __post_init__(self) -> None:
        if self.n_demos < 1:
            raise ValueError(f"need at least one demonstration, got n_demos={self.n_demos}")
        if self.n_objects < 1:
            raise ValueError(f"n_objects must be at least 1, got {self.n_objects}")
        if not 0 <= self.duration_jitter < 1:
            raise ValueError(f"duration_jitter must be in [0, 1), got {self.duration_jitter}")
        if self.start_offset < 0 or self.grasp_time < 0 or self.release_time < 0:
            raise ValueError("start_offset, grasp_time and release_time must be >= 0")


@dataclass
class WholeTaskDemo:
    """One continuous demonstration at the control rate: ``times`` (T,), ``positions``
    (T, 3), ``quaternions`` (T, 4), ``velocities`` (T, 3), ``gripper`` (T,) and, for the
    evaluation only, the true skill of each frame (``skills`` (T,) of str)."""

    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    velocities: np.ndarray
    gripper: np.ndarray
    skills: np.ndarray
    seed: int = 0

    def __post_init__(self) -> None:
        n = len(self.times)
        for name in ("positions", "quaternions", "velocities", "gripper", "skills"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} rows for {n} times")

    def __len__(self) -> int:
        return len(self.times)

    def signals(self, names: Sequence[str]) -> np.ndarray:
        """The columns of ``names`` (keys of ``SIGNALS``) side by side, (T, d)."""
        columns = {"position": self.positions, "velocity": self.velocities,
                   "gripper": self.gripper[:, None], "orientation": self.quaternions}
        unknown = [n for n in names if n not in columns]
        if unknown or not names:
            raise ValueError(f"unknown signals {unknown or list(names)} (known: {sorted(columns)})")
        return np.hstack([columns[n] for n in names])


def true_segments(labels: Sequence[Any]) -> list[tuple[Any, int, int]]:
    """Runs of equal labels as (label, start, end) with ``end`` exclusive."""
    labels = list(labels)
    runs, start = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            runs.append((labels[start], start, i))
            start = i
    return runs


def record_whole_task_demo(robot: Robot, world: Any, task: TaskPlugin,
                           config: DemoConfig | None = None,
                           rng: np.random.Generator | None = None, n_objects: int | None = None,
                           seed: int = 0) -> WholeTaskDemo:
    """Guide ``robot`` through ``task``'s nominal run once (``task.nominal_run``), as one
    continuous trajectory, and return what it did. It starts ``start_offset`` away from
    ``world.home_pose``; the arm's waits for the world between skills are not recorded."""
    config = config or DemoConfig()
    rng = rng if rng is not None else np.random.default_rng(seed)
    n_objects = config.n_objects if n_objects is None else n_objects
    frames: list[tuple[Any, str]] = []

    def duration(name: str) -> float:
        j = config.duration_jitter
        return task.durations[name] * float(rng.uniform(1 - j, 1 + j))

    def stream(path: Demonstration, skill: str) -> None:
        for p, q in zip(path.positions[1:], path.quaternions[1:]):
            robot.command_pose(Pose(p, q))
            frames.append((robot.step(), skill))

    def still(seconds: float, skill: str) -> None:
        for _ in range(int(math.ceil(seconds / robot.control_period))):
            frames.append((robot.step(), skill))

    home = world.home_pose
    angle = float(rng.uniform(0, 2 * np.pi))
    start = Pose(home.position + config.start_offset * np.array([np.cos(angle), np.sin(angle), 0.0]),
                 home.orientation)
    robot.open_gripper()
    if not move_to(robot, start):
        raise RuntimeError(f"the arm did not reach the demonstration's start {start.position}")
    for step in task.nominal_run(robot, world, start, duration, n_objects, config.object_timeout):
        stream(step.path, step.skill)
        if step.gripper == "close":      # the gripper acts at the skill's end, as in SkillState
            robot.close_gripper()
            still(config.grasp_time, step.skill)
        elif step.gripper == "open":
            robot.open_gripper()
            still(config.release_time, step.skill)
    dt = robot.control_period
    return WholeTaskDemo(
        times=np.arange(len(frames)) * dt,   # the waits cut out: one continuous clock
        positions=np.array([f.pose.position for f, _ in frames]),
        quaternions=quat_make_continuous(np.array([f.pose.orientation for f, _ in frames])),
        velocities=np.array([f.twist.linear for f, _ in frames]),
        gripper=np.array([f.gripper_width for f, _ in frames]),
        skills=np.array([s for _, s in frames]),
        seed=seed)


def record_whole_task_demos(task: TaskPlugin, config: DemoConfig | None = None,
                            progress: Callable[[int, WholeTaskDemo], None] | None = None
                            ) -> list[WholeTaskDemo]:
    """``config.n_demos`` demonstrations of ``task`` in fresh simulated cells
    (``task.simulation().make``), demonstration i with seed ``config.seed + i`` (where
    the objects are, the durations, the start pose and the sensor noise all follow it)."""
    config = config or DemoConfig()
    sim = task.simulation()
    demos = []
    for i in range(config.n_demos):
        seed = config.seed + i
        robot, world = sim.make(seed, objects=max(config.n_objects, 1))
        try:
            demo = record_whole_task_demo(robot, world, task, config,
                                          rng=np.random.default_rng([seed, 7]), seed=seed)
        finally:
            robot.close()
        demos.append(demo)
        if progress is not None:
            progress(i, demo)
    return demos


_DEMO_ARRAYS = ("times", "positions", "quaternions", "velocities", "gripper", "skills")


def save_demos(demos: Sequence[WholeTaskDemo], path: Any) -> Any:
    """Write demonstrations to one ``.npz`` (plain arrays, no pickles), atomically."""
    import io

    from smach_introspection.storage import atomic_write

    arrays = {"seeds": np.array([d.seed for d in demos], dtype=np.int64)}
    for i, demo in enumerate(demos):
        for name in _DEMO_ARRAYS:
            value = getattr(demo, name)
            arrays[f"{name}_{i}"] = value.astype(str) if name == "skills" else value
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return atomic_write(path, buffer.getvalue())


def load_demos(path: Any) -> list[WholeTaskDemo]:
    """The demonstrations of :func:`save_demos` (ValueError for another file)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            seeds = data["seeds"]
            return [WholeTaskDemo(*(data[f"{name}_{i}"] for name in _DEMO_ARRAYS), seed=int(seed))
                    for i, seed in enumerate(seeds)]
    except (KeyError, OSError, ValueError) as error:
        raise ValueError(f"{path}: not a file of whole-task demonstrations ({error})") from None
