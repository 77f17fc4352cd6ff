"""Named channel sets over feature names, so that modality combinations can be compared
(the book's Fig. 3.8: wrench alone vs wrench + pose, ...).

A *spec* is a string of items joined by ``+`` or ``,`` (a union; a list of strings is
the same). Each item is either a named set (``CHANNEL_SETS``) or a name pattern.

**Matching rule.** Names are split at dots into components; a pattern matches a feature
name if the pattern's components appear as a contiguous run among the name's
components. So ``wrench`` matches ``wrench.force.x`` and
``robotiq_force_sensor.wrench.force.norm.dividedby10``; ``wrench.force`` matches
``wrench.force.x`` and ``wrench.force.norm`` but not ``wrench.torque.x``; ``norm``
matches every norm; a full name matches itself. A component is matched whole:
``pose`` does *not* match ``baxter_enpoint_pose.twist.linear.x`` (a twist).

The result is the matching columns in feature order (not spec order), each once. An
item that matches nothing is an error (a typo must not silently shrink the model's
input), which lists the named sets and the feature names there are.
"""
from __future__ import annotations

from typing import Sequence

#: Named sets: each is the union of its patterns (an empty tuple: every feature).
CHANNEL_SETS: dict[str, tuple[str, ...]] = {
    "all": (),
    "wrench": ("wrench",),  # force, torque and their norms (8)
    "twist": ("twist",),  # linear, angular velocity and their norms (8)
    "tactile": ("tactile",),  # per-pad taxel standard deviation (2)
    "pose": ("pose",),  # position + orientation quaternion (7, if extracted)
    "joints": ("external_torque",),  # external joint torques and their norm (8, if recorded)
    "gripper": ("gripper",),  # the fingers' opening (1, if recorded)
    "book": ("wrench", "twist", "tactile"),  # the 18-D vector of eq. 4.53 / 5.7
    # the 6-D vector of the book's chapter 6: n_f, n_t, n_l, n_a, s_l, s_r
    "norms": ("force.norm", "torque.norm", "linear.norm", "angular.norm", "std"),
}

#: Combinations worth comparing (Fig. 3.8 style); see :func:`available_sets`.
COMPARISON_SETS: tuple[str, ...] = (
    "wrench", "twist", "tactile", "pose", "norms", "wrench+pose", "wrench+twist",
    "wrench+tactile", "wrench+twist+tactile", "wrench+twist+tactile+pose", "joints",
    "wrench+joints", "book+joints", "book+gripper", "book+gripper+joints",
)


class ChannelSetError(ValueError):
    """A channel spec that names no feature."""


def _components(name: str) -> tuple[str, ...]:
    return tuple(name.split("."))


def matches(pattern: str, name: str) -> bool:
    """True if ``pattern`` selects feature ``name`` (the module docstring's rule)."""
    if pattern == name:
        return True
    want, have = _components(pattern), _components(name)
    n = len(want)
    return any(have[i:i + n] == want for i in range(len(have) - n + 1))


def _items(spec: str | Sequence[str]) -> list[str]:
    if isinstance(spec, str):
        parts = [spec]
    else:
        parts = [str(s) for s in spec]
    items: list[str] = []
    for part in parts:
        for chunk in part.split(","):
            items += [item.strip() for item in chunk.split("+")]
    return items


def _describe(names: Sequence[str]) -> str:
    shown = ", ".join(names[:24]) + (f", ... ({len(names)} in all)" if len(names) > 24 else "")
    return f"named sets: {', '.join(CHANNEL_SETS)}; features: {shown}"


def resolve_channels(spec: str | Sequence[str], feature_names: Sequence[str]) -> tuple[int, ...]:
    """The column indices of ``feature_names`` that ``spec`` selects, in feature order."""
    names = list(feature_names)
    if not names:
        raise ChannelSetError("there are no features to select from")
    if isinstance(spec, str) and spec in names:  # a name that holds '+' or ','
        return (names.index(spec),)
    items = _items(spec)
    if not items or any(not item for item in items):
        raise ChannelSetError(f"empty item in channel spec {spec!r}; {_describe(names)}")
    chosen: set[int] = set()
    for item in items:
        patterns = CHANNEL_SETS.get(item, (item,))
        if item == "all":
            found = set(range(len(names)))
        else:
            found = {i for i, name in enumerate(names) for p in patterns if matches(p, name)}
        if not found:
            raise ChannelSetError(f"channel spec item {item!r} (in {spec!r}) matches no feature; "
                                  f"{_describe(names)}")
        chosen |= found
    return tuple(sorted(chosen))


def channel_names(spec: str | Sequence[str], feature_names: Sequence[str]) -> tuple[str, ...]:
    """The feature names ``spec`` selects, in feature order."""
    names = list(feature_names)
    return tuple(names[i] for i in resolve_channels(spec, names))


def available_sets(feature_names: Sequence[str],
                   candidates: Sequence[str] = COMPARISON_SETS) -> dict[str, tuple[str, ...]]:
    """The ``candidates`` every item of which matches some of ``feature_names``, each
    with the names it selects; sets that select the same columns are listed once
    (the first name wins). For modality comparisons on any dataset."""
    found: dict[str, tuple[str, ...]] = {}
    seen: set[tuple[str, ...]] = set()
    for spec in candidates:
        try:
            names = channel_names(spec, feature_names)
        except ChannelSetError:
            continue
        if names not in seen:
            seen.add(names)
            found[spec] = names
    return found


#: What a level watch follows with ``auto`` (introspector.LevelWatch): the gripper's
#: opening and the tactile pads, whose levels say whether the hand holds something.
LEVEL_AUTO: tuple[str, ...] = ("gripper", "tactile")


def level_channels(spec: str, feature_names: Sequence[str]) -> tuple[int, ...]:
    """The columns a level watch follows: ``none`` gives (), ``auto`` those of
    ``LEVEL_AUTO`` that the features have (maybe none: a robot without gripper or
    tactile channels gets no watch), anything else is a channel spec."""
    spec = spec.strip()
    if spec == "none":
        return ()
    if spec == "auto":
        names = list(feature_names)
        return tuple(i for i, name in enumerate(names)
                     if any(matches(p, name) for p in LEVEL_AUTO))
    return resolve_channels(spec, feature_names)
