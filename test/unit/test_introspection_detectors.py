"""Detectors, calibrated skill introspectors and skill identification (issue #5)."""
import json

import numpy as np
import pytest

from smach_introspection.introspection.detectors import (
    DETECTORS, Detector, GradientThreshold, HiddenStateThreshold, LogLikelihoodThreshold,
    Trace, make_detector)
from smach_introspection.introspection.identification import (
    SkillIdentifier, score_identification, summarise)
from smach_introspection.introspection.introspector import SkillIntrospector
from smach_introspection.models import StickyHDPVARHMM
from smach_introspection.models.synthetic import SwitchingVAR

ALL = {name: {} for name in DETECTORS}


@pytest.fixture(scope="module")
def skills():
    """Three 'skills', each a different switching process, with train and test runs."""
    out = {}
    for i in range(3):
        process = SwitchingVAR.random(n_modes=2, n_features=4, seed=i, noise_scale=0.3)
        train, _ = process.sample_many(12, (150, 250), seed=7)
        test, _ = process.sample_many(5, 200, seed=8)
        intro = SkillIntrospector(StickyHDPVARHMM(n_states=5, n_iter=100), detectors=ALL,
                                  random_state=i).fit(train)
        out[f"skill{i}"] = (intro, train, test)
    return out


def _anomalous(sequence, start=120, stop=140, offset=1.5):
    out = sequence.copy()
    out[start:stop] += offset
    return out


def test_trace_is_what_the_online_filter_gives(skills):
    intro, _, test = skills["skill0"]
    trace = Trace.of(intro.model_, test[0])
    assert np.isnan(trace.loglik[0]) and trace.state[0] == -1      # VAR(1) waits one sample
    online = intro.model_.online_filter()
    steps = [online.step(s) for s in test[0]]
    np.testing.assert_array_equal(trace.loglik[1:], [s.loglik for s in steps[1:]])
    np.testing.assert_array_equal(trace.state[1:], [s.state for s in steps[1:]])
    np.testing.assert_allclose(np.nansum(trace.increment), intro.model_.score(test[0]))


def _traces(n=5, length=50, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        inc = rng.normal(1.0, 0.1, length + i)
        inc[0] = np.nan
        state = (np.arange(length + i) // 20) % 2
        state[0] = -1
        out.append(Trace(np.concatenate([[np.nan], np.cumsum(inc[1:])]), inc, state))
    return out


def test_gradient_threshold_is_the_books_outlier_rule():
    traces = _traces()
    values = np.concatenate([t.increment[1:] for t in traces])
    detector = GradientThreshold().fit(traces)
    expected = values.min() - (values.max() - values.min()) / 2
    assert detector.threshold_ == pytest.approx(expected)
    assert detector.update(0, expected - 1e-9, 0)[0] and not detector.update(0, expected + 1e-9, 0)[0]


def test_hidden_state_thresholds_are_per_state_with_a_default_for_unseen_states():
    traces = _traces()
    detector = HiddenStateThreshold().fit(traces)
    for k in (0, 1):
        values = np.concatenate([t.increment[t.state == k] for t in traces])
        assert detector.thresholds_[k] == pytest.approx(values.min() - np.ptp(values) / 2)
    assert detector.signal_and_threshold(0, 0.0, 0.0, 7)[1] == detector.default_


def test_loglik_threshold_follows_mean_minus_c_sigma_and_extends_past_the_longest_run():
    traces = _traces()
    detector = LogLikelihoodThreshold(c=2.0).fit(traces)
    stacked = np.array([t.loglik[:50] for t in traces])
    floor = np.std(np.concatenate([t.increment[1:] for t in traces]))
    t = 30
    expected = stacked[:, t].mean() - 2.0 * max(stacked[:, t].std(), floor)
    assert detector.threshold_at(t) == pytest.approx(expected)
    last = len(detector.mean_) - 1
    assert detector.threshold_at(last + 10) == pytest.approx(
        detector.threshold_at(last) + 10 * detector.slope_)
    assert 0.9 < detector.slope_ < 1.1                    # the nominal increments are ~1
    assert np.all(detector.std_ >= floor)                 # no tiny sigma at the start


def test_patience_needs_consecutive_samples_beyond_the_threshold():
    detector = GradientThreshold(patience=3).fit(_traces())
    low = detector.threshold_ - 1
    high = detector.threshold_ + 1
    verdicts = [detector.update(0, v, 0)[0] for v in (low, low, high, low, low, low)]
    assert verdicts == [False, False, False, False, False, True]
    with pytest.raises(ValueError, match="patience"):
        GradientThreshold(patience=0)


def test_not_ready_samples_are_never_flagged():
    detector = GradientThreshold().fit(_traces())
    assert detector.update(np.nan, -1e9, -1, ready=False)[0] is False


@pytest.mark.parametrize("name", sorted(DETECTORS))
def test_detectors_round_trip_through_json(name, skills):
    intro, _, test = skills["skill1"]
    detector = intro.detectors_[name]
    copy = Detector.from_dict(json.loads(json.dumps(detector.to_dict())))
    trace = Trace.of(intro.model_, _anomalous(test[0]))
    np.testing.assert_array_equal(copy.flags(trace), detector.flags(trace))


def test_unknown_detector_names_are_rejected():
    with pytest.raises(ValueError, match="unknown detection method 'magic'"):
        make_detector("magic")
    with pytest.raises(ValueError, match="unknown detector"):
        Detector.from_dict({"name": "magic"})
    with pytest.raises(ValueError, match="at least one nominal"):
        GradientThreshold().fit([])


@pytest.mark.parametrize("name", ["gradient", "hidden_state"])
def test_held_out_nominal_runs_pass_and_an_offset_is_caught_where_it_happens(skills, name):
    false_alarms, caught = 0, 0
    runs = 0
    for intro, _, test in skills.values():
        for sequence in test:
            runs += 1
            false_alarms += intro.flags(sequence)[name].any()
            flags = intro.flags(_anomalous(sequence))[name]
            caught += flags[120:150].any() and not flags[:120].any()
    assert false_alarms == 0
    assert caught >= 0.9 * runs


def test_thresholds_from_held_out_traces_are_looser_than_from_training_traces(skills):
    _, train, _ = skills["skill2"]
    held_out = SkillIntrospector(StickyHDPVARHMM(n_states=5, n_iter=100), {"gradient": {}},
                                 random_state=0).fit(train)
    trained = SkillIntrospector(StickyHDPVARHMM(n_states=5, n_iter=100), {"gradient": {}},
                                calibration_folds=0, random_state=0).fit(train)
    assert held_out.detectors_["gradient"].threshold_ < trained.detectors_["gradient"].threshold_
    assert len(held_out.calibration_traces_) == len(train)


def test_monitor_steps_match_the_offline_flags(skills):
    intro, _, test = skills["skill0"]
    sequence = _anomalous(test[1])
    monitor = intro.monitor()
    steps = [monitor.step(s) for s in sequence]
    offline = intro.flags(sequence)
    for name in DETECTORS:
        np.testing.assert_array_equal([s.flags[name] for s in steps], offline[name])
    assert not steps[0].ready and not steps[0].anomalous
    monitor.reset()
    again = [monitor.step(s) for s in sequence]
    assert [s.flags for s in again] == [s.flags for s in steps]


def test_introspector_save_and_load(tmp_path, skills):
    intro, _, test = skills["skill1"]
    path = intro.save(tmp_path / "pick")
    assert path.name == "pick.json" and (tmp_path / "pick.model.json").exists()
    loaded = SkillIntrospector.load(tmp_path / "pick")
    sequence = _anomalous(test[2])
    for name, flags in intro.flags(sequence).items():
        np.testing.assert_array_equal(loaded.flags(sequence)[name], flags)
    (tmp_path / "pick.json").write_text("{not json")
    with pytest.raises(ValueError, match="cannot read introspector"):
        SkillIntrospector.load(tmp_path / "pick")
    (tmp_path / "pick.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ValueError, match="not a smach_introspection.introspector file"):
        SkillIntrospector.load(tmp_path / "pick.json")


@pytest.mark.parametrize("method, smoothing", [("loglik", 0.0), ("gradient", 0.0),
                                               ("gradient", 0.8)])
def test_every_skill_is_identified(skills, method, smoothing):
    identifier = SkillIdentifier({k: v[0].model_ for k, v in skills.items()}, method,
                                 smoothing)
    results = [score_identification(skill, identifier.identify(sequence))
               for skill, (_, _, test) in skills.items() for sequence in test]
    summary = summarise(results)
    assert summary["accuracy"] == 1.0
    assert summary["reaction_percent"] < 10.0
    assert set(summary["per_skill"]) == set(skills)


def test_identification_waits_for_a_ready_model_and_checks_its_arguments(skills):
    identifier = SkillIdentifier({k: v[0].model_ for k, v in skills.items()})
    assert identifier.step(np.zeros(4)) is None          # VAR(1): nothing before one lag
    assert identifier.step(np.zeros(4)) in skills
    with pytest.raises(ValueError, match="method"):
        SkillIdentifier({k: v[0].model_ for k, v in skills.items()}, method="vote")
    with pytest.raises(ValueError, match="smoothing"):
        SkillIdentifier({k: v[0].model_ for k, v in skills.items()}, smoothing=1.0)


def test_reaction_time_is_when_the_identification_becomes_right_for_good():
    result = score_identification("b", [None, "a", "b", "a", "b", "b", "b", "b", "b", "b"])
    assert result.reaction == pytest.approx(40.0) and result.correct
    assert result.sample_accuracy == pytest.approx(0.7)
    assert score_identification("b", ["b"] * 4).reaction == 0.0
    assert not score_identification("b", ["b", "a"]).correct
