"""The finite state machine container (SMACH's ``smach.StateMachine``).

Preemption, and how it differs from SMACH: a preempt request is held by the machine until
it is serviced. It is forwarded to the running state; if that state returns without
servicing it (it was already finishing), the machine does not start the next state but
ends with ``preempted`` (or, without that outcome, forwards the request to the next state
before it starts). So a preempt that arrives between two states is never lost, and after
every run the flags are clear, so a machine can be preempted any number of times.
"""
from __future__ import annotations

from typing import Iterable, Mapping

from .container import Container, construction_method, describe, suggest
from .exceptions import InvalidStateError, InvalidTransitionError
from .log import is_shutdown, logdebug, logwarn
from .state import State, state_path
from .userdata import UserData

PREEMPTED = "preempted"


class StateMachine(Container):
    """States connected by transitions ``outcome -> state label | container outcome``.

    An outcome left out of a state's transitions falls through to the container outcome
    of the same name (SMACH's rule); if there is none, a warning is logged when the machine
    is closed and an error raised if the outcome is ever taken.
    """

    def __init__(
        self,
        outcomes: Iterable[str],
        input_keys: Iterable[str] = (),
        output_keys: Iterable[str] = (),
    ) -> None:
        super().__init__(outcomes, input_keys, output_keys)
        self._states: dict[str, State] = {}
        self._transitions: dict[str, dict[str, str | None]] = {}
        self._remappings: dict[str, dict[str, str]] = {}
        self._initial_state_label: str | None = None
        self._current_label: str | None = None
        self._preempt_delivered = False
        self._last_added_label: str | None = None
        self._connector_outcomes: list[str] = []

    # -- construction ------------------------------------------------------------------
    @construction_method
    def add(
        self,
        label: str,
        state: State,
        transitions: Mapping[str, str | None] | None = None,
        remapping: Mapping[str, str] | None = None,
    ) -> State:
        """Add ``state`` under ``label``; the first state added is the initial one."""
        return self._add_state(label, state, transitions, remapping)

    @construction_method
    def add_auto(
        self,
        label: str,
        state: State,
        connector_outcomes: Iterable[str],
        transitions: Mapping[str, str | None] | None = None,
        remapping: Mapping[str, str] | None = None,
    ) -> State:
        """Add a state whose ``connector_outcomes`` lead to the next state added."""
        return self._add_auto(label, state, connector_outcomes, transitions, remapping)

    def _add_state(
        self,
        label: str,
        state: State,
        transitions: Mapping[str, str | None] | None,
        remapping: Mapping[str, str] | None,
    ) -> State:
        transitions = dict(transitions or {})
        with self._lock:
            self._adopt(label, state)
            try:
                outcomes = state.get_registered_outcomes()
                for outcome in transitions:
                    if outcome not in outcomes:
                        raise InvalidTransitionError(
                            f"state '{state_path(state)}' has a transition for outcome "
                            f"'{outcome}', but its outcomes are {outcomes}"
                            f"{suggest(outcome, outcomes)}",
                            state_path(state),
                        )
                for outcome in outcomes:
                    transitions.setdefault(outcome, None)
            except Exception:
                state._smach_parent = state._smach_label = None
                raise
            self._states[label] = state
            self._transitions[label] = transitions
            self._remappings[label] = dict(remapping or {})
            if self._initial_state_label is None:
                self._initial_state_label = label
            if self._last_added_label is not None:
                for outcome in self._connector_outcomes:
                    if self._transitions[self._last_added_label].get(outcome) is None:
                        self._transitions[self._last_added_label][outcome] = label
                self._last_added_label = None
                self._connector_outcomes = []
        self._structure_changed()
        return state

    def _add_auto(
        self,
        label: str,
        state: State,
        connector_outcomes: Iterable[str],
        transitions: Mapping[str, str | None] | None,
        remapping: Mapping[str, str] | None,
    ) -> State:
        connector_outcomes = list(connector_outcomes)
        missing = [o for o in connector_outcomes if o not in state.get_registered_outcomes()]
        if missing:
            raise InvalidStateError(
                f"cannot auto-connect '{label}' by {missing}: its outcomes are "
                f"{state.get_registered_outcomes()}"
            )
        self._add_state(label, state, transitions, remapping)
        with self._lock:
            self._last_added_label = label
            self._connector_outcomes = connector_outcomes
        return state

    def set_initial_state(self, initial_states: list[str], userdata: UserData | None = None) -> None:
        if isinstance(initial_states, str):
            initial_states = [initial_states]
        if len(initial_states) != 1:
            raise InvalidStateError(
                f"a StateMachine has exactly one initial state, got {initial_states}"
            )
        if initial_states[0] not in self._states:
            raise InvalidStateError(
                f"initial state '{initial_states[0]}' is not a state of "
                f"{describe(state_path(self))}{suggest(initial_states[0], self._states)}"
            )
        self._initial_state_label = initial_states[0]
        super().set_initial_state(initial_states, userdata)

    def set_transition(self, label: str, outcome: str, target: str | None) -> None:
        """Rewire one transition (used to rewrite a task graph at run time)."""
        with self._lock:
            if label not in self._states:
                raise InvalidStateError(f"no state '{label}' in {describe(state_path(self))}")
            if outcome not in self._states[label].get_registered_outcomes():
                raise InvalidTransitionError(
                    f"state '{state_path(self._states[label])}' has no outcome '{outcome}'"
                )
            if target is not None:
                self._check_outcome_target(label, outcome, target, self._states)
            self._transitions[label][outcome] = target
        self._structure_changed()

    def replace(self, label: str, state: State,
                transitions: Mapping[str, str | None] | None = None) -> State:
        """Put ``state`` in the place of the state ``label`` (not while that one runs):
        same label, remapping and transitions for the outcomes both have; the new
        state's other outcomes get ``transitions`` (or fall through, SMACH's rule).
        Wrapping a task's skills (``skills.make_introspective``) and rewriting a task
        graph at run time use this. Returns the state it replaced, detached."""
        transitions = dict(transitions or {})
        with self._lock:
            if label not in self._states:
                raise InvalidStateError(f"no state '{label}' in {describe(state_path(self))}"
                                        f"{suggest(label, self._states)}")
            if self._current_label == label:
                raise InvalidStateError(f"cannot replace '{state_path(self._states[label])}' "
                                        f"while it runs")
            old = self._states[label]
            outcomes = state.get_registered_outcomes()
            for outcome in transitions:
                if outcome not in outcomes:
                    raise InvalidTransitionError(
                        f"replacing '{state_path(old)}': a transition for outcome '{outcome}', "
                        f"but the new state's outcomes are {outcomes}{suggest(outcome, outcomes)}",
                        state_path(old))
            kept = {o: t for o, t in self._transitions[label].items() if o in outcomes}
            merged = {o: transitions.get(o, kept.get(o)) for o in outcomes}
            for outcome, target in merged.items():
                if target is not None:
                    self._check_outcome_target(label, outcome, target, self._states)
            order = dict(self._states)
            del self._states[label]          # _adopt refuses a label in use
            try:
                self._adopt(label, state)
            except Exception:
                self._states = order
                raise
            old._smach_parent = old._smach_label = None
            self._states = {k: state if k == label else v for k, v in order.items()}
            self._transitions[label] = merged
        self._structure_changed()
        return old

    # -- introspection -----------------------------------------------------------------
    def get_children(self) -> dict[str, State]:
        return dict(self._states)

    def get_transitions(self, label: str) -> dict[str, str | None]:
        return dict(self._transitions[label])

    def _child_remappings(self) -> dict[str, Mapping[str, str]]:
        return dict(self._remappings)

    def get_initial_states(self) -> list[str]:
        return [self._initial_state_label] if self._initial_state_label else []

    def get_active_states(self) -> list[str]:
        label = self._current_label
        return [label] if label is not None else []

    def get_internal_edges(self) -> list[tuple[str, str, str]]:
        return [
            (outcome, label, target if target is not None else outcome)
            for label, transitions in self._transitions.items()
            for outcome, target in transitions.items()
        ]

    # -- checks ------------------------------------------------------------------------
    def check_structure(self) -> None:
        where = describe(state_path(self))
        if not self._states:
            raise InvalidStateError(f"state machine {where} has no states", state_path(self))
        initial = self._initial_state_label
        if initial not in self._states:
            raise InvalidStateError(
                f"initial state '{initial}' of {where} is not one of its states", state_path(self)
            )
        for label, transitions in self._transitions.items():
            for outcome, target in transitions.items():
                if target is not None:
                    self._check_outcome_target(label, outcome, target, self._states)
        unbound = self._unbound_outcomes()
        if unbound:
            # SMACH accepts these (many machines never bind 'preempted'); an unbound
            # outcome is an error only if it actually happens.
            logwarn(f"{where}: outcomes bound to no transition: {unbound}")
        # Reachable from the first state added or from the current initial state: a run
        # may start in the middle (resuming, re-entering an earlier behaviour).
        first = next(iter(self._states))
        reached = {initial, first}
        frontier = list(reached)
        while frontier:
            for target in self._transitions[frontier.pop()].values():
                if target in self._states and target not in reached:
                    reached.add(target)
                    frontier.append(target)
        unreachable = [label for label in self._states if label not in reached]
        if unreachable:
            paths = [state_path(self._states[label]) for label in unreachable]
            raise InvalidStateError(
                f"states {paths} of {where} cannot be reached from its initial state "
                f"'{first}'" + (f" or from '{initial}'" if initial != first else ""),
                paths[0],
            )

    def _unbound_outcomes(self) -> list[str]:
        return [
            f"{state_path(self._states[label])}:{outcome}"
            for label, transitions in self._transitions.items()
            for outcome, target in transitions.items()
            if target is None and outcome not in self._outcomes
        ]

    # -- execution ---------------------------------------------------------------------
    def _after_run(self) -> None:
        with self._lock:
            self._current_label = None

    def _run(self) -> str:
        label = self._initial_state_label
        assert label is not None
        last_run: list[str] = []
        with self._lock:
            self._current_label = label
        self.call_start_cbs()
        while True:
            if is_shutdown():
                self.request_preempt()
            with self._lock:
                state = self._states[label]
                if self.preempt_requested() and PREEMPTED in self._outcomes:
                    state.recall_preempt()  # it may have been forwarded before the start
                    self.service_preempt()
                    self._current_label = None
                    logdebug(f"{describe(state_path(self))} preempted before '{label}'")
                    target = PREEMPTED
                    break
                self._preempt_delivered = self.preempt_requested()
                if self._preempt_delivered:
                    state.request_preempt()
            outcome = self._execute_child(state, self._remappings[label])
            last_run = [label]
            with self._lock:
                if state.preempt_requested():
                    # The state finished without servicing the request: keep ours (if we
                    # forwarded one) and clear the child's so it can run again later.
                    state.recall_preempt()
                    if not self._preempt_delivered:
                        logwarn(f"state '{state_path(state)}' ignored a preempt request")
                elif self._preempt_delivered:
                    self.service_preempt()
                bound = self._transitions[label][outcome]
                target = outcome if bound is None else bound
                if bound is None and target not in self._outcomes:
                    raise InvalidTransitionError(
                        f"state '{state_path(state)}' returned '{outcome}', which is bound to "
                        f"no transition, and {describe(state_path(self))} has no outcome of "
                        f"that name (its outcomes: {self._outcomes})",
                        state_path(state),
                    )
                self._last_transition = (label, outcome, target)
                self._current_label = target if target in self._states else None
            if target in self._states:
                label = target
                self.call_transition_cbs()
                continue
            break
        self.call_termination_cbs(last_run, target)
        return target

    def request_preempt(self) -> None:
        with self._lock:
            super().request_preempt()
            if self._current_label is not None:
                self._preempt_delivered = True
                self._states[self._current_label].request_preempt()
