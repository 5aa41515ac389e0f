"""ℓ1 solvers on :class:`QuadProblem` data: a fast positive homotopy and OSQP references."""

from rgbw_service.localize.solvers.homotopy import HomotopyResult, positive_homotopy
from rgbw_service.localize.solvers.problem import DenseProblem, QuadProblem, objective

__all__ = ["DenseProblem", "HomotopyResult", "QuadProblem", "objective", "positive_homotopy"]
