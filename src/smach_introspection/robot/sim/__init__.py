"""The simulated kitting cell: a pybullet Franka Panda with wrist F/T, tactile pads and a
gripper, implementing ``smach_introspection.robot.Robot``.

Quick start::

    from smach_introspection.robot.sim import SimConfig, SimRobot, motion

    robot = SimRobot(SimConfig(seed=3))          # or SimConfig.from_yaml() (config/sim.yaml)
    cell = robot.cell
    spec = cell.specs[0]                         # the seed's first object
    cell.spawn_object(spec)                      # stands at cell.collection_pose
    grasp = cell.grasp_pose(cell.collection_pose, spec)
    frames = motion.move_linear(robot, motion.offset(grasp, 0.1), 2.0)  # SensorFrames
    robot.command_pose(grasp)                    # or stream set-points yourself (a 10 cm
    frame = robot.step()                         # jump: taken at the speed limit, logged)

``motion.move_linear`` / ``motion.pick_and_place`` stream smooth (minimum-jerk) paths: a
velocity step in a stream is an acceleration spike that the wrist feels, as on a real arm.

The cell (``cell.py``)
    World frame = the robot's base on the table top (z up, x forward). A Panda
    (pybullet_data's ``franka_panda/panda.urdf``, fixed base, finger collision replaced by
    flat pads: ``panda.py``) stands on a 1.2 x 1.2 m table; objects appear in the
    collection area at (0.45, -0.30); the packaging box (four walls and a floor, inside
    0.28 x 0.30 m, 0.06 m high) at (0.45, +0.30) has six slots (3 x 2). ``home_pose``,
    ``collection_pose``, ``slot_poses``, ``box_geometry``, ``grasp_pose``, ``place_pose``
    and ``spawn_object`` give the task what it needs. ``cell.specs``: six seeded
    ``ObjectSpec`` (boxes and bottles, 0.03-1.05 kg, friction 0.4-1.0, 3-7 cm between the
    fingers).

Rates (``SimConfig``)
    Physics at 200 Hz (``physics_dt`` 5 ms), two physics steps per control period, 50
    solver iterations; commands and sensor frames at 100 Hz (``control_period`` 10 ms, an
    FT 300's output rate). Why 200 Hz: the fastest time constants in the cell, the
    finger pads' soft contact (30 kN/m with 1 kN s/m: 33 ms) and the joint servos
    (20 ms), span four or more physics steps; impacts are impulses that the wrist sensor
    averages over its period, so what it reads of them does not depend on the step.
    Against a 1 kHz reference over scripted pick-and-places the wrench differs by
    0.1-0.3 N RMS while lifting, holding, carrying and placing (the sensor's own noise
    is 0.1 N; 400 Hz gets 0.02-0.13 N) and by 2-5 N while the closed hand squeezes an
    object still standing on the table (0.2-2.5 N at 400 Hz): a statically indeterminate
    contact whose locked-in friction is chaotic at any step. Weights, the Coulomb slip
    threshold and grasp success are the same at 200, 400 and 1000 Hz. 400 Hz costs twice
    the physics and brings the loop under 10x real time on one core; set
    ``physics_dt: 0.0025`` in ``config/sim.yaml`` for the finer steps.
    ``bench/bench_sim.py`` measures the speed.

Noise models (``sensors.py``, levels in ``NoiseConfig``)
    Wrist F/T: pybullet's reaction force of the flange-hand joint, averaged over the
    period, plus a random start-up offset, a random-walk drift and white noise (0.1 N,
    0.005 N m: an FT 300), minus the tare bias (the arm tares at start-up and on
    ``robot.tare()``). Pose/twist: gaussian (0.1 mm, 1 mrad; 1 mm/s, 5 mrad/s).
    Tactile: the pad's contact patch spread over 4 x 7 taxels, per-taxel gain spread,
    white noise 0.01 N, a 0.04 N dead band (no contact reads exactly 0), saturation.
    Joints: encoder, velocity and torque noise; gripper width 0.1 mm. Every generator is
    spawned from ``SimConfig.seed``: the same seed gives the same run, bit for bit.

Hooks (``world.py``)
    ``robot.world.add_step_hook(fn)`` calls ``fn(world)`` once per control period,
    before its physics; ``world.apply_force(body, link, force, duration)`` pushes a link
    for a while; ``world.move_body`` / ``cell.spawn_object`` / ``cell.remove_object``
    change the scene. Anomalies and a simulated human are built on these.

GUI
    ``SimRobot(SimConfig(gui=True, realtime=True))`` opens pybullet's window (needs a
    display, e.g. ``xvfb-run`` on a server; pybullet allows one GUI per process;
    ``realtime`` paces sim time to the wall clock). DIRECT (headless) otherwise. Several
    DIRECT worlds may live in one process; each ``SimRobot`` owns one (``robot.close()``).

Known limitations
    The arm is a stiff position-controlled arm (IK + joint position servos): pressing
    into something raises the force up to the joint torque limits, with no compliance and
    no collision reflex. No self-collision. Contacts are pybullet's: at most four points
    per touching pair (the tactile model spreads them over a patch), the finger pads'
    softness is the URDF's (30 kN/m). While the closed hand squeezes an object still
    standing on the table the wrench holds a few N of locked-in friction that differs
    with any change (see Rates). No sensor latency is modelled.
"""
from .cell import CellLayout, SimCell, SimScene
from .config import NoiseConfig, SimConfig
from .objects import ObjectSpec, generate_specs
from .robot import CommandStats, SimRobot
from .world import ExternalForce, SimWorld

__all__ = [
    "CellLayout",
    "CommandStats",
    "ExternalForce",
    "NoiseConfig",
    "ObjectSpec",
    "SimConfig",
    "SimCell",
    "SimRobot",
    "SimScene",
    "SimWorld",
    "generate_specs",
]
