"""Whole-task demonstrations (step 1 of ``tasks.task_learning``): the scripted per-skill
paths of the kitting task chained into one continuous trajectory per demonstration,
streamed to the simulated arm and recorded with the true skill of every frame (kept
for the evaluation only), and their ``.npz`` files."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from smach_introspection.dmp.quaternion import quat_make_continuous
from smach_introspection.robot import Pose, Robot

from ..demonstrations import Demonstration, move_to, via_point_path
from ..kitting import KittingConfig, above


#: the skill order of the hand-written task, per object (``build_kitting_task``)
PER_OBJECT: tuple[str, ...] = ("pre_pick", "pick", "lift", "pre_place", "place", "retract")
SIGNALS: dict[str, int] = {"position": 3, "velocity": 3, "gripper": 1, "orientation": 4}


@dataclass(frozen=True)
class DemoConfig:
    """How the whole-task demonstrations are recorded (lengths m, durations s)."""

    n_demos: int = 6
    n_objects: int = 2
    seed: int = 0
    #: each skill's duration is its ``KittingConfig`` duration times U(1 - j, 1 + j)
    duration_jitter: float = 0.15
    #: the first Home starts this far (uniform direction in the horizontal plane) from home
    start_offset: float = 0.12
    grasp_time: float = 0.6     # s the hand stays still while the fingers close (as SkillState)
    release_time: float = 0.4   # s while they open
    object_timeout: float = 20.0

    def __post_init__(self) -> None:
        if self.n_demos < 1:
            raise ValueError(f"need at least one demonstration, got n_demos={self.n_demos}")
        if not 1 <= self.n_objects <= 6:
            raise ValueError(f"n_objects must be 1..6 (the box has six slots), got {self.n_objects}")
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


def _skill_path(name: str, start: Pose, goal: Pose, duration: float, top: float) -> Demonstration:
    """The scripted path of skill ``name`` (as ``kitting.skill_demonstrations``: straight,
    and an arc at height ``top`` over the box wall for pre_place)."""
    a, b = start.position, goal.position
    if name == "pre_place":
        points = [a, np.array([*(a[:2] + 0.25 * (b[:2] - a[:2])), top]),
                  np.array([*(a[:2] + 0.75 * (b[:2] - a[:2])), top]), b]
        quats = [start.orientation, start.orientation, goal.orientation, goal.orientation]
    else:
        points, quats = [a, b], [start.orientation, goal.orientation]
    return via_point_path(points, quats, duration)


def record_whole_task_demo(robot: Robot, world: Any, config: DemoConfig | None = None,
                           kitting: KittingConfig | None = None,
                           rng: np.random.Generator | None = None, n_objects: int | None = None,
                           seed: int = 0) -> WholeTaskDemo:
    """Guide ``robot`` through the whole kitting task once, as one continuous
    trajectory, and return what it did. ``world`` is a ``KittingWorld`` (the simulated
    human); each object is taken where the world says it is."""
    config = config or DemoConfig()
    kitting = kitting or KittingConfig()
    rng = rng if rng is not None else np.random.default_rng(seed)
    n_objects = config.n_objects if n_objects is None else n_objects
    h = kitting.approach_height
    frames: list[tuple[Any, str]] = []

    def duration(name: str) -> float:
        j = config.duration_jitter
        return kitting.durations[name] * float(rng.uniform(1 - j, 1 + j))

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
    stream(_skill_path("home", start, home, duration("home"), 0.0), "home")
    here = home
    for k in range(n_objects):
        obj = world.next_object(robot, config.object_timeout)   # not recorded: the arm waits
        if obj is None:
            raise RuntimeError(f"object {k + 1} did not come within {config.object_timeout} s")
        grasp, release = obj.grasp_pose, world.release_pose(obj, k)
        pre_grasp, pre_release = above(grasp, h), above(release, h)
        top = max(pre_grasp.position[2], pre_release.position[2]) + kitting.transfer_clearance
        goals = {"pre_pick": pre_grasp, "pick": grasp, "lift": pre_grasp,
                 "pre_place": pre_release, "place": release, "retract": pre_release}
        for name in PER_OBJECT:
            stream(_skill_path(name, here, goals[name], duration(name), top), name)
            here = goals[name]
            if name == "pick":          # the gripper acts at the skill's end, as in SkillState
                robot.close_gripper()
                still(config.grasp_time, name)
            elif name == "place":
                robot.open_gripper()
                still(config.release_time, name)
    stream(_skill_path("home", here, home, duration("home"), 0.0), "home")
    dt = robot.control_period
    return WholeTaskDemo(
        times=np.arange(len(frames)) * dt,   # the waits cut out: one continuous clock
        positions=np.array([f.pose.position for f, _ in frames]),
        quaternions=quat_make_continuous(np.array([f.pose.orientation for f, _ in frames])),
        velocities=np.array([f.twist.linear for f, _ in frames]),
        gripper=np.array([f.gripper_width for f, _ in frames]),
        skills=np.array([s for _, s in frames]),
        seed=seed)


def record_whole_task_demos(config: DemoConfig | None = None,
                            progress: Callable[[int, WholeTaskDemo], None] | None = None
                            ) -> list[WholeTaskDemo]:
    """``config.n_demos`` demonstrations in fresh simulated cells, demonstration i with
    seed ``config.seed + i`` (where the human puts the objects, the durations, the
    start pose and the sensor noise all follow it)."""
    from smach_introspection.robot.sim.config import SimConfig
    from smach_introspection.robot.sim.robot import SimRobot
    from smach_introspection.tasks.kitting.scene import KittingScene, SimKittingWorld

    config = config or DemoConfig()
    demos = []
    for i in range(config.n_demos):
        seed = config.seed + i
        robot = SimRobot(SimConfig(seed=seed, objects=max(config.n_objects, 1)), scene=KittingScene())
        try:
            human = SimKittingWorld(robot.cell, n_objects=config.n_objects)
            demo = record_whole_task_demo(robot, human, config,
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
