"""Diagnosis windows ±w s around anomaly flags (book 5.4, ``introspection/windows.py``)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from smach_introspection.introspection.windows import (
    as_window_list,
    cut_window,
    to_time_series_array,
    windows_from_dataset,
)
from smach_introspection.dataset import Anomaly, DatasetInfo, DatasetWriter

SHARED = Path(os.environ.get("SMACH_INTROSPECTION_SHARED", Path(__file__).resolve().parents[3] / "shared")) \
    / "datasets" / "birl-kitting-skill4"

RATE = 10.0


def ramp(duration=6.0, start=100.0):
    times = start + np.arange(int(duration * RATE) + 1) / RATE
    values = np.column_stack([times - start, -(times - start)])
    return times, values


def test_cut_keeps_the_samples_inside_the_window():
    times, values = ramp()
    cut = cut_window(times, values, 103.0, 1.0)
    assert not cut.skipped and cut.reason == ""
    np.testing.assert_allclose(cut.times, 102.0 + np.arange(21) / RATE)
    np.testing.assert_allclose(cut.values[:, 0], cut.times - 100.0)
    # asymmetric halves
    cut = cut_window(times, values, 103.0, 0.5, 1.5)
    assert cut.times[0] == pytest.approx(102.5) and cut.times[-1] == pytest.approx(104.5)


def test_cut_resamples_to_a_fixed_length_between_samples():
    times, values = ramp()
    cut = cut_window(times, values, 103.04, 2.0, length=41)
    assert cut.values.shape == (41, 2)
    np.testing.assert_allclose(cut.times, np.linspace(101.04, 105.04, 41))
    np.testing.assert_allclose(cut.values[:, 0], cut.times - 100.0)  # linear data: exact


def test_flags_near_the_skill_start_or_end_are_skipped_with_a_reason():
    times, values = ramp()
    early = cut_window(times, values, 101.2, 2.0, length=41)
    assert early.skipped and early.values is None
    assert "too close to the skill start" in early.reason and "1.200 s" in early.reason
    late = cut_window(times, values, 105.0, 2.0)
    assert late.skipped and "end of the recording" in late.reason
    # half a sample of slack: a flag 1.96 s into the skill still gets its 2 s window
    assert not cut_window(times, values, 101.96, 2.0).skipped
    # padding instead of skipping repeats the edge sample
    padded = cut_window(times, values, 100.5, 2.0, length=41, partial="pad")
    assert padded.values.shape == (41, 2)
    assert np.all(padded.values[:16, 0] == 0.0) and padded.values[-1, 0] == pytest.approx(2.5)


def test_cut_rejects_bad_input():
    times, values = ramp()
    with pytest.raises(ValueError, match="must match"):
        cut_window(times[:-1], values, 103.0, 1.0)
    with pytest.raises(ValueError, match="length"):
        cut_window(times, values, 103.0, 1.0, length=1)
    with pytest.raises(ValueError, match="partial"):
        cut_window(times, values, 103.0, 1.0, partial="zero")
    with pytest.raises(ValueError, match="increase"):
        cut_window(times[::-1], values, 103.0, 1.0)


def test_window_list_and_padded_array_round_trip():
    windows = [np.ones((5, 2)), 2 * np.ones((3, 2))]
    data = to_time_series_array(windows)
    assert data.shape == (2, 5, 2) and np.isnan(data[1, 3:]).all()
    back = as_window_list(data)
    assert [w.shape for w in back] == [(5, 2), (3, 2)]
    with pytest.raises(ValueError, match="channels"):
        as_window_list([np.ones((5, 2)), np.ones((5, 3))])
    with pytest.raises(ValueError, match="NaN"):
        as_window_list([np.array([[1.0], [np.nan], [2.0]])])


def test_windows_from_dataset_labels_skips_and_false_positives(tmp_path):
    writer = DatasetWriter(tmp_path / "ds", DatasetInfo(name="t", rate_hz=RATE, features=("a", "b")))
    times, values = ramp(start=0.0)
    writer.write("pick", "anomalous", "r1", times, values, [Anomaly("object_slip", 3.0)])
    writer.write("pick", "anomalous", "r2", times, values,
                 [Anomaly("human_collision", 0.8), Anomaly("tool_collision", 3.5)])
    writer.write("place", "anomalous", "r3", times, values, [Anomaly("false_positive", 3.0)])
    writer.write("place", "nominal", "n1", times, values)

    ws = windows_from_dataset(tmp_path / "ds", window=2.0)
    X, y, trials = ws  # unpacks as a tuple
    assert list(y) == ["object_slip", "tool_collision"]
    assert list(trials) == ["pick/r1", "pick/r2"]
    assert [x.shape for x in X] == [(41, 2), (41, 2)]  # "auto": 4 s at 10 Hz, both ends
    assert ws.features == ("a", "b")
    assert [(t, label) for t, label, _, _ in ws.skipped] == [("pick/r2", "human_collision")]
    assert "skill start" in ws.skipped[0][3]

    ws = windows_from_dataset(tmp_path / "ds", window=2.0, false_positive="class", length=None)
    assert list(ws.y) == ["object_slip", "tool_collision", "false_positive"]
    only = windows_from_dataset(tmp_path / "ds", skills=["place"], false_positive="class")
    assert list(only.trials) == ["place/r3"]
    with pytest.raises(ValueError, match="false_positive"):
        windows_from_dataset(tmp_path / "ds", false_positive="nominal")


def test_windows_from_the_real_baxter_skill():
    assert SHARED.is_dir(), f"shared dataset missing at {SHARED}"
    ws = windows_from_dataset(SHARED, window=2.0)
    assert len(ws) == 6 and not ws.skipped  # every flag is > 2 s into the skill, 3 s from its end
    assert {x.shape for x in ws.X} == {(41, 16)}
    assert sorted(set(ws.y)) == ["human_collision", "tool_collision"]
    assert all(np.isfinite(x).all() for x in ws.X)
    # a 3 s half-window no longer fits in front of every flag
    wide = windows_from_dataset(SHARED, window=3.0)
    assert len(wide) + len(wide.skipped) == 6 and len(wide.skipped) >= 1


def test_a_window_spec_is_the_length_rule_and_cuts_on_its_grid():
    from smach_introspection.introspection.windows import WindowSpec

    spec = WindowSpec(0.5, 0.3, RATE)
    assert spec.length == 9 and WindowSpec.symmetric(0.2, 100.0).length == 41
    times, values = ramp()
    cut = spec.cut(times, values, 102.0)
    np.testing.assert_array_equal(cut.values, cut_window(times, values, 102.0, 0.5, 0.3,
                                                         length=9).values)
    assert spec.cut(times, values, 100.2).skipped                       # too close to the start
    assert spec.cut(times, values, 100.2, partial="pad").values.shape == (9, 2)
    for bad in ((0.0, 0.0, RATE), (-1.0, 1.0, RATE), (1.0, 1.0, 0.0), (1.0, float("nan"), RATE)):
        with pytest.raises(ValueError):
            WindowSpec(*bad)
