"""The collisions the ROS tests' fixtures record in ``reach``: a push on the hand or a
tool in the way, at a random time (both fixtures train their models on these)."""
from __future__ import annotations

import numpy as np

LABELS = ("human_collision", "tool_collision")


def collision_plan(label: str, rng: np.random.Generator, static_tool: bool = False):
    """A ``Planned`` human push (0.5-1.1 s into reach, 25-50 N for 0.2-0.4 s) or tool
    (0.35-0.8 s in; ``static_tool``: one that cannot be pushed away)."""
    from smach_introspection.robot.sim.anomalies import Planned

    if label == "human_collision":
        return Planned(label, "reach", at=float(rng.uniform(0.5, 1.1)), params={
            "target": "panda_hand", "peak_force": float(rng.uniform(25.0, 50.0)),
            "duration": float(rng.uniform(0.2, 0.4))})
    if label == "tool_collision":
        return Planned(label, "reach", at=float(rng.uniform(0.35, 0.8)),
                       params={"static": True} if static_tool else {})
    raise ValueError(f"no collision plan for {label!r}; known: {LABELS}")
