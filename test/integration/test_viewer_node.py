"""The live viewer (ros/viewer_node.py) in a real headless Chromium, during a real run:
the example task (example.launch: a StateMachine with a Concurrence, its
IntrospectionServer) on the session's master, the viewer node launched beside it. The
page must draw the graph (its Concurrence collapsed into one node, marked while a state
inside it runs), follow the active state as it changes, and show the
log-likelihood and anomaly topics; a screenshot of the page while the task works is
saved (its path is printed)."""
from __future__ import annotations

import json
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

from integration.rosutil import free_port, wait_for
from integration.webdriver import HeadlessChromium

pytestmark = pytest.mark.integration


def _launch(master, *args):
    return subprocess.Popen(["roslaunch", "smach_introspection", *args], env=master.env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _state(url):
    with urllib.request.urlopen(url + "state", timeout=2) as response:
        return json.loads(response.read())


def _stop(proc):
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.stdout.read() if proc.stdout else ""


@pytest.mark.timeout(120)
def test_the_page_follows_a_running_task_in_chromium(ros_master, ros_node, ros_env):
    from std_msgs.msg import Float64

    import rospy
    from smach_introspection.msg import AnomalyEvent

    port = free_port()
    url = f"http://127.0.0.1:{port}/"
    viewer = _launch(ros_master, "viewer.launch", "server_name:=example", f"port:={port}",
                     "collapse:=Concurrence")
    task = browser = None
    try:
        def up():
            try:
                return _state(url)
            except OSError:
                return None
        wait_for(lambda: up() is not None, 30, "the viewer's page")
        browser = HeadlessChromium()
        browser.get(url)
        browser.wait_for("document.getElementById('connection').textContent.length > 0", 10)
        # the task starts once the viewer listens to its status: every state change is seen
        task = _launch(ros_master, "example.launch", "steps:=40", "step_time:=0.1",
                       "wait_for_subscribers:=10")
        first = browser.wait_for(
            "(document.getElementById('active').textContent.match(/\\/EXAMPLE[^\\s,]*/) || [''])[0]", 30)
        browser.wait_for("document.querySelectorAll('#graph g.node').length >= 3", 10)
        highlighted = browser.wait_for("document.querySelectorAll('#graph g.node.active').length", 10)
        assert highlighted >= 1
        # WORK is one node; it is marked while MOVE and MONITOR inside it run
        assert browser.script("return !!document.getElementById('/EXAMPLE/WORK') && "
                              "!document.getElementById('/EXAMPLE/WORK/MOVE');")
        if first.startswith("/EXAMPLE/WORK/"):
            assert browser.wait_for("document.getElementById('/EXAMPLE/WORK')"
                                    ".classList.contains('active')", 10)
        # the plot and the events table follow their topics
        loglik = rospy.Publisher("/introspection/loglik", Float64, queue_size=10)
        threshold = rospy.Publisher("/introspection/loglik_threshold", Float64, queue_size=10)
        anomaly = rospy.Publisher("/introspection/anomaly", AnomalyEvent, queue_size=10)
        diagnosis = rospy.Publisher("/introspection/diagnosis", AnomalyEvent, queue_size=10)
        wait_for(lambda: loglik.get_num_connections() and anomaly.get_num_connections()
                 and threshold.get_num_connections() and diagnosis.get_num_connections(), 10,
                 "the viewer's subscriptions")
        for k in range(50):
            loglik.publish(Float64(-10.0 * k))
            threshold.publish(Float64(-300.0))
            time.sleep(0.005)
        # as the introspection node flags it, then as the task runner names it
        event = AnomalyEvent(skill="move", task_path="/EXAMPLE/WORK/MOVE", detector="gradient",
                             score=-500.0, threshold=-300.0)
        event.header.stamp = rospy.Time.now()
        anomaly.publish(event)
        browser.wait_for("document.querySelectorAll('#events tr').length >= 2", 10)
        event.label, event.probability = "human_collision", 0.93
        diagnosis.publish(event)
        browser.wait_for("document.getElementById('events').textContent.includes('human_collision')", 10)
        assert "0.93" in browser.script("return document.getElementById('events').textContent;")
        shot = browser.screenshot(Path(ros_env["ROS_HOME"]) / "viewer_screenshot.png")
        assert shot.stat().st_size > 10_000
        # PREPARE and PLACE take no time (the page may never show them); WORK lasts 4 s:
        # wait for the page to leave it (PLACE, or nothing active once the task ended)
        changed = browser.wait_for(
            f"(t => !t.includes({json.dumps(first)}) && t)"
            "(document.getElementById('active').textContent)", 30)
        print(f"active {first} -> {changed}; screenshot while {first} ran: {shot}")
        state = _state(url)
        assert len(state["loglik"]["value"]) == 50 and state["anomaly_count"] == 1
        assert state["status_count"] >= 2
        seen = {path for _, active in state["transitions"] for path in active}
        assert {"/EXAMPLE/WORK/MOVE", "/EXAMPLE/WORK/MONITOR", "/EXAMPLE/PLACE"} <= seen, seen
    finally:
        if browser is not None:
            browser.close()
        log = _stop(task) if task is not None else ""
        log += _stop(viewer)
    assert "Traceback" not in log, log[-3000:]
