"""Page 1: the scenario, its symbolic model typeset with mathtext, versions and the scenario
hash. The control law, ``sigma = e^T P b`` and the adaptive law come from
:mod:`mrac_analysis.equations` (the law's own :meth:`~mrac_analysis.laws.AdaptiveLaw.rate`),
never rebuilt here."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy
from matplotlib.figure import Figure

from ...equations import adaptation_signal, adaptive_law, control_law_terms
from ...experiments.gain_sweep import gamma_label
from ...expressions import to_mathtext
from ...scenario_direct import input_gamma
from ..style import FONT, SMALL
from ..style import matrix as _matrix
from ..style import new_page as _page
from ..style import number as _g
from ..style import wrap as _wrap
from ..typeset import dotted as _dotted
from ..typeset import hat_names as _hat_names
from ..typeset import ordered_sum as _ordered_sum
from ..typeset import rational as _rational

if TYPE_CHECKING:
    from ...certificates import CertificateSet
    from ...design import Design

__all__ = ["model_matrices", "title_page"]

DETAILS_WIDTH = 85
"""Characters per line of the title page's settings (the column left of reproducibility)."""


def _model_equations(design: Design, certificates: CertificateSet) -> list[tuple[str, str]]:
    """(label, mathtext) pairs for the title page, all printed from the symbolic model."""
    plant = design.plant
    lines: list[tuple[str, str]] = []
    for state, equation in zip(plant.states, plant.equations, strict=True):
        lines.append(("plant", rf"${_dotted(to_mathtext(state))} = {to_mathtext(equation)}$"))
    regressor = r",\ ".join(to_mathtext(phi) for phi in plant.regressor)
    if plant.n_inputs > 1:
        return lines + _input_lines(design, regressor, certificates)
    if plant.is_direct:
        lines += _direct_lines(design, regressor)
    else:
        lines.append(("regressor", rf"$\phi(x) = \left[{regressor}\right]^T$"))
        params = r",\ ".join(to_mathtext(th) for th in plant.parameters)
        true = ", ".join(f"{v:g}" for v in plant.theta)
        lines.append(
            (
                "parameters",
                rf"$\theta = \left[{params}\right]^T = [{true}]^T$ (unknown to the law)",
            )
        )
        uncertainty = to_mathtext(plant.uncertainty())
        lines.append(("uncertainty", rf"$\Delta(x) = \theta^T\phi(x) = {uncertainty}$"))
    xm = [sympy.Symbol(f"xm{i + 1}") for i in range(plant.n_states)]
    r = sympy.Symbol("r")
    am, bm = design.reference.Am, design.reference.bm
    for i in range(plant.n_states):
        rhs = (
            sum((_rational(am[i, k]) * xm[k] for k in range(plant.n_states)), sympy.S.Zero)
            + _rational(bm[i]) * r
        )
        lines.append(("reference model", rf"${_dotted(to_mathtext(xm[i]))} = {to_mathtext(rhs)}$"))
    lines.append(("command", rf"$r(t) = {to_mathtext(design.reference.command)}$"))
    hats = _hat_names(plant.parameters)
    law = _ordered_sum(control_law_terms(design), hats)
    lines.append(("control law", rf"$u = {law}$"))
    sigma_expr = adaptation_signal(design, certificates.lyapunov.P_exact)
    sigma_sym = sympy.Symbol("sigma_e")
    sigma_text = to_mathtext(sigma_expr).replace(r"\frac", r"\dfrac")
    signal = r"e^T P B\,\mathrm{sgn}(\Lambda)" if plant.is_direct else "e^T P b"
    lines.append(("adaptation signal", rf"$\sigma_e = {signal} = {sigma_text}$"))
    for th, update in zip(plant.parameters, adaptive_law(design, sigma_sym), strict=True):
        hat = hats[sympy.Symbol(f"{th.name}_hat")]
        rate = to_mathtext(update, {sigma_sym: r"\sigma_e", **hats})
        lines.append(("adaptive law", rf"${_dotted(hat)} = {rate}$"))
    return lines


def _direct_lines(design: Design, regressor: str) -> list[tuple[str, str]]:
    """The direct form's lines: the unknown input gain, the regressor ``[Phi; -x; -r]`` and the
    estimate ``[Theta; kx; kr]`` with its ideal value (from the true plant, unknown to the
    law)."""
    plant = design.plant
    sign = "> 0" if plant.gain_sign > 0 else "< 0"
    gain = to_mathtext(plant.input_gain)
    lines = [
        (
            "input gain",
            rf"$\Lambda = {gain} = {plant.Lambda:g}$ (unknown; its sign $\Lambda {sign}$ is "
            "declared)",
        ),
        ("regressor", rf"$\omega = [\Phi;\ -x;\ -r] = \left[{regressor}\right]^T$"),
    ]
    names = r",\ ".join(to_mathtext(th) for th in plant.parameters)
    ideal = ", ".join(f"{v:.4g}" for v in plant.theta)
    lines.append(("estimate", rf"$w = [\Theta;\ k_x;\ k_r] = \left[{names}\right]^T$"))
    lines.append(("ideal", f"w* = [{ideal}] (from the true plant, unknown to the law)"))
    return lines


def _input_lines(
    design: Design, regressor: str, certificates: CertificateSet
) -> list[tuple[str, str]]:
    """Several inputs: the gains, the shared regressor, the reference model with ``Bm r``, one
    control law per input and the adaptive laws in matrix form."""
    plant = design.plant
    n, m = plant.n_states, plant.n_inputs
    symbols = r",\ ".join("1" if g is None else to_mathtext(g) for g in plant.input_gains)
    values = ", ".join(f"{v:g}" for v in np.asarray(plant.Lambda))
    signs = ", ".join("+" if s > 0 else "-" for s in np.asarray(plant.gain_sign))
    lines = [
        (
            "input gain",
            rf"$\Lambda = \mathrm{{diag}}({symbols}) = \mathrm{{diag}}({values})$ "
            f"(unknown; signs {signs} declared)",
        ),
        ("regressor", rf"$\omega = [\Phi;\ -x;\ -r] = \left[{regressor}\right]^T$"),
        (
            "estimate",
            rf"$W = [\Theta;\ K_x;\ K_r]$, {plant.channel_width} x {m}: column j adapts "
            "input j",
        ),
    ]
    xm = [sympy.Symbol(f"xm{i + 1}") for i in range(n)]
    rs = [sympy.Symbol(f"r{k + 1}") for k in range(m)]
    am, bm = design.reference.Am, np.asarray(design.reference.bm).reshape(n, m)
    for i in range(n):
        rhs = sum((_rational(am[i, k]) * xm[k] for k in range(n)), sympy.S.Zero) + sum(
            (_rational(bm[i, k]) * rs[k] for k in range(m)), sympy.S.Zero
        )
        lines.append(("reference model", rf"${_dotted(to_mathtext(xm[i]))} = {to_mathtext(rhs)}$"))
    for k, command in enumerate(design.reference.command):
        lines.append(("command", rf"$r_{k + 1}(t) = {to_mathtext(command)}$"))
    hats = _hat_names(plant.parameters)
    for j, u in enumerate(plant.inputs):
        law = _ordered_sum(control_law_terms(design, j), hats)
        lines.append(("control law", rf"${to_mathtext(u)} = {law}$"))
    lines.append(
        (
            "adaptive law",
            r"$\sigma = \mathrm{sgn}(\Lambda) B^T P e$, "
            r"$\dot W_{:,j} = \Gamma\, \omega\, \sigma_j$, "
            r"$\Gamma = \mathrm{blockdiag}(\Gamma_\Theta, \Gamma_x, \Gamma_r)$",
        )
    )
    del certificates
    return lines


def model_matrices(design: Design) -> list[tuple[str, Any]]:
    """The model's matrices the title page prints, ``(name, array)`` in order: the plant's
    linear part ``A`` and input vector ``b`` (from the structure analysis) and the reference
    model's ``Am`` and ``bm``. One place to add a matrix (an input-gain ``Lambda`` of a direct
    MRAC form): the page prints whatever this lists."""
    if design.plant.is_direct:
        return [
            ("A", design.plant.A),
            ("B", design.plant.b),
            ("Lambda", np.diag(np.atleast_1d(np.asarray(design.plant.Lambda, dtype=float)))),
            ("Am", design.reference.Am),
            ("bm", design.reference.bm),
        ]
    return [
        ("A", design.plant.A),
        ("b", design.plant.b),
        ("Am", design.reference.Am),
        ("bm", design.reference.bm),
    ]


def _column(value: Any) -> Any:
    """A vector as a column (``[0; 1]``), a matrix as it is."""
    array = np.asarray(value, dtype=float)
    return array.reshape(-1, 1) if array.ndim == 1 else array


def title_page(
    design: Design,
    certificates: CertificateSet,
    versions: Mapping[str, str],
    *,
    experiments: Sequence[str] = (),
    pages: Sequence[str] = (),
    left_out: Mapping[str, str] | None = None,
    ran: str = "",
) -> Figure:
    """Page 1: scenario, symbolic model typeset with mathtext, versions and the scenario hash."""
    fig = _page(
        "title",
        f"scenario {design.name}" + (f" — {design.title}" if design.title else ""),
        ran=ran,
    )
    law = design.law
    y = 0.86
    fig.text(
        0.04,
        y,
        "Model (printed from the symbolic structure analysis)",
        fontsize=FONT + 2,
        weight="bold",
    )
    y -= 0.045
    previous = ""
    equations = _model_equations(design, certificates)
    # Several inputs print more lines (one control law and command per input): closer together.
    step = 0.042 if design.plant.n_inputs == 1 else min(0.042, 0.40 / len(equations))
    for label, equation in equations:
        tall = r"\dfrac" in equation
        if tall:
            y -= 0.012
        if label != previous:
            fig.text(0.05, y, label, fontsize=FONT, color="0.3", va="center")
        fig.text(0.19, y, equation, fontsize=FONT + 2, va="center")
        previous = label
        y -= (0.054 if step == 0.042 else step + 0.012) if tall else step
    if law.name != "gradient":
        fig.text(0.05, y, "law", fontsize=FONT, color="0.3", va="center")
        fig.text(
            0.19,
            y,
            _wrap(f"{law.describe()}, the rate above: {law.guarantee}", 90),
            fontsize=FONT,
            va="center",
        )
        y -= 0.05
    settings = design.simulation
    gamma_text = gamma_label(input_gamma(design.plant, design.gamma)) + (
        " (each input's)" if design.plant.n_inputs > 1 else ""
    )
    details = [
        f"Gamma = {gamma_text},  Q = {gamma_label(design.Q)}",
        f"x(0) = {_g(design.initial_state.tolist(), 6)},  xm(0) = "
        f"{_g(design.reference.initial_state.tolist(), 6)},  "
        f"thetahat(0) = {_g(design.initial_estimate.tolist(), 6)}",
        ",  ".join(
            f"{name} = {_matrix(_column(value), 6)}" for name, value in model_matrices(design)
        ),
        (
            f"kx* = {_g(design.gains.kx.tolist(), 6)},  kr* = {_g(design.gains.kr, 6)}"
            if design.plant.n_inputs == 1
            else f"Kx* = {_matrix(design.gains.kx, 6)},  Kr* = {_matrix(design.gains.kr, 6)}"
        ),
        f"integrator {settings.method}, dt = {settings.dt:g} s, t_final = {settings.t_final:g} s"
        + (
            f", sample period {settings.sample_period:g} s"
            if settings.sample_period is not None
            else ""
        ),
        f"adaptive law: {law.describe()}",
    ]
    fig.text(0.05, y - 0.01, "settings", fontsize=FONT, color="0.3", va="top")
    # Wrapped to the column left of the reproducibility block (a long matrix of a bigger plant).
    text = "\n".join(_wrap(line, DETAILS_WIDTH) for line in details)
    fig.text(0.19, y - 0.01, text, fontsize=FONT, va="top", linespacing=1.5)

    x = 0.70
    fig.text(x, 0.86, "Reproducibility", fontsize=FONT + 2, weight="bold")
    digest = design.scenario_hash
    fig.text(
        x,
        0.83,
        f"scenario hash (SHA-256)\n{digest[:32]}\n{digest[32:]}",
        fontsize=SMALL,
        family="monospace",
        va="top",
        linespacing=1.4,
    )
    version_lines = [f"{name:<14}{value}" for name, value in versions.items()]
    fig.text(x, 0.74, "software versions", fontsize=FONT, color="0.3", va="top")
    fig.text(
        x,
        0.715,
        "\n".join(version_lines),
        fontsize=SMALL,
        family="monospace",
        va="top",
        linespacing=1.4,
    )
    y = 0.44  # room below for the page list (eleven pages in the lesson report)
    if experiments:
        fig.text(x, y, "experiments run", fontsize=FONT, color="0.3", va="top")
        text = _wrap(", ".join(experiments), 42)
        if left_out:
            text += "\n" + _wrap(
                "left out, as they do not fit this scenario: "
                + "; ".join(f"{name} ({reason})" for name, reason in left_out.items()),
                56,
            )
        fig.text(x, y - 0.025, text, fontsize=FONT if not left_out else SMALL, va="top")
        y -= 0.05 + 0.018 * text.count("\n")
    if pages:
        y = min(y, 0.35)
        fig.text(x, y, "pages", fontsize=FONT, color="0.3", va="top")
        fig.text(
            x,
            y - 0.025,
            "\n".join(f"{i}. {title}" for i, title in enumerate(pages, start=1)),
            fontsize=FONT,
            va="top",
            linespacing=1.35,
        )
    return fig
