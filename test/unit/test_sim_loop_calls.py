"""Calls handed over to the sim loop's thread without ROS (robot/sim/loop_calls.py)."""
from __future__ import annotations

import threading
import time

from smach_introspection.robot.sim.loop_calls import LoopCalls


def _serve_in_a_thread(calls: LoopCalls, stop: threading.Event) -> threading.Thread:
    def loop():
        calls.running.set()
        while not stop.is_set():
            calls.serve()
            time.sleep(0.001)
        calls.running.clear()
        calls.drop()

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    while not calls.running.is_set():
        time.sleep(0.001)
    return thread


def test_a_call_runs_in_the_loop_thread_and_returns_its_answer():
    woken = []
    calls = LoopCalls(wake=lambda: woken.append(1))
    stop = threading.Event()
    thread = _serve_in_a_thread(calls, stop)
    try:
        answer = calls.submit(lambda request: (request, threading.current_thread() is thread), 4, str)
        assert answer == (4, True) and woken == [1]
    finally:
        stop.set()
        thread.join()


def test_without_the_loop_or_when_a_call_fails_the_error_answers():
    calls = LoopCalls(timeout=0.2)
    assert calls.submit(lambda r: r, 1, lambda why: f"error: {why}") == "error: the simulator loop is not running"
    calls.running.set()  # the loop claims to run but never serves
    assert "did not answer within 0.2 s" in calls.submit(lambda r: r, 1, lambda why: why)
    assert calls.pending
    calls.drop()
    assert not calls.pending

    def broken(request):
        raise RuntimeError("no such object")

    stop = threading.Event()
    thread = _serve_in_a_thread(calls, stop)
    try:
        assert calls.submit(broken, None, lambda why: why) == "failed: RuntimeError: no such object"
    finally:
        stop.set()
        thread.join()


def test_a_loop_that_stops_answers_its_waiting_calls():
    calls = LoopCalls()
    calls.running.set()
    answers = []
    caller = threading.Thread(target=lambda: answers.append(calls.submit(lambda r: r, 1, lambda why: why)))
    caller.start()
    while not calls.pending:
        time.sleep(0.001)
    calls.running.clear()  # the loop is gone without serving
    caller.join(5.0)
    assert answers == ["the simulator stopped"]
