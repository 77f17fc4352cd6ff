#!/usr/bin/env python3
"""ROS node: the multimodal node: raw topics -> features, /introspection/sample, Redis (see smach_introspection/ros/multimodal_node.py)."""
import sys

from smach_introspection.ros.multimodal_node import main

if __name__ == "__main__":
    sys.exit(main())
