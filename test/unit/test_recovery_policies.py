"""Reverse execution (book 6.5, eq. 6.2-6.3) and human interaction (6.6) policies
(``recovery/policies.py``)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from smach_introspection.recovery import (
    HumanInteractionPolicy,
    PolicyError,
    ReverseExecutionPolicy,
    policies_from_dict,
    policies_to_dict,
)

DONE = ("pre_pick", "pick", "lift")   # the behaviours executed so far, lift interrupted
HCWO = "human_collision_with_object"


def test_theta_is_the_dirichlet_posterior_mean_of_the_counts():
    policy = ReverseExecutionPolicy(alpha=0.5, min_counts=3)
    np.testing.assert_allclose(policy.probabilities(HCWO, "lift", DONE), [1 / 3] * 3)
    for chosen in ("pick", "pick", "lift"):
        policy.learn(HCWO, "lift", chosen)
    # (N_k + alpha) / (N + K alpha) with N = (0, 2, 1), K = 3
    np.testing.assert_allclose(policy.probabilities(HCWO, "lift", DONE),
                               np.array([0.5, 2.5, 1.5]) / 4.5)
    # the current behaviour is always a candidate, and duplicates count once
    np.testing.assert_allclose(policy.probabilities(HCWO, "lift", ["pick", "pick"]),
                               np.array([2.5, 1.5]) / 4.0)
    # counts are per (anomaly, behaviour)
    np.testing.assert_allclose(policy.probabilities("object_slip", "lift", DONE), [1 / 3] * 3)


def test_ask_the_human_while_counts_are_few_then_act():
    policy = ReverseExecutionPolicy(min_counts=2)
    first = policy.decide(HCWO, "lift", DONE)
    assert first.action == "ask" and first.counts == 0
    assert first.behaviour == "lift"            # a tie: the latest candidate
    policy.learn(HCWO, "lift", "pick")
    assert policy.decide(HCWO, "lift", DONE).action == "ask"
    policy.learn(HCWO, "lift", "pick")
    decision = policy.decide(HCWO, "lift", DONE)
    assert (decision.action, decision.behaviour, decision.counts) == ("act", "pick", 2)
    assert decision.candidates == DONE and sum(decision.probabilities) == pytest.approx(1.0)
    # the robot's own successes keep teaching it
    for _ in range(3):
        policy.learn(HCWO, "lift", "pre_pick")
    assert policy.decide(HCWO, "lift", DONE).behaviour == "pre_pick"
    assert policy.table() == [{"label": HCWO, "behaviour": "lift",
                               "counts": {"pick": 2, "pre_pick": 3},
                               "probabilities": {"pick": round(2.5 / 6.5, 4),
                                                 "pre_pick": round(3.5 / 6.5, 4),
                                                 "lift": round(0.5 / 6.5, 4)}}]


def test_persistent_after_two_reverse_attempts_and_reset_when_passed():
    human = HumanInteractionPolicy()
    assert not human.needs_demonstration("wall_collision", "pre_place")
    assert human.reversed("wall_collision", "pre_place") == 1
    assert not human.needs_demonstration("wall_collision", "pre_place")
    human.reversed("wall_collision", "pre_place")
    assert human.needs_demonstration("wall_collision", "pre_place")
    assert not human.needs_demonstration("wall_collision", "place")
    assert not human.needs_demonstration("tool_collision", "pre_place")
    human.passed("pre_place")
    assert not human.needs_demonstration("wall_collision", "pre_place")


def test_bad_settings_and_documents_are_refused():
    for kwargs, message in (({"alpha": 0.0}, "alpha"), ({"min_counts": -1}, "min_counts"),
                            ({"min_counts": True}, "min_counts")):
        with pytest.raises(PolicyError, match=message):
            ReverseExecutionPolicy(**kwargs)
    with pytest.raises(PolicyError, match="max_reverse_attempts"):
        HumanInteractionPolicy(0)
    with pytest.raises(PolicyError, match="needs a label"):
        ReverseExecutionPolicy().learn("", "lift", "pick")


def test_json_round_trip_and_corrupt_documents():
    reverse, human = ReverseExecutionPolicy(alpha=1.0), HumanInteractionPolicy(3)
    reverse.learn(HCWO, "lift", "pick")
    human.reversed("wall_collision", "pre_place")
    text = json.dumps(policies_to_dict(reverse, human))
    again_reverse, again_human = policies_from_dict(json.loads(text))
    assert (again_reverse, again_human) == (reverse, human)
    data = json.loads(text)
    for broken, message in (({**data, "format": "x"}, "not a"), ({**data, "version": 2}, "version 2"),
                            ({**data, "reverse": {"alpha": 1.0}}, "reverse policy: malformed"),
                            ({**data, "human": {**data["human"], "attempts": [["a", "b", -2]]}},
                             "human interaction policy: malformed")):
        with pytest.raises(PolicyError, match=message):
            policies_from_dict(broken)
