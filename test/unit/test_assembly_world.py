"""The assembly task's world as a pose world (tasks/assembly/world.py): a view's named
poses, facts and counts are the task's poses and the run's state, a world that sees
no peg locates none, a view without the task's poses is a clear error, and the
simulated cell's view reads back as the scene it was built from."""
from __future__ import annotations

import numpy as np
import pytest

from smach_introspection.robot import Pose
from smach_introspection.tasks.assembly import AssemblyPoses
from smach_introspection.tasks.assembly.plugin import AssemblyTask
from smach_introspection.tasks.assembly.sim import AssemblySimulation
from smach_introspection.tasks.assembly.world import (POSE_NAMES, AssemblyState, PoseAssemblyWorld, assembly_poses,
                                                      assembly_state, assembly_view, assembly_world)
from smach_introspection.tasks.plugin import TaskError
from smach_introspection.tasks.pose_world import WorldView

DOWN = np.array([1.0, 0.0, 0.0, 0.0])
HOME = Pose([0.3, 0.0, 0.4], DOWN)


def poses(x: float = 0.5) -> AssemblyPoses:
    return AssemblyPoses(grasp=Pose([x, -0.14, 0.06], DOWN), extracted=Pose([x, -0.14, 0.11], DOWN),
                         mouth=Pose([x, 0.05, 0.1], DOWN), seat=Pose([x, 0.05, 0.065], DOWN))


def same(a: AssemblyPoses | None, b: AssemblyPoses) -> bool:
    """The same poses (``Pose`` holds arrays: ``==`` does not compare them)."""
    return a is not None and all(np.allclose(getattr(a, n).position, getattr(b, n).position)
                                 and np.allclose(getattr(a, n).orientation, getattr(b, n).orientation)
                                 for n in POSE_NAMES)


class Perception:
    """A pose world as a cell's perception would offer it: what it knows, and whether a
    look finds the peg; it counts its looks."""

    def __init__(self, view: WorldView | None, finds: bool = True) -> None:
        self.known, self.finds, self.looks, self.refreshed = view, finds, 0, 0

    @property
    def home_pose(self) -> Pose:
        return HOME

    def view(self, look: bool = False) -> WorldView | None:
        if look:
            self.looks += 1
            if not self.finds:
                return None
        return self.known

    def refresh(self) -> None:
        self.refreshed += 1


def test_a_view_is_the_tasks_poses_and_the_runs_state_and_back():
    state = AssemblyState(inserted=True, in_holder=False, taken_away=1, returned=2)
    view = assembly_view(HOME, poses(), state)
    assert sorted(view.poses) == sorted(POSE_NAMES) == ["extracted", "grasp", "mouth", "seat"]
    assert view.facts == {"peg_inserted"} and view.counts == {"taken_away": 1, "returned": 2}
    assert same(assembly_poses(view), poses()) and assembly_state(view) == state
    # facts and counts a world does not offer: false and none
    assert assembly_state(WorldView(HOME)) == AssemblyState(False, False, 0, 0)


def test_the_adapter_locates_the_peg_by_looking_and_reads_the_run_without():
    world = Perception(assembly_view(HOME, poses(0.52), AssemblyState(False, True, 0, 3)))
    adapted = assembly_world(world)
    assert isinstance(adapted, PoseAssemblyWorld) and assembly_world(adapted) is adapted
    assert adapted.home_pose is HOME
    assert same(adapted.locate(), poses(0.52)) and world.looks == 1
    assert same(adapted.demonstration_poses(), poses(0.52)) and world.looks == 1
    assert adapted.peg_in_holder() and not adapted.peg_inserted()
    assert adapted.state().returned == 3
    adapted.refresh()
    assert world.refreshed == 1


def test_a_world_that_sees_no_peg_locates_none():
    world = Perception(assembly_view(HOME, poses(), AssemblyState(False, False, 1, 0)), finds=False)
    adapted = assembly_world(world)
    assert adapted.locate() is None and world.looks == 1
    assert adapted.state().taken_away == 1      # it still says how the run went


def test_a_world_that_knows_nothing_or_lacks_a_pose_is_a_clear_error():
    with pytest.raises(TaskError, match="knows nothing.*'grasp', 'extracted', 'mouth', 'seat'"):
        assembly_world(Perception(None)).demonstration_poses()
    partial = WorldView(HOME, {"grasp": poses().grasp})
    with pytest.raises(KeyError, match="no pose 'extracted'; it knows \\['grasp'\\]"):
        assembly_world(Perception(partial)).locate()
    with pytest.raises(TypeError, match="must be a pose world .*got object"):
        assembly_world(object())
    # the plug-in adapts what it is given
    with pytest.raises(TypeError, match="must be a pose world"):
        AssemblyTask().demonstrations(object())


def test_the_simulated_cell_is_a_pose_world_of_its_scene():
    robot, world = AssemblySimulation(AssemblyTask(), settle=0.0).make(2)
    with robot:
        view = world.view()
        assert same(assembly_poses(view), world.scene.poses)
        assert np.allclose(view.home.position, robot.cell.home_pose.position)
        assert view.facts == {"peg_in_holder"} and view.counts == {"taken_away": 0, "returned": 0}
        looked = world.view(look=True)                  # the peg stands in its holder: nothing changes
        assert same(assembly_poses(looked), world.scene.poses) and looked.facts == view.facts
        assert looked.counts == view.counts and world.returned == 0
        adapted = assembly_world(world)
        assert same(adapted.locate(), world.scene.poses) and not adapted.peg_inserted()
        adapted.refresh()                               # a world in process caches nothing


def test_under_ros_the_task_asks_and_the_sim_node_serves_the_generic_pose_world():
    from smach_introspection.ros import pose_world
    from smach_introspection.ros.live_tasks import world_factory
    from smach_introspection.ros.sim_node import _resolve

    assert world_factory(AssemblyTask()) is pose_world.connect
    assert _resolve(AssemblyTask().simulation().ros_world_services) is pose_world.PoseWorldServices
