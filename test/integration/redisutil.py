"""Helpers for tests against a real redis-server (Debian's, /usr/bin/redis-server).

Each test module starts its own server on a private unix socket through the library's
``RedisServer`` (the same helper launch files use). A test that only reads and writes may
use a server given in SMACH_INTROSPECTION_REDIS_URL instead (keys under a unique prefix,
deleted afterwards); a test that kills and restarts the server always starts its own.
When redis-server is missing the tests FAIL (never skip), as with ROS in rosutil.
"""

import os
import shutil
import time
import uuid

import pytest

URL_ENV = "SMACH_INTROSPECTION_REDIS_URL"


def require_redis_server():
    """The path of redis-server, or fail the calling test with how to get it."""
    path = shutil.which("redis-server")
    if path is None:
        pytest.fail("redis-server is not installed: run `make setup` (requirements/apt.txt "
                    "lists Debian's redis-server)", pytrace=False)
    return path


def given_url():
    """The Redis URL given in the environment, or None (then tests start their own)."""
    return os.environ.get(URL_ENV) or None


def unique_prefix(name="test"):
    """A key prefix no other test (or run) uses, so tests can share one server."""
    return "si-test:%s:%s" % (name, uuid.uuid4().hex[:12])


def delete_prefix(client, prefix):
    """Delete every key under ``prefix`` (cleanup on a shared server)."""
    keys = list(client.scan_iter(match=prefix + ":*", count=1000))
    if keys:
        client.delete(*keys)


def paced(n, period, start=None):
    """Yield 0..n-1, the k-th not before start + k * period (wall clock), like a sensor
    at 1 / period Hz. A late step is not made up by skipping: the next comes at once."""
    t0 = time.monotonic() if start is None else start
    for k in range(n):
        delay = t0 + k * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        yield k
