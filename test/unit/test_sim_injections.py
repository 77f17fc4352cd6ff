"""Requested anomalies without ROS (robot/sim/injections.py, robot/sim/episodes.py): the
request's checks, the queue that starts them through ``AnomalyInjector.inject`` within
their skill execution, the feed of what the injector logged, and episodes on one clock."""
from __future__ import annotations

import pytest

from smach_introspection.robot.sim import SimConfig
from smach_introspection.robot.sim.anomalies import AnomalyInjector, InjectedAnomaly, Planned, TaskProfile
from smach_introspection.robot.sim.episodes import Episodes
from smach_introspection.robot.sim.human import SimulatedHuman
from smach_introspection.robot.sim.injections import InjectionQueue, InjectorFeed, check_request
from table_scene import TableScene


class FakeInjector:
    """What the queue reads of an ``AnomalyInjector``: the skill execution going on,
    whether an anomaly goes on, and ``inject``."""

    def __init__(self) -> None:
        self.current_skill, self.execution, self.busy = "", -1, False
        self.ready = True
        self.injected: list[tuple[str, dict]] = []
        self.events: list = []
        self.skipped: list = []
        self.log: list = []

    def start_skill(self, skill: str) -> None:
        self.current_skill, self.execution = skill, self.execution + 1

    def inject(self, label: str, **params) -> bool:
        if "boom" in params:
            raise ValueError("a zero push direction")
        if not self.ready:
            return False
        self.injected.append((label, params))
        return True


def test_requests_are_checked_in_order():
    assert check_request("object_slip", 2.0, 0.5, 0.0, "") == (2.5, {})
    assert check_request("object_slip", 2.0, 0.5, 3.0, "{pull: true}") == (3.0, {"pull": True})
    for args, match in ((("earthquake", 1.0, 0.0, 0.0, ""), "unknown anomaly label"),
                        (("object_slip", 1.0, -1.0, 0.0, ""), "delay must be >= 0"),
                        (("object_slip", 1.0, float("nan"), 0.0, ""), "delay must be >= 0"),
                        (("object_slip", 1.0, 0.0, float("inf"), ""), "at_time must be >= 0"),
                        (("object_slip", 1.0, 0.0, 0.5, ""), "in the past"),
                        (("object_slip", 1.0, 0.0, 0.0, "{a: ["), "not YAML/JSON"),
                        (("object_slip", 1.0, 0.0, 0.0, "[1, 2]"), "mapping"),
                        (("object_slip", 1.0, 0.0, 0.0, "{f: .nan}"), "not finite"),
                        (("object_slip", 1.0, 0.0, 0.0, "{f: [a, b]}"), "list of numbers"),
                        (("human_collision", 1.0, 0.0, 0.0, "{target: nose}"), "the human pushes one of"),
                        (("human_collision", 1.0, 0.0, 0.0, "{target: object}"), "the human pushes one of")):
        with pytest.raises(ValueError, match=match):
            check_request(*args)
    assert check_request("human_collision_with_object", 1.0, 0.0, 0.0, "{target: object}")[1] == {"target": "object"}
    # a task's own label: known when the injector's labels are given
    with pytest.raises(ValueError, match="unknown anomaly label 'jam'; known: human_collision"):
        check_request("jam", 1.0, 0.0, 0.0, "")
    assert check_request("jam", 1.0, 0.5, 0.0, "{depth: 0.01}", ("object_slip", "jam")) == (1.5, {"depth": 0.01})


def test_a_request_starts_at_its_time_one_at_a_time_in_order():
    injector = FakeInjector()
    queue = InjectionQueue(injector)
    assert queue.schedule("tool_collision", 1.2, {"gap": 0.05}) == ""
    queue.schedule("human_collision", 1.1, {})
    assert queue.start_due(1.0) == [] and injector.injected == []
    assert queue.start_due(1.2) == []
    assert injector.injected == [("human_collision", {})]  # the earliest only
    injector.busy = True
    assert queue.start_due(1.3) == [] and len(injector.injected) == 1  # not while one goes on
    injector.busy = False
    queue.start_due(1.4)
    assert injector.injected[-1] == ("tool_collision", {"gap": 0.05}) and queue.waiting == []


def test_a_request_waits_for_its_preconditions_within_its_skill_execution():
    injector = FakeInjector()
    injector.start_skill("lift")
    queue = InjectionQueue(injector)
    assert queue.schedule("object_slip", 0.0, {}) == "lift"
    injector.ready = False
    assert queue.start_due(1.0) == [] and len(queue.waiting) == 1
    injector.start_skill("lift")  # the next execution of the same skill: too late
    [dropped] = queue.start_due(1.1)
    assert dropped.request.label == "object_slip" and not dropped.failed
    assert "before 'lift' ended" in dropped.reason and queue.waiting == []


def test_a_request_made_while_idle_belongs_to_the_next_skill():
    injector = FakeInjector()
    queue = InjectionQueue(injector)
    queue.schedule("object_slip", 5.0, {})
    injector.start_skill("lift")
    assert queue.start_due(1.0) == []  # bound to this lift, not due yet
    assert (queue.waiting[0].skill, queue.waiting[0].execution) == ("lift", 0)
    injector.start_skill("pre_place")
    assert len(queue.start_due(1.1)) == 1


def test_a_request_that_fails_to_start_is_dropped():
    injector = FakeInjector()
    queue = InjectionQueue(injector)
    queue.schedule("human_collision", 0.0, {"boom": 1})
    [dropped] = queue.start_due(0.0)
    assert dropped.failed and "ValueError: a zero push direction" in dropped.reason
    assert queue.waiting == []


def test_the_feed_hands_out_each_entry_once():
    injector = FakeInjector()
    feed = InjectorFeed(injector)
    entry = InjectedAnomaly("object_slip", 1.0, "lift", 0)
    injector.log.append(entry)
    injector.events.append(("wall_raised", 0.5, {}))
    news = feed.read()
    assert news.happened == [entry] and news.events == [("wall_raised", 0.5, {})] and news.skipped == []
    planned = Planned("no_object", "pre_pick", at=0.1)
    injector.skipped.append((planned, "why"))
    news = feed.read()
    assert news.happened == [] and news.events == [] and news.skipped == [(planned, "why")]


def test_episodes_go_on_on_one_clock_with_a_fresh_injector_each():
    made = []

    def make(robot, world, seed):
        made.append(seed)
        assert world.cell is robot.cell and isinstance(robot.cell.scene, TableScene)
        return AnomalyInjector(robot, world, task=TaskProfile())

    episodes = Episodes(SimConfig(seed=3, objects=1), TableScene, lambda robot: SimulatedHuman(robot.cell), make)
    try:
        first = episodes.injector
        for _ in range(5):
            episodes.robot.step()
        end = episodes.now()
        episodes.reset(7)
        assert made == [3, 7] and episodes.config.seed == 7 and episodes.injector is not first
        assert episodes.injections.injector is episodes.injector is episodes.feed.injector
        assert episodes.now() == pytest.approx(end + episodes.robot.control_period)
        episodes.robot.step()
        assert episodes.now() == pytest.approx(end + 2 * episodes.robot.control_period)
        episodes.reset()
        assert made == [3, 7, 7]
    finally:
        episodes.close()
