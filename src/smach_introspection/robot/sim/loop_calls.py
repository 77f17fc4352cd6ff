"""Calls handed over to the one thread that steps the simulator: pybullet and the cell are
touched by that thread alone, so another thread (a service callback) hands its call over
and waits; the loop serves the calls between its periods. ROS-free: the sim node's
services go through it.
"""
from __future__ import annotations

import logging
import queue
import threading
import time
from typing import Any, Callable

LOG = logging.getLogger(__name__)
TIMEOUT = 30.0  # s of wall time a call waits for the loop


class _Call:
    def __init__(self, handler: Callable[[Any], Any], request: Any, error: Callable[[str], Any]) -> None:
        self.handler, self.request, self.error = handler, request, error
        self.response: Any = None
        self.done = threading.Event()


class LoopCalls:
    """``submit`` (any thread) waits for the loop to run ``handler(request)`` and returns
    its answer, or ``error(why)`` when the loop does not run, stops, fails the call or
    does not answer within ``timeout`` s. ``running`` is set while the loop serves
    (``serve()`` between its periods; ``drop()`` once it ends). ``wake``: called after
    each hand-over (to cut a wait of the loop short)."""

    def __init__(self, timeout: float = TIMEOUT, wake: Callable[[], None] | None = None) -> None:
        self.timeout, self.wake = timeout, wake
        self.running = threading.Event()
        self._calls: "queue.Queue[_Call]" = queue.Queue()

    @property
    def pending(self) -> bool:
        return not self._calls.empty()

    def submit(self, handler: Callable[[Any], Any], request: Any, error: Callable[[str], Any]) -> Any:
        if not self.running.is_set():
            return error("the simulator loop is not running")
        call = _Call(handler, request, error)
        self._calls.put(call)
        if self.wake is not None:
            self.wake()
        deadline = time.monotonic() + self.timeout
        while not call.done.wait(0.05):
            if not self.running.is_set():
                self.drop()  # the loop ended after this was handed over
            elif time.monotonic() > deadline:
                return error(f"the simulator loop did not answer within {self.timeout} s")
        return call.response if call.response is not None else error("the simulator stopped")

    def serve(self) -> None:
        """Run the waiting calls (in the loop's thread); a failing one is answered with
        its error, the loop goes on."""
        while True:
            try:
                call = self._calls.get_nowait()
            except queue.Empty:
                return
            try:
                call.response = call.handler(call.request)
            except Exception as error:  # a call must be answered, not kill the loop
                message = f"failed: {type(error).__name__}: {error}"
                LOG.error("sim: a service request %s", message)
                call.response = call.error(message)
            finally:
                call.done.set()

    def drop(self) -> None:
        """Answer the waiting calls with "stopped" (the loop is gone)."""
        while True:
            try:
                self._calls.get_nowait().done.set()
            except queue.Empty:
                return
