"""The demo's ROS-free parts: its settings, its folders, and the table it prints of the
task runner's results."""
from __future__ import annotations

import json

import pytest

from smach_introspection.pipeline.live_demo import (
    DemoError,
    LiveDemoConfig,
    check_ros,
    format_live,
    next_live_folder,
    save_live_summary,
    summarise_live,
)

RESULTS = {
    "taught": ["PRE_PLACE_WALL_COLLISION"],
    "runs": [
        {"run": 0, "outcome": "succeeded", "completed": True, "placed": 3, "objects": 3,
         "sim_time": 80.0, "wall_time": 70.0,
         "injected": [{"label": "wall_collision", "time": 21.2, "skill": "pre_place"},
                      {"label": "wall_collision", "time": 21.4, "skill": ""},
                      {"label": "tool_collision", "time": 30.0, "skill": "pre_pick"}],
         "events": [{"action": "asked", "label": "wall_collision"},
                    {"action": "demonstrated", "label": "wall_collision"},
                    {"action": "reversed", "label": "tool_collision"}]},
        {"run": 1, "outcome": "failed", "completed": False, "placed": 1, "objects": 3,
         "sim_time": 50.0, "wall_time": 40.0, "injected": [], "events": []},
    ],
}


def test_the_summary_counts_per_run_and_overall():
    summary = summarise_live(RESULTS)
    first, second = summary.runs
    assert first.injected == {"wall_collision": 1, "tool_collision": 1}   # the lid contact once
    assert first.human_requests == 2 and first.demonstrations == 1
    assert first.actions == {"asked": 1, "demonstrated": 1, "reversed": 1}
    assert second.recoveries == 0 and not second.completed
    assert summary.completed == 1 and summary.completion_rate == 0.5
    table = format_live(summary)
    assert "completed 1/2 runs (50%); 1 demonstrations; taught: PRE_PLACE_WALL_COLLISION" in table
    assert "3/3" in table and "1/3" in table and "tool_collision x1" in table


def test_the_saved_summary_keeps_its_keys_in_order(tmp_path):
    path = save_live_summary(summarise_live(RESULTS), tmp_path)
    saved = json.loads(path.read_text())
    assert list(saved) == ["runs", "completed", "completion_rate", "demonstrations", "taught"]
    assert list(saved["runs"][0]) == ["run", "outcome", "completed", "placed", "objects",
                                      "injected", "recoveries", "actions", "human_requests",
                                      "demonstrations", "sim_time", "wall_time"]
    assert saved["runs"][1] == {"run": 1, "outcome": "failed", "completed": False, "placed": 1,
                                "objects": 3, "injected": {}, "recoveries": 0, "actions": {},
                                "human_requests": 0, "demonstrations": 0, "sim_time": 50.0,
                                "wall_time": 40.0}
    assert saved["taught"] == ["PRE_PLACE_WALL_COLLISION"] and saved["completion_rate"] == 0.5


def test_no_runs_is_no_rate():
    assert summarise_live({"runs": []}).completion_rate is None


def test_each_launch_gets_a_new_folder(tmp_path):
    assert next_live_folder(tmp_path).name == "001"
    (tmp_path / "live" / "007").mkdir()
    (tmp_path / "live" / "notes").mkdir()
    assert next_live_folder(tmp_path).name == "008"


@pytest.mark.parametrize("kwargs, message", [
    ({"runs": 0}, "runs must be"), ({"timeout": 0}, "timeout"),
    ({"launch_args": ("gui=true",)}, "name:=value"),
])
def test_bad_settings_are_refused(tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=message):
        LiveDemoConfig(tmp_path, **kwargs)


def test_without_ros_the_demo_says_what_to_do(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(DemoError, match="roslaunch is not on PATH"):
        check_ros()
    (tmp_path / "roslaunch").write_text("#!/bin/sh\n")
    (tmp_path / "roslaunch").chmod(0o755)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path))
    with pytest.raises(DemoError, match="ROS_PACKAGE_PATH has no smach_introspection"):
        check_ros()
