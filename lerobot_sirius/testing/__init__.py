"""Builders of small labelled datasets and hardware-free devices, shared by the tests and benchmarks.

LeRobot's device factory looks for a device class next to its config's module, so the fakes are
exported here.
"""

from lerobot_sirius.testing.fakes import (
    FakeFollower,
    FakeFollowerConfig,
    FakeJointFollower,
    FakeKeys,
    FakeLeader,
    ScriptedOperator,
)

__all__ = [
    "FakeFollower", "FakeFollowerConfig", "FakeJointFollower", "FakeKeys", "FakeLeader", "ScriptedOperator",
]  # fmt: skip
