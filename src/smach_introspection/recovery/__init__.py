"""Recovery (book chapter 6): the task graph and its exploring nodes, the reverse
execution and human interaction policies."""
from .graph import Behaviour, Node, TaskGraph, TaskGraphError, render_png
from .policies import (
    HumanInteractionPolicy,
    PolicyError,
    ReverseDecision,
    ReverseExecutionPolicy,
    policies_from_dict,
    policies_to_dict,
)

__all__ = ["Behaviour", "HumanInteractionPolicy", "Node", "PolicyError", "ReverseDecision",
           "ReverseExecutionPolicy", "TaskGraph", "TaskGraphError", "policies_from_dict",
           "policies_to_dict", "render_png"]
