"""The library logs through ``logging``; a node sends those records to rosout."""
from __future__ import annotations

import logging

import rospy


class RospyHandler(logging.Handler):
    """Log records into rosout at the matching rospy level."""

    _LEVELS = ((logging.ERROR, rospy.logerr), (logging.WARNING, rospy.logwarn),
               (logging.INFO, rospy.loginfo))

    def emit(self, record: logging.LogRecord) -> None:
        try:
            message = self.format(record)
        except Exception:  # pragma: no cover - logging must not raise
            return
        for level, log in self._LEVELS:
            if record.levelno >= level:
                log(message)
                return
        rospy.logdebug(message)


def route_library_logs(level: int = logging.WARNING) -> None:
    """Send the library's (``smach_introspection.*``) log records at ``level`` and above
    to rosout, once per process."""
    library = logging.getLogger("smach_introspection")
    if not any(isinstance(h, RospyHandler) for h in library.handlers):
        library.addHandler(RospyHandler())
    library.setLevel(level)
    library.propagate = False
