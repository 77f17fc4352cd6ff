#!/usr/bin/env python3
"""ROS node: a task with introspection and recovery (see smach_introspection/ros/task_runner_node.py)."""
import sys

from smach_introspection.ros.task_runner_node import main

if __name__ == "__main__":
    sys.exit(main())
