"""Peg-in-hole assembly, a contact-rich task (a second example task beside kitting):

- ``task.py``       the state machine, its skills, goals and scripted demonstrations
                    (no simulator: it runs on any ``Robot`` and ``AssemblyWorld``)
- ``episode.py``    what an episode is (a peg), the re-entry hook, when a run is complete
- ``plugin.py``     the task as a ``TaskPlugin`` (``AssemblyTask``)
- ``scene.py``      its scene in the simulated cell (the peg, its holder, the fixture with
                    the hole) and the simulated world
- ``anomalies.py``  its own anomalies in simulation: the jam and the cable across the transfer
- ``sim.py``        the task in the simulated cell: which anomalies happen where, the
                    injector's numbers, ``AssemblySimulation``
- ``measure.py``    one simulated run measured (``bench/bench_assembly.py``)

The names of ``task.py`` are importable from here.
"""
from .task import (
    CONTACT_SKILLS,
    GRIPPER,
    SKILLS,
    AssemblyConfig,
    AssemblyPoses,
    AssemblyWorld,
    Locate,
    above,
    build_assembly_task,
    skill_demonstrations,
    skill_goals,
    transfer_height,
)

__all__ = [
    "CONTACT_SKILLS", "GRIPPER", "SKILLS", "AssemblyConfig", "AssemblyPoses", "AssemblyWorld", "Locate", "above",
    "build_assembly_task", "skill_demonstrations", "skill_goals", "transfer_height",
]
