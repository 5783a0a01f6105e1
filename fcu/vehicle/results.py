"""What a Commander command returns: a MAV_RESULT by name."""

from __future__ import annotations

from enum import StrEnum


class Result(StrEnum):
    """A command's outcome. Values are MAV_RESULT's names without the prefix, so a lookup
    keyed by ``"ACCEPTED"`` (the ground link's) keeps working."""

    ACCEPTED = "ACCEPTED"
    DENIED = "DENIED"  # invalid here: never retry as is
    TEMPORARILY_REJECTED = "TEMPORARILY_REJECTED"  # valid, but not now (e.g. no setpoints yet)
    FAILED = "FAILED"
