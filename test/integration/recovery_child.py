"""A task process for test_recovery_restart.py: the two-skill task of the kinematic arm
(test/unit/kinematic_arm.py) with a fixed obstacle in REACH's way, run again and again
by a RecoveryManager on a store, printing one JSON line per event. The test SIGKILLs it
mid-run and starts it again on the same store.

    python recovery_child.py MODELS STORE RUNS
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit"))

import smach_introspection.core as smach  # noqa: E402
from kinematic_arm import BACK_END, GOAL, KinematicArm, make_skill, line_dmp, START  # noqa: E402
from smach_introspection.introspection.model_store import load_bundle  # noqa: E402
from smach_introspection.recovery.manager import RecoveryManager  # noqa: E402
from smach_introspection.skills import LiveIntrospection, SampleTap  # noqa: E402

WALL_X, WALL_Y, WALL_Z = (0.48, 0.52), 0.08, 0.265


def wall(t, p):
    """A fixed obstacle high in REACH's straight way, which the hand slides under."""
    inside = WALL_X[0] <= p[0] <= WALL_X[1] and p[1] < WALL_Y and p[2] > WALL_Z
    return np.array([0.0, 0.0, 40.0]) if inside else np.zeros(3)


class Teacher:
    """Re-enter where it happened; demonstrate a way under the wall."""

    def choose_reentry(self, label, behaviour, candidates):
        say("asked", behaviour=behaviour, label=label)
        return behaviour

    def demonstrate(self, behaviour, label, start, goal):
        say("demonstration", behaviour=behaviour, label=label)
        via = [start.position, np.array([start.position[0], 0.0, 0.2]),
               np.array([goal.position[0], goal.position[1], 0.2]), goal.position]
        s = np.linspace(0.0, 1.0, 151)
        legs = np.clip(s * 3 - np.arange(3)[:, None], 0.0, 1.0)
        positions = via[0] + sum(legs[i][:, None] * (via[i + 1] - via[i]) for i in range(3))
        return 3.0 * s, positions, np.tile(goal.orientation, (len(s), 1))


def say(event: str, **fields) -> None:
    print(json.dumps({"event": event, **fields}), flush=True)


def main(models: str, store: str, runs: int) -> int:
    for run in range(runs):
        bundle = load_bundle(models)
        tap = SampleTap(KinematicArm(100 + run, wall))
        machine = smach.StateMachine(outcomes=["done", "failed"])
        with machine:
            smach.StateMachine.add("REACH", make_skill(tap, line_dmp(START, GOAL), "reach", GOAL),
                                   transitions={"succeeded": "BACK"})
            smach.StateMachine.add("BACK", make_skill(tap, line_dmp(GOAL, BACK_END), "back", BACK_END),
                                   transitions={"succeeded": "done"})
        manager = RecoveryManager(machine, LiveIntrospection(bundle, tap), Teacher(),
                                  store=store).install()
        say("installed", run=run, taught=sorted(t.state for t in manager.taught.values()))
        machine.register_transition_cb(
            lambda ud, states: say("entered", run=run, states=list(states)))
        outcome = machine.execute()
        say("finished", run=run, outcome=outcome,
            actions=[e.action for e in manager.events])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2], int(sys.argv[3])))
