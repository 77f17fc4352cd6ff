"""Task graphs written as YAML (tasks/graph_file.py): kitting's graph file builds the same
state machine as its Python, and every mistake in a file is a clear error."""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from smach_introspection.dmp import CartesianDMP
from smach_introspection.skills import SkillState
from smach_introspection.tasks.graph_file import GraphFileError, TaskGraphSpec, build_from_graph
from smach_introspection.tasks.registry import load_task

ROOT = Path(__file__).resolve().parents[2]
KITTING_GRAPH = ROOT / "config" / "kitting_graph.yaml"


def line_dmp() -> CartesianDMP:
    t = np.linspace(0.0, 1.0, 51)
    return CartesianDMP().fit(t, np.outer(t, [0.1, 0.0, 0.0]), np.tile([0.0, 0.0, 0.0, 1.0], (51, 1)))


def signature(machine) -> dict:
    """Everything that makes the graph: each state's class, skill, outcomes and
    transitions, the initial state, the outcomes and the userdata."""
    states = {}
    for label, state in machine.get_children().items():
        skill = state.name if isinstance(state, SkillState) else None
        states[label] = (type(state).__name__, skill, sorted(state.get_registered_outcomes()),
                         dict(machine.get_transitions(label)))
    userdata = {key: getattr(machine.userdata, key) for key in ("placed", "object", "slot", "counted")}
    return {"states": states, "initial": machine.get_initial_states(),
            "outcomes": sorted(machine.get_registered_outcomes()), "userdata": userdata}


@pytest.fixture(scope="module")
def kitting_cell():
    task = load_task("kitting")
    robot, world = task.simulation().make(0, objects=1)
    yield task, robot, world
    robot.close()


def test_kittings_graph_file_builds_the_same_machine_as_its_python(kitting_cell):
    task, robot, world = kitting_cell
    dmps = {skill: line_dmp() for skill in task.skills}
    from_python = task.build(robot, world, dmps)
    from_file = task.build_graph(KITTING_GRAPH, robot, world, dmps)
    assert signature(from_file) == signature(from_python)
    assert len(signature(from_file)["states"]) == 10
    # the two machines' skill states run the same skills with the same durations
    for label, state in from_python.get_children().items():
        other = from_file.get_children()[label]
        if isinstance(state, SkillState):
            assert (other.duration, other.dmp) == (state.duration, state.dmp)


def test_a_changed_transition_makes_a_different_machine(kitting_cell, tmp_path):
    task, robot, world = kitting_cell
    dmps = {skill: line_dmp() for skill in task.skills}
    changed = tmp_path / "graph.yaml"
    changed.write_text(KITTING_GRAPH.read_text().replace("{done: NEXT_OBJECT}", "{done: HOME_END}"))
    assert signature(task.build_graph(changed, robot, world, dmps)) != signature(task.build(robot, world, dmps))


def spec(text: str) -> TaskGraphSpec:
    import yaml

    return TaskGraphSpec.from_dict(yaml.safe_load(textwrap.dedent(text)), "graph.yaml")


GOOD_STATE = "  - {label: HOME, skill: home, transitions: {succeeded: succeeded, failed: failed, preempted: preempted}}\n"


@pytest.mark.parametrize("text, message", [
    ("[1, 2]", "a task graph is a mapping"),
    ("states: []", "states must be a non-empty list"),
    ("colour: red\nstates:\n" + GOOD_STATE, r"unknown keys \['colour'\]"),
    ("states:\n  - {skill: home}", "has no label"),
    ("states:\n  - {label: A, skill: home, state: next_object}", "exactly one of skill: and state:"),
    ("states:\n  - {label: A, skill: home, params: {x: 1}}", "only for a state class"),
    ("states:\n  - {label: A, skill: home, transitions: {succeeded: NOWHERE}}", "unknown states {'succeeded': 'NOWHERE'}"),
    ("states:\n" + GOOD_STATE + GOOD_STATE, r"states named twice: \['HOME'\]"),
    ("initial: START\nstates:\n" + GOOD_STATE, "initial state 'START' is not one of"),
    ("states:\n  - {label: succeeded, skill: home}", "both as states and as outcomes"),
    ("states:\n  - {label: A, skil: home}", r"unknown keys \['skil'\]"),
])
def test_a_malformed_graph_file_is_refused_naming_the_problem(text, message):
    with pytest.raises(GraphFileError, match=message):
        spec(text)


@pytest.mark.parametrize("text, message", [
    ("states:\n  - {label: A, skill: fly, transitions: {}}", r"has no skills \['fly'\]"),
    ("states:\n  - {label: A, state: teleport, transitions: {}}", "no state class 'teleport'"),
    ("states:\n  - {label: A, state: next_object, params: {timout: 3}, transitions: {}}", r"no params \['timout'\]"),
    ("states:\n  - {label: HOME, skill: home, transitions: {succeeded: succeeded}}",
     r"no transition for its outcomes \['failed', 'preempted'\]"),
])
def test_a_graph_that_does_not_fit_its_task_is_refused(kitting_cell, text, message):
    task, robot, world = kitting_cell
    with pytest.raises(GraphFileError, match=message):
        build_from_graph(spec(text), task, robot, world, {skill: line_dmp() for skill in task.skills})


def test_a_file_that_is_not_yaml_or_missing_is_a_clear_error(tmp_path):
    (tmp_path / "bad.yaml").write_text("states: [unclosed")
    with pytest.raises(GraphFileError, match="not YAML"):
        TaskGraphSpec.from_yaml(tmp_path / "bad.yaml")
    with pytest.raises(GraphFileError, match="cannot read task graph"):
        TaskGraphSpec.from_yaml(tmp_path / "absent.yaml")


def test_a_task_may_be_written_as_a_graph_file_alone(kitting_cell, tmp_path):
    """A task with no build() of its own: its graph file and its skill states make its machine."""
    from smach_introspection.tasks.kitting.task import KittingConfig, kitting_skill_state, skill_demonstrations
    from smach_introspection.tasks.plugin import TaskPlugin

    _, robot, world = kitting_cell
    graph = tmp_path / "home_only.yaml"
    graph.write_text("states:\n" + GOOD_STATE)

    class HomeOnly(TaskPlugin):
        name, skills, durations = "home_only", ("home",), {"home": 2.0}

        def demonstrations(self, world, durations=None):
            return {"home": skill_demonstrations(world)["home"]}

        def skill_state(self, skill, robot, world, dmps, durations):
            return kitting_skill_state(skill, robot, world, dmps, KittingConfig())

    HomeOnly.graph = graph
    machine = HomeOnly().build(robot, world, {"home": line_dmp()})
    assert list(machine.get_children()) == ["HOME"]
    assert isinstance(machine.get_children()["HOME"], SkillState)
    HomeOnly.graph = None
    with pytest.raises(ValueError, match="neither a build"):
        HomeOnly().build(robot, world, {"home": line_dmp()})


def test_the_task_runner_builds_the_graph_its_graph_param_names(kitting_cell, tmp_path):
    """``~graph``: checked as the node starts, then built instead of the task's own machine."""
    from smach_introspection.ros.live_tasks import build_live_task, load_live_graph
    from smach_introspection.tasks.episode import PlainEpisode
    from smach_introspection.tasks.kitting.plugin import KittingTask

    task, robot, world = kitting_cell

    class Offline(KittingTask):
        ros_world_factory = None          # built here without world services (nothing runs)

        def episode(self, world, robot=None, durations=None):
            return PlainEpisode()

    assert load_live_graph("") is None
    with pytest.raises(ValueError, match="~graph: cannot read task graph"):
        load_live_graph(str(tmp_path / "absent.yaml"))
    dmps = {skill: line_dmp() for skill in task.skills}
    spec = load_live_graph(str(KITTING_GRAPH))
    live = build_live_task(Offline(), robot, dmps, "/nowhere", 1.0, spec)
    assert list(live.machine.get_children()) == [s.label for s in spec.states]
    own = build_live_task(Offline(), robot, dmps, "/nowhere", 1.0)
    assert signature(own.machine) == signature(live.machine)
