"""Planning over abstract states."""

from cigan.planning.graph import TransitionGraph

__all__ = ["TransitionGraph"]
