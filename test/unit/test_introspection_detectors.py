"""Detectors, calibrated skill introspectors and skill identification (issue #5)."""
import json

import numpy as np
import pytest

from smach_introspection.introspection.detectors import (
    DETECTORS, MIN_EXTREME_TRACES, Detector, GradientThreshold, Gumbel, HiddenStateThreshold,
    LogLikelihoodDerivative, LogLikelihoodThreshold, Trace, make_detector)
from smach_introspection.introspection.identification import (
    SkillIdentifier, score_identification, summarise)
from smach_introspection.introspection.introspector import SkillIntrospector
from smach_introspection.models import StickyHDPVARHMM
from smach_introspection.models.synthetic import SwitchingVAR

ALL = {name: {} for name in DETECTORS}
#: the detectors that judge samples (end_state judges how an execution ends)
PER_SAMPLE = sorted(set(DETECTORS) - {"end_state"})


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
    detector = GradientThreshold(rule="book", settle=0).fit(traces)
    expected = values.min() - (values.max() - values.min()) / 2
    assert detector.threshold_ == pytest.approx(expected)
    run = detector.start()
    assert run.update(0, expected - 1e-9, 0)[0] and not run.update(0, expected + 1e-9, 0)[0]


def test_hidden_state_thresholds_are_per_state_with_a_default_for_unseen_states():
    traces = _traces()
    detector = HiddenStateThreshold(rule="book").fit(traces)
    for k in (0, 1):
        values = np.concatenate([t.increment[t.state == k] for t in traces])
        assert detector.thresholds_[k] == pytest.approx(values.min() - np.ptp(values) / 2)
    assert detector.signal_and_threshold(0, 0.0, 0.0, 7)[1] == detector.default_


def test_loglik_threshold_follows_mean_minus_c_sigma_and_extends_past_the_longest_run():
    traces = _traces()
    detector = LogLikelihoodThreshold(c=2.0).fit(traces)        # a given c: either rule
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
    run = detector.start()
    verdicts = [run.update(0, v, 0)[0] for v in (low, low, high, low, low, low)]
    assert verdicts == [False, False, False, False, False, True]
    with pytest.raises(ValueError, match="patience"):
        GradientThreshold(patience=0)


def test_not_ready_samples_are_never_flagged():
    detector = GradientThreshold().fit(_traces())
    assert detector.start().update(np.nan, -1e9, -1, ready=False)[0] is False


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
    book = {"gradient": {"rule": "book"}}
    held_out = SkillIntrospector(StickyHDPVARHMM(n_states=5, n_iter=100), book,
                                 random_state=0).fit(train)
    trained = SkillIntrospector(StickyHDPVARHMM(n_states=5, n_iter=100), book,
                                calibration_folds=0, random_state=0).fit(train)
    assert held_out.detectors_["gradient"].threshold_ < trained.detectors_["gradient"].threshold_
    # extreme rule: the typical per-execution minimum is lower too (the 1 % quantile of 12
    # executions is mostly noise)
    typical = [GradientThreshold().fit(i.calibration_traces_).gumbel_.location
               for i in (held_out, trained)]
    assert typical[0] < typical[1]
    assert len(held_out.calibration_traces_) == len(train)


def test_monitor_steps_match_the_offline_flags(skills):
    intro, _, test = skills["skill0"]
    sequence = _anomalous(test[1])
    monitor = intro.monitor()
    steps = [monitor.step(s) for s in sequence]
    end = monitor.finish()
    offline = intro.flags(sequence)
    for name in DETECTORS:
        online = np.array([s.flags[name] for s in steps])
        online[-1] |= end[name][0]
        np.testing.assert_array_equal(online, offline[name])
        assert name == "end_state" or end[name][0] is False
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


# --- the extreme-value rule -------------------------------------------------------------

def _nominal(rng, n, length=80, outlier=None):
    """Traces like those of a well-specified Gaussian model: dL = -chi2_3 / 2, scaled and
    shifted per state (two states, blocks of 15 samples). ``outlier``: one sample of
    that value in the first trace."""
    out = []
    for i in range(n):
        state = (np.arange(length) // 15) % 2
        x = rng.standard_normal((length, 3))
        inc = -0.5 * (x ** 2).sum(axis=1) * np.where(state == 0, 1.0, 2.0) + state
        if outlier is not None and i == 0:
            inc[length // 2] = outlier
        inc[0], state[0] = np.nan, -1
        out.append(Trace(np.concatenate([[np.nan], np.cumsum(inc[1:])]), inc, state))
    return out


def _with_drop(trace, start=40, stop=44, drop=-30.0):
    inc = trace.increment.copy()
    inc[start:stop] = drop
    return Trace(np.concatenate([[np.nan], np.cumsum(inc[1:])]), inc, trace.state)


def test_gumbel_fit_recovers_location_and_scale_and_its_quantiles():
    rng = np.random.default_rng(0)
    maxima = rng.gumbel(5.0, 2.0, 20000)
    fit = Gumbel.fit(maxima, "max")
    assert fit.location == pytest.approx(5.0, abs=0.05)
    assert fit.scale == pytest.approx(2.0, rel=0.03)
    assert np.mean(maxima > fit.quantile(0.01)) == pytest.approx(0.01, abs=0.002)
    minima = Gumbel.fit(-maxima, "min")
    assert minima.location == pytest.approx(-fit.location)
    assert minima.quantile(0.01) == pytest.approx(-fit.quantile(0.01))
    assert Gumbel.fit([1.0, np.nan, np.inf], "max") is None          # < 3 finite values
    spread = Gumbel.fit([1.0, 1.0, 1.0, 1.0, 2.0], "min")            # IQR 0: moment scale
    assert spread.scale > 0 and spread.quantile(0.01) < 1.0
    same = Gumbel.fit([1.0] * 5, "min")                              # no spread at all
    assert 0 < same.scale < 1e-6 and same.quantile(0.01) < 1.0


@pytest.mark.parametrize("name", ["gradient", "hidden_state", "loglik_derivative"])
def test_one_outlier_in_calibration_blinds_the_book_rule_but_not_the_extreme_rule(name):
    calibration = _nominal(np.random.default_rng(1), 40, outlier=-400.0)
    fresh = _nominal(np.random.default_rng(2), 20)
    book = make_detector(name, rule="book").fit(calibration)
    extreme = make_detector(name).fit(calibration)
    assert not any(extreme.flags(t).any() for t in fresh)
    caught = [extreme.flags(_with_drop(t))[40:44].any() for t in fresh]
    assert all(caught)
    assert not any(book.flags(_with_drop(t)).any() for t in fresh)


@pytest.mark.parametrize("name", PER_SAMPLE)
def test_fresh_nominal_executions_are_flagged_at_about_the_target_rate(name):
    """200 calibration executions: the realised rate of the fitted 5 % quantile varies
    between about 2 and 10 % from draw to draw (seen over seeds), hence the factor 2."""
    calibration = _nominal(np.random.default_rng(3), 200)
    fresh = _nominal(np.random.default_rng(4), 1000)
    detector = make_detector(name, false_alarm=0.05).fit(calibration)
    rate = np.mean([detector.flags(t).any() for t in fresh])
    assert 0.025 <= rate <= 0.1
    tighter = make_detector(name, false_alarm=0.005).fit(calibration)
    assert np.mean([tighter.flags(t).any() for t in fresh]) < rate


def test_loglik_c_is_calibrated_unless_given():
    calibration = _nominal(np.random.default_rng(5), 50)
    assert LogLikelihoodThreshold(rule="book").fit(calibration).c_ == 3.0
    calibrated = LogLikelihoodThreshold().fit(calibration)
    assert calibrated.gumbel_ is not None and calibrated.c_ != 3.0
    assert LogLikelihoodThreshold(c=0.0).fit(calibration).c_ == 0.0      # mu(t) itself
    derivative = LogLikelihoodDerivative().fit(calibration)
    assert derivative.c_ == calibrated.c_ and derivative.c_gumbel_ == calibrated.gumbel_


def test_patience_is_calibrated_as_consecutive_samples():
    calibration = _nominal(np.random.default_rng(6), 100)
    single, triple = GradientThreshold().fit(calibration), GradientThreshold(patience=3)
    assert triple.fit(calibration).threshold_ > single.threshold_    # 3 in a row: rarer


@pytest.mark.parametrize("name", PER_SAMPLE)
def test_with_one_or_two_executions_the_extreme_rule_falls_back_to_the_book_rule(name):
    calibration = _nominal(np.random.default_rng(7), MIN_EXTREME_TRACES - 1)
    fallback = make_detector(name).fit(calibration)
    book = make_detector(name, rule="book").fit(calibration)
    assert fallback.fallback_ and fallback.gumbel_ is None and not book.fallback_
    trace = _with_drop(_nominal(np.random.default_rng(8), 1)[0])
    np.testing.assert_array_equal(fallback.flags(trace), book.flags(trace))
    assert fallback.to_dict()["fallback"] is True


def test_non_finite_extremes_and_constant_increments_give_finite_thresholds():
    calibration = _nominal(np.random.default_rng(9), 30)
    calibration[0].increment[10] = -np.inf                 # one execution the model rejects
    assert np.isfinite(GradientThreshold().fit(calibration).threshold_)
    assert np.isfinite(HiddenStateThreshold().fit(calibration).thresholds_).all()
    state = np.r_[-1, np.zeros(29, dtype=np.int64)]
    flat = [Trace(np.r_[np.nan, np.arange(1.0, 30.0)], np.r_[np.nan, np.ones(29)], state)
            for _ in range(5)]
    for name in ("gradient", "hidden_state"):
        detector = make_detector(name, settle=0).fit(flat)
        assert not detector.flags(flat[0]).any()
        assert detector.start().update(0.0, 0.9, 0)[0]


@pytest.mark.parametrize("name", PER_SAMPLE)
def test_extreme_rule_round_trips_with_its_fitted_values(name):
    detector = make_detector(name, false_alarm=0.02, patience=2).fit(
        _nominal(np.random.default_rng(10), 30))
    data = json.loads(json.dumps(detector.to_dict()))
    assert data["rule"] == "extreme" and data["false_alarm"] == 0.02
    assert data["gumbel"]["executions"] == 30 and data["fallback"] is False
    copy = Detector.from_dict(data)
    assert copy.to_dict() == detector.to_dict()
    trace = _with_drop(_nominal(np.random.default_rng(11), 1)[0], drop=-6.0)
    np.testing.assert_array_equal(copy.flags(trace), detector.flags(trace))


OLD_DICTS = {       # as saved before the extreme rule: no rule, false_alarm, gumbel, c_fixed
    "gradient": {"name": "gradient", "patience": 1, "threshold": -5.0},
    "hidden_state": {"name": "hidden_state", "patience": 2, "thresholds": [-4.0, -6.0],
                     "default": -6.0},
    "loglik": {"name": "loglik", "patience": 1, "c": 3.0, "tail": 20, "mean": [0.0, -1.0],
               "std": [1.0, 1.0], "slope": -1.0},
    "loglik_derivative": {"name": "loglik_derivative", "patience": 1, "c": 2.0, "tail": 20,
                          "mean": [0.0, -1.0], "std": [1.0, 1.0], "slope": -1.0,
                          "derivative_threshold": -4.0},
}


@pytest.mark.parametrize("name", sorted(OLD_DICTS))
def test_dicts_saved_before_the_extreme_rule_restore_as_the_book_rule(name):
    detector = Detector.from_dict(OLD_DICTS[name])
    assert detector.rule == "book" and detector.gumbel_ is None and not detector.fallback_
    assert detector.settle == 0                   # they judged every ready sample
    if name.startswith("loglik"):
        c = OLD_DICTS[name]["c"]
        assert detector.c == detector.c_ == c
        assert detector.threshold_at(3) == pytest.approx(-1.0 - 2.0 - c)
    refit = make_detector(name, **Detector._params(detector.to_dict())).fit(_traces())
    assert refit.rule == "book" and refit.gumbel_ is None


@pytest.mark.parametrize("name", sorted(DETECTORS))
def test_bad_arguments_and_traces_are_rejected_clearly(name):
    with pytest.raises(ValueError, match="at least one nominal execution"):
        make_detector(name).fit([])
    not_ready = Trace(np.full(5, np.nan), np.full(5, np.nan), np.full(5, -1))
    with pytest.raises(ValueError, match="no sample where the model is ready"):
        make_detector(name).fit([not_ready])
    for bad in (0.0, 1.0, -0.1, 1.5, float("nan"), "often", None):
        with pytest.raises(ValueError, match=r"false_alarm must be a probability in \(0, 1\)"):
            make_detector(name, false_alarm=bad)
    with pytest.raises(ValueError, match="unknown threshold rule 'strict' .*book, extreme"):
        make_detector(name, rule="strict")


def test_calibration_folds_keep_groups_together(caplog):
    from smach_introspection.introspection.introspector import _calibration_parts

    groups = np.array(["a", "a", "b", "b", "b", "c", "d", "d"])
    order = np.random.default_rng(0).permutation(len(groups))
    parts = _calibration_parts(order, groups, 3, np.random.default_rng(1))
    assert sorted(np.concatenate(parts).tolist()) == list(range(8))
    held = [set(groups[p]) for p in parts]
    assert all(not (a & b) for i, a in enumerate(held) for b in held[i + 1:])   # no group split
    few = _calibration_parts(order, np.array(["a"] * 4 + ["b"] * 4), 3, np.random.default_rng(1))
    assert len(few) == 3 and "2 groups for 3 calibration folds" in caplog.text
    sequences = [np.random.default_rng(i).normal(size=(30, 2)) for i in range(6)]
    with pytest.raises(ValueError, match="one label per execution"):
        SkillIntrospector(StickyHDPVARHMM(n_states=3, n_iter=5)).fit(sequences, groups=["a"] * 5)


def test_calibration_traces_score_held_out_but_number_states_as_the_final_model():
    process = SwitchingVAR.random(n_modes=2, n_features=3, seed=4, noise_scale=0.3)
    sequences = [process.sample_many(1, 120 + i, seed=20 + i)[0][0] for i in range(6)]
    intro = SkillIntrospector(StickyHDPVARHMM(n_states=4, n_iter=30), {"hidden_state": {}},
                              random_state=0).fit(sequences)
    by_length = {len(s): s for s in sequences}
    assert sorted(len(t.state) for t in intro.calibration_traces_) == sorted(by_length)
    for trace in intro.calibration_traces_:
        final = Trace.of(intro.model_, by_length[len(trace.state)])
        np.testing.assert_array_equal(trace.state, final.state)
        assert not np.allclose(trace.loglik[1:], final.loglik[1:])   # another fit's scores


@pytest.mark.parametrize("name", PER_SAMPLE)
def test_the_first_ready_sample_of_an_execution_is_neither_flagged_nor_calibrated_on(name):
    def handed_over(trace):                    # a hand-over jolt at the first ready sample
        first = int(np.flatnonzero(trace.state >= 0)[0])
        return _with_drop(trace, start=first, stop=first + 1, drop=-400.0)

    calibration = _nominal(np.random.default_rng(12), 40)
    fresh = [_with_drop(t) for t in _nominal(np.random.default_rng(13), 20)]  # real drops
    settled = make_detector(name).fit([handed_over(t) for t in calibration])
    clean = make_detector(name).fit(calibration)
    assert settled.settle == 1
    for trace in fresh:                        # as if the jolts had never been there
        np.testing.assert_array_equal(settled.flags(handed_over(trace)), clean.flags(trace))
    if name != "loglik":                       # (the cumulative L hardly moves by 4 samples)
        assert sum(settled.flags(t)[40:44].any() for t in fresh) >= 18
    if name in ("gradient", "hidden_state"):   # judged, the jolts loosen the threshold
        every = make_detector(name, settle=0).fit([handed_over(t) for t in calibration])
        assert sum(every.flags(t)[40:44].any() for t in fresh) < 18
    with pytest.raises(ValueError, match="settle must be an integer >= 0"):
        make_detector(name, settle=-1)


@pytest.mark.parametrize("name", sorted(DETECTORS))
def test_runs_of_one_fitted_detector_are_independent_and_leave_it_unchanged(name):
    traces = _traces()
    detector = make_detector(name).fit(traces)
    saved = detector.to_dict()
    trace = traces[0]
    first, second = detector.start(), detector.start()
    for t in range(len(trace.loglik)):
        ready = bool(trace.state[t] >= 0)
        step = (trace.loglik[t], trace.increment[t], int(trace.state[t]), ready)
        a = first.update(*step)
        if t % 2 == 0:       # the second run lags: interleaved steps must not mix state
            continue
        second.update(*step)
    assert detector.to_dict() == saved
    fresh = detector.start()
    replay = [fresh.update(trace.loglik[t], trace.increment[t], int(trace.state[t]),
                           bool(trace.state[t] >= 0)) for t in range(len(trace.loglik))]
    assert np.allclose([r[1] for r in replay][-1:], [a[1]], equal_nan=True)
    assert fresh.finish() == first.finish()
