"""Recovery (book chapter 6): the task graph and its exploring nodes, the reverse
execution and human interaction policies, the recovery manager that decides
(``manager``), the arm's recovery motions (``motions``), taught behaviours and the
training of their models (``taught``), and the store that keeps what was learned
(``store``)."""
from .graph import Behaviour, Node, TaskGraph, TaskGraphError, render_png
from .manager import GIVE_UP, RECOVER, REENTER, RecoveryConfig, RecoveryEvent, RecoveryManager, Teacher
from .policies import (
    HumanInteractionPolicy,
    PolicyError,
    ReverseDecision,
    ReverseExecutionPolicy,
    policies_from_dict,
    policies_to_dict,
)
from .store import RecoveryStore
from .taught import TaughtBehaviour, synthetic_variants

__all__ = ["GIVE_UP", "RECOVER", "REENTER", "Behaviour", "HumanInteractionPolicy", "Node",
           "PolicyError", "RecoveryConfig", "RecoveryEvent", "RecoveryManager", "RecoveryStore",
           "ReverseDecision", "ReverseExecutionPolicy", "TaskGraph", "TaskGraphError", "Teacher",
           "TaughtBehaviour", "policies_from_dict", "policies_to_dict", "render_png",
           "synthetic_variants"]
