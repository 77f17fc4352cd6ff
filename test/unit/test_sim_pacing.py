"""Wall-clock pacing of the sim loop without ROS (robot/sim/pacing.py), on a fake clock:
one period per slot, a short hiccup caught up with wall-clock stamps and given up at once
under simulated time, a long lag given up, waits and restarts that are no misses."""
from __future__ import annotations

import pytest

from smach_introspection.robot.sim.pacing import Miss, Pacer


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds


def _pacer(clock: FakeClock, catch_up: bool = True, period: float = 0.01) -> Pacer:
    pacer = Pacer(period, catch_up=catch_up, clock=clock, sleep=clock.sleep)
    pacer.start()
    return pacer


def test_on_time_periods_sleep_to_their_slots():
    clock = FakeClock()
    pacer = _pacer(clock)
    for _ in range(3):
        clock.now += 0.004  # the period's work
        assert pacer.tick() is None
    assert clock.sleeps == pytest.approx([0.006, 0.006, 0.006])
    assert clock.now == pytest.approx(100.03)


def test_a_short_hiccup_is_caught_up_with_wall_clock_stamps():
    clock = FakeClock()
    pacer = _pacer(clock)
    clock.now += 0.055  # 45 ms behind: later than LATE, under MAX_LAG
    ticks = [pacer.tick() for _ in range(5)]  # back to back until the schedule is met
    assert [m.behind for m in ticks[:3]] == pytest.approx([0.045, 0.035, 0.025])
    assert not any(m.resynced for m in ticks[:3]) and ticks[3:] == [None, None]
    assert clock.sleeps == []
    assert pacer.tick() is None and clock.sleeps == pytest.approx([0.005])  # on its slot again


def test_under_simulated_time_every_miss_is_given_up():
    clock = FakeClock()
    pacer = _pacer(clock, catch_up=False)
    clock.now += 0.05
    assert pacer.tick() == Miss(pytest.approx(0.04), True)
    assert pacer.tick() is None and clock.sleeps == pytest.approx([0.01])  # at its pace


def test_a_long_lag_is_given_up_and_a_small_one_is_no_miss():
    clock = FakeClock()
    pacer = _pacer(clock)
    clock.now += 0.025  # 15 ms behind: under LATE
    assert pacer.tick() is None
    clock.now += 0.5
    miss = pacer.tick()
    assert miss is not None and miss.resynced and miss.behind > 0.1
    assert pacer.tick() is None and clock.sleeps == pytest.approx([0.01])


def test_waits_and_restarts_are_no_misses():
    clock = FakeClock()
    pacer = _pacer(clock)
    clock.now += 0.3  # a lockstep wait
    pacer.waited()
    assert pacer.tick() is None and clock.sleeps == pytest.approx([0.01])
    pacer.restart()
    clock.now += 0.3  # a reset's pause
    assert pacer.tick() is None and clock.sleeps[-1] == pytest.approx(0.01)


def test_as_fast_as_possible_only_yields():
    clock = FakeClock()
    pacer = _pacer(clock, period=0.0)
    clock.now += 1.0
    assert pacer.tick() is None and clock.sleeps == [0]
    with pytest.raises(ValueError):
        Pacer(-0.01)
