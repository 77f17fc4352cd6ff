"""ros/lockstep.py: when the simulator in lockstep may start the next control period."""
import threading
import time

import pytest

from smach_introspection.ros.lockstep import LockstepGate

DT = 0.01
TOL = DT / 2


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_nobody_heard_from_holds_nothing():
    gate = LockstepGate(0.5)
    gate.pose_received("/teacher")  # set-points alone make no client
    assert gate.wait(1.0, TOL) == 0.0
    assert gate.waits == 0 and gate.clients == []


def test_a_stepping_client_is_waited_for_until_it_is_done_with_the_frame():
    gate = LockstepGate(2.0)
    assert gate.done("/task", 1.00) is True  # heard from for the first time
    assert gate.done("/task", 1.00) is False and gate.clients == ["/task"]
    assert gate.wait(1.00, TOL) == 0.0  # done with the newest frame: go
    started = time.monotonic()
    threading.Timer(0.15, gate.done, ("/task", 1.01)).start()
    waited = gate.wait(1.01, TOL)
    assert 0.1 < waited < 1.0 and time.monotonic() - started < 1.0
    assert gate.waits == 1 and gate.released == 0


def test_float_noise_in_the_stamps_is_tolerated():
    gate = LockstepGate(0.5, clock=FakeClock())
    gate.done("/task", 9.0099999999)
    assert gate.wait(9.01, TOL) == 0.0


def test_the_announced_set_points_must_have_arrived():
    clock = FakeClock()
    gate = LockstepGate(0.5, clock=clock)
    gate.done("/task", 1.0, pose_commands=4)
    for _ in range(3):
        gate.pose_received("/task")
    late, _ = gate._waiting_for(1.0, TOL, clock())
    assert late == ["/task"]  # the done message overtook the last set-point
    gate.pose_received("/task")
    assert gate.wait(1.0, TOL) == 0.0


def test_a_client_that_stops_stepping_is_released_after_the_timeout_and_rejoins():
    gate = LockstepGate(0.1)
    gate.done("/task", 1.0)
    waited = gate.wait(1.01, TOL)
    assert 0.09 < waited < 0.5
    assert gate.released == 1
    assert gate.wait(1.02, TOL) == 0.0  # released: no further waits
    gate.done("/task", 1.02)  # stepping again
    threading.Timer(0.05, gate.done, ("/task", 1.03)).start()
    assert gate.wait(1.03, TOL) > 0.03
    assert gate.released == 1


@pytest.mark.parametrize("interval, phase", [(DT, 0.0), (DT, 0.3 * DT), (DT, 0.999 * DT),
                                             (2 * DT, 0.0), (2 * DT, 1.5 * DT)])
def test_a_client_of_a_resampled_stream_may_be_one_sample_behind(interval, phase):
    """A monitor of samples on a grid of its own (``interval`` apart, ``phase`` after the
    frames): the grid sample after the newest frame needs the next frame, so it is not
    waited for; a client two samples behind the newest it could have is."""
    clock = FakeClock()
    gate = LockstepGate(0.5, clock=clock)
    newest = 1.00
    last_possible = newest - ((newest - phase) % interval)  # the newest grid time <= frame
    gate.done("/monitor", last_possible, interval=interval)
    assert gate._waiting_for(newest, TOL, clock())[0] == []
    gate.done("/other", last_possible - 2 * interval, interval=interval)
    assert gate._waiting_for(newest, TOL, clock())[0] == ["/other"]


def test_the_slowest_of_several_clients_sets_the_pace():
    clock = FakeClock()
    gate = LockstepGate(0.5, clock=clock)
    gate.done("/task", 2.0)
    gate.done("/monitor", 1.99)
    assert gate._waiting_for(2.0, TOL, clock())[0] == ["/monitor"]
    gate.done("/monitor", 1.98)  # an old message arriving late changes nothing
    gate.done("/monitor", 2.0)
    assert gate._waiting_for(2.0, TOL, clock())[0] == []


def test_stop_ends_a_wait():
    gate = LockstepGate(5.0)
    gate.done("/task", 1.0)
    stop = threading.Event()
    threading.Timer(0.05, stop.set).start()
    assert gate.wait(1.01, TOL, stop.is_set) < 1.0


def test_the_timeout_must_be_positive():
    with pytest.raises(ValueError, match="timeout"):
        LockstepGate(0.0)


def test_set_points_lost_on_the_way_hold_the_sim_once_only():
    gate = LockstepGate(0.1)
    gate.done("/task", 1.0, pose_commands=5)
    for _ in range(4):  # one was dropped by a full queue
        gate.pose_received("/task")
    assert gate.wait(1.0, TOL) > 0.09 and gate.released == 1
    gate.done("/task", 1.01, pose_commands=6)
    gate.pose_received("/task")
    assert gate.wait(1.01, TOL) == 0.0
