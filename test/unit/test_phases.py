"""The resumable phase runner (pipeline/phases.py)."""
from __future__ import annotations

import json

import pytest

from smach_introspection.pipeline.phases import Phase, PhaseError, PhaseRunner


class Recorder:
    """Phases that count their runs, write a file and read their inputs."""

    def __init__(self):
        self.runs: list[str] = []
        self.settings = {"a": 1, "b": 1, "c": 1}
        self.fail: set[str] = set()

    def phase(self, name, after=(), always=False):
        def run(ctx):
            self.runs.append(name)
            if name in self.fail:
                raise RuntimeError(f"{name} broke")
            inputs = {a: (ctx.input(a) / "out.txt").read_text() for a in after}
            (ctx.folder / "out.txt").write_text(f"{name}{self.settings[name]}")
            return {"name": name, "inputs": inputs}
        return Phase(name, run, lambda: self.settings[name], after=after, always=always)

    def runner(self, out):
        return PhaseRunner(out, [self.phase("a"), self.phase("b", ("a",)), self.phase("c")])


def test_a_second_run_keeps_every_finished_phase(tmp_path):
    rec = Recorder()
    first = rec.runner(tmp_path).run()
    assert rec.runs == ["a", "b", "c"] and not any(o.skipped for o in first)
    assert first[1].result["inputs"] == {"a": "a1"}
    second = rec.runner(tmp_path).run()
    assert rec.runs == ["a", "b", "c"]
    assert all(o.skipped for o in second)
    assert second[1].result == first[1].result   # the stored result comes back
    assert (tmp_path / "b" / "out.txt").read_text() == "b1"


def test_changed_settings_redo_the_phase_and_those_that_read_it_only(tmp_path):
    rec = Recorder()
    rec.runner(tmp_path).run()
    rec.settings["a"] = 2
    rec.runner(tmp_path).run()
    assert rec.runs == ["a", "b", "c", "a", "b"]
    assert (tmp_path / "a" / "out.txt").read_text() == "a2"
    assert json.loads((tmp_path / "phases" / "b.json").read_text())["result"]["inputs"] == {"a": "a2"}


def test_a_failed_phase_keeps_those_before_it_and_runs_again_next_time(tmp_path):
    rec = Recorder()
    rec.fail = {"b"}
    with pytest.raises(PhaseError, match="phase b failed: b broke"):
        rec.runner(tmp_path).run()
    assert (tmp_path / "a" / "out.txt").is_file()
    assert not (tmp_path / "b").exists() and not (tmp_path / "phases" / "b.json").exists()
    assert (tmp_path / ".b.partial").is_dir()          # what it left, for a look
    rec.fail = set()
    outcomes = rec.runner(tmp_path).run()
    assert [o.skipped for o in outcomes] == [True, False, False]
    assert not (tmp_path / ".b.partial").exists()


def test_an_interrupted_phase_leaves_no_finished_state(tmp_path):
    rec = Recorder()
    rec.runner(tmp_path).run()

    def interrupted(ctx):
        (ctx.folder / "half.txt").write_text("half")
        raise KeyboardInterrupt
    runner = PhaseRunner(tmp_path, [Phase("a", interrupted, lambda: 99)])
    with pytest.raises(KeyboardInterrupt):
        runner.run()
    # the old, finished folder is still there, but its state no longer matches: redone
    assert (tmp_path / "a" / "out.txt").read_text() == "a1"
    assert not (tmp_path / "phases" / "a.json").exists()


def test_until_redo_always_and_a_corrupt_state_file(tmp_path):
    rec = Recorder()
    rec.runner(tmp_path).run(until="a")
    assert rec.runs == ["a"]
    rec.runner(tmp_path).run(redo=["c"])
    assert rec.runs == ["a", "b", "c"]
    rec.runner(tmp_path).run(redo=["c"])
    assert rec.runs == ["a", "b", "c", "c"]
    (tmp_path / "phases" / "a.json").write_text("{not json")
    rec.runner(tmp_path).run()
    # a unreadable: redone; b is kept (its fingerprint is made of a's settings, not a's files)
    assert rec.runs[-2:] == ["c", "a"]
    always = PhaseRunner(tmp_path / "x", [rec.phase("a", always=True)])
    always.run()
    always.run()
    assert rec.runs[-2:] == ["a", "a"]


def test_bad_phase_lists_and_names_are_refused(tmp_path):
    rec = Recorder()
    with pytest.raises(ValueError, match="repeat"):
        PhaseRunner(tmp_path, [rec.phase("a"), rec.phase("a")])
    with pytest.raises(ValueError, match="do not run before it"):
        PhaseRunner(tmp_path, [rec.phase("b", ("a",)), rec.phase("a")])
    with pytest.raises(ValueError, match="unknown phase 'z'"):
        rec.runner(tmp_path).run(until="z")
    with pytest.raises(ValueError, match="unknown phase 'z'"):
        rec.runner(tmp_path).run(redo=["z"])


def test_progress_off_a_terminal_is_a_line_at_every_tenth(capsys):
    from smach_introspection.pipeline.parallel import LineProgress, parallel_map

    with LineProgress(20, "record", "run") as bar:
        for _ in range(20):
            bar.update()
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 10 and lines[-1].startswith("record: 20/20 runs")
    assert parallel_map(abs, [-3, 2, -1], 1, "abs") == [3, 2, 1]
    assert parallel_map(abs, [-3, 2, -1, -7], 2, "abs") == [3, 2, 1, 7]   # in order
