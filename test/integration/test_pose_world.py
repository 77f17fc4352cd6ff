"""The pose world over ROS (ros/pose_world.py): the sim node serves a task's simulated
pose world on ``~world/poses``, and the task runner's client reads the same view of it,
poses, facts and counts, as the task would in process; a world that sees nothing is
answered as such, and a service that is not there is a clear error."""
from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from integration.rosutil import wait_for
from smach_introspection.robot import Pose
from smach_introspection.tasks.plugin import AnomalyKinds, TaskPlugin
from smach_introspection.tasks.pose_world import WorldView

pytestmark = pytest.mark.integration

MARK = np.array([0.5, 0.1, 0.02])


class MarkWorld:
    """A pose world: one mark on the table, which a look may find gone."""

    def __init__(self, cell):
        from smach_introspection.robot.sim.human import SimulatedHuman

        self.cell, self.human = cell, SimulatedHuman(cell)
        self.gone, self.looks = False, 0

    @property
    def home_pose(self):
        return self.cell.home_pose

    def view(self, look=False):
        if look:
            self.looks += 1
        if self.gone:
            return None
        home = self.home_pose
        return WorldView(home, {"mark": Pose(MARK, home.orientation), "above": Pose(MARK + [0, 0, 0.1], home.orientation)},
                         frozenset({"mark_seen"}), {"looks": self.looks})


class MarkTask(TaskPlugin):
    name, skills, durations = "mark", ("reach",), {"reach": 1.0}
    ros_world_factory = "smach_introspection.ros.pose_world:connect"

    def build(self, robot, world, dmps, durations=None):
        raise NotImplementedError("only the world is asked here")

    def demonstrations(self, world, durations=None):
        return {}

    def simulation(self):
        from smach_introspection.tasks.simulation import SceneSimulation

        class MarkSimulation(SceneSimulation):
            anomalies = AnomalyKinds(accidental=(), skills={})
            ros_world_services = "smach_introspection.ros.pose_world:PoseWorldServices"

            def world(self, robot, objects=None):
                return MarkWorld(robot.cell)

        return MarkSimulation(self)


@pytest.fixture
def mark_sim(ros_node):
    from smach_introspection.ros import sim_node

    settings = sim_node.SimNodeSettings(task=f"{__name__}:MarkTask", rate_factor=0.0, seed=3)
    node = sim_node.SimNode(settings, namespace=f"/pose_world_{os.getpid()}")
    thread = threading.Thread(target=node.run, daemon=True)
    thread.start()
    wait_for(lambda: node.calls.running.is_set(), 10.0, "the sim loop")
    yield node
    node.stop()
    thread.join(5.0)
    node.close()


def test_the_task_runner_reads_the_sim_nodes_pose_world_as_the_task_would(mark_sim):
    from smach_introspection.ros.live_tasks import world_factory

    world = world_factory(MarkTask())(mark_sim.topic("world"), 10.0)
    try:
        here = mark_sim.world
        assert np.allclose(world.home_pose.position, here.home_pose.position)
        view = world.view()
        assert sorted(view.poses) == ["above", "mark"]
        assert np.allclose(view.pose("mark").position, MARK)
        assert np.allclose(view.pose("above").orientation, here.home_pose.orientation)
        assert view.facts == {"mark_seen"} and view.counts == {"looks": 0}
        assert world.view(look=True).counts == {"looks": 1} and here.looks == 1
        with pytest.raises(KeyError, match="no pose 'peg'"):
            view.pose("peg")
        here.gone = True
        assert world.view(look=True) is None
        assert world.refresh() is None          # nothing seen, but the home pose is still known
        assert np.allclose(world.home_pose.position, here.home_pose.position)
    finally:
        world.close()


def test_a_pose_world_that_is_not_served_is_a_clear_error(ros_node):
    from smach_introspection.ros.pose_world import RosPoseWorld, WorldUnavailable, connect

    with pytest.raises(WorldUnavailable, match="no world service .*/nowhere/poses within 0.5 s"):
        connect("/nowhere", 0.5)
    with pytest.raises(ValueError, match="timeout must be > 0"):
        RosPoseWorld("/nowhere", timeout=0)
