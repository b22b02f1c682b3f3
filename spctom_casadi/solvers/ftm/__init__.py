"""The thesis's method: a cubic spline sd(s) in the phase plane (:mod:`.phase_spline`)
optimized by the Flexible Tolerance Method (:mod:`.optimizer`), multi-start (:mod:`.method`)."""

from spctom_casadi.solvers.ftm.method import solve_ftm

__all__ = ["solve_ftm"]
