#!/usr/bin/env python3
"""ROS node: the diagnosis node: /introspection/classify from Redis windows (see smach_introspection/ros/diagnosis_node.py)."""
import sys

from smach_introspection.ros.diagnosis_node import main

if __name__ == "__main__":
    sys.exit(main())
