"""The names of the anomalies the simulator injects, and which of them pass by themselves
(``ACCIDENTAL``) and which stays until the task changes (``PERSISTENT``).

The plans (``schedules.py``), the effects (``effects.py``) and the injector
(``anomalies.py``) all name the labels, so they live below all three;
``anomalies.py`` re-exports them.
"""
from __future__ import annotations

HUMAN_COLLISION = "human_collision"
HUMAN_COLLISION_WITH_OBJECT = "human_collision_with_object"
TOOL_COLLISION = "tool_collision"
OBJECT_SLIP = "object_slip"
NO_OBJECT = "no_object"
WALL_COLLISION = "wall_collision"
LABELS: tuple[str, ...] = (HUMAN_COLLISION, HUMAN_COLLISION_WITH_OBJECT, TOOL_COLLISION,
                           OBJECT_SLIP, NO_OBJECT, WALL_COLLISION)
#: The effects that pass by themselves (a person steps back, a tool is taken away, the
#: object is let go of): what a random schedule draws and reverse execution recovers.
ACCIDENTAL: tuple[str, ...] = tuple(label for label in LABELS if label != WALL_COLLISION)
#: The effect that stays until the task changes (the lid over the box): what a human teaches.
PERSISTENT = WALL_COLLISION


def check_label(label: str) -> None:
    """Refuse a name that is not one of ``LABELS``."""
    if label not in LABELS:
        raise ValueError(f"unknown anomaly label {label!r}; known: {LABELS}")
