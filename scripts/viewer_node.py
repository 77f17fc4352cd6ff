#!/usr/bin/env python3
"""ROS node: the live web viewer of a running task (see smach_introspection/ros/viewer_node.py)."""
import sys

from smach_introspection.ros.viewer_node import main

if __name__ == "__main__":
    sys.exit(main())
