"""The names of the anomalies the simulator itself knows (its generic effects, in
``effects.py``), and the check of a label against the labels of a run.

Every generic anomaly passes by itself (a person steps back, a tool is taken away, the
object is let go of): what a random schedule draws and reverse execution recovers. A
task adds its own labels with their effects (``TaskProfile.effects``), e.g. a persistent
obstacle; the labels of a run are the generic ones and the task's.

The plans (``schedules.py``), the effects (``effects.py``) and the injector
(``anomalies.py``) all name the labels, so they live below all three;
``anomalies.py`` re-exports them.
"""
from __future__ import annotations

from collections.abc import Collection

HUMAN_COLLISION = "human_collision"
HUMAN_COLLISION_WITH_OBJECT = "human_collision_with_object"
TOOL_COLLISION = "tool_collision"
OBJECT_SLIP = "object_slip"
NO_OBJECT = "no_object"
#: The generic labels, all accidental.
LABELS: tuple[str, ...] = (HUMAN_COLLISION, HUMAN_COLLISION_WITH_OBJECT, TOOL_COLLISION,
                           OBJECT_SLIP, NO_OBJECT)
ACCIDENTAL: tuple[str, ...] = LABELS


def check_label(label: object, known: Collection[str] = LABELS) -> str:
    """``label`` if it is one of ``known`` (default: the generic labels), else a
    ValueError naming them."""
    if not isinstance(label, str) or label not in known:
        raise ValueError(f"unknown anomaly label {label!r}; known: {', '.join(known)}")
    return label
