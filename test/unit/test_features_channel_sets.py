"""Channel sets: modality combinations over feature names, for the book's and any
dataset's columns, with clear errors."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from smach_introspection.features.channel_sets import (
    ChannelSetError, available_sets, channel_names, matches, resolve_channels)
from smach_introspection.features.extract import BOOK_FEATURES, POSE_FEATURES
from smach_introspection.dataset import Dataset

SHARED = Path(os.environ.get("SMACH_INTROSPECTION_SHARED", Path(__file__).resolve().parents[3] / "shared")) \
    / "datasets" / "birl-kitting-skill4"
ALL = BOOK_FEATURES + POSE_FEATURES


def test_named_sets_over_the_book_features():
    assert channel_names("wrench", ALL) == (
        "wrench.force.x", "wrench.force.y", "wrench.force.z", "wrench.torque.x",
        "wrench.torque.y", "wrench.torque.z", "wrench.force.norm", "wrench.torque.norm")
    assert resolve_channels("twist", ALL) == tuple(range(8, 16))
    assert channel_names("tactile", ALL) == ("tactile.left.std", "tactile.right.std")
    assert channel_names("pose", ALL) == POSE_FEATURES
    assert resolve_channels("wrench+twist", ALL) == tuple(range(16))
    assert channel_names("wrench+twist+tactile", ALL) == BOOK_FEATURES == channel_names("book", ALL)
    assert channel_names("all", ALL) == ALL
    assert channel_names("norms", ALL) == (
        "wrench.force.norm", "wrench.torque.norm", "twist.linear.norm", "twist.angular.norm",
        "tactile.left.std", "tactile.right.std")
    assert len(channel_names("wrench+pose", ALL)) == 15


def test_lists_prefixes_and_order():
    # feature order, each once, whatever the spec order and repetitions
    assert channel_names("tactile.right.std,wrench.force.x, wrench.force.x", ALL) == (
        "wrench.force.x", "tactile.right.std")
    assert channel_names(["twist.angular", "wrench.force"], ALL) == (
        "wrench.force.x", "wrench.force.y", "wrench.force.z", "wrench.force.norm",
        "twist.angular.x", "twist.angular.y", "twist.angular.z", "twist.angular.norm")
    assert channel_names("force", ALL) == channel_names("wrench.force", ALL)
    assert channel_names("x", ALL) == ("wrench.force.x", "wrench.torque.x", "twist.linear.x",
                                       "twist.angular.x", "pose.position.x", "pose.orientation.x")


def test_components_match_whole_not_as_substrings():
    assert matches("wrench", "robotiq_force_sensor.wrench.force.norm.dividedby10")
    assert matches("wrench.force", "wrench.force.x.ret/10.0")
    assert not matches("pose", "baxter_enpoint_pose.twist.linear.x")
    assert not matches("wrench.torque", "wrench.force.x")
    assert not matches("force.x", "wrench.force.xx")
    assert matches("a+b", "a+b")  # a full name always matches itself
    assert resolve_channels("a+b", ["x", "a+b"]) == (1,)


def test_errors_list_what_is_valid():
    with pytest.raises(ChannelSetError, match="'wrnch'.*matches no feature") as error:
        resolve_channels("wrench+wrnch", BOOK_FEATURES)
    message = str(error.value)
    assert "named sets: all, wrench, twist, tactile, pose, joints, gripper, book, norms" in message
    assert "wrench.force.x" in message
    with pytest.raises(ChannelSetError, match="'pose'"):
        resolve_channels("wrench+pose", BOOK_FEATURES)  # no pose features extracted
    with pytest.raises(ChannelSetError, match="empty item"):
        resolve_channels("wrench+", BOOK_FEATURES)
    with pytest.raises(ChannelSetError, match="no features"):
        resolve_channels("all", [])


def test_sets_on_the_real_baxter_columns():
    assert SHARED.is_dir(), f"shared dataset missing at {SHARED}"
    names = Dataset.open(SHARED).info.features
    wrench = channel_names("wrench", names)
    twist = channel_names("twist", names)
    assert len(wrench) == 8 and all("wrench" in n.split(".") for n in wrench)
    assert len(twist) == 8 and all(n.startswith("baxter_enpoint_pose.twist") for n in twist)
    assert set(wrench) | set(twist) == set(names)
    assert len(channel_names("norms", names)) == 4
    with pytest.raises(ChannelSetError):
        resolve_channels("pose", names)  # the Baxter columns hold no pose
    sets = available_sets(names)
    assert list(sets) == ["wrench", "twist", "norms", "wrench+twist"]
    assert sets["wrench+twist"] == tuple(names)


def test_available_sets_for_book_features():
    sets = available_sets(BOOK_FEATURES)
    assert "pose" not in sets and "wrench+pose" not in sets
    assert sets["wrench+twist+tactile"] == BOOK_FEATURES
    assert "wrench+twist+tactile+pose" in available_sets(ALL)
