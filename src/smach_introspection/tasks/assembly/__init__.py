"""Peg-in-hole assembly, a contact-rich task (a second example task beside kitting):

- ``task.py``       the state machine, its skills, goals and scripted demonstrations
                    (no simulator: it runs on any ``Robot`` and ``AssemblyWorld``)
- ``plugin.py``     the task as a ``TaskPlugin``
- ``scene.py``      the simulated parts: the peg, its holder, the fixture with the hole
- ``anomalies.py``  the simulated anomalies: what each does to the scene, and when

The names of ``task.py`` are importable from here.
"""
from .task import (
    CONTACT_SKILLS,
    GRIPPER,
    SKILLS,
    AssemblyConfig,
    AssemblyPoses,
    AssemblyWorld,
    above,
    build_assembly_task,
    skill_demonstrations,
    skill_goals,
    transfer_height,
)

__all__ = [
    "CONTACT_SKILLS", "GRIPPER", "SKILLS", "AssemblyConfig", "AssemblyPoses", "AssemblyWorld", "above",
    "build_assembly_task", "skill_demonstrations", "skill_goals", "transfer_height",
]
