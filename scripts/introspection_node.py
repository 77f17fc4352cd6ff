#!/usr/bin/env python3
"""ROS node: the introspection node: skill monitors, identification, /introspection/anomaly (see smach_introspection/ros/introspection_node.py)."""
import sys

from smach_introspection.ros.introspection_node import main

if __name__ == "__main__":
    sys.exit(main())
