"""StateMachine, Sequence, Iterator, CBState and userdata scoping behave like SMACH's."""
from __future__ import annotations

import pytest

import smach_introspection.core as smach

from core_states import Done


class Counter(smach.State):
    def __init__(self):
        super().__init__(outcomes=["again", "enough"], input_keys=["n_in"], output_keys=["n_out"])

    def execute(self, ud):
        if ud.n_in < 3:
            ud.n_out = ud.n_in + 1
            return "again"
        return "enough"


def test_smach_tutorial_loop_with_remapping():
    sm = smach.StateMachine(outcomes=["finished"])
    sm.userdata.count = 0
    with sm:
        smach.StateMachine.add(
            "COUNT", Counter(), transitions={"again": "IDLE", "enough": "finished"},
            remapping={"n_in": "count", "n_out": "count"},
        )
        smach.StateMachine.add("IDLE", Done(), transitions={"done": "COUNT"})
    assert sm.execute() == "finished"
    assert sm.userdata.count == 3
    assert sm["IDLE"].runs == 3


def test_unmapped_outcome_falls_through_to_container_outcome():
    sm = smach.StateMachine(outcomes=["done"])
    with sm:
        smach.StateMachine.add("A", Done())
    assert sm.execute() == "done"


def test_instance_add_works_without_with_block():
    sm = smach.StateMachine(outcomes=["done"])
    sm.add("A", Done(), transitions={"done": "B"})
    sm.add("B", Done())
    assert sm.execute() == "done"


def test_static_add_outside_with_block_is_rejected():
    with pytest.raises(smach.InvalidStateError, match="outside a 'with' block"):
        smach.StateMachine.add("A", Done())


def test_callbacks_report_start_transitions_and_termination():
    events = []
    sm = smach.StateMachine(outcomes=["done"])
    with sm:
        smach.StateMachine.add("A", Done(), transitions={"done": "B"})
        smach.StateMachine.add("B", Done())
    sm.register_start_cb(lambda ud, initial, tag: events.append(("start", initial, tag)), ["x"])
    sm.register_transition_cb(lambda ud, active: events.append(("transition", active)))
    sm.register_termination_cb(lambda ud, terminal, outcome: events.append(("end", terminal, outcome)))
    sm.execute()
    assert events == [("start", ["A"], "x"), ("transition", ["B"]), ("end", ["B"], "done")]


def test_failing_callback_does_not_break_the_machine(caplog):
    sm = smach.StateMachine(outcomes=["done"])
    sm.add("A", Done())
    sm.register_start_cb(lambda ud, initial: 1 / 0)
    assert sm.execute() == "done"
    assert "ZeroDivisionError" in caplog.text


def test_set_initial_state_and_userdata():
    sm = smach.StateMachine(outcomes=["done"])
    sm.add("A", Done(), transitions={"done": "B"})
    sm.add("B", Done())
    sm.set_initial_state(["B"], smach.UserData(x=1))
    assert sm.execute() == "done"
    assert sm["A"].runs == 0 and sm.userdata.x == 1
    with pytest.raises(smach.InvalidStateError, match="did you mean 'B'"):
        sm.set_initial_state(["b"])


def test_add_auto_and_sequence_connect_states_in_order():
    sm = smach.StateMachine(outcomes=["done", "failed"])
    with sm:
        smach.StateMachine.add_auto("A", Done(outcomes=["ok", "failed"]), ["ok"])
        smach.StateMachine.add_auto("B", Done(outcomes=["ok", "failed"]), ["ok"])
        smach.StateMachine.add("C", Done())
    assert sm.get_transitions("A")["ok"] == "B" and sm.get_transitions("B")["ok"] == "C"
    assert sm.execute() == "done"

    seq = smach.Sequence(outcomes=["succeeded", "aborted"], connector_outcome="succeeded")
    with seq:
        for label in "XYZ":
            smach.Sequence.add(label, Done(outcomes=["succeeded", "aborted"]))
    assert seq.execute() == "succeeded"
    assert all(seq[label].runs == 1 for label in "XYZ")
    with pytest.raises(smach.InvalidStateError, match="connector outcome"):
        seq.add("W", Done(outcomes=["other"]))


def test_cbstate_and_cb_interface():
    @smach.cb_interface(outcomes=["ok"], input_keys=["a"], output_keys=["b"])
    def double(ud, factor):
        ud.b = ud.a * factor
        return "ok"

    sm = smach.StateMachine(outcomes=["ok"], input_keys=["a"], output_keys=["b"])
    sm.add("DOUBLE", smach.CBState(double, cb_args=[2]))
    parent = smach.UserData(a=21)
    assert sm.execute(parent) == "ok"
    assert parent.b == 42


def test_iterator_loops_breaks_and_exhausts():
    seen = []

    @smach.cb_interface(outcomes=["next", "stop"], input_keys=["item"])
    def visit(ud):
        seen.append(ud.item)
        return "stop" if ud.item == "stop" else "next"

    def make(items):
        it = smach.Iterator(outcomes=["finished", "exhausted"], input_keys=[], it=items,
                            it_label="item", exhausted_outcome="exhausted")
        with it:
            smach.Iterator.set_contained_state("VISIT", smach.CBState(visit), loop_outcomes=["next"],
                                               break_outcomes=["stop"], final_outcome_map={"stop": "finished"})
        return it

    assert make([1, 2]).execute() == "exhausted"
    assert make(lambda: [3, "stop", 4]).execute() == "finished"
    assert seen == [1, 2, 3, "stop"]


def test_nested_containers_return_output_keys():
    @smach.cb_interface(outcomes=["done"], output_keys=["result"])
    def produce(ud):
        ud.result = "from inner"
        return "done"

    @smach.cb_interface(outcomes=["done"], output_keys=["side"])
    def side(ud):
        ud.side = "from concurrence"
        return "done"

    top = smach.StateMachine(outcomes=["done"], output_keys=["answer", "side_answer"])
    with top:
        inner = smach.StateMachine(outcomes=["done"], output_keys=["result"])
        with inner:
            deeper = smach.StateMachine(outcomes=["done"], output_keys=["result"])
            with deeper:
                smach.StateMachine.add("PRODUCE", smach.CBState(produce))
            smach.StateMachine.add("DEEPER", deeper)
        smach.StateMachine.add("INNER", inner, transitions={"done": "PAR"}, remapping={"result": "answer"})
        par = smach.Concurrence(outcomes=["done"], default_outcome="done", output_keys=["side"])
        with par:
            smach.Concurrence.add("SIDE", smach.CBState(side))
        smach.StateMachine.add("PAR", par, remapping={"side": "side_answer"})
    parent = smach.UserData()
    assert top.execute(parent) == "done"
    assert parent.answer == "from inner"
    assert parent.side_answer == "from concurrence"


def test_container_input_keys_are_scoped():
    @smach.cb_interface(outcomes=["done"], input_keys=["x"], output_keys=["y"])
    def copy(ud):
        ud.y = ud.x
        return "done"

    top = smach.StateMachine(outcomes=["done"])
    top.userdata.outer_x = 5
    inner = smach.StateMachine(outcomes=["done"], input_keys=["x"], output_keys=["y"])
    inner.add("COPY", smach.CBState(copy))
    top.add("INNER", inner, remapping={"x": "outer_x", "y": "outer_y"})
    assert top.execute() == "done"
    assert top.userdata.outer_y == 5
    assert "outer_x" not in inner.userdata.keys()  # the child sees only its own names


def test_run_time_rewiring_with_set_transition():
    sm = smach.StateMachine(outcomes=["done"])
    sm.add("A", Done(), transitions={"done": "done"})
    sm.add("B", Done(), transitions={"done": "A"})
    sm.set_initial_state(["B"])
    sm.set_transition("A", "done", "done")
    with pytest.raises(smach.InvalidTransitionError, match="did you mean 'B'"):
        sm.set_transition("A", "done", "BB")
    assert sm.execute() == "done"


def test_replace_keeps_the_place_transitions_and_remapping_of_a_state():
    class Step(smach.State):
        def __init__(self, outcomes, mark):
            super().__init__(outcomes=outcomes, input_keys=["log"], output_keys=["log"])
            self.mark, self.first = mark, outcomes[0]

        def execute(self, ud):
            ud.log = ud.log + [self.mark]
            return self.first

    sm = smach.StateMachine(outcomes=["finished", "trouble"])
    sm.userdata.trace = []
    with sm:
        smach.StateMachine.add("A", Step(["next"], "a"), transitions={"next": "B"},
                               remapping={"log": "trace"})
        smach.StateMachine.add("B", Step(["done"], "b"), transitions={"done": "finished"},
                               remapping={"log": "trace"})
    wrapped = Step(["anomaly", "next"], "a2")
    old = sm.replace("A", wrapped, transitions={"anomaly": "trouble"})
    assert old.get_registered_outcomes() == ["next"] and state_parent(old) is None
    assert list(sm.get_children()) == ["A", "B"] and sm.get_children()["A"] is wrapped
    assert sm.get_transitions("A") == {"anomaly": "trouble", "next": "B"}
    assert sm.execute() == "trouble" and sm.userdata.trace == ["a2"]
    sm.replace("A", Step(["next"], "a3"))                  # "anomaly" gone with the state
    assert sm.get_transitions("A") == {"next": "B"}
    sm.userdata.trace = []
    assert sm.execute() == "finished" and sm.userdata.trace == ["a3", "b"]
    with pytest.raises(smach.InvalidStateError, match="no state 'C'"):
        sm.replace("C", Step(["next"], "c"))
    with pytest.raises(smach.InvalidTransitionError, match="outcome 'oops'"):
        sm.replace("A", Step(["next"], "c"), transitions={"oops": "B"})
    with pytest.raises(smach.InvalidTransitionError, match="neither a state"):
        sm.replace("A", Step(["next", "x"], "c"), transitions={"x": "NOWHERE"})
    assert sm.get_transitions("A") == {"next": "B"}        # refused: nothing changed


def state_parent(state):
    return state._smach_parent
