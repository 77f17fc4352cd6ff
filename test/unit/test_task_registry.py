"""The task plug-in contract (tasks/plugin.py) and how commands find a task
(tasks/registry.py): by built-in name, by entry point, by module:attr."""
from __future__ import annotations

import sys
import textwrap
from importlib.metadata import EntryPoint

import pytest

from smach_introspection.tasks import registry
from smach_introspection.tasks.plugin import AnomalyKinds, TaskError, TaskPlugin


def test_kitting_is_the_default_task_and_is_found_by_name():
    task = registry.load_task(registry.DEFAULT_TASK)
    assert task.name == "kitting"
    assert task.skills[0] == "home" and "pre_place" in task.skills
    assert set(task.durations) == set(task.skills)
    assert "kitting" in registry.task_names()


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    """A user's package with a task in it, importable as ``user_tasks``."""
    (tmp_path / "user_tasks.py").write_text(textwrap.dedent('''
        from smach_introspection.tasks.plugin import TaskPlugin

        class Wave(TaskPlugin):
            name = "wave"
            skills = ("up", "down")
            durations = {"up": 1.0, "down": 1.0}
            def build(self, robot, world, dmps, durations=None):
                raise NotImplementedError
            def demonstrations(self, world, durations=None):
                return {}

        WAVE = Wave()
        def make_wave():
            return Wave()
        NOT_A_TASK = 3
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "user_tasks"
    sys.modules.pop("user_tasks", None)


@pytest.mark.parametrize("attr", ["Wave", "WAVE", "make_wave"])
def test_a_users_task_is_found_by_module_and_attribute(user_module, attr):
    task = registry.load_task(f"{user_module}:{attr}")
    assert isinstance(task, TaskPlugin) and task.name == "wave"


def test_a_task_registered_by_entry_point_is_found_by_its_name(user_module, monkeypatch):
    point = EntryPoint("wave", f"{user_module}:Wave", registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "entry_points",
                        lambda group: [point] if group == registry.ENTRY_POINT_GROUP else [])
    assert "wave" in registry.task_names()
    assert registry.load_task("wave").skills == ("up", "down")
    assert registry.check_task_name("wave") == "wave"


def test_an_entry_point_cannot_shadow_a_built_in_task(user_module, monkeypatch):
    point = EntryPoint("kitting", f"{user_module}:Wave", registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "entry_points", lambda group: [point])
    assert registry.load_task("kitting").name == "kitting"


@pytest.mark.parametrize("text, message", [
    ("no_such_task", "unknown task"),
    ("no_such_module_xyz:Task", "cannot import"),
    ("user_tasks:Missing", "has no Missing"),
    ("user_tasks:NOT_A_TASK", "not a TaskPlugin"),
    ("user_tasks:", "unknown task"),
])
def test_a_task_that_cannot_be_loaded_is_a_clear_error(user_module, text, message):
    with pytest.raises(TaskError, match=message):
        registry.load_task(text)


def test_durations_are_checked_against_the_skills():
    task = registry.load_task("kitting")
    assert task.timed(None) == dict(task.durations)
    with pytest.raises(ValueError, match="no duration for skills"):
        task.timed({"home": 1.0})
    with pytest.raises(ValueError, match="must be > 0"):
        task.timed({**task.durations, "pick": 0.0})


def test_missing_skill_files_name_the_file(tmp_path):
    task = registry.load_task("kitting")
    with pytest.raises(ValueError, match="no skills directory"):
        task.load_skills(tmp_path / "absent")
    with pytest.raises(ValueError, match="home.json is missing"):
        task.load_skills(tmp_path)
    (tmp_path / "home.json").write_text("{not json")
    with pytest.raises(ValueError, match="not a DMP"):
        task.load_skills(tmp_path)


def test_anomaly_kinds_refuse_labels_without_skills_and_a_doubly_named_label():
    with pytest.raises(ValueError, match="no skills given"):
        AnomalyKinds(accidental=("slip",), skills={})
    with pytest.raises(ValueError, match="both accidental and persistent"):
        AnomalyKinds(accidental=("slip",), skills={"slip": ("a",)}, persistent="slip")
    kinds = AnomalyKinds(accidental=("slip",), skills={"slip": ("a",)}, persistent="jam")
    assert kinds.labels == ("slip", "jam")


def test_a_task_without_a_simulation_says_so(user_module):
    task = registry.load_task(f"{user_module}:Wave")
    with pytest.raises(TaskError, match="no simulated scene"):
        task.simulation()
