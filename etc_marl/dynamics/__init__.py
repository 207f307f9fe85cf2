"""Euler-Lagrange agent models M(q) q̈ + C(q, q̇) q̇ + G = τ + d (eq: System dynamique Lagrange), G = 0.

Each model is a module of per-agent numba functions (``mass_apply``, ``coriolis_apply``, ``mass_solve``,
``regressor``) and constants (``N_DIM``, ``N_PARAMS``, ``THETA_NOMINAL``). The functions below dispatch
on an integer model id so that one compiled kernel serves both models.
"""

from numba import njit

from . import double_integrator, surface_ship

DI, SS = 0, 1
MODEL_ID = {"DI": DI, "SS": SS}
MODELS = {"DI": double_integrator, "SS": surface_ship}


def theta_nominal(model: str):
    """θ_nominal of a model, shape [p] (a copy)."""
    return MODELS[model].THETA_NOMINAL.copy()


@njit(cache=True, inline="always")
def mass_apply(model, theta, q, x, out):
    """out = M(q) x with M built from θ (eq:Prop. Yi)."""
    if model == DI:
        double_integrator.mass_apply(theta, q, x, out)
    else:
        surface_ship.mass_apply(theta, q, x, out)


@njit(cache=True, inline="always")
def coriolis_apply(model, theta, q, qd, y, out):
    """out = C(q, q̇) y with C built from θ."""
    if model == DI:
        double_integrator.coriolis_apply(theta, q, qd, y, out)
    else:
        surface_ship.coriolis_apply(theta, q, qd, y, out)


@njit(cache=True, inline="always")
def mass_solve(model, theta, q, rhs, out):
    """out = M(q)⁻¹ rhs."""
    if model == DI:
        double_integrator.mass_solve(theta, q, rhs, out)
    else:
        surface_ship.mass_solve(theta, q, rhs, out)


@njit(cache=True, inline="always")
def regressor(model, q, qd, x1, x2, Y):
    """Y[n, p] = Y(q, q̇, x1, x2) (A3)."""
    if model == DI:
        double_integrator.regressor(q, qd, x1, x2, Y)
    else:
        surface_ship.regressor(q, qd, x1, x2, Y)
