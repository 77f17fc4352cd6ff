"""The simulated human in any scene (here a tiny one of the tests' own): pushes the arm
with a half-sine force, takes an object away and tells whoever listens, demonstrates
motions over an obstacle given as a box, and says where to resume after an anomaly by
the task's preferences — real pybullet physics where it matters. (Kitting's hand-overs
and its lid: ``test_kitting_human.py``.)"""
from __future__ import annotations

import collections

import numpy as np
import pytest

from smach_introspection.robot import Pose
from smach_introspection.robot.sim.demonstration import DemoPhase, demo_arrays
from smach_introspection.robot.sim.human import (
    ANY,
    OBJECT,
    PUSH_LINKS,
    SAME,
    HumanConfig,
    ReentryPreference,
    SimulatedHuman,
)
from table_scene import table_robot

CHAIN = ["REACH", "CLOSE", "CARRY", "OPEN", "BACK"]


# --- pushes ---------------------------------------------------------------------------------------------

def test_a_push_is_a_half_sine_at_the_wrist():
    with table_robot(seed=1) as robot:
        human = SimulatedHuman(robot.cell)
        robot.run(0.2)
        quiet = np.linalg.norm(robot.read().wrench.force)
        push = human.push(target="panda_hand", peak_force=20.0, duration=0.3, direction=[1.0, 0.0, 0.0],
                          point=[0.0, 0.0, 0.0])
        start = robot.now()
        assert push.start == start and push.end == pytest.approx(start + 0.3)
        frames = robot.run(0.5)
        t = np.array([f.time for f in frames])
        measured = np.array([np.linalg.norm(f.wrench.force) for f in frames])
        # each frame averages its period's two physics steps of the half sine
        dt = robot.world.physics_dt
        expected = np.array([np.mean([push.magnitude(s - (i + 0.5) * dt) for i in range(2)]) for s in t])
        assert quiet < 0.5 and not human.pushing
        assert np.abs(measured - expected).max() < 1.5
        assert measured.max() == pytest.approx(20.0, abs=1.0) and 0.12 < t[np.argmax(measured)] - start < 0.18
        assert measured[t > start + 0.35].max() < 0.5


def test_a_push_above_the_wrist_shows_in_the_external_torques_only():
    # the stiff arm hardly yields: the wrist sensor does not feel a push on the elbow;
    # the joint torque estimate does, about J^T F (F = 20 N at ~0.3-0.5 m: several N m)
    with table_robot(seed=1) as robot:
        human = SimulatedHuman(robot.cell)
        quiet = robot.run(0.3)
        rest = np.array([f.external_torques for f in quiet])
        assert rest.shape == (30, 7)
        human.push(target="panda_link4", peak_force=20.0, duration=0.3, direction=[0.0, 1.0, 0.0],
                   point=[0.0, 0.0, 0.0])
        frames = robot.run(0.5)
        torque = np.array([np.linalg.norm(f.external_torques) for f in frames])
        force = np.array([np.linalg.norm(f.wrench.force) for f in frames])
        baseline = np.linalg.norm(rest, axis=1).max()
        assert baseline < 0.5
        assert torque.max() > max(2.0, 10 * baseline) and torque[36:].max() < baseline + 0.3
        assert force.max() < 1.0  # the wrist never felt it


def test_push_draws_stay_in_their_ranges():
    config = HumanConfig()
    with table_robot(seed=2) as robot:
        human = SimulatedHuman(robot.cell, config)
        body = robot.cell.scene.put(0)
        pushes = [human.push() for _ in range(300)] + [human.push(carried=body) for _ in range(300)]
    empty, carrying = pushes[:300], pushes[300:]
    for p in pushes:
        assert config.push_force[0] <= p.peak <= config.push_force[1]
        assert config.push_duration[0] <= p.duration <= config.push_duration[1]
        assert abs(np.linalg.norm(p.direction) - 1.0) < 1e-9
        assert abs(np.arcsin(p.direction[2])) <= config.push_max_elevation + 1e-9
    assert {p.target for p in empty} == set(PUSH_LINKS)
    assert {p.target for p in carrying} == set(PUSH_LINKS) | {OBJECT}
    assert all(p.body == body for p in carrying if p.target == OBJECT)
    elevation = np.degrees(np.arcsin([p.direction[2] for p in pushes]))
    assert np.mean(np.abs(elevation) < 30) > 0.9  # mostly horizontal
    hand = np.mean([p.target == "panda_hand" for p in empty])
    assert hand == pytest.approx(0.6, abs=0.08)
    weak = np.mean([p.peak < 15 for p in pushes])
    assert weak == pytest.approx(10 / 55, abs=0.05)  # weak pushes are as likely as any
    with pytest.raises(ValueError):
        SimulatedHuman(robot.cell).push(target=OBJECT)


# --- taking an object away ------------------------------------------------------------------------

def test_taking_an_object_away_tells_the_listeners_first():
    with table_robot(seed=3) as robot:
        human = SimulatedHuman(robot.cell)
        body = robot.cell.scene.put(0)
        heard = []
        human.on_take_away.append(lambda name, b: heard.append((name, b, b in robot.cell.objects)))
        name = human.take_away(body)
        assert name == robot.cell.specs[0].name and heard == [(name, body, True)]
        assert body not in robot.cell.objects and human.taken_away == [name]
        with pytest.raises(ValueError, match="not one of the cell's objects"):
            human.take_away(body)


# --- demonstrations ---------------------------------------------------------------------------------

def test_a_demonstration_goes_over_a_box_and_repeats_with_the_seed():
    def demo(seed):
        with table_robot(seed=seed) as robot:
            human = SimulatedHuman(robot.cell)
            home = robot.cell.home_pose
            start = Pose(home.position + [0.0, -0.25, -0.2], home.orientation)
            goal = Pose(home.position + [0.0, 0.25, -0.2], home.orientation)
            box = (np.array([0.3, -0.05, 0.0]), np.array([0.6, 0.05, 0.25]))
            hang = robot.cell.carried_hang()
            samples = list(human.demonstrate(start, goal, avoid=box))
            return samples, start, goal, box, hang

    samples, start, goal, (low, high), hang = demo(2)
    assert samples[0].phase == DemoPhase.START and samples[-1].phase == DemoPhase.STOP
    times, positions, _ = demo_arrays(samples)
    assert np.linalg.norm(positions[0] - start.position) < 0.002
    assert np.linalg.norm(positions[-1] - goal.position) < 0.006
    over = (positions[:, 1] > low[1] - 0.05) & (positions[:, 1] < high[1] + 0.05)
    assert hang > 0.0 and over.any() and positions[over, 2].min() > high[2] + hang + 0.02
    again, other = demo_arrays(demo(2)[0])[1], demo_arrays(demo(3)[0])[1]
    assert np.array_equal(again, positions) and (len(other) != len(positions) or not np.allclose(other, positions))


# --- re-entry ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def human():
    with table_robot(seed=5) as robot:
        yield SimulatedHuman(robot.cell)


def _frequencies(human, label, behaviour, candidates, n=2000):
    counts = collections.Counter(human.choose_reentry(label, behaviour, candidates) for _ in range(n))
    return {c: counts[c] / n for c in candidates}


def test_without_preferences_the_robot_resumes_where_the_anomaly_happened():
    with table_robot(seed=5) as robot:
        plain = SimulatedHuman(robot.cell)
        assert _frequencies(plain, "object_slip", "CARRY", CHAIN, n=100) == {c: float(c == "CARRY") for c in CHAIN}


def test_configured_reentry_preference(human):
    human.reentry = ReentryPreference({
        ("object_slip", ANY): {"reach": 3.0, "back": 1.0},
        ("tool_collision", "carry"): {SAME: 1.0, "close": 1.0},
        (ANY, ANY): {SAME: 1.0},
    })
    slip = _frequencies(human, "object_slip", "CLOSE", CHAIN)
    assert slip["REACH"] == pytest.approx(0.75, abs=0.03) and slip["BACK"] == pytest.approx(0.25, abs=0.03)
    tool = _frequencies(human, "tool_collision", "carry", ["carry", "close", "back"])
    assert tool["carry"] == pytest.approx(0.5, abs=0.04) and tool["back"] == 0.0
    # none of the preferred behaviours on offer: any of them
    odd = _frequencies(human, "object_slip", "CLOSE", ["OPEN", "CARRY"])
    assert odd["OPEN"] == pytest.approx(0.5, abs=0.04)
    with pytest.raises(ValueError):
        human.choose_reentry("object_slip", "CLOSE", [])
    with pytest.raises(ValueError):
        ReentryPreference({("a", "b"): {"c": -1.0}})


def test_reentry_choices_repeat_with_the_seed():
    def choices(seed):
        with table_robot(seed=seed) as robot:
            human = SimulatedHuman(robot.cell, reentry=ReentryPreference({(ANY, ANY): {SAME: 1.0, "back": 1.0}}))
            return [human.choose_reentry("human_collision", "CLOSE", CHAIN) for _ in range(50)]

    assert choices(7) == choices(7) and choices(7) != choices(8)


