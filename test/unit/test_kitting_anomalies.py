"""Anomaly injection in the simulated kitting cell (the generic effects and kitting's lid,
in kitting's scene, timed by kitting's profile): each anomaly leaves the signature it
should in the robot's signals, against the nominal run of the same seed (which the
anomalous run equals, bit for bit, until the logged onset), and the ground-truth log
says when and in which skill — real pybullet physics, one or two objects per run."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from smach_introspection.robot.sim import SimConfig, SimRobot
from smach_introspection.robot.sim.anomalies import AnomalyInjector, InjectedAnomaly, Planned, TaskProfile
from smach_introspection.tasks.kitting.plugin import KittingTask
from smach_introspection.tasks.kitting import KittingConfig, build_kitting_task
from smach_introspection.tasks.kitting.anomalies import KittingProfile, LidConfig, transfer_bottom
from smach_introspection.tasks.kitting.scene import KittingScene, SimKittingWorld
from smach_introspection.tasks.kitting.sim import (
    KITTING_ANOMALIES,
    KittingSimulation,
    kitting_injector,
    kitting_profile,
)

SKILLS = KITTING_ANOMALIES.skills


def kitting_schedule(seed, rate: float, **options):
    return kitting_profile().schedule(seed, rate, **options)

SEED = 0
DT = 0.01
G = 9.81


@dataclass
class Run:
    outcome: str
    frames: list
    injector: AnomalyInjector | None
    human: SimKittingWorld
    specs: list

    def series(self, name: str) -> np.ndarray:
        get = {
            "force": lambda f: f.wrench.force,
            "tactile": lambda f: f.tactile_left.sum() + f.tactile_right.sum(),
            "width": lambda f: f.gripper_width,
            "efforts": lambda f: f.joint_efforts,
        }[name]
        return np.array([get(f) for f in self.frames])

    @property
    def times(self) -> np.ndarray:
        return np.array([f.time for f in self.frames])

    def starts(self, skill: str) -> list[float]:
        """Start times (world clock) of each execution of ``skill``: its first frame is
        stamped one period after the start."""
        out, previous = [], None
        for f in self.frames:
            if f.skill == skill and previous != skill:
                out.append(round(f.time - DT, 6))
            previous = f.skill
        return out

    @property
    def log(self) -> list[InjectedAnomaly]:
        assert self.injector is not None
        return self.injector.log


def _run(plan=(), n_objects=1, schedule=None, injector=True, hook=None) -> Run:
    with SimRobot(SimConfig(seed=SEED), scene=KittingScene()) as robot:
        human = SimKittingWorld(robot.cell, n_objects=n_objects)
        inj = (AnomalyInjector(robot, human.human, plan=plan, schedule=schedule, task=kitting_profile())
               if injector else None)
        skills = KittingTask().learn_skills(robot, human)
        if hook is not None:
            robot.world.add_step_hook(lambda world: hook(inj))
        task = build_kitting_task(robot, human, skills)
        frames = []
        step = robot.step

        def recording_step():
            frame = step()
            frames.append(frame)
            return frame

        robot.step = recording_step  # type: ignore[method-assign]
        outcome = task.execute()
        return Run(outcome, frames, inj, human, list(robot.cell.specs))


@pytest.fixture(scope="module")
def nominal() -> Run:
    """Two objects, the injector installed with nothing to do."""
    run = _run(n_objects=2)
    assert run.outcome == "succeeded" and run.log == []
    return run


def _same(a, b) -> bool:
    return (np.array_equal(a.wrench.force, b.wrench.force) and np.array_equal(a.wrench.torque, b.wrench.torque)
            and np.array_equal(a.pose.position, b.pose.position)
            and np.array_equal(a.tactile_left, b.tactile_left) and a.gripper_width == b.gripper_width
            and a.skill == b.skill and a.time == b.time)


def _nominal_until(run: Run, nominal: Run, onset: float) -> None:
    """The run is the nominal one up to ``onset``; the first frame after it is the
    first that may differ."""
    before = [i for i, f in enumerate(run.frames) if f.time <= onset + 1e-9]
    assert before and all(_same(run.frames[i], nominal.frames[i]) for i in before)


def _window(run: Run, start: float, stop: float) -> slice:
    t = run.times
    return slice(int(np.searchsorted(t, start + 1e-9)), int(np.searchsorted(t, stop + 1e-9)))


def _force_change(run: Run, nominal: Run, start: float, stop: float) -> np.ndarray:
    w = _window(run, start, stop)
    return np.linalg.norm(run.series("force")[w] - nominal.series("force")[w], axis=1)


# --- ground truth without any anomaly ---------------------------------------------------------

def test_an_idle_injector_changes_nothing(nominal):
    bare = _run(n_objects=1, injector=False)
    # one object: the same frames as the two-object run until the first object is packed
    end = nominal.starts("retract")[0] + 1.0
    shared = [i for i, f in enumerate(bare.frames) if f.time <= end]
    assert len(shared) > 1500
    assert all(_same(bare.frames[i], nominal.frames[i]) for i in shared)


# --- human collisions ----------------------------------------------------------------------------

def test_human_collision_on_the_hand(nominal):
    push = dict(target="panda_hand", peak_force=30.0, duration=0.3, direction=[0.0, 1.0, 0.0])
    run = _run([Planned("human_collision", "pre_pick", at=1.0, params=push)])
    (entry,) = run.log
    start = run.starts("pre_pick")[0]
    assert (entry.label, entry.skill, entry.skill_index) == ("human_collision", "pre_pick", 0)
    assert entry.time == pytest.approx(start + 1.0, abs=1e-6)
    assert entry.params["peak_force"] == 30.0 and entry.params["target"] == "panda_hand"
    _nominal_until(run, nominal, entry.time)
    change = _force_change(run, nominal, entry.time, entry.time + 0.3)
    assert change[0] > 0.0  # the first frame after the onset shows it
    assert 27.0 < change.max() < 33.0  # the half sine's peak, through the wrist
    assert np.argmax(change) in range(12, 19)  # ... in the middle of the 0.3 s push
    # the nominal wrist reads a couple of newtons in pre_pick
    w = _window(nominal, start, start + 2.0)
    assert np.linalg.norm(nominal.series("force")[w], axis=1).max() < 5.0
    after = _force_change(run, nominal, entry.time + 0.35, entry.time + 0.6)
    assert after.max() < 2.0  # it is over


def test_a_push_on_the_upper_arm_shows_in_the_joints_not_at_the_wrist(nominal):
    push = dict(target="panda_link5", peak_force=40.0, duration=0.3, direction=[0.0, 1.0, 0.0])
    run = _run([Planned("human_collision", "pre_pick", at=1.0, params=push)])
    (entry,) = run.log
    _nominal_until(run, nominal, entry.time)
    w = _window(run, entry.time, entry.time + 0.3)
    assert _force_change(run, nominal, entry.time, entry.time + 0.3).max() < 0.5  # a weak one
    efforts = np.abs(run.series("efforts")[w] - nominal.series("efforts")[w]).max()
    assert efforts > 5.0  # N m


def test_human_collision_with_object(nominal):
    push = dict(target="object", peak_force=15.0, duration=0.2, direction=[1.0, 0.0, 0.0])
    run = _run([Planned("human_collision_with_object", "pre_place", at=0.8, params=push)])
    (entry,) = run.log
    assert (entry.skill, entry.skill_index) == ("pre_place", 0)
    assert entry.params["object"] == run.specs[0].name and entry.params["target"] == "object"
    assert entry.time == pytest.approx(run.starts("pre_place")[0] + 0.8, abs=1e-6)
    _nominal_until(run, nominal, entry.time)
    assert _force_change(run, nominal, entry.time, entry.time + 0.2).max() > 10.0


def test_human_collisions_wait_for_the_right_hand_state():
    # not carrying in lift: a human_collision planned there cannot happen
    run = _run([Planned("human_collision", "lift", at=0.2, execution=0),
                Planned("human_collision_with_object", "pre_pick", at=0.2, execution=0)])
    assert run.log == []
    assert {p.label for p, _ in run.injector.skipped} == {"human_collision", "human_collision_with_object"}


# --- tool collision ----------------------------------------------------------------------------------

def test_tool_collision(nominal):
    tool = dict(static=False, mass=3.0, overlap=0.03, gap=0.04)
    run = _run([Planned("tool_collision", "pre_pick", fraction=0.3, params=tool)])
    (entry,) = run.log
    start = run.starts("pre_pick")[0]
    assert (entry.skill, entry.skill_index) == ("pre_pick", 0)
    due = start + 0.3 * KittingConfig().durations["pre_pick"]
    assert due <= entry.time < due + 0.5  # 4 cm ahead of a hand moving at 0.1-0.4 m/s
    assert entry.params["mass"] == 3.0 and 0.0 < entry.params["height"] < 0.6
    _nominal_until(run, nominal, entry.time)
    change = _force_change(run, nominal, entry.time, entry.time + 1.0)
    assert change[0] > 0.0 and change.max() > 10.0
    assert entry.params["removed_at"] > entry.time


# --- object slip -----------------------------------------------------------------------------------------

def test_object_slip(nominal):
    slip = dict(pull=False, relative_friction=0.2, ramp=0.1)
    run = _run([Planned("object_slip", "pre_place", at=0.8, params=slip)])
    (entry,) = run.log
    spec = run.specs[0]
    assert (entry.skill, entry.skill_index) == ("pre_place", 0) and entry.params["object"] == spec.name
    begun = run.starts("pre_place")[0] + 0.8
    # the friction falls for a while before it stops holding: that is the onset
    assert begun < entry.time < begun + 0.1
    assert entry.params["friction_after"] < entry.params["holding_friction"] < entry.params["friction_before"]
    _nominal_until(run, nominal, entry.time)
    w = _window(run, entry.time + 0.5, entry.time + 1.0)
    weight = spec.mass * G
    assert np.linalg.norm(nominal.series("force")[w], axis=1).min() > 0.7 * weight
    assert np.linalg.norm(run.series("force")[w], axis=1).max() < 0.2 * weight + 1.0  # weight gone
    assert nominal.series("tactile")[w].min() > 10.0
    assert np.all(run.series("tactile")[w] == 0.0)  # the pads feel nothing
    assert entry.time < entry.params["left_hand_at"] < entry.time + 0.5


# --- no object -------------------------------------------------------------------------------------------

def test_no_object(nominal):
    run = _run([Planned("no_object", "pre_pick", at=0.5)])
    (entry,) = run.log
    assert (entry.label, entry.skill, entry.skill_index) == ("no_object", "pick", 0)
    assert entry.params["removed_in"] == "pre_pick"
    assert entry.params["removed_at"] == pytest.approx(run.starts("pre_pick")[0] + 0.5, abs=1e-6)
    assert entry.params["object"] in run.human.taken_back and entry.params["object"] not in run.human.placed
    # nothing shows until the fingers close past where the object was
    _nominal_until(run, nominal, entry.time)
    lift = run.starts("lift")[0]
    w = _window(run, lift + 0.4, lift + 1.2)  # closed by then (0.1 m/s)
    # (closed on nothing, the pads may just touch each other: at the 0.04 N dead band)
    assert run.series("width")[w].max() < 0.005 and run.series("tactile")[w].max() < 0.1
    assert nominal.series("width")[w].min() > 0.03 and nominal.series("tactile")[w].min() > 10.0
    weight = run.specs[0].mass * G
    assert np.linalg.norm(run.series("force")[w], axis=1).max() < 1.5
    assert np.median(np.linalg.norm(nominal.series("force")[w], axis=1)) > 0.8 * weight


# --- wall collision -------------------------------------------------------------------------------------

def test_wall_collision_hits_every_transfer(nominal):
    lid = dict(penetration=0.006, stiffness=1000.0)
    run = _run([Planned("wall_collision", "pick", at=0.1, execution=0, params=lid)], n_objects=2)
    assert run.outcome == "succeeded"
    raised = [e for e in run.injector.events if e[0] == "wall_raised"]
    assert len(raised) == 1 and raised[0][1] == pytest.approx(run.starts("pick")[0] + 0.1, abs=1e-6)
    hits = [e for e in run.log if e.skill == "pre_place"]
    assert [(e.label, e.skill_index, e.params["hit"]) for e in hits] == [
        ("wall_collision", 0, 1), ("wall_collision", 1, 2)]
    _nominal_until(run, nominal, hits[0].time)  # raising the lid changed nothing by itself
    for k, hit in enumerate(hits):
        # against the same pre_place of the nominal run (aligned on the skill's start)
        offset = hit.time - run.starts("pre_place")[k]
        start = nominal.starts("pre_place")[k] + offset
        a = _window(run, hit.time, hit.time + 0.5)
        b = _window(nominal, start, start + 0.5)
        n = min(a.stop - a.start, b.stop - b.start)
        change = np.linalg.norm(run.series("force")[a][:n] - nominal.series("force")[b][:n], axis=1)
        assert change.max() > 2.0, f"pre_place {k}: no transient"
    assert run.injector.obstacle is not None and run.injector.obstacle.rim_z > 0.195


def test_undoing_the_wall():
    def undo_after_the_first_hit(inj):
        if inj.current_skill == "retract" and inj.obstacle is not None:
            inj.remove_obstacle()

    run = _run([Planned("wall_collision", "pick", at=0.1, execution=0)], n_objects=2,
               hook=undo_after_the_first_hit)
    assert [(e.skill, e.skill_index) for e in run.log if e.skill == "pre_place"] == [("pre_place", 0)]
    assert run.injector.obstacle is None and [e[0] for e in run.injector.events] == ["wall_raised", "wall_removed"]


def test_the_kitting_lid_goes_up_as_the_first_pre_place_starts_even_if_it_is_cut_short():
    # a pre_place stopped after two periods (a flag on its first samples) must not take the
    # planned lid with it: it is raised in its first period and stays up
    robot = SimRobot(SimConfig(seed=SEED, objects=1), scene=KittingScene())
    try:
        injector = kitting_injector(robot, SimKittingWorld(robot.cell), SEED, lid=True)
        for _ in range(3):
            robot.step()
        assert injector.obstacle is None
        robot.set_active_skill("pre_place")
        start = robot.now()
        robot.step()
        robot.step()
        robot.set_active_skill("")
        for _ in range(3):
            robot.step()
        assert [(kind, when) for kind, when, _ in injector.events] == [("wall_raised", start)]
        assert injector.obstacle is not None and not injector.skipped
    finally:
        robot.close()


def test_a_lid_contact_is_one_entry_per_execution_not_per_tag_change():
    from smach_introspection.robot.interface import Pose

    robot = SimRobot(SimConfig(seed=SEED, objects=1), scene=KittingScene())
    try:
        injector = kitting_injector(robot, SimKittingWorld(robot.cell), SEED, lid=True)
        frame = robot.read()
        here, orientation = frame.pose.position.copy(), frame.pose.orientation.copy()

        def move(a, b, steps):
            for n in range(1, steps + 1):
                u = n / steps
                robot.command_pose(Pose(a + (b - a) * (10 * u**3 - 15 * u**4 + 6 * u**5), orientation))
                robot.step()

        start, stop = np.array([0.45, -0.2, 0.16]), np.array([0.45, 0.05, 0.16])
        move(here, start, 200)
        robot.set_active_skill("pre_place")
        move(start, stop, 150)              # too low: the hand stops against the lid's rim
        assert len(injector.log) == 1 and injector.log[0].skill == "pre_place"
        robot.set_active_skill("")          # the tag cleared, the arm still against the lid
        for _ in range(30):
            robot.step()
        assert len(injector.log) == 1, injector.log
        robot.set_active_skill("pre_place")  # a re-entry that starts against it
        robot.step()
        robot.step()                         # (seen in the contacts of its first period)
        assert [(e.skill, e.skill_index, e.params["hit"]) for e in injector.log] == [
            ("pre_place", 0, 1), ("pre_place", 1, 2)]
    finally:
        robot.close()


# --- schedules ---------------------------------------------------------------------------------------------

def test_random_schedules_are_reproducible_and_never_overlap():
    first = _run(schedule=kitting_schedule(11, 0.6))
    again = _run(schedule=kitting_schedule(11, 0.6))
    other = _run(schedule=kitting_schedule(12, 0.6))
    key = [(e.label, e.time, e.skill, e.skill_index, e.params) for e in first.log]
    assert len(key) >= 3
    assert key == [(e.label, e.time, e.skill, e.skill_index, e.params) for e in again.log]
    assert key != [(e.label, e.time, e.skill, e.skill_index, e.params) for e in other.log]
    for run in (first, other):
        events = sorted((e for e in run.log if e.label != "wall_collision"), key=lambda e: e.time)
        for e in events:
            assert e.skill in SKILLS[e.label] or (e.label == "no_object" and e.skill == "pick")
        for a, b in zip(events, events[1:]):
            assert b.time >= _end(a) - 1e-9, (a, b)


def _end(entry: InjectedAnomaly) -> float:
    p = entry.params
    if entry.label.startswith("human_collision"):
        return entry.time + p["duration"]
    if entry.label == "tool_collision":
        return p["removed_at"]
    if entry.label == "object_slip":
        return p.get("left_hand_at", entry.time)
    return entry.time


def test_random_schedule_draws():
    schedule = kitting_schedule(np.random.default_rng(3), 0.3)
    drawn = [schedule.draw(skill, 0, carrying=skill in ("lift", "pre_place"), obstacle=False)
             for _ in range(500) for skill in ("home", "pre_pick", "pick", "lift", "pre_place", "place", "retract")]
    hits = [p for p in drawn if p is not None]
    # place has no anomaly of its own: 6 of 7 skills can get one
    assert len(hits) / len(drawn) == pytest.approx(0.3 * 6 / 7, abs=0.03)
    for p in hits:
        assert p.skill in SKILLS[p.label] and p.execution == 0
    assert {p.label for p in hits} == set(KITTING_ANOMALIES.labels)
    carrying = {p.label for p in hits if p.skill in ("lift", "pre_place")}
    assert "human_collision" not in carrying
    same = kitting_schedule(np.random.default_rng(3), 0.3)
    again = [same.draw(skill, 0, carrying=skill in ("lift", "pre_place"), obstacle=False)
             for _ in range(500) for skill in ("home", "pre_pick", "pick", "lift", "pre_place", "place", "retract")]
    assert drawn == again
    limited = kitting_schedule(4, 1.0, labels=["human_collision"], max_anomalies=2)
    assert sum(limited.draw("home", i, False, False) is not None for i in range(10)) == 2
    # the raised lid is hit in pre_place: nothing else is scheduled there
    walled = kitting_schedule(5, 1.0)
    assert all(walled.draw("pre_place", i, True, True) is None for i in range(20))


def test_planned_validation():
    with pytest.raises(ValueError, match="anomaly label"):
        Planned("", "pick")
    with pytest.raises(ValueError, match="unknown anomaly label 'earthquake'; known: human_collision"):
        kitting_schedule(0, 0.5, labels=["earthquake"])
    with pytest.raises(ValueError, match="at most one"):
        Planned("no_object", "pre_pick", at=1.0, fraction=0.5)
    with pytest.raises(ValueError):
        Planned("no_object", "pre_pick", at=-1.0)
    durations = KittingConfig().durations
    assert Planned("no_object", "pre_pick", fraction=0.25).delay(durations) == pytest.approx(0.5)
    assert Planned("no_object", "pre_pick").delay(durations) == pytest.approx(1.0)
    assert Planned("no_object", "pre_pick", at=0.3).delay(durations) == 0.3
    with pytest.raises(ValueError, match="anomaly_rate"):
        kitting_schedule(0, 1.5)
    entry = InjectedAnomaly("object_slip", 12.5, "lift", 0, {"mass": 0.1})
    assert entry.as_label() == {"label": "object_slip", "time": 12.5}


def test_the_injector_refuses_what_the_task_numbers_it_was_given_cannot_time():
    robot, world = KittingSimulation().make(SEED)
    with robot:
        human = world.human
        bare = TaskProfile(closing=("pick",))
        with pytest.raises(ValueError, match=r"no duration known for skills \['pre_pick'\]"):
            AnomalyInjector(robot, human, plan=[Planned("no_object", "pre_pick", fraction=0.5)], task=bare)
        with pytest.raises(ValueError, match="no duration known"):
            AnomalyInjector(robot, human, schedule=kitting_schedule(0, 0.5, labels=KITTING_ANOMALIES.accidental),
                            task=bare)
        # the lid is kitting's: an injector without kitting's profile does not know it
        with pytest.raises(ValueError, match="unknown anomaly label 'wall_collision'; known: human_collision"):
            AnomalyInjector(robot, human, plan=[Planned("wall_collision", "pre_place", at=0.0)], task=bare)
        with pytest.raises(ValueError, match="closing"):
            AnomalyInjector(robot, human, plan=[Planned("no_object", "pre_pick", at=0.5)])
        untimed = KittingProfile(effects=kitting_profile().effects)
        with pytest.raises(ValueError, match="transfer's height"):
            AnomalyInjector(robot, human, plan=[Planned("wall_collision", "pre_place", at=0.0)], task=untimed)
        timed = AnomalyInjector(robot, human, plan=[Planned("no_object", "pre_pick", at=0.5)], task=bare)
        with pytest.raises(ValueError, match="the task has none"):
            timed.raise_obstacle()
        timed.remove()
        task = kitting_profile(KittingConfig(approach_height=0.1, transfer_clearance=0.05))
        assert task.durations == dict(KittingConfig().durations)
        layout = robot.cell.scene.layout
        assert transfer_bottom(task, robot.cell.scene) == pytest.approx(
            0.15 + layout.box.floor_top + layout.place_clearance)
        fixed = KittingProfile(effects=task.effects, lid=LidConfig(transfer_bottom=0.2))
        assert transfer_bottom(fixed, robot.cell.scene) == 0.2
