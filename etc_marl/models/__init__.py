"""Euler-Lagrange agent models M(q) q̈ + C(q, q̇) q̇ + G = τ + d (eq. 1), G = 0.

Each model is a module of per-agent numba functions on 3-tuples (``mass_mul``, ``coriolis_mul``,
``mass_div``, ``regressor``) and constants (``N_DIM``, ``N_PARAMS``, ``THETA_NOMINAL``). The functions
here dispatch on an integer model id so that one compiled kernel serves both models; the ``*_apply`` /
``mass_solve`` forms take and return plain arrays, for use from Python and tests.
"""

import numpy as np
from numba import njit, types
from numba.extending import overload

from etc_marl.core import vec3
from etc_marl.models import double_integrator, surface_ship

DI, SS = 0, 1
MODEL_ID = {"DI": DI, "SS": SS}
MODELS = {"DI": double_integrator, "SS": surface_ship}


def theta_nominal(model: str) -> np.ndarray:
    """θ_nominal of a model, shape [p] (a copy)."""
    return MODELS[model].THETA_NOMINAL.copy()


def true_theta(model: str, scale, N: int) -> np.ndarray:
    """The true θ_i of N agents [N, p]: θ_nominal (D4), with the entries of each model's ``MASS_INERTIA`` (the
    mass and inertia parameters) multiplied by agent i's factor scale[i] (D35); ``scale`` None: θ_nominal."""
    nominal = MODELS[model].THETA_NOMINAL
    theta = np.broadcast_to(nominal, (N, nominal.shape[0])).copy()
    if scale is not None:
        cols = list(MODELS[model].MASS_INERTIA)
        theta[:, cols] = nominal[cols] * np.asarray(scale, dtype=np.float64)[:, None]
    return theta


def _fixed(model) -> int | None:
    """The model id a compiled caller fixed (an integer literal: a model-specialised kernel), else None."""
    return model.literal_value if isinstance(model, types.IntegerLiteral) else None


def mass_mul(model, theta, r, o, q, x):
    """M(q) x with M built from θ = theta[r, o:o+p] (eq. 2)."""


def coriolis_mul(model, theta, r, o, q, qd, y):
    """C(q, q̇) y with C built from θ = theta[r, o:o+p]."""


def mass_div(model, theta, r, o, q, rhs):
    """M(q)⁻¹ rhs."""


def regressor3(model, q, qd, x1, x2, Y):
    """Y[n, p] = Y(q, q̇, x1, x2) (A3) for 3-tuple arguments."""


def n_dim(model, n):
    """n, the model's number of coordinates: a compile-time constant in a model-specialised kernel (its
    ``if n == 3`` branches then compile to one side), else the run-time value n."""


def n_params(model, p):
    """p, the model's number of parameters: as :func:`n_dim`."""


# The double integrator's formulas as compiled functions of their own, which the DI-specialised kernels call
# (LLVM inlines them when it links the kernel); numba inlining their bodies at each call site instead made the
# DI kernel's compile 1.5× longer for no speed.
@njit(cache=True, _nrt=False)
def _di_mass_mul(theta, r, o, q, x):
    return double_integrator.mass_mul(theta, r, o, q, x)


@njit(cache=True, _nrt=False)
def _di_coriolis_mul(theta, r, o, q, qd, y):
    return double_integrator.coriolis_mul(theta, r, o, q, qd, y)


@njit(cache=True, _nrt=False)
def _di_mass_div(theta, r, o, q, rhs):
    return double_integrator.mass_div(theta, r, o, q, rhs)


@njit(cache=True, _nrt=False)
def _di_regressor(q, qd, x1, x2, Y):
    double_integrator.regressor(q, qd, x1, x2, Y)


# Each dispatcher is chosen when numba compiles its caller: a caller given the model id as an integer literal
# (``kernels.slot_serial_di``) gets that model's formula alone, and the other model's is never compiled; a
# caller given a run-time id gets both behind a branch (the generic kernels, mass_apply …).
@overload(mass_mul, inline="always", prefer_literal=True)
def _mass_mul(model, theta, r, o, q, x):
    m = _fixed(model)
    if m == DI:
        return lambda model, theta, r, o, q, x: _di_mass_mul(theta, r, o, q, x)
    if m == SS:
        return lambda model, theta, r, o, q, x: surface_ship.mass_mul(theta, r, o, q, x)

    def impl(model, theta, r, o, q, x):
        if model == DI:
            return double_integrator.mass_mul(theta, r, o, q, x)
        return surface_ship.mass_mul(theta, r, o, q, x)

    return impl


@overload(coriolis_mul, inline="always", prefer_literal=True)
def _coriolis_mul(model, theta, r, o, q, qd, y):
    m = _fixed(model)
    if m == DI:
        return lambda model, theta, r, o, q, qd, y: _di_coriolis_mul(theta, r, o, q, qd, y)
    if m == SS:
        return lambda model, theta, r, o, q, qd, y: surface_ship.coriolis_mul(theta, r, o, q, qd, y)

    def impl(model, theta, r, o, q, qd, y):
        if model == DI:
            return double_integrator.coriolis_mul(theta, r, o, q, qd, y)
        return surface_ship.coriolis_mul(theta, r, o, q, qd, y)

    return impl


@overload(mass_div, inline="always", prefer_literal=True)
def _mass_div(model, theta, r, o, q, rhs):
    m = _fixed(model)
    if m == DI:
        return lambda model, theta, r, o, q, rhs: _di_mass_div(theta, r, o, q, rhs)
    if m == SS:
        return lambda model, theta, r, o, q, rhs: surface_ship.mass_div(theta, r, o, q, rhs)

    def impl(model, theta, r, o, q, rhs):
        if model == DI:
            return double_integrator.mass_div(theta, r, o, q, rhs)
        return surface_ship.mass_div(theta, r, o, q, rhs)

    return impl


@overload(regressor3, inline="always", prefer_literal=True)
def _regressor3(model, q, qd, x1, x2, Y):
    m = _fixed(model)
    if m == DI:
        return lambda model, q, qd, x1, x2, Y: _di_regressor(q, qd, x1, x2, Y)
    if m == SS:
        return lambda model, q, qd, x1, x2, Y: surface_ship.regressor(q, qd, x1, x2, Y)

    def impl(model, q, qd, x1, x2, Y):
        if model == DI:
            double_integrator.regressor(q, qd, x1, x2, Y)
        else:
            surface_ship.regressor(q, qd, x1, x2, Y)

    return impl


_N_DIM = {DI: double_integrator.N_DIM, SS: surface_ship.N_DIM}
_N_PARAMS = {DI: double_integrator.N_PARAMS, SS: surface_ship.N_PARAMS}


@overload(n_dim, inline="always", prefer_literal=True)
def _n_dim(model, n):
    m = _fixed(model)
    if m is not None:
        k = _N_DIM[m]
        return lambda model, n: k
    return lambda model, n: n


@overload(n_params, inline="always", prefer_literal=True)
def _n_params(model, p):
    m = _fixed(model)
    if m is not None:
        k = _N_PARAMS[m]
        return lambda model, p: k
    return lambda model, p: p


# -- array forms, for Python and tests -----------------------------------------------------------------
@njit(cache=True, _nrt=False)
def mass_apply(model, theta, q, x, out):
    """out = M(q) x for arrays (θ [p], q, x, out [n])."""
    vec3.to_array(mass_mul(model, theta.reshape(1, -1), 0, 0, vec3.from_array(q), vec3.from_array(x)), out)


@njit(cache=True, _nrt=False)
def coriolis_apply(model, theta, q, qd, y, out):
    """out = C(q, q̇) y for arrays."""
    vec3.to_array(
        coriolis_mul(model, theta.reshape(1, -1), 0, 0, vec3.from_array(q), vec3.from_array(qd), vec3.from_array(y)),
        out,
    )


@njit(cache=True, _nrt=False)
def mass_solve(model, theta, q, rhs, out):
    """out = M(q)⁻¹ rhs for arrays."""
    vec3.to_array(mass_div(model, theta.reshape(1, -1), 0, 0, vec3.from_array(q), vec3.from_array(rhs)), out)


@njit(cache=True, _nrt=False)
def regressor(model, q, qd, x1, x2, Y):
    """Y[n, p] = Y(q, q̇, x1, x2) for arrays."""
    regressor3(model, vec3.from_array(q), vec3.from_array(qd), vec3.from_array(x1), vec3.from_array(x2), Y)
