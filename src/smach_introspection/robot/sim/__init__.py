"""The simulated cell: a pybullet Franka Panda with wrist F/T, tactile pads and a gripper
on a table, implementing ``smach_introspection.robot.Robot``, in which a task builds its
scene. The simulator knows no task: a task hands it a ``SimScene`` (its fixtures and
objects) and a ``TaskProfile`` (its numbers for the anomalies), and may add effects of
its own (``docs/simulation.md``; kitting's are in ``tasks/kitting/``).

Quick start::

    from smach_introspection.robot import Pose
    from smach_introspection.robot.sim import ObjectSpec, SimConfig, SimRobot, SimScene, motion

    robot = SimRobot(SimConfig(seed=3), scene=SimScene())  # or a task's scene
    cell = robot.cell
    spec = ObjectSpec.box("block", (0.04, 0.05, 0.08), mass=0.3)
    spot = Pose([0.45, -0.30, 0.0], [0.0, 0.0, 0.0, 1.0])  # its bottom centre on the table
    cell.spawn_object(spec, spot)
    grasp = cell.grasp_pose(spot, spec)
    frames = motion.move_linear(robot, motion.offset(grasp, 0.1), 2.0)  # SensorFrames
    robot.command_pose(grasp)                    # or stream set-points yourself (a 10 cm
    frame = robot.step()                         # jump: taken at the speed limit, logged)

``motion.move_linear`` / ``motion.pick_and_place`` stream smooth (minimum-jerk) paths: a
velocity step in a stream is an acceleration spike that the wrist feels, as on a real arm.

The cell (``cell.py``)
    World frame = the robot's base on the table top (z up, x forward). A Panda
    (pybullet_data's ``franka_panda/panda.urdf``, fixed base, finger collision replaced by
    flat pads: ``panda.py``) stands on a 1.2 x 1.2 m table. ``SimCell`` keeps the
    registry of the graspable objects (``spawn_object``, ``remove_object``,
    ``object_pose``) and of the scene's fixtures (static bodies, ``add_fixture``), and
    computes top-down grasps (``grasp_pose``). The scene (``SimScene``) is built into
    the cell before the arm is loaded (``build(cell)``), names its objects (``specs``),
    may give the arm's home posture (``home_joints``; default: the Panda's ready
    posture, the TCP above the table pointing down) and says which object waits to be
    picked (``waiting_object``, for ``no_object``). ``generate_specs`` draws seeded
    ``ObjectSpec`` (boxes and bottles, 0.03-1.05 kg, friction 0.4-1.0, 3-7 cm between
    the fingers) for a scene that wants random objects.

The human and the anomalies (``human.py``, ``anomalies.py``, ``effects.py``)
    ``SimulatedHuman`` pushes the arm, takes an object away, demonstrates motions over
    obstacles and chooses where to resume; the ``AnomalyInjector`` makes the generic
    anomalies happen (``labels.py``) by effect, timed and placed by the task's
    ``TaskProfile``, plus the task's own effects.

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
