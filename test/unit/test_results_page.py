"""docs/results.md is written from a summary.json: its numbers, date, commit and command."""
from __future__ import annotations

import json

import pytest

from smach_introspection import cli
from smach_introspection.pipeline.results_page import (
    ResultsPageError,
    markdown_table,
    results_markdown,
    write_results_page,
)

SUMMARY = {
    "identification_accuracy": 0.99,
    "detection_f1": 0.9123,
    "diagnosis_accuracy": 0.95,
    "accidental_recovery_rate": 0.875,
    "persistent_recovery_rate": 0.5,
    "online_us_per_sample": 50.31,
    "online_peer_ratio": 4.0,
    "elapsed_s": 120.4,
    "written": "2030-01-02T03:04:05",
    "config": {"source": "config/tiny.yaml", "jobs": 2},
    "results": {
        "nominal": {"runs": 2, "succeeded": 2, "trials": {"nominal": 14}, "anomalies": {}},
        "detection": {
            "family": "shdp-var", "headline": "gradient+level",
            "results": {"shdp-var": {
                "gradient": {"precision": 0.8, "recall": 0.7, "f1": 0.7467, "accuracy": 0.81,
                             "nominal_flagged_rate": 0.05},
                "gradient+level": {"precision": 0.9, "recall": 0.925, "f1": 0.9123,
                                   "accuracy": 0.93, "nominal_flagged_rate": 0.04}}},
            "recall_per_label": {"tool_collision": {"executions": 3, "recall": 1.0}}},
        "recovery": {"accidental": {"runs": 4, "completion_rate": 1.0, "anomalies_injected": 8,
                                    "anomaly_recovery_rate": 0.875, "human_requests": 2,
                                    "taught": ["HOME_TOOL_COLLISION"]}},
    },
}


def test_the_page_names_the_commit_the_command_and_the_date():
    page = results_markdown(SUMMARY, "abc1234", "make experiment")
    assert page.startswith("# Results\n")
    assert "`make experiment` at commit `abc1234`" in page
    assert "written 2030-01-02" in page
    assert "config `config/tiny.yaml`, 2 processes" in page


def test_the_headline_table_has_ours_the_books_and_the_target():
    page = results_markdown(SUMMARY, "abc1234", "make experiment")
    row = next(line for line in page.splitlines() if line.startswith("| anomaly detection F1"))
    assert row.split("|")[2:5] == [" 0.912 ", " 0.800 ", " 0.900 "]
    assert "| online path, µs per sample | 50.3 (4.0x faster than a plain peer) |" in page


def test_sections_come_from_the_results_present_and_only_those():
    page = results_markdown(SUMMARY, "abc1234", "make experiment")
    assert "| **gradient+level** | 0.900 | 0.925 | 0.912 | 0.930 | 0.040 |" in page
    assert "| tool_collision | 3 | 1.000 |" in page
    assert "| taught behaviours | HOME_TOOL_COLLISION |" in page
    assert "| nominal | 2 | 2 | 14 | 0 | 0 |" in page
    assert "## Diagnosis" not in page and "## Online path" not in page


def test_a_summary_without_headline_numbers_is_refused():
    with pytest.raises(ResultsPageError, match="headline"):
        results_markdown({"results": {}}, "abc1234", "make experiment")
    with pytest.raises(ResultsPageError, match="commit"):
        results_markdown(SUMMARY, "", "make experiment")


def test_table_cells_escape_the_column_separator():
    assert markdown_table(["a", "b"], [["x|y", None]]).splitlines()[2] == "| x\\|y | - |"


def test_the_subcommand_writes_the_page(tmp_path, capsys):
    summary = tmp_path / "summary.json"
    summary.write_text(json.dumps(SUMMARY))
    out = tmp_path / "docs" / "results.md"
    assert cli.main(["results", "--summary", str(summary), "--out", str(out),
                     "--commit", "abc1234"]) == 0
    assert out.read_text() == results_markdown(SUMMARY, "abc1234", "make experiment")
    assert not [p for p in out.parent.iterdir() if p.name != "results.md"]  # no temporary left


def test_the_subcommand_reports_a_bad_summary(tmp_path, capsys):
    summary = tmp_path / "summary.json"
    summary.write_text("[1, 2]")
    assert cli.main(["results", "--summary", str(summary), "--out", str(tmp_path / "r.md"),
                     "--commit", "abc1234"]) == 2
    assert "expected a JSON object" in capsys.readouterr().err
    with pytest.raises(ResultsPageError, match="no such summary file"):
        write_results_page(tmp_path / "missing.json", tmp_path / "r.md", "abc1234", "make experiment")


def test_several_tasks_each_get_a_section_with_their_own_command(tmp_path):
    other = {**SUMMARY, "task": "assembly", "detection_f1": 0.5}
    page = results_markdown([{**SUMMARY, "task": "kitting"}, other], "abc1234",
                            ["make experiment", "make experiment TASK=assembly"])
    kitting, assembly = page.split("\n## kitting\n")[1].split("\n## assembly\n")
    assert "### Headline" in kitting and "### Headline" in assembly and "\n## Headline" not in page
    assert "`make experiment` at commit" in kitting and "0.912" in kitting
    assert "`make experiment TASK=assembly` at commit" in assembly and "0.500" in assembly
    with pytest.raises(ResultsPageError, match="2 summaries need one command or one each, got 3"):
        results_markdown([SUMMARY, other], "abc1234", ["a", "b", "c"])
    paths = []
    for name, summary in (("k.json", SUMMARY), ("a.json", other)):
        (tmp_path / name).write_text(json.dumps(summary))
        paths.append(str(tmp_path / name))
    out = tmp_path / "results.md"
    assert cli.main(["results", "--summary", paths[0], "--summary", paths[1], "--out", str(out),
                     "--commit", "abc1234"]) == 0
    text = out.read_text()
    assert "## assembly" in text and "`make experiment TASK=assembly` at commit `abc1234`" in text
