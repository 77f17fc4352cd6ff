"""Record what an arm senses while a task runs, and cut it into one series per skill
execution.

``RecordingRobot`` wraps any ``Robot`` and keeps every frame ``step`` returns, so the
recorder works the same on the simulator and on a real arm. Storage grows in chunks of
preallocated arrays: appending a frame costs the same at the first and the millionth.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smach_introspection.features.raw import RAW_CHANNELS, frame_vector
from smach_introspection.robot.interface import Robot, RobotWrapper, SensorFrame


@dataclass(frozen=True)
class Segment:
    """One contiguous execution of one skill."""

    skill: str
    index: int  # the n-th execution of this skill in the recording (0-based)
    times: np.ndarray
    values: np.ndarray  # (len(times), len(RAW_CHANNELS))

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])


class FrameLog:
    """Append-only log of frames as raw vectors, with their times and skill tags."""

    def __init__(self, chunk: int = 4096) -> None:
        self._chunk = chunk
        self._values = np.empty((chunk, len(RAW_CHANNELS)))
        self._times = np.empty(chunk)
        self._skills: list[str] = []
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def append(self, frame: SensorFrame) -> None:
        if self._n == len(self._times):
            grow = max(self._chunk, self._n)  # amortised O(1) appends
            self._values = np.concatenate([self._values, np.empty((grow, len(RAW_CHANNELS)))])
            self._times = np.concatenate([self._times, np.empty(grow)])
        frame_vector(frame, self._values[self._n])
        self._times[self._n] = frame.time
        self._skills.append(frame.skill)
        self._n += 1

    @property
    def times(self) -> np.ndarray:
        return self._times[: self._n]

    @property
    def values(self) -> np.ndarray:
        return self._values[: self._n]

    def segments(self) -> list[Segment]:
        """Maximal runs of frames with the same non-empty skill tag, in time order."""
        found: list[Segment] = []
        counts: dict[str, int] = {}
        start = 0
        for i in range(1, self._n + 1):
            if i == self._n or self._skills[i] != self._skills[start]:
                skill = self._skills[start]
                if skill:
                    found.append(Segment(skill, counts.get(skill, 0), self.times[start:i].copy(),
                                         self.values[start:i].copy()))
                    counts[skill] = counts.get(skill, 0) + 1
                start = i
        return found


class RecordingRobot(RobotWrapper):
    """A ``Robot`` that logs every frame of the robot it wraps."""

    def __init__(self, robot: Robot, log: FrameLog | None = None) -> None:
        super().__init__(robot)
        self.log = log if log is not None else FrameLog()

    def step(self) -> SensorFrame:
        frame = self.inner.step()
        self.log.append(frame)
        return frame
