"""The result of a simulation: signals, derived quantities, metrics and the seed's CSV schema."""

from __future__ import annotations

import io
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .._optional import optional_import
from .._typing import Float1D, Float2D
from ..io import text_or_file
from .metrics import RunMetrics

__all__ = ["Trajectory"]


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulated closed-loop run (python-control's ``TimeResponseData`` in spirit).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times.
    x, xm : ndarray, shape (N, n)
        Plant and reference-model states.
    theta_hat : ndarray, shape (N, p)
        Parameter estimates.
    u, u_command : ndarray, shape (N,)
        Applied control (after any actuator limit) and the law's commanded control.
    r : ndarray, shape (N,)
        Command signal.
    sigma : ndarray, shape (N,)
        The adaptation signal ``e^T P b`` as the controller computed it (lesson section 7).
    phi : ndarray, shape (N, p)
        The regressor ``phi(x(t))`` along the run (for excitation certificates).
    theta : ndarray, shape (p,)
        True parameters.
    P, gamma, Q : ndarray
        The Lyapunov matrix, adaptation gain and weight used.
    state_names, parameter_names : tuple of str
        Names for columns and plots.
    metrics_ : RunMetrics
        Metrics accumulated over every integration step (see :meth:`metrics`).
    kx_hat, kr_hat : ndarray, shape (N, n) and (N,), or None
        The direct form's adaptive state and command gains (None when the input gain is
        known and they are fixed at their ideal values); ``theta_hat`` is then the ``Theta``
        block, ``theta`` its ideal value and ``phi`` the whole regressor ``[Phi; -x; -r]``.
    estimate, ideal : ndarray or None
        The direct form's whole estimate ``[Theta; kx; kr]`` (N, p + n + 1) and its ideal value.
    estimate_names : tuple of str
        Names of the estimate's entries (the direct form).
    gain_scale : float or ndarray
        ``|Lambda|`` (1 for a known input gain), the weight of the estimate error in ``V``;
        with several inputs one weight per estimate entry (``|lambda_c|`` on input c's block).
    n_inputs : int
        Number of inputs ``m``. With several, ``u``, ``u_command``, ``r`` and ``sigma`` are
        ``(N, m)``, ``kx_hat`` is ``(N, n, m)``, ``kr_hat`` ``(N, m, m)`` (column c: input c's
        gains), ``theta_hat`` the ``Theta`` blocks of every input one after the other.
    """

    t: Float1D
    x: Float2D
    xm: Float2D
    theta_hat: Float2D
    u: Float1D
    u_command: Float1D
    r: Float1D
    sigma: Float1D
    phi: Float2D
    theta: Float1D
    P: Float2D
    gamma: Float2D
    Q: Float2D
    state_names: tuple[str, ...]
    parameter_names: tuple[str, ...]
    metrics_: RunMetrics
    scenario: str = ""
    law: str = "gradient"
    kx_hat: Float2D | None = None
    kr_hat: Float1D | None = None
    estimate: Float2D | None = None
    ideal: Float1D | None = None
    estimate_names: tuple[str, ...] = ()
    gain_scale: float | Float1D = 1.0
    n_inputs: int = 1

    @property
    def e(self) -> Float2D:
        """Tracking error ``e = x - xm`` (lesson section 4)."""
        return self.x - self.xm

    @property
    def tracking_error_norm(self) -> Float1D:
        """``||e(t)||_2``."""
        return np.linalg.norm(self.e, axis=1)

    @property
    def theta_tilde(self) -> Float2D:
        """Parameter error ``thetahat - theta``."""
        return self.theta_hat - self.theta

    @property
    def estimates(self) -> Float2D:
        """The whole estimate: ``theta_hat``, or the direct form's ``[Theta; kx; kr]``."""
        return self.theta_hat if self.estimate is None else self.estimate

    @property
    def estimate_error(self) -> Float2D:
        """The whole estimate's error (``theta_tilde``; the direct form's ``[Theta; kx; kr]``
        minus its ideal value), the vector that pairs with :attr:`phi`."""
        if self.estimate is None or self.ideal is None:
            return self.theta_tilde
        return self.estimate - self.ideal

    @property
    def parameter_error_norm(self) -> Float1D:
        """``||thetatilde(t)||_2`` (in the direct form of the whole estimate, gains included)."""
        return np.linalg.norm(self.estimate_error, axis=1)

    @cached_property
    def V(self) -> Float1D:
        """Lyapunov function ``V = e^T P e + thetatilde^T Gamma^-1 thetatilde`` (section 5)."""
        e = self.e
        if self.estimate is None or self.ideal is None:
            tt = self.theta_tilde
            gamma_inv_tt = np.linalg.solve(self.gamma, tt.T).T
            return np.einsum("ki,ij,kj->k", e, self.P, e) + np.einsum("ki,ki->k", tt, gamma_inv_tt)
        # The direct form: V = e^T P e + |Lambda| (w - w*)^T Gamma^-1 (w - w*) over the whole
        # estimate w = [Theta; kx; kr] (Lavretsky & Wise 2013, ch. 9).
        tt = self.estimate - self.ideal
        gamma_inv_tt = np.linalg.solve(self.gamma, tt.T).T
        if self.n_inputs > 1:
            # V = e^T P e + sum_c |lambda_c| w~_c^T Gamma^-1 w~_c (Gamma block diagonal).
            return np.einsum("ki,ij,kj->k", e, self.P, e) + np.einsum(
                "ki,ki->k", tt * self.gain_scale, gamma_inv_tt
            )
        return np.einsum("ki,ij,kj->k", e, self.P, e) + self.gain_scale * np.einsum(
            "ki,ki->k", tt, gamma_inv_tt
        )

    def metrics(self) -> RunMetrics:
        """Peak, final and RMS tracking error, parameter error, drift, peak control."""
        return self.metrics_

    @property
    def columns(self) -> list[str]:
        """CSV column names: ``t, x1..xn, xm1..xmn, e1..en, theta_hat1..theta_hatp, u``."""
        n = len(self.state_names)
        p = len(self.parameter_names)
        if self.n_inputs > 1:
            return self._input_columns()
        columns = (
            ["t"]
            + [f"x{i + 1}" for i in range(n)]
            + [f"xm{i + 1}" for i in range(n)]
            + [f"e{i + 1}" for i in range(n)]
            + [f"theta_hat{j + 1}" for j in range(p)]
            + ["u"]
        )
        if self.kx_hat is not None:
            columns += [f"kx_hat{i + 1}" for i in range(n)] + ["kr_hat"]
        return columns

    def _input_columns(self) -> list[str]:
        """Several inputs: ``t, x, xm, e, theta_hat<q>_<j>, u<j>, r<j>, kx_hat<i>_<j>,
        kr_hat<k>_<j>`` (``j`` the input, 1-based)."""
        n, m = len(self.state_names), self.n_inputs
        k = len(self.parameter_names) // m
        return (
            ["t"]
            + [f"{name}{i + 1}" for name in ("x", "xm", "e") for i in range(n)]
            + [f"theta_hat{q + 1}_{j + 1}" for j in range(m) for q in range(k)]
            + [f"u{j + 1}" for j in range(m)]
            + [f"r{j + 1}" for j in range(m)]
            + [f"kx_hat{i + 1}_{j + 1}" for i in range(n) for j in range(m)]
            + [f"kr_hat{q + 1}_{j + 1}" for q in range(m) for j in range(m)]
        )

    def table(self) -> Float2D:
        """The CSV columns as one ``(N, 3n + p + 2)`` array (``+ n + 1`` adaptive gains in the
        direct form)."""
        if self.n_inputs > 1 and self.kx_hat is not None and self.kr_hat is not None:
            N = self.t.shape[0]
            return np.column_stack(
                [
                    self.t,
                    self.x,
                    self.xm,
                    self.e,
                    self.theta_hat,
                    self.u,
                    self.r,
                    self.kx_hat.reshape(N, -1),
                    self.kr_hat.reshape(N, -1),
                ]
            )
        columns = [self.t, self.x, self.xm, self.e, self.theta_hat, self.u]
        if self.kx_hat is not None and self.kr_hat is not None:
            columns += [self.kx_hat, self.kr_hat]
        return np.column_stack(columns)

    def to_csv(self, path: str | Path | None = None) -> str | None:
        """Write the seed programs' schema with 15 significant digits (C++ ``setprecision(15)``).

        Returns the text when ``path`` is None; otherwise writes it atomically and returns None.
        """
        buffer = io.StringIO()
        buffer.write(",".join(self.columns) + "\n")
        np.savetxt(buffer, self.table(), fmt="%.15g", delimiter=",")
        return text_or_file(buffer.getvalue(), path)

    def to_pandas(self) -> Any:
        """A ``pandas.DataFrame`` of the CSV columns plus ``r``, ``sigma``, ``V``."""
        pd = optional_import("pandas", feature="Trajectory.to_pandas")
        frame = pd.DataFrame(self.table(), columns=self.columns)
        frame["r"] = self.r
        frame["sigma"] = self.sigma
        frame["V"] = self.V
        return frame

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __repr__(self) -> str:
        m = self.metrics_
        return (
            f"<Trajectory {self.scenario} law={self.law} samples={len(self)} "
            f"t=[{self.t[0]:g}, {self.t[-1]:g}] final |e|={m.final_tracking_error:.3e} "
            f"theta_hat={np.array2string(self.theta_hat[-1], precision=6)}>"
        )

    # --- views for interactive work (simulation/trajectory_views.py; imported when called) ---

    def to_timeresponse(self) -> Any:
        """The run as a ``control.TimeResponseData``: input ``r``, outputs ``x1..xn, u``, state
        ``[x, xm, thetahat]``
        (:func:`~mrac_analysis.simulation.trajectory_views.to_timeresponse`)."""
        from .trajectory_views import to_timeresponse

        return to_timeresponse(self)

    def plot(self, panels: Any = None, **kwargs: Any) -> Any:
        """Plot states against the reference, ``||e||``, the estimates and ``u``, like
        ``TimeResponseData.plot``; returns a ``control.ControlPlot``
        (:func:`~mrac_analysis.simulation.trajectory_views.plot_trajectory`)."""
        from .trajectory_views import PANELS, plot_trajectory

        return plot_trajectory(self, PANELS if panels is None else panels, **kwargs)
