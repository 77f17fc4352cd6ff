"""A live web viewer of a running task: its graph with the active state, the anomaly
events with their diagnosis, and the log-likelihood against its threshold.

ROS-free: the ROS node (``smach_introspection.ros.viewer_node``) feeds a
:class:`ViewerState`, and a :class:`ViewerServer` serves it as a page (static files in
``static/``, no build step, no external resources).
"""
from .graph import ViewerError, render_svg, structure_dot
from .server import ViewerServer
from .state import ViewerState

__all__ = ["ViewerError", "ViewerServer", "ViewerState", "render_svg", "structure_dot"]
