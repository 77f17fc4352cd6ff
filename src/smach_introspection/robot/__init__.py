"""What a skill needs from an arm (``interface``), implemented by the pybullet cell
(``sim``) and, later, by a real robot's ROS topics."""
from .interface import Pose, Robot, RobotWrapper, SeenObject, SensorFrame, Twist, Wrench, motion_start

__all__ = ["Pose", "Robot", "RobotWrapper", "SeenObject", "SensorFrame", "Twist", "Wrench", "motion_start"]
