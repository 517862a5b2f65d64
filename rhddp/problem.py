"""Compatibility path: the homes are :mod:`rhddp.ddp.problem` and :mod:`rhddp.swimmer.task`."""

from rhddp.ddp.problem import LinearQuadraticProblem, Problem, take_problems
from rhddp.swimmer.task import SwimmerTask

__all__ = ["LinearQuadraticProblem", "Problem", "SwimmerTask", "take_problems"]
