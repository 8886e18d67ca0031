"""Trajectory expansion: operators that turn seed demos into new feasible trajectories."""

from .base import ExpandContext, Operator

__all__ = ["ExpandContext", "Operator"]
