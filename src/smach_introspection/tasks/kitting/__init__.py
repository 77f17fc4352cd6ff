"""The kitting task (book sections 4.6.3, 6.7.1), one example task among others:

- ``task.py``      the state machine, its skills, goals and scripted demonstrations
- ``episode.py``   what an episode is, the re-entry hook, when a run is complete
- ``plugin.py``    the task as a plug-in (``KittingTask``)
- ``scene.py``     its scene in the simulated cell (the box, the collection area, the
                   objects) and the simulated human's hand-overs
- ``anomalies.py`` its own anomaly in simulation: the raised lid (``wall_collision``)
- ``sim.py``       the task in the simulated cell: which anomalies happen where, the
                   injector's numbers, ``KittingSimulation``

The names of ``task.py`` are importable from here.
"""
from .task import (
    CARRY_TACTILE,
    GRIPPER,
    REENTRY_KEYS,
    REENTRY_RETRACT_ABOVE,
    REENTRY_TARGETS,
    SKILLS,
    CountPlaced,
    KittingConfig,
    KittingWorld,
    NextObject,
    above,
    build_kitting_task,
    kitting_reentry,
    skill_demonstrations,
    skill_goals,
    skill_path,
    transfer_top,
)

__all__ = [
    "CARRY_TACTILE", "GRIPPER", "REENTRY_KEYS", "REENTRY_RETRACT_ABOVE", "REENTRY_TARGETS", "SKILLS",
    "CountPlaced", "KittingConfig", "KittingWorld", "NextObject", "above", "build_kitting_task",
    "kitting_reentry", "skill_demonstrations",
    "skill_goals", "skill_path", "transfer_top",
]
