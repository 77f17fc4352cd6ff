"""The layer contract (.importlinter, docs/architecture.md) holds, and the check catches
an import that breaks it."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / ".importlinter"
LINT = Path(sys.executable).with_name("lint-imports")


def lint(src: Path, tmp_path: Path) -> subprocess.CompletedProcess:
    """lint-imports on the package found under ``src`` (first on PYTHONPATH), without a
    cache, so that a copied tree is analysed as it is."""
    env = dict(os.environ, PYTHONPATH=str(src), COLUMNS="200", NO_COLOR="1")
    return subprocess.run([str(LINT), "--config", str(CONFIG), "--no-cache"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=120)


def report(result: subprocess.CompletedProcess) -> str:
    """The check's output with line wrapping undone."""
    return " ".join((result.stdout + result.stderr).split())


def copy_package(tmp_path: Path) -> Path:
    src = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "smach_introspection", src / "smach_introspection",
                    ignore=shutil.ignore_patterns("__pycache__"))
    return src


def test_the_source_tree_keeps_the_layer_contract(tmp_path):
    result = lint(ROOT / "src", tmp_path)
    assert result.returncode == 0, report(result)
    assert "BROKEN" not in report(result)


@pytest.mark.parametrize("module, upward", [
    ("robot/interface.py", "smach_introspection.tasks.kitting"),
    ("introspection/scoring.py", "smach_introspection.pipeline.record"),
    ("core/state.py", "smach_introspection.skills"),
])
def test_an_upward_import_breaks_the_check(tmp_path, module, upward):
    src = copy_package(tmp_path)
    path = src / "smach_introspection" / module
    path.write_text(path.read_text() + f"\nimport {upward}  # deliberately upward\n")
    result = lint(src, tmp_path)
    assert result.returncode != 0
    importer = "smach_introspection." + module[:-3].replace("/", ".")
    assert f"{importer} -> {upward}" in report(result), report(result)


def test_a_library_module_that_imports_the_simulator_breaks_the_check(tmp_path):
    src = copy_package(tmp_path)
    path = src / "smach_introspection" / "recovery" / "policies.py"
    path.write_text(path.read_text() + "\nfrom smach_introspection.robot.sim import anomalies\n")
    result = lint(src, tmp_path)
    assert result.returncode != 0
    assert "smach_introspection.recovery.policies -> smach_introspection.robot.sim" in report(result)


#: names only the kitting task knows: its skills, states, labels, obstacle and types
KITTING_NAMES = re.compile(r"\b(pre_pick|pre_place|wall_collision|lid|next_object|"
                           r"kittingconfig|kittingworld|kittingscene)\b", re.I)
#: the kitting task's own modules
KITTING_MODULES = ("tasks/kitting/", "ros/kitting_", "msg/", "srv/")


def kitting_mentions(package: Path) -> list[str]:
    found = []
    for path in sorted(package.rglob("*.py")):
        relative = path.relative_to(package).as_posix()
        if relative.startswith(KITTING_MODULES):
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if KITTING_NAMES.search(line):
                found.append(f"{relative}:{number}: {line.strip()}")
    return found


def test_only_the_kitting_task_names_its_skills_and_objects():
    """Kitting is one task among others: no other module, code or docstring, knows its
    skills, states, anomaly or lid (the task's name itself may appear: it is the default)."""
    mentions = kitting_mentions(ROOT / "src" / "smach_introspection")
    assert not mentions, "\n".join(mentions)


def test_a_kitting_name_in_a_generic_module_is_found(tmp_path):
    src = copy_package(tmp_path)
    path = src / "smach_introspection" / "recovery" / "policies.py"
    path.write_text(path.read_text() + "\n# back to PRE_PICK\n")
    assert kitting_mentions(src / "smach_introspection") == [
        f"recovery/policies.py:{len(path.read_text().splitlines())}: # back to PRE_PICK"]
