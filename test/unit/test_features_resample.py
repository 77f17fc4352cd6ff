"""Resampling and synchronising streams onto a fixed-rate grid, offline and online."""
from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from smach_introspection.features.resample import (
    ResampleError, StreamSynchronizer, resample, synchronise)


def jittered(rate, t0, t1, rng, jitter=0.4):
    """Stamps at ``rate`` from t0 to t1, each late by up to ``jitter`` of a period."""
    base = np.arange(t0, t1, 1.0 / rate)
    return base + rng.uniform(0, jitter / rate, len(base))


def f_a(t):
    t = np.atleast_1d(t)
    return np.column_stack([np.sin(3 * t), np.cos(2 * t), t])


def f_b(t):
    t = np.atleast_1d(t)
    return np.column_stack([t ** 2, np.exp(-t)])


def arrivals(stamps, latency, rng):
    """Arrival times: each stamp plus a random latency, FIFO within the stream."""
    return np.maximum.accumulate(stamps + rng.uniform(0, latency, len(stamps)))


def interleave(streams, rng, latency=0.03):
    """{name: (stamps, values)} -> messages (name, stamp, vector) in arrival order."""
    msgs = []
    for name, (stamps, values) in streams.items():
        for arrival, stamp, vector in zip(arrivals(stamps, latency, rng), stamps, values):
            msgs.append((arrival, name, stamp, vector))
    msgs.sort(key=lambda m: m[0])
    return [m[1:] for m in msgs]


def run(sync, msgs):
    for name, stamp, vector in msgs:
        sync.push(name, stamp, vector)
    out = sync.drain()
    return np.array([t for t, _ in out]), np.array([v for _, v in out])


# ------------------------------------------------------------------------ offline


def test_resample_known_function_within_linear_interpolation_bound():
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0.0, 2.0, 3000))
    t = np.unique(np.concatenate([[0.0], t, [2.0]]))
    result = resample(t, np.sin(2 * np.pi * t), 100)
    assert result.values.ndim == 1  # 1-D in, 1-D out
    np.testing.assert_allclose(result.times, np.arange(201) / 100, atol=1e-12)
    h = np.max(np.diff(t))
    bound = h ** 2 / 8 * (2 * np.pi) ** 2  # |f''| <= (2 pi)^2
    error = np.abs(result.values - np.sin(2 * np.pi * result.times))
    assert error.max() <= bound
    assert error.max() > 0  # it did interpolate (not sample an exact grid)
    assert (result.duplicates, result.nonfinite, result.gap_samples) == (0, 0, 0)


def test_resample_multichannel_exact_for_linear_signals_and_start_stop():
    t = np.array([0.0, 0.013, 0.05, 0.051, 0.2, 0.33])
    values = np.column_stack([2 * t + 1, -t])
    result = resample(t, values, 10, start=0.03, stop=0.33)
    np.testing.assert_allclose(result.times, [0.03, 0.13, 0.23, 0.33])
    np.testing.assert_allclose(result.values, np.column_stack([2 * result.times + 1, -result.times]))


def test_resample_grid_keeps_the_last_sample_of_noisy_epoch_stamps():
    # 10 Hz epoch stamps as in the Baxter recordings: (stop - start) * rate is 9.99999...
    t = 1526716120.58 + np.arange(11) / 10
    result = resample(t, np.arange(11.0), 10)
    assert len(result.times) == 11
    np.testing.assert_allclose(result.values, np.arange(11.0), atol=1e-5)


def test_resample_rejects_decreasing_times_naming_the_sample():
    with pytest.raises(ResampleError, match=r"sample 3 at 0\.1 comes after 0\.3"):
        resample([0.0, 0.2, 0.3, 0.1], [1, 2, 3, 4], 10)


def test_resample_drops_duplicates_keeping_the_first_and_nonfinite_rows():
    t = [0.0, 0.1, 0.1, 0.2, np.nan, 0.3]
    v = [0.0, 1.0, 99.0, 2.0, 5.0, np.inf]
    result = resample(t, v, 10)
    assert (result.duplicates, result.nonfinite) == (1, 2)
    np.testing.assert_allclose(result.times, [0.0, 0.1, 0.2])
    np.testing.assert_allclose(result.values, [0.0, 1.0, 2.0])


def test_resample_does_not_extrapolate_and_checks_its_arguments():
    t, v = np.arange(5) / 10, np.arange(5.0)
    with pytest.raises(ResampleError, match="does not extrapolate"):
        resample(t, v, 10, start=-0.1)
    with pytest.raises(ResampleError, match="does not extrapolate"):
        resample(t, v, 10, stop=0.5)
    with pytest.raises(ResampleError, match="rate_hz"):
        resample(t, v, 0)
    with pytest.raises(ResampleError, match="method"):
        resample(t, v, 10, method="cubic")
    with pytest.raises(ResampleError, match="one row per time"):
        resample(t, v[:4], 10)
    with pytest.raises(ResampleError, match="no finite samples"):
        resample([np.nan], [1.0], 10)


def test_gaps_are_interpolated_unless_max_gap_marks_them_nan():
    t = np.array([0.0, 0.1, 0.2, 0.7, 0.8])
    v = np.array([0.0, 1.0, 2.0, 7.0, 8.0])
    across = resample(t, v, 10)
    np.testing.assert_allclose(across.values, np.arange(9.0))  # linear across the gap
    marked = resample(t, v, 10, max_gap=0.25)
    assert marked.gap_samples == 4  # 0.3 .. 0.6 lie strictly inside the 0.5 s gap
    assert np.isnan(marked.values[3:7]).all()
    np.testing.assert_allclose(marked.values[[0, 1, 2, 7, 8]], [0, 1, 2, 7, 8])


def test_hold_keeps_the_last_sample_at_or_before():
    t = np.array([0.0, 0.25, 0.5])
    v = np.array([1.0, 2.0, 3.0])
    result = resample(t, v, 10, method="hold")
    np.testing.assert_allclose(result.values, [1, 1, 1, 2, 2, 3])


def test_synchronise_streams_with_different_rates_over_the_common_span():
    rng = np.random.default_rng(1)
    ta, tb = jittered(1000, 0.0, 2.0, rng), jittered(30, 0.2, 1.5, rng)
    sync = synchronise({"a": (ta, f_a(ta)), "b": (tb, f_b(tb))}, 100)
    assert sync.times[0] == pytest.approx(max(ta[0], tb[0]))
    assert sync.times[-1] <= min(ta[-1], tb[-1]) and sync.times[-1] > min(ta[-1], tb[-1]) - 0.01
    np.testing.assert_allclose(np.diff(sync.times), 0.01, atol=1e-12)
    assert sync.stack().shape == (len(sync.times), 5)
    np.testing.assert_allclose(sync.values["a"], f_a(sync.times), atol=2e-6)
    np.testing.assert_allclose(sync.values["b"], f_b(sync.times), atol=2e-3)
    with pytest.raises(ResampleError, match="do not overlap"):
        synchronise({"a": ([0.0, 1.0], [0, 1]), "b": ([2.0, 3.0], [0, 1])}, 10)


# ------------------------------------------------------------------------- online


def test_online_equals_offline_for_interleaved_jittered_streams():
    rng = np.random.default_rng(2)
    ta, tb = jittered(250, 0.003, 3.0, rng), jittered(30, 0.01, 3.0, rng)
    msgs = interleave({"a": (ta, f_a(ta)), "b": (tb, f_b(tb))}, rng, latency=0.05)
    # the two streams really are interleaved out of stamp order
    stamps = [m[1] for m in msgs]
    assert any(later < earlier for earlier, later in zip(stamps, stamps[1:]))
    sync = StreamSynchronizer({"a": 3, "b": 2}, 100, stale_after=0.2)
    times, values = run(sync, msgs)
    assert len(times) > 280 and sync.n_stale_events == 0 and sync.n_skipped == 0
    np.testing.assert_allclose(np.diff(times), 0.01, atol=1e-9)
    np.testing.assert_allclose(times * 100, np.round(times * 100), atol=1e-6)  # absolute grid
    offline = synchronise({"a": (ta, f_a(ta)), "b": (tb, f_b(tb))}, 100,
                          start=times[0], stop=times[-1])
    assert len(offline.times) == len(times)
    np.testing.assert_allclose(values, offline.stack(), rtol=0, atol=1e-12)
    assert sync.layout == {"a": slice(0, 3), "b": slice(3, 5)}


def test_online_hold_equals_offline_hold_and_callback_gets_the_samples():
    rng = np.random.default_rng(3)
    ta, tb = jittered(120, 0.0, 1.0, rng), jittered(20, 0.0, 1.0, rng)
    msgs = interleave({"a": (ta, f_a(ta)), "b": (tb, f_b(tb))}, rng)
    got = []
    sync = StreamSynchronizer({"a": 3, "b": 2}, 50, stale_after=0.3, method="hold",
                              on_sample=lambda t, v: got.append((t, v.copy())))
    counts = [sync.push(*m) for m in msgs]
    assert sum(counts) == len(got) > 30 and sync.drain() == []
    times = np.array([t for t, _ in got])
    offline = synchronise({"a": (ta, f_a(ta)), "b": (tb, f_b(tb))}, 50, start=times[0],
                          stop=times[-1], method="hold")
    np.testing.assert_array_equal(np.array([v for _, v in got]), offline.stack())


def test_a_silent_stream_is_stale_samples_are_dropped_not_invented(caplog):
    rate, stale = 100, 0.1
    sync = StreamSynchronizer({"a": 1, "b": 1}, rate, stale_after=stale)
    ta = np.arange(0, 300) * 0.004  # 250 Hz for 1.2 s
    tb = np.concatenate([np.arange(0, 0.4, 0.01), np.arange(0.9, 1.2, 0.01)])  # silent 0.4 .. 0.9
    msgs = sorted([(t, "a", t, [t]) for t in ta] + [(t + 0.002, "b", t, [-t]) for t in tb])
    with caplog.at_level(logging.WARNING, logger="smach_introspection.features.resample"):
        times, values = run(sync, [m[1:] for m in msgs])
    assert sync.n_stale_events == 1 and len(sync.events) == 1
    event = sync.events[0]
    assert event.stream == "b" and event.last_stamp == pytest.approx(tb[39])
    assert event.detected_at == pytest.approx(tb[39] + stale, abs=0.005)
    assert sum("stale" in r.getMessage() for r in caplog.records) == 1
    # nothing emitted strictly inside b's gap, and emission resumed after it
    assert not np.any((times > tb[39] + 1e-9) & (times < 0.9 - 1e-9))
    assert times[-1] > 1.1
    gap_grid = int(round((0.9 - tb[39]) * rate)) - 1  # grid points strictly inside
    assert sync.stale_samples == gap_grid
    # what was emitted is exact (linear signals)
    np.testing.assert_allclose(values[:, 0], times, atol=1e-12)
    np.testing.assert_allclose(values[:, 1], -times, atol=1e-12)
    assert sync.stale_streams == []  # b came back


def test_repeated_outages_are_all_counted_and_only_the_first_of_a_stream_is_warned(caplog):
    sync = StreamSynchronizer({"a": 1, "b": 1}, 100, stale_after=0.1)
    ta = np.arange(0, 500) * 0.004                       # 2 s at 250 Hz
    tb = np.array([t for t in np.arange(0, 2, 0.01) if (t % 0.5) < 0.2])   # silent 0.3 s of every 0.5
    msgs = sorted([(t, "a", t, [t]) for t in ta] + [(t + 0.002, "b", t, [-t]) for t in tb])
    with caplog.at_level(logging.DEBUG, logger="smach_introspection.features.resample"):
        run(sync, [m[1:] for m in msgs])
    assert sync.n_stale_events == 4 and len(sync.events) == 4    # the last one at the end
    stale = [r for r in caplog.records if "stale" in r.getMessage()]
    assert [r.levelno for r in stale] == [logging.WARNING] + [logging.DEBUG] * 3
    assert "outage 4" in stale[-1].getMessage()


def test_a_stream_that_never_sends_is_reported_once_and_nothing_is_emitted():
    sync = StreamSynchronizer({"a": 1, "b": 1}, 10, stale_after=0.5)
    emitted = sum(sync.push("a", t, [1.0]) for t in np.arange(0, 3, 0.05))
    assert emitted == 0 and sync.n_emitted == 0
    assert sync.n_stale_events == 1 and sync.events[0].last_stamp is None
    assert sync.stale_streams == ["b"]


def test_bad_messages_are_counted_skips_that_change_nothing(caplog):
    rng = np.random.default_rng(4)
    ta, tb = jittered(200, 0.0, 1.0, rng), jittered(40, 0.0, 1.0, rng)
    msgs = interleave({"a": (ta, f_a(ta)), "b": (tb, f_b(tb))}, rng)
    clean_t, clean_v = run(StreamSynchronizer({"a": 3, "b": 2}, 100, 0.2), msgs)
    dirty = list(msgs)
    dirty.insert(50, ("a", ta[30] + 1e-4, [np.nan, 0.0, 0.0]))
    dirty.insert(60, ("b", tb[10] + 1e-4, [1.0, 2.0, 3.0]))  # wrong length
    dirty.insert(70, ("b", np.nan, [1.0, 2.0]))
    dirty.insert(200, ("a", 0.0, [0.0, 0.0, 0.0]))  # back in time
    sync = StreamSynchronizer({"a": 3, "b": 2}, 100, 0.2)
    with caplog.at_level(logging.WARNING, logger="smach_introspection.features.resample"):
        times, values = run(sync, dirty)
    assert sync.skipped == {("a", "nonfinite"): 1, ("b", "wrong_length"): 1,
                            ("b", "nonfinite"): 1, ("a", "out_of_order"): 1}
    assert sum("skipped a message" in r.getMessage() for r in caplog.records) == 4
    np.testing.assert_array_equal(times, clean_t)
    np.testing.assert_array_equal(values, clean_v)
    with pytest.raises(KeyError, match="unknown stream 'c'"):
        sync.push("c", 1.0, [0.0])


def test_long_runs_keep_a_bounded_buffer_and_reset_clears():
    sync = StreamSynchronizer({"a": 2, "b": 2}, 100, stale_after=0.25)
    capacity = sync._buffer.shape[0]
    assert capacity == math.ceil(0.25 * 100) + 3
    t = 0.0
    for i in range(20000):  # b lags a by up to 0.2 s, always within the limit
        t = i * 0.001
        sync.push("a", t, [t, 1.0])
        if i % 10 == 0 and t >= 0.2:
            sync.push("b", t - 0.2, [1.0, t])
    assert sync._buffer.shape[0] == capacity
    assert sync.n_emitted == pytest.approx((20 - 0.4) * 100, abs=12) and sync.n_stale_events == 0
    assert len(sync.drain()) == sync.n_emitted
    sync.reset()
    assert (sync.n_emitted, sync.n_skipped, sync.drain()) == (0, 0, [])


def test_synchronizer_checks_its_configuration():
    with pytest.raises(ResampleError, match="stale_after"):
        StreamSynchronizer({"a": 1}, 10, stale_after=0)
    with pytest.raises(ResampleError, match="width"):
        StreamSynchronizer({"a": 0}, 10)
    with pytest.raises(ResampleError, match="no streams"):
        StreamSynchronizer({}, 10)
