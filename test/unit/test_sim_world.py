"""SimWorld and SimConfig: clock, hooks, timed forces, bodies, config loading."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pybullet
import pytest

from smach_introspection.robot.sim import ObjectSpec, SimConfig, SimWorld, generate_specs
from smach_introspection.robot.sim.cell import SimCell
from smach_introspection.robot.sim.config import DEFAULT_CONFIG_PATH
from smach_introspection.robot.sim.objects import DENSITY_RANGE, MASS_RANGE
from table_scene import TableScene


@pytest.fixture
def world():
    with SimWorld(SimConfig()) as w:
        yield w


def _free_box(world: SimWorld, mass: float = 2.0, z: float = 1.0) -> int:
    c = world.client
    shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[0.05, 0.05, 0.05])
    body = c.createMultiBody(mass, shape, -1, [0.0, 0.0, z])
    c.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0)  # pybullet's default: 0.04
    return body


# --- config ------------------------------------------------------------------------------
def test_config_file_loads_and_states_the_defaults():
    assert DEFAULT_CONFIG_PATH.exists()
    config = SimConfig.from_yaml()
    assert config == SimConfig()  # the file documents the defaults: keep them in step
    assert config.substeps * config.physics_dt == pytest.approx(config.control_period)
    assert 1 / config.control_period >= 100  # sensors at 100 Hz or more


def test_config_overrides_and_errors(tmp_path: Path):
    config = SimConfig.from_yaml(seed=7, noise={"force": 0.5})
    assert config.seed == 7 and config.noise.force == 0.5 and config.noise.torque == 0.005
    bad = tmp_path / "bad.yaml"
    bad.write_text("seeed: 3\n")
    with pytest.raises(ValueError, match="seeed"):
        SimConfig.from_yaml(bad)
    bad.write_text("noise: {forse: 1}\n")
    with pytest.raises(ValueError, match="forse"):
        SimConfig.from_yaml(bad)
    bad.write_text("gui: 1\n")
    with pytest.raises(ValueError, match="true/false"):
        SimConfig.from_yaml(bad)
    with pytest.raises(ValueError, match="whole multiple"):
        SimConfig(physics_dt=0.003)
    with pytest.raises(ValueError, match="below 100 Hz"):
        SimConfig(physics_dt=0.005, control_period=0.02)
    with pytest.raises(ValueError, match="positive"):
        SimConfig(physics_dt=float("nan"))


def test_config_is_frozen_and_noise_scales():
    config = SimConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.seed = 3  # type: ignore[misc]
    quiet = config.noise.scaled(0.0)
    assert quiet.force == 0.0 and quiet.tactile == 0.0
    assert quiet.tactile_threshold == config.noise.tactile_threshold


def test_random_streams_are_named_and_seeded():
    a, b = SimConfig(seed=1), SimConfig(seed=2)
    assert np.array_equal(a.rng("ft").normal(size=5), SimConfig(seed=1).rng("ft").normal(size=5))
    assert not np.array_equal(a.rng("ft").normal(size=5), a.rng("tactile").normal(size=5))
    assert not np.array_equal(a.rng("ft").normal(size=5), b.rng("ft").normal(size=5))


# --- object specs --------------------------------------------------------------------------
def test_object_specs_per_seed():
    specs = generate_specs(SimConfig(seed=4).rng("objects"))
    again = generate_specs(SimConfig(seed=4).rng("objects"))
    other = generate_specs(SimConfig(seed=5).rng("objects"))
    assert specs == again and specs != other
    assert len(specs) == 6
    assert {s.shape for s in specs} == {"box", "cylinder"}
    for spec in specs:
        assert MASS_RANGE[0] <= spec.mass <= MASS_RANGE[1]
        assert DENSITY_RANGE[0] * 0.99 <= spec.density <= DENSITY_RANGE[1] * 1.01
        assert 0.03 <= spec.grasp_width <= 0.07  # fits the 0.08 m hand with margin
        assert 0.4 <= spec.friction <= 1.0


def test_object_spec_validation():
    with pytest.raises(ValueError):
        ObjectSpec.box("b", (0.05, 0.05, -0.1), 0.5)
    with pytest.raises(ValueError):
        ObjectSpec("c", "cylinder", (0.05, 0.04, 0.1), 0.5, 0.5)
    with pytest.raises(ValueError):
        ObjectSpec.box("b", (0.05, 0.05, 0.1), 0.0)
    with pytest.raises(ValueError):
        ObjectSpec("s", "sphere", (0.05, 0.05, 0.05), 0.5, 0.5)


# --- clock and hooks -------------------------------------------------------------------------
def test_clock_counts_control_periods(world: SimWorld):
    assert world.time == 0.0
    for _ in range(7):
        world.step()
    assert world.time == pytest.approx(0.07)
    assert world.steps == 7


def test_hooks_run_once_per_period_in_order_and_can_be_removed(world: SimWorld):
    calls: list[tuple[str, float]] = []
    first = world.add_step_hook(lambda w: calls.append(("a", w.time)))
    world.add_step_hook(lambda w: calls.append(("b", w.time)))
    world.step()
    world.step()
    assert calls == [("a", 0.0), ("b", 0.0), ("a", 0.01), ("b", 0.01)]
    world.remove_step_hook(first)
    world.step()
    assert calls[-1] == ("b", 0.02) and len(calls) == 5
    with pytest.raises(TypeError):
        world.add_step_hook("not callable")  # type: ignore[arg-type]


def test_physics_callbacks_run_per_physics_step(world: SimWorld):
    before, after = [], []
    world.step(before.append, after.append)
    assert before == after == list(range(world.substeps))


def test_timed_force_gives_the_impulse_of_its_duration():
    # no gravity: a free 2 kg box pushed with 10 N for 0.2 s reaches 1 m/s, then coasts
    with SimWorld(SimConfig(gravity=1e-9)) as world:
        body = _free_box(world, mass=2.0)
        push = world.add_step_hook(lambda w: w.apply_force(body, -1, [10.0, 0.0, 0.0], 0.2))
        world.step()
        world.remove_step_hook(push)
        assert len(world.active_forces) == 1
        for _ in range(40):
            world.step()
        assert world.active_forces == ()
        velocity = world.client.getBaseVelocity(body)[0]
        assert velocity[0] == pytest.approx(1.0, rel=0.02)
        assert abs(velocity[1]) < 1e-6 and abs(velocity[2]) < 1e-3


def test_force_can_be_cancelled_and_is_validated(world: SimWorld):
    body = _free_box(world)
    push = world.apply_force(body, -1, [0.0, 0.0, 100.0], 1.0)
    push.cancel()
    world.step()
    assert world.active_forces == ()
    with pytest.raises(ValueError):
        world.apply_force(body, -1, [float("nan"), 0, 0], 0.1)
    with pytest.raises(ValueError):
        world.apply_force(body, -1, [1, 0, 0], 0.0)
    with pytest.raises(ValueError):
        world.apply_force(body, -1, [1, 0, 0], 0.1, frame="tool")


def test_a_hook_spawns_moves_and_removes_objects():
    with SimWorld(SimConfig()) as world:
        cell = SimCell(world, TableScene())
        spec = ObjectSpec.box("b", (0.04, 0.04, 0.06), 0.2)
        seen: dict[str, object] = {}

        def scene(w: SimWorld) -> None:
            if w.steps == 2:
                seen["body"] = cell.spawn_object(spec, cell.scene.pick_pose)
            elif w.steps == 30:
                w.move_body(seen["body"], [0.3, 0.0, 0.03])
            elif w.steps == 40:
                seen["moved"] = cell.object_pose(seen["body"]).position
                cell.remove_object(seen["body"])

        world.add_step_hook(scene)
        for _ in range(29):
            world.step()
        resting = cell.object_pose(seen["body"]).position
        assert resting == pytest.approx([*cell.scene.pick_pose.position[:2], 0.03], abs=1e-3)
        for _ in range(12):
            world.step()
        assert seen["moved"][0] == pytest.approx(0.3, abs=1e-3)
        assert seen["body"] not in cell.objects
        with pytest.raises(pybullet.error):
            world.client.getBasePositionAndOrientation(seen["body"])


def test_closed_world_refuses_to_step():
    world = SimWorld(SimConfig())
    world.close()
    world.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        world.step()
