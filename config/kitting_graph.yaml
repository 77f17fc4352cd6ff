# The kitting task as a graph file (tasks/graph_file.py): the same state machine as
# tasks/kitting/task.py's build_kitting_task, test/unit/test_graph_file.py checks that
# both build the same graph. The task runner builds it with graph:=this file.
outcomes: [succeeded, failed, preempted]
userdata: {placed: 0, object: null, slot: 0, counted: null}
states:
  - label: HOME
    skill: home
    transitions: {succeeded: NEXT_OBJECT, failed: failed, preempted: preempted}
  - label: NEXT_OBJECT
    state: next_object
    params: {timeout: 20.0}
    transitions: {ready: PRE_PICK, finished: HOME_END, timeout: failed}
  - label: PRE_PICK
    skill: pre_pick
    transitions: {succeeded: PICK, failed: failed, preempted: preempted}
  - label: PICK
    skill: pick
    transitions: {succeeded: LIFT, failed: failed, preempted: preempted}
  - label: LIFT
    skill: lift
    transitions: {succeeded: PRE_PLACE, failed: failed, preempted: preempted}
  - label: PRE_PLACE
    skill: pre_place
    transitions: {succeeded: PLACE, failed: failed, preempted: preempted}
  - label: PLACE
    skill: place
    transitions: {succeeded: RETRACT, failed: failed, preempted: preempted}
  - label: RETRACT
    skill: retract
    transitions: {succeeded: COUNT, failed: failed, preempted: preempted}
  - label: COUNT
    state: count_placed
    transitions: {done: NEXT_OBJECT}
  - label: HOME_END
    skill: home
    transitions: {succeeded: succeeded, failed: failed, preempted: preempted}
