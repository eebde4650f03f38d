"""Optimal control of reference trajectories (direct collocation, IPOPT)."""
from .synthesize import synthesize

__all__ = ["synthesize"]
