"""Skills: states that move the arm with a learned movement primitive, and the
introspection container that watches them (``introspective``)."""
from .introspective import (
    AnomalyReport,
    IntrospectionSettings,
    IntrospectiveSkill,
    LiveIntrospection,
    SampleTap,
    make_introspective,
)
from .skill_state import GoalFn, SkillState

__all__ = ["AnomalyReport", "GoalFn", "IntrospectionSettings", "IntrospectiveSkill",
           "LiveIntrospection", "SampleTap", "SkillState", "make_introspective"]
