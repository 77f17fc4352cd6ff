"""The end-state detector and the level watch (issue #5: anomalies that are a level or a
missing event, which a VAR model's per-sample scores cannot see)."""
import json

import numpy as np
import pytest

from smach_introspection.features.channel_sets import ChannelSetError, level_channels
from smach_introspection.introspection.detectors import (
    Detector, EndStateThreshold, Trace, make_detector)
from smach_introspection.introspection.introspector import LevelWatch, SkillIntrospector
from smach_introspection.models import StickyHDPHMM, StickyHDPVARHMM


def _trace(states):
    states = np.asarray(states)
    increment = np.where(states >= 0, -1.0, np.nan)
    return Trace(np.cumsum(np.nan_to_num(increment)), increment, states)


def test_end_state_flags_only_the_last_sample_of_an_execution_ending_elsewhere():
    nominal = [_trace([-1, 0, 0, 1, 1]) for _ in range(30)] + [_trace([-1, 0, 2, 2])]
    detector = EndStateThreshold().fit(nominal)
    np.testing.assert_allclose(detector.shares_, [0, 30 / 31, 1 / 31])
    assert not detector.flags(_trace([-1, 0, 1, 1])).any()
    assert not detector.flags(_trace([-1, 0, 1, 2])).any()       # rare, but seen (3 %)
    np.testing.assert_array_equal(detector.flags(_trace([-1, 1, 1, 0, 0])),
                                  [False, False, False, False, True])
    np.testing.assert_array_equal(detector.flags(_trace([-1, 1, 7, -1])),   # unknown state
                                  [False, False, True, False])
    assert not detector.flags(_trace([-1, -1])).any()              # never ready
    # online: no sample flags, finish() judges the end
    run = detector.start()
    steps = [run.update(0.0, -1.0, s) for s in (1, 1, 0)]
    assert not any(flag for flag, _, _ in steps)
    assert steps[-1][1:] == (0.0, 0.01)
    assert run.finish() == (True, 0.0, 0.01)
    run.reset()
    assert run.finish()[0] is False
    stricter = EndStateThreshold(false_alarm=0.05).fit(nominal)
    assert stricter.flags(_trace([-1, 0, 1, 2]))[-1]                # 3 % < 5 %


def test_end_state_round_trips_through_json():
    detector = make_detector("end_state", false_alarm=0.02).fit(
        [_trace([-1, 0, 1]), _trace([-1, 1, 1])])
    copy = Detector.from_dict(json.loads(json.dumps(detector.to_dict())))
    assert copy.to_dict() == detector.to_dict()
    trace = _trace([-1, 1, 0])
    np.testing.assert_array_equal(copy.flags(trace), detector.flags(trace))
    assert copy.flags(trace)[-1]


def _grasps(n, seed, closes_on_nothing=False):
    """A gripper-like skill: channel 0 moves (noise around a drift), channel 1 is the
    opening, which closes from 1 to where an object stops it (0.4 - 0.6) and stays there,
    or, with nothing in the hand, closes on to 0."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        length = int(rng.integers(90, 110))
        stop = 0.0 if closes_on_nothing else float(rng.uniform(0.4, 0.6))
        width = np.maximum(1.0 - 0.02 * np.maximum(np.arange(length) - 30, 0), stop)
        motion = np.cumsum(rng.normal(0.0, 0.05, length))
        out.append(np.column_stack([motion, width + rng.normal(0.0, 0.005, length)]))
    return out


@pytest.fixture(scope="module")
def watched():
    train = _grasps(30, 0)
    intro = SkillIntrospector(StickyHDPVARHMM(n_states=5, n_iter=60), {"gradient": {}},
                              random_state=0,
                              level=LevelWatch((1,), StickyHDPHMM(n_states=5, n_iter=60)))
    return intro.fit(train)


def test_the_level_watch_sees_fingers_closing_on_nothing(watched):
    assert watched.detector_names == ["gradient", "level.gradient", "level.end_state"]
    nominal, empty = _grasps(10, 1), _grasps(10, 2, closes_on_nothing=True)
    level_alarms = [watched.flags(s) for s in nominal]
    assert not any(f["level.gradient"].any() or f["level.end_state"].any()
                   for f in level_alarms)
    caught = [watched.flags(s) for s in empty]
    assert all(f["level.gradient"].any() or f["level.end_state"].any() for f in caught)
    # the VAR model alone misses them (seen: all 10): closing on goes as closing did
    assert sum(f["gradient"].any() for f in caught) <= 2
    assert watched.level_.model_.n_features_in_ == 1
    np.testing.assert_array_equal(watched.level_channels_, [1])


def test_the_monitor_follows_both_models_and_finish_gives_the_end_flag(watched):
    sequence = _grasps(1, 3, closes_on_nothing=True)[0]
    monitor = watched.monitor()
    steps = [monitor.step(x) for x in sequence]
    end = monitor.finish()
    offline = watched.flags(sequence)
    assert set(steps[-1].flags) == set(offline) == set(end)
    for name, flags in offline.items():
        online = np.array([s.flags[name] for s in steps])
        online[-1] |= end[name][0]
        np.testing.assert_array_equal(online, flags, err_msg=name)
    assert end["level.end_state"][0] == offline["level.end_state"][-1]
    monitor.reset()
    assert [monitor.step(x).flags for x in sequence] == [s.flags for s in steps]


def test_a_level_watch_is_saved_and_loaded_with_its_introspector(tmp_path, watched):
    path = watched.save(tmp_path / "pick")
    meta = json.loads(path.read_text())
    assert meta["level"] == {"introspector": "pick.level", "channels": [1]}
    assert (tmp_path / "pick.level.json").exists() and (tmp_path / "pick.level.model.json").exists()
    loaded = SkillIntrospector.load(tmp_path / "pick")
    sequence = _grasps(1, 4, closes_on_nothing=True)[0]
    expected = watched.flags(sequence)
    for name, flags in loaded.flags(sequence).items():
        np.testing.assert_array_equal(flags, expected[name], err_msg=name)
    for bad, message in [({"introspector": "pick.level", "channels": [5]}, "channel indices"),
                         ({"introspector": "pick.level", "channels": []}, "channel indices"),
                         ({"introspector": "../pick.level", "channels": [1]}, "not a file name"),
                         ({"introspector": "pick.level", "channels": [0, 1]}, "2 channels")]:
        path.write_text(json.dumps({**meta, "level": bad}))
        with pytest.raises(ValueError, match=message):
            SkillIntrospector.load(tmp_path / "pick")


def test_a_level_watch_checks_its_channels():
    with pytest.raises(ValueError, match="channel indices"):
        LevelWatch((), StickyHDPHMM())
    with pytest.raises(ValueError, match="at least one detector"):
        LevelWatch((0,), StickyHDPHMM(), detectors=())
    intro = SkillIntrospector(StickyHDPVARHMM(n_states=3, n_iter=5), {"gradient": {}},
                              level=LevelWatch((2,), StickyHDPHMM(n_states=3, n_iter=5)))
    with pytest.raises(ValueError, match=r"beyond the 2 features"):
        intro.fit(_grasps(4, 0))


def test_level_channels_none_auto_or_a_spec():
    names = ["wrench.force.x", "tactile.left.std", "tactile.right.std", "gripper.width"]
    assert level_channels("none", names) == ()
    assert level_channels("auto", names) == (1, 2, 3)
    assert level_channels("auto", ["wrench.force.x", "twist.linear.x"]) == ()
    assert level_channels("gripper", names) == (3,)
    with pytest.raises(ChannelSetError, match="sonar"):
        level_channels("sonar", names)


def test_a_skill_that_keeps_the_watched_channels_still_is_not_watched(caplog):
    caplog.set_level("INFO")
    rng = np.random.default_rng(5)
    still = [np.column_stack([s[:, 0], 1.0 + 1e-4 * rng.standard_normal(len(s))])
             for s in _grasps(6, 0)]                   # an open, empty hand throughout
    watch = LevelWatch((1,), StickyHDPHMM(n_states=3, n_iter=10))
    intro = SkillIntrospector(StickyHDPVARHMM(n_states=3, n_iter=10), {"gradient": {}},
                              level=watch).fit(still)
    assert intro.level_ is None and intro.detector_names == ["gradient"]
    assert intro.level_flags(still[0]) == {} and set(intro.flags(still[0])) == {"gradient"}
    assert set(intro.monitor().finish()) == {"gradient"}
    assert "keep channels [1] still" in caplog.text
    moving = SkillIntrospector(StickyHDPVARHMM(n_states=3, n_iter=10), {"gradient": {}},
                               level=watch).fit(_grasps(6, 0))
    assert moving.level_ is not None
    with pytest.raises(ValueError, match="min_spread"):
        LevelWatch((1,), StickyHDPHMM(), min_spread=-1.0)
