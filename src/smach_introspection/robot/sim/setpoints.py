"""The arm's streamed commands, ordered by their stamps: pose set-points and skill tags a
client sends ahead of time, each applied at the start of the first control period at or
after its stamp, the gripper's last command, and the hold once the pose stream goes
quiet.

ROS-free: the sim node adds what its subscribers receive (under its own lock: nothing
here is thread-safe), takes each period's due commands in its loop and ``apply``-s them
to the robot. Stamps are
compared in whole microseconds (``slot``): a stamp a client computes (a frame's time + n
periods) and the frames' own differ by float noise (9.01 vs 9.0099999999); compared as
floats, an older continuation stamped a nanosecond later would win over the set-point
that replaces it.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from ..interface import Pose

if TYPE_CHECKING:
    from .robot import SimRobot

MAX_SCHEDULED = 1000  # commands waiting for their stamp; more are refused
MAX_AHEAD = 10.0  # s: a set-point stamped further ahead of the newest period is refused
AHEAD = "ahead"  # ``add_pose``'s refusals
FULL = "full"
OPEN = "open"  # the gripper's commands
CLOSE = "close"


def slot(stamp: float) -> int:
    """A stamp in whole microseconds: the order of commands."""
    return round(stamp * 1e6)


@dataclass
class Due:
    """What one period applies: the pose set-point (None: nothing new), how many due
    set-points a later-stamped one replaced, the skill tags in order of arrival (every
    one counts: an execution that ends and one that starts in the same period are two)
    and the gripper's command (OPEN or CLOSE, and a force in N: None for the default)."""

    pose: Pose | None = None
    superseded: int = 0
    tags: list[str] = field(default_factory=list)
    gripper: tuple[str, float | None] | None = None


class SetpointSchedule:
    """Pose set-points and skill tags waiting for their period. Among the set-points due
    in one period the latest stamp wins, and of equal ones the last to arrive; stamp 0
    means the next period, and drops the set-points still scheduled (a hold after a
    preemption). A set-point stamped more than ``max_ahead`` s after the newest period's
    start, or one more than ``max_scheduled`` waiting, is refused."""

    def __init__(self, max_scheduled: int = MAX_SCHEDULED, max_ahead: float = MAX_AHEAD) -> None:
        self.max_scheduled, self.max_ahead = max_scheduled, max_ahead
        self.latest = 0.0  # the start of the newest period (for max_ahead)
        self._arrivals = 0
        self._next_pose: Pose | None = None  # stamp 0: the next period's
        self._poses: list[tuple[int, int, Pose]] = []  # heap of (slot, arrival, pose)
        self._next_tags: list[tuple[int, str]] = []  # (arrival, tag): at the next period
        self._tags: list[tuple[int, int, str]] = []  # heap of (slot, arrival, tag)
        self._gripper: tuple[str, float | None] | None = None

    @property
    def scheduled(self) -> tuple[int, int]:
        """How many (set-points, skill tags) wait for their stamps."""
        return len(self._poses), len(self._tags)

    def add_pose(self, stamp: float, pose: Pose) -> str:
        """Schedule ``pose`` for ``stamp``; "" if taken, else why not (AHEAD, FULL)."""
        if stamp == 0.0:
            self._next_pose, self._poses = pose, []
            return ""
        if self.latest and stamp > self.latest + self.max_ahead:
            return AHEAD
        if len(self._poses) >= self.max_scheduled:
            return FULL
        self._arrivals += 1
        heapq.heappush(self._poses, (slot(stamp), self._arrivals, pose))
        return ""

    def add_tag(self, stamp: float, tag: str) -> bool:
        """Schedule a skill tag for ``stamp`` (0: the next period); False if full."""
        if len(self._tags) + len(self._next_tags) >= self.max_scheduled:
            return False
        self._arrivals += 1
        if stamp == 0.0:
            self._next_tags.append((self._arrivals, tag))
        else:
            heapq.heappush(self._tags, (slot(stamp), self._arrivals, tag))
        return True

    def grip(self, command: str, force: float | None = None) -> None:
        """The gripper's command for the next period (the last one given wins)."""
        if command not in (OPEN, CLOSE):
            raise ValueError(f"gripper command {command!r}: expected {OPEN!r} or {CLOSE!r}")
        self._gripper = (command, force)

    def tag_now(self, tag: str) -> None:
        """A skill tag for the next period, unbounded (an unstamped topic's)."""
        self._arrivals += 1
        self._next_tags.append((self._arrivals, tag))

    def take_due(self, period_start: float) -> Due:
        """The commands of the period starting at ``period_start``: a set-point stamped
        at a frame's time is due in the period after that frame."""
        self.latest = period_start
        due_by = slot(period_start)
        due = Due(pose=self._next_pose, gripper=self._gripper)
        self._next_pose = self._gripper = None
        poses = []
        while self._poses and self._poses[0][0] <= due_by:
            poses.append(heapq.heappop(self._poses))
        if poses:
            due.pose = max(poses)[2]
            due.superseded = len(poses) - 1
        tags, self._next_tags = self._next_tags, []
        while self._tags and self._tags[0][0] <= due_by:
            _, arrival, tag = heapq.heappop(self._tags)
            tags.append((arrival, tag))
        due.tags = [tag for _, tag in sorted(tags)]
        return due

    def clear(self) -> None:
        """Drop every waiting command (a fresh episode)."""
        self._next_pose = self._gripper = None
        self._poses, self._next_tags, self._tags = [], [], []


class StaleHold:
    """When the arm holds because its pose stream went quiet: more than ``timeout`` s
    (simulated) after the last applied set-point, once per quiet spell."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.holding = True
        self.last: float | None = None  # when the last set-point was applied

    def commanded(self, now: float) -> None:
        self.last, self.holding = now, False

    def due(self, now: float) -> float | None:
        """The quiet time if the arm must hold now (then it counts as holding), else None."""
        if self.holding or self.last is None or now - self.last <= self.timeout:
            return None
        self.holding = True
        return now - self.last

    def reset(self) -> None:
        self.holding, self.last = True, None


@dataclass(frozen=True)
class Applied:
    """What ``apply`` did with the pose: sent a set-point (``commanded``), had it
    refused by the robot (``refused``: why), or held the arm after ``held_after`` s of
    silence (None: none of these)."""

    commanded: bool = False
    refused: str = ""
    held_after: float | None = None


def apply(robot: "SimRobot", due: Due, hold: StaleHold, now: float) -> Applied:
    """Apply one period's commands to ``robot`` at simulated time ``now``: the skill
    tags in order, the gripper, then the set-point, or the hold once the stream went
    quiet."""
    for tag in due.tags:
        robot.set_active_skill(tag)
    if due.gripper is not None:
        command, force = due.gripper
        if command == OPEN:
            robot.open_gripper()
        elif force is None:
            robot.close_gripper()
        else:
            robot.close_gripper(force)
    if due.pose is not None:
        try:
            robot.command_pose(due.pose)
        except ValueError as error:  # checked on the way in; the robot has the last word
            return Applied(refused=str(error))
        hold.commanded(now)
        return Applied(commanded=True)
    quiet = hold.due(now)
    if quiet is not None:
        robot.hold()
    return Applied(held_after=quiet)
