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
        {"run": 0, "outcome": "succeeded", "completed": True,
         "end": {"completed": True, "placed": 3, "objects": 3}, "sim_time": 80.0, "wall_time": 70.0,
         "injected": [{"label": "wall_collision", "time": 21.2, "skill": "pre_place"},
                      {"label": "wall_collision", "time": 21.4, "skill": ""},
                      {"label": "tool_collision", "time": 30.0, "skill": "pre_pick"}],
         "events": [{"action": "asked", "label": "wall_collision"},
                    {"action": "demonstrated", "label": "wall_collision"},
                    {"action": "reversed", "label": "tool_collision"}]},
        {"run": 1, "outcome": "failed", "completed": False,
         "end": {"completed": False, "placed": 1, "objects": 3}, "sim_time": 50.0, "wall_time": 40.0, "injected": [], "events": []},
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
    assert "tool_collision x1" in table
    assert table.splitlines()[1].endswith("placed 3, objects 3")
    assert table.splitlines()[2].endswith("placed 1, objects 3")


def test_the_saved_summary_keeps_its_keys_in_order(tmp_path):
    path = save_live_summary(summarise_live(RESULTS), tmp_path)
    saved = json.loads(path.read_text())
    assert list(saved) == ["runs", "completed", "completion_rate", "demonstrations", "taught"]
    assert list(saved["runs"][0]) == ["run", "outcome", "completed", "end", "injected", "recoveries",
                                      "actions", "human_requests", "demonstrations", "sim_time",
                                      "wall_time"]
    assert saved["runs"][1] == {"run": 1, "outcome": "failed", "completed": False,
                                "end": {"placed": 1, "objects": 3}, "injected": {}, "recoveries": 0, "actions": {},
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


def test_the_table_shows_the_end_fields_each_task_s_episode_gives():
    results = {"taught": [], "runs": [
        {"run": 0, "outcome": "succeeded", "error": "", "completed": True, "sim_time": 30.0,
         "end": {"completed": True, "inserted": True, "taken_away": 0, "returned": 1},
         "wall_time": 60.0, "injected": [], "events": []},
        {"run": 1, "outcome": "succeeded", "completed": True, "injected": [], "events": []}]}
    summary = summarise_live(results)
    assert summary.runs[0].end == {"inserted": True, "taken_away": 0, "returned": 1}
    assert summary.runs[1].end == {}
    header, seated, plain, _ = format_live(summary).splitlines()
    assert header.split()[-1] == "end" and seated.split()[:3] == ["0", "succeeded", "yes"]
    assert seated.endswith("inserted yes, taken_away 0, returned 1") and plain.endswith(" -")


def test_the_default_folder_names_a_task_other_than_the_default():
    from pathlib import Path

    from smach_introspection.pipeline.live_demo import default_demo_folder

    assert default_demo_folder("kitting") == Path("runs/demo")
    assert default_demo_folder("kitting", quick=True) == Path("runs/demo-quick")
    assert default_demo_folder("peg") == Path("runs/peg-demo")
    assert default_demo_folder("peg", quick=True) == Path("runs/peg-demo-quick")


def test_the_live_part_launches_the_generic_demo_with_the_task(monkeypatch, tmp_path):
    """A stand-in roslaunch on PATH: it is given demo.launch and task:=, and writes the
    results file it is pointed at, as the task runner would."""
    from pathlib import Path

    from smach_introspection.pipeline.live_demo import run_live

    repo = Path(__file__).resolve().parents[2]
    assert (repo / "launch" / "demo.launch").is_file()
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    called = tmp_path / "args.txt"
    (bin_dir / "roslaunch").write_text(
        "#!/bin/sh\n"
        f'echo "$@" > {called}\n'
        'for a in "$@"; do case "$a" in results:=*) echo \'{"runs": [], "taught": []}\' > "${a#results:=}";; esac; done\n')
    (bin_dir / "roslaunch").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}:/usr/bin:/bin")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(repo))
    folder = tmp_path / "live"
    folder.mkdir()
    config = LiveDemoConfig(tmp_path / "exp", runs=1, task="my_tasks:Peg", launch_args=("gui:=true",))
    assert run_live(config, folder, say=lambda text: None) == {"runs": [], "taught": []}
    args = called.read_text().split()
    assert args[:3] == ["smach_introspection", "demo.launch", "task:=my_tasks:Peg"]
    assert "runs:=1" in args and args[-1] == "gui:=true"


def test_the_demo_of_a_task_that_cannot_be_simulated_or_is_unknown_is_refused(capsys):
    from smach_introspection.cli import main

    assert main(["demo", "--task", "reach_back", "--no-live"]) == 2
    assert "task 'reach_back' has no simulated scene" in capsys.readouterr().err
    assert main(["demo", "--task", "juggle", "--quick", "--no-live"]) == 2
    assert "unknown task 'juggle': give one of assembly, kitting, reach_back" in capsys.readouterr().err
