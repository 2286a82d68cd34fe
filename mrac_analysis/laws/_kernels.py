"""What a law's numba functions see, and the pieces they share.

The kernel calls a law's two functions (:class:`~mrac_analysis.laws.base.AdaptiveLaw`'s
``update`` and ``post_step``) with a :data:`LawContext`, a named tuple of the closed loop at that
moment:

``t``
    time; ``x`` the state the controller sees (measured with noise): read ``x[i]`` for
    ``i < e.shape[0]`` (the array may be the augmented ``[x, xm, thetahat]``, never sliced);
``r``, ``u``
    command and applied control;
``e``, ``sigma``, ``phi``
    ``x - xm``, ``e^T P b`` and the regressor ``phi(x)``;
``theta_hat``
    the estimate (``post_step`` may change it in place: a projection);
``state``
    the law's own state (length :meth:`AdaptiveLaw.state_size`, initially
    :meth:`AdaptiveLaw.initial_state`): read-only in ``update``, changed in place by
    ``post_step``;
``gamma``, ``params``
    the adaptation gain and the law's packed options (:meth:`AdaptiveLaw.pack`);
``step``
    the estimator's step: ``dt`` with RK4, the sample period with the sampled estimator;
``filtered``
    a law with ``filters = True`` (the MIT rule's sensitivity filters): its continuous state,
    one entry per estimate, integrated by RK4 with the plant from the rate its
    ``filter_rate(ctx, out)`` writes (empty for every other law);
``h``
    the known matched term ``h(x)`` at that moment (the sample's in ``post_step``; with several
    inputs, the block's input's), which the control cancels (0 for most plants).

``update(ctx, out)`` writes ``thetahat_dot`` into ``out`` at every RK4 stage (or sample).
``post_step(ctx)`` runs once after each estimator step: after every RK4 step, with the sample
the step started from (``t_k, x_k, r_k, u_k, e_k, sigma_k, phi_k``) and the estimate after the
step; with the sampled estimator after each sample's Euler update, with that sample. The law's
state therefore evolves in discrete time, once per estimator step, in ``post_step`` (a filter
or integral is discretised there with ``ctx.step``); it is not integrated by RK4.

The helpers below (the ``Gamma phi sigma`` product every gradient-type law starts from, the
``Gamma v`` leakage term, a squared norm) are plain Python, so a law runs without numba too;
:func:`jit_law_function` compiles a law function for the kernel with every helper it calls
compiled and inlined (numba only calls compiled functions, and ``import mrac_analysis`` must not
import numba).
"""

from __future__ import annotations

import types
from collections import namedtuple
from collections.abc import Callable
from typing import Any

import numpy as np

from .._typing import Float1D, Float2D

__all__ = [
    "HELPERS",
    "LawContext",
    "gamma_phi",
    "jit_law_function",
    "law_context",
    "no_filter",
    "no_post_step",
    "squared_norm",
    "subtract_gamma_times",
]

LawContext = namedtuple(
    "LawContext",
    [
        "t",
        "x",
        "r",
        "u",
        "e",
        "sigma",
        "phi",
        "theta_hat",
        "state",
        "gamma",
        "params",
        "step",
        "filtered",
        "h",
    ],
)
"""The closed loop as a law's ``update`` / ``post_step`` see it (module docstring)."""


def gamma_phi(gamma: Float2D, phi: Float1D, scale: float, out: Float1D) -> None:
    """``out = (Gamma phi) scale``: the gradient direction ``Gamma phi e^T P b`` for
    ``scale = sigma``."""
    p = phi.shape[0]
    for i in range(p):
        acc = 0.0
        for j in range(p):
            acc += gamma[i, j] * phi[j]
        out[i] = acc * scale


def subtract_gamma_times(gamma: Float2D, v: Float1D, scale: float, out: Float1D) -> None:
    """``out -= scale Gamma v`` (a leakage ``Gamma thetahat``, a projection's correction)."""
    p = v.shape[0]
    for i in range(p):
        acc = 0.0
        for j in range(p):
            acc += gamma[i, j] * v[j]
        out[i] -= scale * acc


def squared_norm(v: Float1D) -> float:
    """``v^T v``, summed in index order."""
    acc = 0.0
    for i in range(v.shape[0]):
        acc += v[i] * v[i]
    return acc


def no_post_step(ctx: Any) -> None:
    """Leave the estimate as the integrator produced it, and the law's state as it is."""
    return None


def no_filter(ctx: Any, out: Float1D) -> None:
    """A law without filters: nothing to integrate (``out`` is empty)."""
    return None


HELPERS: tuple[Callable[..., Any], ...] = (gamma_phi, subtract_gamma_times, squared_norm)
"""The helpers :func:`jit_law_function` compiles for a law function that calls them."""

_EMPTY = np.zeros(0)


def law_context(
    theta_hat: Float1D,
    phi: Float1D = _EMPTY,
    e: Float1D = _EMPTY,
    sigma: float = 0.0,
    gamma: Float2D | None = None,
    params: Float1D = _EMPTY,
    *,
    t: float = 0.0,
    x: Float1D | None = None,
    r: float = 0.0,
    u: float = 0.0,
    state: Float1D = _EMPTY,
    step: float = 0.0,
    filtered: Float1D | None = None,
    h: float = 0.0,
) -> Any:
    """A :data:`LawContext` for calling a law outside the kernel (tests, checks); ``x``
    defaults to ``e``, ``gamma`` to the identity, ``filtered`` to ``phi`` (filters at rest on
    a constant regressor)."""
    p = np.shape(theta_hat)[0]
    return LawContext(
        t=float(t),
        x=e if x is None else x,
        r=float(r),
        u=float(u),
        e=e,
        sigma=float(sigma),
        phi=phi,
        theta_hat=theta_hat,
        state=state,
        gamma=np.eye(p) if gamma is None else gamma,
        params=params,
        step=float(step),
        filtered=phi if filtered is None else filtered,
        h=float(h),
    )


def jit_law_function(fn: Callable[..., Any], *, inline: bool = True, **options: Any) -> Any:
    """``fn`` compiled by numba with the :data:`HELPERS` it calls compiled (and inlined) too.

    The law's module keeps the plain helpers; the compiled function is a copy of ``fn`` whose
    globals see compiled ones. ``inline`` inlines ``fn`` itself into its caller at numba level
    (the kernel: no call, no reference counting of the context's arrays).
    """
    from numba import njit

    flags: dict[str, Any] = {"error_model": "numpy", **options}
    compiled_helpers = {
        helper.__name__: njit(inline="always", error_model="numpy")(helper) for helper in HELPERS
    }
    names = dict(fn.__globals__)
    for name, value in fn.__globals__.items():
        if any(value is helper for helper in HELPERS):
            names[name] = compiled_helpers[value.__name__]
    copy = types.FunctionType(fn.__code__, names, fn.__name__, fn.__defaults__, fn.__closure__)
    copy.__module__ = fn.__module__
    copy.__qualname__ = fn.__qualname__
    copy.__doc__ = fn.__doc__
    if inline:
        flags["inline"] = "always"
    return njit(**flags)(copy)
