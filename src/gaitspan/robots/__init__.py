"""Embodiments: one typed RobotSpec per robot, and the MjSpec edits that make an RL-ready model."""

from __future__ import annotations

from gaitspan.errors import GaitSpanError
from gaitspan.robots.configs import ROBOTS
from gaitspan.robots.model import build_model, build_spec, model_summary, robots_table
from gaitspan.robots.spec import RobotSpec


class UnknownRobotError(GaitSpanError, ValueError):
    """A robot name that is not one of ROBOTS."""


def get_robot(name: str) -> RobotSpec:
    """The `RobotSpec` of ``name``; UnknownRobotError naming the robots there are."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise UnknownRobotError(f"unknown robot {name!r}: choose one of {', '.join(ROBOTS)}") from None


__all__ = [
    "ROBOTS",
    "RobotSpec",
    "UnknownRobotError",
    "build_model",
    "build_spec",
    "get_robot",
    "model_summary",
    "robots_table",
]
