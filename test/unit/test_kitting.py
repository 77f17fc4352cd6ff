"""The kitting task on the simulated cell: skills learned from one demonstration each
pack the human's objects into the box; a skill stops within one control period when
preempted."""
from __future__ import annotations

import numpy as np
import pytest

from smach_introspection.core import Remapper, UserData
from smach_introspection.pipeline.recorder import RecordingRobot
from smach_introspection.robot import Pose
from smach_introspection.robot.sim import motion
from smach_introspection.robot.sim.kinematics import rotation_angle
from smach_introspection.robot.sim.transforms import quat_to_matrix
from smach_introspection.tasks.kitting.plugin import KittingTask
from smach_introspection.tasks.kitting import SKILLS, build_kitting_task
from smach_introspection.tasks.kitting.sim import KittingSimulation


@pytest.fixture(scope="module")
def cell():
    robot, human = KittingSimulation().make(11, objects=2)
    skills = KittingTask().learn_skills(robot, human)
    yield robot, human, skills
    robot.close()


def test_nominal_kitting_packs_every_object_into_its_slot(cell):
    robot, human, skills = cell
    recording = RecordingRobot(robot)
    task = build_kitting_task(recording, human, skills)
    assert task.execute() == "succeeded"
    assert task.userdata.placed == 2
    slots = robot.cell.scene.slot_poses
    for index, body in enumerate(human.placed.values()):
        position = robot.cell.object_pose(body).position
        assert np.linalg.norm(position[:2] - slots[index].position[:2]) < 0.01
        assert position[2] < 0.1  # standing in the box, not held or dropped on the wall
    order = [s.skill for s in recording.log.segments()]
    per_object = ["pre_pick", "pick", "lift", "pre_place", "place", "retract"]
    assert order == ["home", *per_object, *per_object, "home"]
    assert set(order) == set(SKILLS)
    # every frame of a skill execution carries its tag, at the control rate
    for segment in recording.log.segments():
        assert np.allclose(np.diff(segment.times), robot.control_period)


def test_a_preempted_skill_stops_within_one_control_period(cell):
    robot, human, skills = cell
    home = build_kitting_task(robot, human, skills)["HOME"]
    above_box = robot.cell.scene.slot_poses[0].position + [0.0, 0.0, 0.25]
    home.goal = lambda ud: Pose(above_box, robot.cell.home_pose.orientation)
    original_step = robot.step
    steps_after_request = []

    def step():
        frame = original_step()
        if home.preempt_requested():
            steps_after_request.append(frame.time)
        elif frame.time > started + 0.5:
            home.request_preempt()  # as a monitor thread would, mid-motion
        return frame

    robot.step = step
    try:
        started = robot.now()
        outcome = home.execute(Remapper(UserData(object=None, slot=0), ["object", "slot"], []))
    finally:
        robot.step = original_step
    assert outcome == "preempted"
    assert len(steps_after_request) == 0  # it checked before the next period began
    assert not home.preempt_requested()
    before = robot.read().pose.position
    robot.run(0.3)
    assert np.linalg.norm(robot.read().pose.position - before) < 0.02  # holding, not moving on


def test_the_re_entry_hook_looks_again_keeps_a_carried_object_and_asks_for_the_next():
    from smach_introspection.robot import SeenObject
    from smach_introspection.tasks.kitting import kitting_reentry

    class World:
        where = None
        boxed = False

        def locate(self, obj):
            return None if self.where is None else SeenObject(obj.name, self.where)

        def object_in_box(self, obj):
            return self.boxed

        def release_pose(self, obj, slot):
            return Pose(np.array([0.45, 0.3 + 0.1 * slot, 0.05]), np.array([0.0, 0.0, 0.0, 1.0]))

    class Arm:
        load = 0.0                     # N on each tactile pad
        one_side = False               # only the left pad is pressed (a bump, not a grasp)
        height = 0.12                  # m, the TCP's (down in the box: < 0.05 + 0.75 * 0.12)

        def read(self):
            pads = np.full((4, 7), self.load / 28)
            right = np.zeros((4, 7)) if self.one_side else pads
            pose = Pose(np.array([0.45, 0.4, self.height]), np.array([0.0, 0.0, 0.0, 1.0]))
            return type("Frame", (), {"tactile_left": pads, "tactile_right": right, "pose": pose})()

    world, arm = World(), Arm()
    hook = kitting_reentry(world, arm)
    ud = UserData()
    ud.counted = None
    ud.slot = 1
    ud.object = SeenObject("cube", Pose(np.array([0.5, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0])))
    world.where = Pose(np.array([0.52, 0.03, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]))
    assert hook(ud, "PICK") == "PICK"                            # seen again, elsewhere
    np.testing.assert_allclose(ud.object.grasp_pose.position, [0.52, 0.03, 0.0])
    world.where = None
    assert hook(ud, "PRE_PICK") == "NEXT_OBJECT"                 # gone
    assert hook(ud, "RETRACT") == "RETRACT"                      # not about the object
    # not carrying it: released in the box already (go on), or lost (fetch it again)
    assert hook(ud, "PLACE") == "NEXT_OBJECT"                    # lost, and gone
    world.where = Pose(np.array([0.5, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]))
    assert hook(ud, "PRE_PLACE") == "PRE_PICK"                   # lost, seen again
    world.boxed = True            # placed, not counted: finish its cycle, whatever was chosen
    assert [hook(ud, s) for s in ("PLACE", "LIFT", "HOME", "PRE_PICK", "RETRACT")] == ["RETRACT"] * 5
    arm.height = 0.2              # it fell into the box from above: count it, no retract
    assert [hook(ud, s) for s in ("PLACE", "PRE_PICK", "RETRACT")] == ["COUNT"] * 3
    world.release_pose = lambda obj, slot: (_ for _ in ()).throw(RuntimeError("service gone"))
    assert hook(ud, "PLACE") == "RETRACT"                        # no release pose: as if down
    del world.release_pose
    arm.height = 0.12
    ud.counted = "cube"           # counted: the next object's business
    assert hook(ud, "HOME") == "HOME"
    world.boxed = False
    arm.load = 35.0
    assert hook(ud, "HOME") == "PRE_PLACE" and hook(ud, "LIFT") == "LIFT"   # carrying it
    assert hook(ud, "PLACE") == "PLACE"
    arm.one_side = True           # a tool against one finger is not a grasp
    assert hook(ud, "PICK") == "PICK"
    ud.object = None
    assert hook(ud, "PICK") == "PICK"


def test_every_slot_is_reachable_from_home():
    robot, world = KittingSimulation().make(11)
    with robot:
        cell, scene = robot.cell, robot.cell.scene
        spec = cell.specs[0]
        misses = []
        for slot in range(len(scene.slot_poses)):
            motion.move_linear(robot, cell.home_pose, 1.0)
            place = scene.place_pose(slot, spec)
            above = motion.offset(place, 0.25)
            for target in (above, place):
                motion.move_linear(robot, target, 1.2)
                motion.wait(robot, 0.2)
                pose = robot.read().pose
                position = float(np.linalg.norm(pose.position - target.position))
                angle = rotation_angle(quat_to_matrix(pose.orientation), quat_to_matrix(target.orientation))
                if position > 0.005 or np.degrees(angle) > 2.0:
                    misses.append((slot, position, np.degrees(angle)))
            motion.move_linear(robot, above, 0.8)
        assert misses == []
        assert robot.stats.unreachable == 0
