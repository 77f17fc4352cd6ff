#!/usr/bin/env python3
"""ROS node: the sample buffer's private redis-server, supervised (see smach_introspection/ros/redis_node.py)."""
import sys

from smach_introspection.ros.redis_node import main

if __name__ == "__main__":
    sys.exit(main())
