"""The recovery store (recovery/store.py): a taught behaviour written and read back as
it was, and descriptions it cannot trust refused with the file named."""
from __future__ import annotations

import json

import numpy as np
import pytest

from smach_introspection.dmp import CartesianDMP
from smach_introspection.recovery import (
    HumanInteractionPolicy,
    RecoveryStore,
    ReverseExecutionPolicy,
    TaskGraph,
    TaughtBehaviour,
)


def _taught():
    t = np.linspace(0.0, 1.0, 51)
    positions = np.stack([0.4 + 0.1 * t, np.zeros_like(t), 0.3 - 0.05 * t], axis=1)
    quaternions = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1))
    dmp = CartesianDMP().fit(t, positions, quaternions)
    return TaughtBehaviour("push_z", "REACH", "REACH_PUSH_Z", "reach_push_z", dmp,
                           np.array([0.01, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]), 1.0,
                           runs=[np.arange(12.0).reshape(6, 2), np.ones((7, 2))], trained_on=0,
                           where=[np.array([0.45, 0.0, 0.28])])


def _store(tmp_path):
    store = RecoveryStore(tmp_path)
    store.save_learning(TaskGraph.chain(["REACH", "BACK"]), ReverseExecutionPolicy(),
                        HumanInteractionPolicy())
    return store


def test_a_taught_behaviour_comes_back_as_it_was_written(tmp_path):
    store, taught = _store(tmp_path), _taught()
    assert store.load({"REACH", "BACK"}).taught == []
    store.save_taught(taught, None, files=True)
    meta = json.loads((tmp_path / "taught" / "reach_push_z.taught.json").read_text())
    assert (meta["format"], meta["version"], meta["runs"]) == (
        "smach_introspection.taught_behaviour", 2, "reach_push_z.runs.npz")
    (back, model), = store.load({"REACH", "BACK"}).taught
    assert model is None
    assert (back.label, back.behaviour, back.state, back.name, back.duration, back.trained_on) == (
        "push_z", "REACH", "REACH_PUSH_Z", "reach_push_z", 1.0, 0)
    np.testing.assert_array_equal(back.offset, taught.offset)
    np.testing.assert_array_equal(back.where[0], taught.where[0])
    assert [r.tolist() for r in back.runs] == [r.tolist() for r in taught.runs]
    assert back.dmp.to_dict() == taught.dmp.to_dict()


def test_a_store_with_nothing_learned_yet_is_empty(tmp_path):
    assert RecoveryStore(tmp_path / "new").load({"REACH"}) is None


@pytest.mark.parametrize("change, message", [
    ({"version": 1}, "version 1 is not supported"),
    ({"format": "something else"}, "not a smach_introspection.taught_behaviour file"),
    ({"behaviour": "JUGGLE"}, "behaviour 'JUGGLE' is not in this task"),
    ({"runs": "../elsewhere.npz"}, "bad file name"),
])
def test_a_description_it_cannot_trust_is_refused_with_its_file_named(tmp_path, change, message):
    store = _store(tmp_path)
    store.save_taught(_taught(), None, files=True)
    path = tmp_path / "taught" / "reach_push_z.taught.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **change}))
    with pytest.raises(ValueError, match=f"reach_push_z.taught.json: cannot load the taught behaviour .*{message}"):
        store.load({"REACH", "BACK"})
