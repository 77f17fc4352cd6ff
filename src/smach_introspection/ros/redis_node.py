"""The Redis of the sample buffer as a ROS node (``redis``; ``/introspection/redis`` under
``launch/introspection.launch``).

Unless ``~redis_url`` is given, it starts a private redis-server (``buffer.RedisServer``:
a unix socket in a fresh directory, no TCP, nothing saved to disk) and supervises it: a
redis-server that dies (crash, OOM kill, SIGKILL) is started again on the same socket
within ``~check_period`` s, so the buffer's writers reconnect and replay what Redis lost
(``buffer.SampleBuffer`` keeps the recent samples). With ``~redis_url`` it starts
nothing and only tells the others where that Redis is.

Out (latched):
    ~url     std_msgs/String  the URL for ``SampleBuffer`` (unix:///.../redis.sock)
    ~status  std_msgs/String  JSON: {"url", "managed", "running", "pid", "restarts"},
                              republished on every change (a restart gives a new pid)
and the parameter ``/introspection/redis_url`` (``~url_param``) with the URL.

Parameters: ``~redis_url`` ("" = start one), ``~dir`` (its directory; "" = a new temp
dir), ``~persistent`` (false: an append-only file would survive restarts),
``~check_period`` (0.1 s), ``~url_param`` ("/introspection/redis_url"). The server is
stopped when the node shuts down.

The helper at the end (:func:`redis_url`) is shared by the
nodes that use the buffer.
"""
from __future__ import annotations

import json
import threading
from dataclasses import dataclass
from typing import Any

import rospy
from std_msgs.msg import String

from smach_introspection.buffer import RedisServer, normalize_url
from smach_introspection.ros.params import RosParams, param, run_node

URL_TOPIC = "/introspection/redis/url"
URL_PARAM = "/introspection/redis_url"


@dataclass(frozen=True)
class RedisNodeSettings(RosParams):
    """The node's parameters (see ``ros/params.py`` for how they are checked)."""

    redis_url: str = param("", "use this Redis (redis://host:port or a unix socket path) instead "
                               "of starting a private redis-server")
    dir: str = param("", "directory of the private server's socket and files; empty: a new "
                         "temporary one")
    persistent: bool = param(False, "keep the private server's data across restarts (AOF)")
    check_period: float = param(0.1, "s between checks that the server is alive",
                                low=0.0, low_open=True)
    url_param: str = param(URL_PARAM, "parameter the URL is also written to; empty: none")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.redis_url:
            normalize_url(self.redis_url)  # ValueError names what is wrong


class RedisNode:
    """Starts (or forwards) the Redis; ``check()`` restarts a dead server. rospy must be
    initialised; ``namespace`` "~" gives the node's private topics."""

    def __init__(self, settings: RedisNodeSettings | None = None, namespace: str = "~") -> None:
        self.settings = settings or RedisNodeSettings()
        if namespace and not namespace.endswith(("/", "~")):
            namespace += "/"
        self.server: RedisServer | None = None
        self.restarts = 0
        self._lock = threading.Lock()
        self._url_pub = rospy.Publisher(namespace + "url", String, queue_size=1, latch=True)
        self._status_pub = rospy.Publisher(namespace + "status", String, queue_size=10, latch=True)
        if self.settings.redis_url:
            self.url = normalize_url(self.settings.redis_url)
            rospy.loginfo(f"redis: using the Redis at {self.url} (not started here)")
        else:
            self.server = RedisServer(self.settings.dir or None, persistent=self.settings.persistent)
            self.url = self.server.url
            rospy.loginfo(f"redis: started redis-server (pid {self.server.pid}) at {self.url}")
        if self.settings.url_param:
            rospy.set_param(self.settings.url_param, self.url)
        self._url_pub.publish(String(self.url))
        self._publish_status()

    @property
    def url_topic(self) -> str:
        return self._url_pub.resolved_name

    @property
    def status_topic(self) -> str:
        return self._status_pub.resolved_name

    def status(self) -> dict[str, Any]:
        server = self.server
        return {"url": self.url, "managed": server is not None,
                "running": bool(server is None or server.running),
                "pid": None if server is None else server.pid, "restarts": self.restarts}

    def _publish_status(self) -> None:
        self._status_pub.publish(String(json.dumps(self.status())))

    def check(self) -> bool:
        """Restart the managed server if it died; True if it is running (or external)."""
        with self._lock:
            server = self.server
            if server is None or server.running:
                return True
            code = server.proc.returncode if server.proc is not None else None
            rospy.logerr(f"redis: redis-server exited (code {code}); restarting it on {self.url}")
            try:
                server.start()
            except (RuntimeError, OSError) as error:
                rospy.logerr_throttle(5.0, f"redis: restart failed: {error}")
                return False
            self.restarts += 1
            rospy.logwarn(f"redis: redis-server restarted (pid {server.pid}, restart "
                          f"{self.restarts}); it starts empty: the buffer's writers replay "
                          f"their recent samples")
            self._publish_status()
            return True

    def spin(self) -> None:
        """Supervise until rospy shuts down."""
        period = self.settings.check_period
        while not rospy.is_shutdown():
            self.check()
            rospy.rostime.wallsleep(period)  # wall time: /clock may be paused

    def close(self) -> None:
        if self.server is not None:
            self.server.close()
            rospy.loginfo("redis: redis-server stopped")
        if self.settings.url_param:
            try:
                rospy.delete_param(self.settings.url_param)
            except (KeyError, OSError, rospy.ROSException):
                pass
        self._url_pub.unregister()
        self._status_pub.unregister()


# --- shared by the nodes that use the buffer ----------------------------------------------
def redis_url(given: str = "", topic: str = URL_TOPIC, timeout: float = 30.0) -> str:
    """The Redis URL: ``given`` if set, else the redis node's latched ``topic`` (waiting
    up to ``timeout`` s of wall time). Raises RuntimeError when none comes."""
    if given:
        return normalize_url(given)
    done = threading.Event()
    got: list[str] = []

    def on_url(msg: String) -> None:
        if msg.data and not got:
            got.append(msg.data)
            done.set()

    subscriber = rospy.Subscriber(topic, String, on_url, queue_size=1)
    try:
        if not done.wait(timeout):
            raise RuntimeError(f"no Redis URL on {topic} within {timeout:g} s: start the redis "
                               f"node (launch/introspection.launch does) or set ~redis_url")
    finally:
        subscriber.unregister()
    return normalize_url(got[0])


def main() -> int:
    return run_node("redis", RedisNodeSettings, RedisNode, started=lambda node, settings: "",
                    spin=lambda node: node.spin())
