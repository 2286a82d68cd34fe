"""One function per report page: results in, a :class:`matplotlib.figure.Figure` out.

Figures are built with :class:`~matplotlib.figure.Figure` directly (no pyplot state), so they
work under any backend and in threads. They only draw what the experiments and certificates
computed; the few derived curves (norms, the running dissipation integral) are read off the
recorded signals. Every axis is titled and labelled, with ``(s)`` for time and ``(–)`` for the
lesson's dimensionless signals.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..equations import adaptive_law
from ..experiments.gain_sweep import gamma_label
from ..experiments.table import RunTable
from ..expressions import to_mathtext

if TYPE_CHECKING:
    from ..certificates import CertificateSet
    from ..certificates.decrease import DecreaseCertificate
    from ..certificates.excitation import ExcitationCertificate
    from ..design import Design
    from ..simulation import Trajectory

__all__ = [
    "PAGE_SIZE",
    "PAGE_TITLES",
    "certificates_page",
    "convergence_page",
    "convergence_sentence",
    "gain_sweep_page",
    "parameters_page",
    "sample_period_page",
    "title_page",
    "tracking_page",
    "unavailable_page",
    "variants_page",
    "zero_command_page",
]

PAGE_SIZE = (11.69, 8.27)
"""A4 landscape, inches."""

PAGE_TITLES: Mapping[str, str] = {
    "title": "Model-reference adaptive control report",
    "certificates": "Certificates",
    "tracking": "Tracking",
    "parameters": "Parameters",
    "convergence": "Tracking against parameter convergence",
    "gain_sweep": "Problem 7: adaptation-gain sweep",
    "excitation": "Problem 5: zero command",
    "sample_period": "Sample-period study",
    "variants": "Robust adaptive-law variants",
}
"""Section title of each page (the PDF's outline and text layer carry these)."""

FONT = 9.0
SUBTITLE_LENGTH = 170
"""Most characters of a page's subtitle line (about the page width at its font size)."""
SMALL = 8.0
COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf")
TIME_LABEL = "t (s)"
FAILED = "#b00000"
GOOD = "#dff0d8"


# --------------------------------------------------------------------------- helpers


def plain_text(text: object) -> str:
    """``text`` as typed, for any figure text: never read as mathtext.

    Scenario names, titles, command names and run labels are plain text; matplotlib parses a
    string with an even number of unescaped ``$`` as mathtext, where ``\\frac{1}{`` fails to
    parse and deeply nested braces exhaust the recursion limit. With every ``$`` escaped no
    mathtext parsing happens (backslashes, ``^``, ``_`` and braces then show as typed), and
    matplotlib shows ``\\$`` as ``$``. The title page's equations, printed by
    :func:`~mrac_analysis.expressions.to_mathtext` from the symbolic model, are the only text
    drawn as mathtext.
    """
    return str(text).replace("$", r"\$")


def _page(key: str, subtitle: str = "") -> Figure:
    fig = Figure(figsize=PAGE_SIZE)
    fig.text(0.04, 0.955, PAGE_TITLES[key], fontsize=15, weight="bold", va="baseline")
    if subtitle:
        if len(subtitle) > SUBTITLE_LENGTH:  # one line; the PDF's metadata keeps the whole title
            subtitle = subtitle[: SUBTITLE_LENGTH - 1] + "…"
        fig.text(0.04, 0.925, plain_text(subtitle), fontsize=FONT + 1, va="baseline", color="0.25")
    return fig


def _axes(
    ax: Axes, title: str, ylabel: str, *, xlabel: str = TIME_LABEL, log: bool = False
) -> Axes:
    ax.set_title(plain_text(title), fontsize=FONT + 1, loc="left")
    ax.set_xlabel(xlabel, fontsize=FONT)
    ax.set_ylabel(ylabel, fontsize=FONT)
    ax.tick_params(labelsize=SMALL)
    if log:
        ax.set_yscale("log")
    ax.grid(True, which="major", alpha=0.3)
    return ax


def _legend(ax: Axes, **kwargs: Any) -> None:
    """A small legend in the best free corner, translucent so no data is hidden."""
    options: dict[str, Any] = {"fontsize": SMALL, "framealpha": 0.85, "loc": "best"}
    options.update(kwargs)
    ax.legend(**options)


def _legend_above(ax: Axes, **kwargs: Any) -> None:
    """A legend above the axes on the right (titles are left-aligned), clear of the data."""
    labels = ax.get_legend_handles_labels()[1]
    options: dict[str, Any] = {
        "fontsize": SMALL,
        "loc": "lower right",
        "bbox_to_anchor": (1.0, 1.0),
        "borderaxespad": 0.15,
        "frameon": False,
        "ncol": len(labels),
        "handlelength": 1.8,
        "columnspacing": 1.0,
    }
    options.update(kwargs)
    ax.legend(**options)


def _outside_legend(ax: Axes, **kwargs: Any) -> None:
    """A legend to the right of the axes, where it cannot cover data."""
    options: dict[str, Any] = {
        "fontsize": SMALL,
        "loc": "upper left",
        "bbox_to_anchor": (1.01, 1.0),
        "borderaxespad": 0.0,
        "frameon": False,
    }
    options.update(kwargs)
    ax.legend(**options)


def _positive(values: Any) -> Any:
    """Values for a log axis: zeros (exact convergence) drawn at the smallest positive float."""
    out = np.asarray(values, dtype=float)
    return np.where(out > 0, out, np.nan)


def _g(value: Any, digits: int = 4) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_g(v, digits) for v in value) + "]"
    if isinstance(value, (int, float, np.integer, np.floating)):
        f = float(value)
        if math.isnan(f):
            return "–"
        return f"{f:.{digits}g}"
    return str(value)


def _matrix(m: Any, digits: int = 10) -> str:
    rows = np.atleast_2d(np.asarray(m, dtype=float))
    return "[" + "; ".join(", ".join(f"{v:.{digits}g}" for v in row) for row in rows) + "]"


def _wrap(text: str, width: int) -> str:
    return "\n".join(textwrap.fill(part, width) for part in text.split("\n"))


def _lines(text: str) -> int:
    return text.count("\n") + 1


def _table(
    fig: Figure,
    rect: tuple[float, float, float],
    header: Sequence[str],
    cells: Sequence[Sequence[str]],
    *,
    col_widths: Sequence[float],
    font: float = FONT,
    line_height: float = 0.028,
    failed_rows: Sequence[int] = (),
    highlight: Mapping[tuple[int, int], str] | None = None,
) -> float:
    """A real table (text cells) below ``rect = (left, top, width)``; failed rows in dark red.

    Each row is as tall as its longest wrapped cell. Returns the bottom of the table (figure
    coordinates).
    """
    heights = [max(_lines(c) for c in header)] + [max(_lines(c) for c in row) for row in cells]
    total = sum(heights) + 0.4 * len(heights)
    left, top, width = rect
    bottom = top - line_height * total
    ax = fig.add_axes((left, bottom, width, top - bottom))
    ax.axis("off")
    table = ax.table(
        cellText=[[plain_text(c) for c in row] for row in cells],
        colLabels=[plain_text(h) for h in header],
        colWidths=list(col_widths),
        loc="upper center",
        cellLoc="left",
        colLoc="left",
    )
    table.auto_set_font_size(False)
    table.set_fontsize(font)
    for (r, c), cell in table.get_celld().items():
        cell.set_height((heights[r] + 0.4) / total)
        cell.set_edgecolor("0.75")
        cell.PAD = 0.03
        if r == 0:
            cell.set_text_props(weight="bold")
            cell.set_facecolor("0.92")
        elif r - 1 in failed_rows:
            cell.get_text().set_color(FAILED)
        if highlight and (r - 1, c) in highlight:
            cell.set_facecolor(highlight[(r - 1, c)])
    return bottom


def _status_note(rows: Sequence[Mapping[str, Any]]) -> str:
    failed = [row for row in rows if row.get("status") not in (None, "ok")]
    if not failed:
        return ""
    return "Failed runs (not plotted): " + "; ".join(
        f"{row.get('run')}: {row.get('status')}" for row in failed
    )


def _cumulative_dissipation(trajectory: Trajectory) -> Any:
    """``int_0^t e^T Q e dtau`` by the trapezoid rule on the recorded samples."""
    e = trajectory.e
    integrand = np.einsum("ki,ij,kj->k", e, trajectory.Q, e)
    steps = 0.5 * np.diff(trajectory.t) * (integrand[1:] + integrand[:-1])
    return np.concatenate(([0.0], np.cumsum(steps)))


def _hat_names(parameters: Sequence[sympy.Symbol]) -> dict[sympy.Symbol, str]:
    out = {}
    for symbol in parameters:
        base = to_mathtext(symbol)
        out[sympy.Symbol(f"{symbol.name}_hat")] = (
            r"\hat{"
            + base.split("_", 1)[0]
            + "}"
            + ("_" + base.split("_", 1)[1] if "_" in base else "")
        )
    return out


def _dotted(latex: str) -> str:
    """``\\dot`` over the base of ``x_{1}`` or ``\\hat{\\theta}_{1}``, not over the subscript."""
    base, sep, sub = latex.partition("_")
    return rf"\dot{{{base}}}{sep}{sub}"


def _ordered_sum(terms: Sequence[sympy.Expr], names: Mapping[sympy.Symbol, str]) -> str:
    """Mathtext of ``terms`` added in the given order (sympy would sort them)."""
    text = ""
    for term in terms:
        piece = to_mathtext(term, names).strip()
        if not text:
            text = "-" + piece[1:].lstrip() if piece.startswith("-") else piece
        elif piece.startswith("-"):
            text += " - " + piece[1:].lstrip()
        else:
            text += " + " + piece
    return text or "0"


def _rational(value: float) -> sympy.Expr:
    return sympy.nsimplify(float(value), rational=True)


# --------------------------------------------------------------------------- page 1


def _model_equations(design: Design, certificates: CertificateSet) -> list[tuple[str, str]]:
    """(label, mathtext) pairs for the title page, all printed from the symbolic model."""
    plant = design.plant
    lines: list[tuple[str, str]] = []
    for state, equation in zip(plant.states, plant.equations, strict=True):
        lines.append(("plant", rf"${_dotted(to_mathtext(state))} = {to_mathtext(equation)}$"))
    regressor = r",\ ".join(to_mathtext(phi) for phi in plant.regressor)
    lines.append(("regressor", rf"$\phi(x) = \left[{regressor}\right]^T$"))
    params = r",\ ".join(to_mathtext(th) for th in plant.parameters)
    true = ", ".join(f"{v:g}" for v in plant.theta)
    lines.append(
        ("parameters", rf"$\theta = \left[{params}\right]^T = [{true}]^T$ (unknown to the law)")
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
    law = _ordered_sum(design.control_law_terms(), hats)
    lines.append(("control law", rf"$u = {law}$"))
    e = [sympy.Symbol(f"e{i + 1}") for i in range(plant.n_states)]
    exact = certificates.lyapunov.P_exact
    if exact is not None:
        p_mat = sympy.Matrix(
            [[sympy.Rational(v.numerator, v.denominator) for v in row] for row in exact]
        )
    else:
        p_mat = sympy.Matrix(design.P.tolist())
    b_vec = sympy.Matrix([_rational(v) for v in plant.b])
    sigma_expr = (sympy.Matrix([e]) * p_mat * b_vec)[0, 0]
    sigma_sym = sympy.Symbol("sigma_e")
    sigma_text = to_mathtext(sigma_expr).replace(r"\frac", r"\dfrac")
    lines.append(("adaptation signal", rf"$\sigma_e = e^T P b = {sigma_text}$"))
    for th, update in zip(plant.parameters, adaptive_law(design, sigma_sym), strict=True):
        hat = hats[sympy.Symbol(f"{th.name}_hat")]
        rate = to_mathtext(update, {sigma_sym: r"\sigma_e", **hats})
        lines.append(("adaptive law", rf"${_dotted(hat)} = {rate}$"))
    return lines


def title_page(
    design: Design,
    certificates: CertificateSet,
    versions: Mapping[str, str],
    *,
    experiments: Sequence[str] = (),
    pages: Sequence[str] = (),
) -> Figure:
    """Page 1: scenario, symbolic model typeset with mathtext, versions and the scenario hash."""
    fig = _page("title", f"scenario {design.name}" + (f" — {design.title}" if design.title else ""))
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
    for label, equation in _model_equations(design, certificates):
        tall = r"\dfrac" in equation
        if tall:
            y -= 0.012
        if label != previous:
            fig.text(0.05, y, label, fontsize=FONT, color="0.3", va="center")
        fig.text(0.19, y, equation, fontsize=FONT + 2, va="center")
        previous = label
        y -= 0.054 if tall else 0.042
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
    details = [
        f"Gamma = {gamma_label(design.gamma)},  Q = {gamma_label(design.Q)}",
        f"x(0) = {_g(design.initial_state.tolist(), 6)},  xm(0) = "
        f"{_g(design.reference.initial_state.tolist(), 6)},  "
        f"thetahat(0) = {_g(design.initial_estimate.tolist(), 6)}",
        f"kx* = {_g(design.gains.kx.tolist(), 6)},  kr* = {_g(design.gains.kr, 6)}",
        f"integrator {settings.method}, dt = {settings.dt:g} s, t_final = {settings.t_final:g} s"
        + (
            f", sample period {settings.sample_period:g} s"
            if settings.sample_period is not None
            else ""
        ),
        f"adaptive law: {law.describe()}",
    ]
    fig.text(0.05, y - 0.01, "settings", fontsize=FONT, color="0.3", va="top")
    fig.text(0.19, y - 0.01, "\n".join(details), fontsize=FONT, va="top", linespacing=1.5)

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
    if experiments:
        fig.text(x, 0.40, "experiments run", fontsize=FONT, color="0.3", va="top")
        fig.text(x, 0.375, _wrap(", ".join(experiments), 42), fontsize=FONT, va="top")
    if pages:
        fig.text(x, 0.31, "pages", fontsize=FONT, color="0.3", va="top")
        fig.text(
            x,
            0.285,
            "\n".join(f"{i}. {title}" for i, title in enumerate(pages, start=1)),
            fontsize=FONT,
            va="top",
            linespacing=1.35,
        )
    return fig


# --------------------------------------------------------------------------- page 2


def certificates_page(certificates: CertificateSet) -> Figure:
    """Page 2: Lyapunov, LMI, PE and decrease certificates as one table."""
    ly, lmi, pe, dec = (
        certificates.lyapunov,
        certificates.lmi,
        certificates.excitation,
        certificates.decrease,
    )
    verdict = "stability VERIFIED" if certificates.stability_verified else "stability NOT VERIFIED"
    fig = _page(
        "certificates",
        f"{verdict}; persistent excitation along the nominal run: {certificates.pe_status}",
    )
    exact = (
        "not available"
        if ly.P_exact is None
        else "[" + "; ".join(", ".join(str(v) for v in row) for row in ly.P_exact) + "]"
    )
    rows: list[tuple[str, str, str]] = [
        ("Lyapunov", "claim", ly.checked),
        ("", "P exact (rational)", exact),
        ("", "P float", _matrix(ly.P, 10)),
        ("", "eigenvalues of P", _g(ly.eigenvalues.tolist(), 6)),
        (
            "",
            "residual / exact check",
            f"{ly.residual:.3e} relative;  exact rational check: "
            + {True: "holds", False: "FAILS", None: "not run"}[ly.exact_verified],
        ),
        ("", "verified / margin", f"{_g(ly.verified)};  margin {ly.margin:.6g}  ({ly.method})"),
        ("LMI", "claim", lmi.checked),
        (
            "",
            "status / solver",
            f"{lmi.status} / {lmi.solver};  feasible {_g(lmi.feasible)}",
        ),
        ("", "verified / margin", f"{_g(lmi.verified)};  margin {lmi.margin:.6g}"),
        (
            "",
            "decay rate",
            f"{_g(lmi.decay_rate, 8)}  (supremum -max Re eig(Am) = {-lmi.spectral_abscissa:.6g})",
        ),
        ("PE", "window / threshold", f"T = {pe.window:.6g} s;  threshold {pe.threshold:.3g}"),
        (
            "",
            "alpha",
            f"{pe.alpha:.6g} (numpy)"
            + ("" if pe.alpha_cvxpy is None else f";  {pe.alpha_cvxpy:.6g} (cvxpy)"),
        ),
        (
            "",
            "verdict",
            ("persistently exciting" if pe.persistently_exciting else "NOT persistently exciting")
            + f";  verified {_g(pe.verified)}",
        ),
        (
            "",
            "weakest direction",
            f"{_g(pe.weakest_direction.tolist(), 4)} over "
            f"({', '.join(pe.parameter_names)}), window starting at "
            f"t = {pe.weakest_window_start:.4g} s",
        ),
        ("", "explanation", pe.explanation),
        ("Decrease", "claim", dec.checked),
        (
            "",
            "V(0) - V(T) vs int e^T Q e",
            f"{dec.drop:.6g} vs {dec.dissipation:.6g};  gap {dec.dissipation_gap:.3g};  "
            f"tolerance {dec.tolerance:.3g}",
        ),
        (
            "",
            "max increase of V",
            f"{dec.max_increase:.3g} at t = {dec.max_increase_time:.4g} s;  verified "
            f"{_g(dec.verified)}",
        ),
    ]
    width = 112
    cells = [(a, b, _wrap(c, width)) for a, b, c in rows]
    ax = fig.add_axes((0.04, 0.04, 0.92, 0.86))
    ax.axis("off")
    table = ax.table(
        cellText=[list(c) for c in cells],
        colLabels=["certificate", "quantity", "value"],
        colWidths=[0.09, 0.17, 0.74],
        loc="upper center",
        cellLoc="left",
        colLoc="left",
    )
    table.auto_set_font_size(False)
    table.set_fontsize(FONT)
    line = 0.0235
    for (r, c), cell in table.get_celld().items():
        text = cells[r - 1][2] if r > 0 else ""
        n_lines = max(1, text.count("\n") + 1)
        cell.set_height(line * n_lines + 0.012)
        cell.set_edgecolor("0.75")
        cell.PAD = 0.02
        if r == 0:
            cell.set_text_props(weight="bold")
            cell.set_facecolor("0.92")
        elif c == 0 and cells[r - 1][0]:
            cell.set_text_props(weight="bold")
        elif c == 2 and cells[r - 1][1].startswith("P exact"):
            cell.set_text_props(weight="bold")
            cell.set_facecolor(GOOD if ly.exact_verified else "white")
    return fig


# --------------------------------------------------------------------------- page 3


def tracking_page(trajectory: Trajectory) -> Figure:
    """Page 3: ``x`` against ``xm`` per state, ``e`` and ``||e||`` (log), control ``u``."""
    fig = _page(
        "tracking",
        f"nominal run, law {trajectory.law}: plant state x against reference-model state xm",
    )
    n = len(trajectory.state_names)
    outer = fig.add_gridspec(1, 2, left=0.07, right=0.97, top=0.86, bottom=0.09, wspace=0.22)
    left = outer[0].subgridspec(n, 1, hspace=0.6)
    right = outer[1].subgridspec(3, 1, hspace=0.75)
    t = trajectory.t
    for i, name in enumerate(trajectory.state_names):
        ax = fig.add_subplot(left[i])
        ax.plot(t, trajectory.x[:, i], color=COLORS[0], lw=1.3, label=f"{name} (plant)")
        ax.plot(
            t,
            trajectory.xm[:, i],
            color=COLORS[1],
            lw=1.0,
            ls="--",
            label=f"xm{i + 1} (reference model)",
        )
        _axes(ax, f"State {name} and reference xm{i + 1}", f"{name}, xm{i + 1} (–)")
        _legend_above(ax)
    ax = fig.add_subplot(right[0])
    for i in range(n):
        ax.plot(t, trajectory.e[:, i], color=COLORS[i % len(COLORS)], lw=1.0, label=f"e{i + 1}")
    ax.axhline(0.0, color="0.4", lw=0.6)
    _axes(ax, "Tracking error e = x - xm", "e (–)")
    _legend_above(ax)
    ax = fig.add_subplot(right[1])
    ax.plot(t, _positive(trajectory.tracking_error_norm), color=COLORS[0], lw=1.0)
    _axes(ax, "Tracking-error norm ||e|| (log scale)", "||e|| (–)", log=True)
    ax = fig.add_subplot(right[2])
    ax.plot(t, trajectory.u, color=COLORS[2], lw=1.0, label="u applied")
    if not np.array_equal(trajectory.u, trajectory.u_command):
        ax.plot(t, trajectory.u_command, color=COLORS[4], lw=0.8, ls=":", label="u commanded")
        _legend_above(ax)
    _axes(ax, "Control u", "u (–)")
    return fig


# --------------------------------------------------------------------------- page 4


def parameters_page(trajectory: Trajectory, decrease: DecreaseCertificate) -> Figure:
    """Page 4: ``thetahat`` against true ``theta``, ``||thetatilde||`` (log), ``V(t)`` and bound."""
    fig = _page(
        "parameters",
        "nominal run: parameter estimates, parameter error and the Lyapunov function "
        "V = e^T P e + thetatilde^T Gamma^-1 thetatilde",
    )
    grid = fig.add_gridspec(
        2, 2, left=0.07, right=0.97, top=0.84, bottom=0.21, hspace=0.5, wspace=0.22
    )
    t = trajectory.t
    ax = fig.add_subplot(grid[0, 0])
    for j, name in enumerate(trajectory.parameter_names):
        color = COLORS[j % len(COLORS)]
        ax.plot(t, trajectory.theta_hat[:, j], color=color, lw=1.3, label=f"{name} estimate")
        ax.axhline(
            trajectory.theta[j],
            color=color,
            lw=0.9,
            ls="--",
            label=f"{name} true = {trajectory.theta[j]:g}",
        )
    _axes(ax, "Estimates thetahat and true theta", "theta (–)")
    _legend(ax, ncol=2)
    ax = fig.add_subplot(grid[0, 1])
    ax.plot(t, _positive(trajectory.parameter_error_norm), color=COLORS[3], lw=1.3)
    _axes(ax, "Parameter-error norm ||thetatilde|| (log scale)", "||thetatilde|| (–)", log=True)
    ax = fig.add_subplot(grid[1, :])
    v = trajectory.V
    bound = v[0] - _cumulative_dissipation(trajectory)
    ax.plot(t, v, color=COLORS[0], lw=2.4, label="V(t)")
    ax.plot(
        t,
        bound,
        color=COLORS[1],
        lw=1.0,
        ls="--",
        label="V(0) - int_0^t e^T Q e dtau (dissipation bound; equal for the gradient law)",
    )
    _axes(ax, "Lyapunov function V(t) and the dissipation bound (lesson section 5.1)", "V (–)")
    _legend_above(ax, ncol=2)
    text = (
        f"Decrease certificate: {'VERIFIED' if decrease.verified else 'NOT VERIFIED'}. "
        f"V(0) - V(T) = {decrease.drop:.6g}, int_0^T e^T Q e dt = {decrease.dissipation:.6g} "
        f"(gap {decrease.dissipation_gap:.3g}, tolerance {decrease.tolerance:.3g}); largest rise "
        f"of V above its running minimum {decrease.max_increase:.3g}. "
    )
    if decrease.verified:
        text += (
            "V does not increase, and the energy dissipated by the tracking error accounts for "
            "its decrease within the tolerance (Vdot = -e^T Q e, lesson section 5)."
        )
    else:
        text += "The run does not show the decrease the lesson's proof predicts; see page 2."
    fig.text(0.07, 0.125, _wrap(text, 150), fontsize=FONT, va="top", linespacing=1.35)
    return fig


# --------------------------------------------------------------------------- page 5


def _change(start: float, end: float) -> str:
    """``"from a to b, 5.85 times smaller"`` or ``"... 6.6 times larger"``."""
    text = f"from {start:.3g} to {end:.3g}"
    if end > 0 and start > end:
        return f"{text}, {start / end:.3g} times smaller"
    if end > start > 0:
        return f"{text}, {end / start:.3g} times larger"
    return text


def convergence_sentence(
    trajectory: Trajectory,
    excitation: ExcitationCertificate,
    zero_row: Mapping[str, Any] | None = None,
) -> str:
    """What page 5 shows, in words, from the numbers (lesson section 6)."""
    e = trajectory.tracking_error_norm
    th = trajectory.parameter_error_norm
    horizon = trajectory.t[-1] - trajectory.t[0]
    e_peak, e_end, th_start, th_end = float(e.max()), float(e[-1]), float(th[0]), float(th[-1])
    e_drop = e_peak / e_end if e_end > 0 else math.inf
    th_drop = th_start / th_end if th_end > 0 else math.inf
    text = (
        f"Over {horizon:g} s the tracking error ||e|| goes {_change(e_peak, e_end)} (from its "
        f"peak), the parameter error ||thetatilde|| {_change(th_start, th_end)}. "
    )
    level = (
        f"lambda_min(W) >= alpha = {excitation.alpha:.3g} over every window of "
        f"T = {excitation.window:.3g} s"
    )
    if excitation.persistently_exciting and th_drop > 1:
        text += f"The regressor is persistently exciting along this run ({level}) and the "
        text += (
            "estimates converge, but more slowly than the tracking error: good tracking alone "
            "does not show that the parameters are right."
            if e_drop > th_drop
            else "estimates converge as fast as the tracking error."
        )
    elif excitation.persistently_exciting:
        text += (
            f"The regressor passes the persistent-excitation test ({level}), yet the parameter "
            "error did not decrease: parameter convergence also needs the plant to be exactly "
            "theta^T phi (no disturbance or residual, lesson section 6.1)."
        )
    else:
        text += (
            f"The regressor is not persistently exciting (alpha = {excitation.alpha:.3g}, "
            f"threshold {excitation.threshold:.3g}): e -> 0 is guaranteed, thetatilde -> 0 is not."
        )
    if zero_row is not None and zero_row.get("status") == "ok":
        text += (
            f" With the zero command (page 7) ||e|| ends at "
            f"{zero_row['final_tracking_error']:.3g} and ||thetatilde|| at "
            f"{zero_row['final_parameter_error']:.3g}; its regressor is "
            + (
                "persistently exciting"
                if zero_row.get("persistently_exciting")
                else "not persistently exciting"
            )
            + f" (alpha = {zero_row['pe_alpha']:.3g})."
        )
    return text


def convergence_page(
    trajectory: Trajectory,
    excitation: ExcitationCertificate,
    zero_row: Mapping[str, Any] | None = None,
) -> Figure:
    """Page 5: ``||e||`` and ``||thetatilde||`` together, and the PE level per window."""
    fig = _page(
        "convergence",
        "the lesson's section 6 in one picture: e -> 0 does not need PE, thetatilde -> 0 does",
    )
    grid = fig.add_gridspec(2, 1, left=0.07, right=0.80, top=0.87, bottom=0.27, hspace=0.45)
    t = trajectory.t
    ax = fig.add_subplot(grid[0])
    ax.plot(
        t,
        _positive(trajectory.tracking_error_norm),
        color=COLORS[0],
        lw=1.2,
        label="||e|| tracking error",
    )
    ax.plot(
        t,
        _positive(trajectory.parameter_error_norm),
        color=COLORS[3],
        lw=1.6,
        label="||thetatilde|| parameter error",
    )
    _axes(ax, "Tracking error and parameter error, nominal run (log scale)", "norm (–)", log=True)
    _outside_legend(ax)
    ax = fig.add_subplot(grid[1])
    starts = excitation.window_starts
    ax.plot(
        starts,
        _positive(excitation.levels),
        color=COLORS[2],
        lw=1.3,
        label=f"lambda_min(W(t)), T = {excitation.window:.3g} s",
    )
    ax.axhline(
        excitation.alpha,
        color=COLORS[2],
        lw=0.8,
        ls=":",
        label=f"alpha = min = {excitation.alpha:.3g}",
    )
    ax.axhline(
        excitation.threshold,
        color=FAILED,
        lw=0.9,
        ls="--",
        label=f"PE threshold {excitation.threshold:.3g}",
    )
    _axes(
        ax,
        "PE level: smallest eigenvalue of W(t) = int_t^(t+T) phi phi^T dtau (log scale)",
        "lambda_min(W) (–)",
        xlabel="window start t (s)",
        log=True,
    )
    _outside_legend(ax)
    fig.text(
        0.07,
        0.19,
        _wrap(convergence_sentence(trajectory, excitation, zero_row), 150),
        fontsize=FONT + 0.5,
        va="top",
        linespacing=1.4,
    )
    return fig


# --------------------------------------------------------------------------- page 6


def _ok_runs(table: RunTable) -> list[Mapping[str, Any]]:
    return [row for row in table.rows if row.get("status") == "ok"]


def _run_colors(table: RunTable) -> dict[str, str]:
    return {str(row["run"]): COLORS[k % len(COLORS)] for k, row in enumerate(table.rows)}


def gain_sweep_page(table: RunTable) -> Figure:
    """Page 6: problem 7's table (peak, final tracking error, peak |u|) and overlaid responses."""
    fig = _page(
        "gain_sweep",
        "same initial conditions and command for each Gamma; only the adaptation gain changes",
    )
    header = [
        "Gamma",
        "peak\n||e||",
        "final\n||e||",
        "RMS\n||e||",
        "peak\n|u|",
        "final\n||thetatilde||",
        "status",
    ]
    metrics = (
        "peak_tracking_error",
        "final_tracking_error",
        "rms_tracking_error",
        "peak_control",
        "final_parameter_error",
    )
    cells = [
        [str(row["run"])] + [_g(row.get(m)) for m in metrics] + [_wrap(str(row["status"]), 26)]
        for row in table.rows
    ]
    failed = [i for i, row in enumerate(table.rows) if row.get("status") != "ok"]
    highlight: dict[tuple[int, int], str] = {}
    ok = _ok_runs(table)
    for c, metric in enumerate(metrics, start=1):
        if ok:
            values = [float(row[metric]) for row in ok]
            best_row = ok[values.index(min(values))]
            highlight[(table.rows.index(best_row), c)] = GOOD
    _table(
        fig,
        (0.04, 0.885, 0.58),
        header,
        cells,
        failed_rows=failed,
        highlight=highlight,
        col_widths=[0.16, 0.12, 0.12, 0.12, 0.12, 0.16, 0.20],
        line_height=0.032,
    )
    note = "Green: best value of the column. " + _status_note(table.rows)
    fig.text(
        0.645,
        0.885,
        _wrap(_gain_sentence(table, table.meta.get("best", {})) + " " + note, 60),
        fontsize=FONT,
        va="top",
        linespacing=1.35,
    )
    grid = fig.add_gridspec(
        2, 2, left=0.07, right=0.97, top=0.56, bottom=0.09, hspace=0.55, wspace=0.22
    )
    axes = [fig.add_subplot(grid[i, j]) for i in range(2) for j in range(2)]
    colors = _run_colors(table)
    reference_drawn = False
    for row in table.rows:
        run = str(row["run"])
        trajectory = table.trajectories.get(run)
        if trajectory is None:
            continue
        color = colors[run]
        label = f"Gamma = {run}"
        if not reference_drawn:
            axes[0].plot(
                trajectory.t,
                trajectory.xm[:, 0],
                color="0.15",
                lw=1.0,
                ls="--",
                label="xm1 (reference model)",
            )
            reference_drawn = True
        axes[0].plot(trajectory.t, trajectory.x[:, 0], color=color, lw=1.0, label=label)
        axes[1].plot(trajectory.t, _positive(trajectory.tracking_error_norm), color=color, lw=1.0)
        axes[2].plot(trajectory.t, trajectory.u, color=color, lw=0.9)
        axes[3].plot(trajectory.t, _positive(trajectory.parameter_error_norm), color=color, lw=1.0)
    state = _state_name(table)
    _axes(axes[0], f"State {state} for each Gamma", f"{state} (–)")
    _axes(axes[1], "Tracking-error norm ||e|| (log scale)", "||e|| (–)", log=True)
    _axes(axes[2], "Control u", "u (–)")
    _axes(
        axes[3], "Parameter-error norm ||thetatilde|| (log scale)", "||thetatilde|| (–)", log=True
    )
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(
            handles,
            labels,
            loc="lower center",
            bbox_to_anchor=(0.5, 0.585),
            ncol=len(labels),
            fontsize=FONT,
            frameon=False,
        )
    return fig


def _state_name(table: RunTable) -> str:
    for trajectory in table.trajectories.values():
        return str(trajectory.state_names[0])
    return "x1"


def _gain_sentence(table: RunTable, best: Mapping[str, Any]) -> str:
    ok = _ok_runs(table)
    if len(ok) < 2:
        return "Fewer than two runs finished; no comparison."
    low, high = ok[0], ok[-1]
    return (
        f"From Gamma = {low['run']} to {high['run']} the final tracking error goes from "
        f"{low['final_tracking_error']:.3g} to {high['final_tracking_error']:.3g} and the final "
        f"parameter error from {low['final_parameter_error']:.3g} to "
        f"{high['final_parameter_error']:.3g}, while the peak tracking error changes from "
        f"{low['peak_tracking_error']:.4g} to {high['peak_tracking_error']:.4g} and the peak "
        f"|u| from {low['peak_control']:.4g} to {high['peak_control']:.4g}. Smallest peak "
        f"error: {best.get('peak_tracking_error')}; smallest final error: "
        f"{best.get('final_tracking_error')}; smallest peak |u|: {best.get('peak_control')}. "
        + (
            "No gain is best on all three metrics: judge a gain by all of them (problem 7)."
            if len(set(best.values())) > 1
            else f"Here {next(iter(best.values()))} is best on all three metrics (problem 7)."
        )
    )


# --------------------------------------------------------------------------- page 7


def zero_command_page(table: RunTable, *, zero: str = "zero") -> Figure:
    """Page 7: the nominal and zero commands: e -> 0 in both, thetatilde -> 0 only with PE."""
    fig = _page(
        "excitation",
        "with r = 0 an ideal plant settles where phi(0) = 0 and adaptation stops: tracking "
        "can converge while the parameters do not",
    )
    certificates: Mapping[str, ExcitationCertificate] = table.meta.get("certificates", {})
    names = table.meta.get("parameter_names", ())
    header = [
        "run",
        "command r(t)",
        "final ||e||",
        "final ||thetatilde||",
        "PE alpha",
        "T (s)",
        "PE",
        "weakest direction",
        "|v^T thetatilde(T)|",
        "status",
    ]
    cells = []
    for row in table.rows:
        cells.append(
            [
                str(row["run"]),
                _wrap(str(row.get("command", "")), 34),
                _g(row.get("final_tracking_error")),
                _g(row.get("final_parameter_error")),
                _g(row.get("pe_alpha")),
                _g(row.get("pe_window")),
                _g(row.get("persistently_exciting")),
                _g(row.get("weakest_direction"), 3),
                _g(row.get("weakest_parameter_error")),
                _wrap(str(row.get("status")), 20),
            ]
        )
    failed = [i for i, row in enumerate(table.rows) if row.get("status") != "ok"]
    bottom = _table(
        fig,
        (0.04, 0.885, 0.92),
        header,
        cells,
        failed_rows=failed,
        font=SMALL,
        col_widths=[0.06, 0.21, 0.08, 0.11, 0.08, 0.06, 0.04, 0.12, 0.12, 0.12],
    )
    top = bottom - 0.11
    grid = fig.add_gridspec(
        2, 2, left=0.07, right=0.97, top=top, bottom=0.19, hspace=0.6, wspace=0.2
    )
    ax_e = fig.add_subplot(grid[0, 0])
    ax_th = fig.add_subplot(grid[0, 1])
    ax_hat = fig.add_subplot(grid[1, 0])
    ax_pe = fig.add_subplot(grid[1, 1])
    colors = _run_colors(table)
    for row in table.rows:
        run = str(row["run"])
        trajectory = table.trajectories.get(run)
        color = colors[run]
        if trajectory is not None:
            ax_e.plot(
                trajectory.t,
                _positive(trajectory.tracking_error_norm),
                color=color,
                lw=1.1,
                label=plain_text(f"r = {row.get('command', run)} ({run})"),
            )
            ax_th.plot(
                trajectory.t, _positive(trajectory.parameter_error_norm), color=color, lw=1.3
            )
        certificate = certificates.get(run)
        if certificate is not None:
            ax_pe.plot(
                certificate.window_starts, _positive(certificate.levels), color=color, lw=1.1
            )
    zero_run = table.trajectories.get(zero)
    if zero_run is not None:
        for j, name in enumerate(zero_run.parameter_names):
            color = COLORS[(j + 3) % len(COLORS)]
            ax_hat.plot(
                zero_run.t, zero_run.theta_hat[:, j], color=color, lw=1.3, label=f"{name} estimate"
            )
            ax_hat.axhline(
                zero_run.theta[j],
                color=color,
                lw=0.9,
                ls="--",
                label=f"{name} true = {zero_run.theta[j]:g}",
            )
    _axes(ax_e, "Tracking-error norm ||e|| (log scale)", "||e|| (–)", log=True)
    _axes(ax_th, "Parameter-error norm ||thetatilde|| (log scale)", "||thetatilde|| (–)", log=True)
    _axes(ax_hat, f"Estimates with the {zero} command, and true theta", "theta (–)")
    windows = ", ".join(f"{run}: T = {c.window:.3g} s" for run, c in certificates.items())
    _axes(
        ax_pe,
        "PE level lambda_min(W(t)) per window (log scale)",
        "lambda_min(W) (–)",
        xlabel="window start t (s)",
        log=True,
    )
    if ax_hat.get_legend_handles_labels()[0]:
        _legend(ax_hat, ncol=2)
    handles, labels = ax_e.get_legend_handles_labels()
    if handles:
        fig.legend(
            handles,
            labels,
            loc="lower center",
            bbox_to_anchor=(0.5, top + 0.035),
            ncol=len(labels),
            fontsize=FONT,
            frameon=False,
        )
    zero_cert = certificates.get(zero)
    zero_row = next((r for r in table.rows if r.get("run") == zero), None)
    if zero_cert is not None and zero_row is not None:
        zero_traj = table.trajectories.get(zero)
        start = "" if zero_traj is None else f"from {zero_traj.parameter_error_norm[0]:.3g} "
        text = (
            f"With the {zero} command ||e|| ends at {zero_row['final_tracking_error']:.3g} and "
            f"||thetatilde|| goes {start}to {zero_row['final_parameter_error']:.3g}; the "
            "regressor is "
            + ("" if zero_cert.persistently_exciting else "not ")
            + f"persistently exciting (alpha = {zero_cert.alpha:.3g}, threshold "
            f"{zero_cert.threshold:.3g}). "
            f"PE windows: {windows}. Weakest direction with the {zero} command: v = "
            f"{_g(zero_cert.weakest_direction.tolist(), 3)} over ({', '.join(names)}). "
            f"{zero_cert.explanation[0].upper()}{zero_cert.explanation[1:]}."
        )
    else:
        text = _status_note(table.rows) or f"No run named {zero!r} in the excitation study."
    fig.text(0.07, 0.115, _wrap(plain_text(text), 160), fontsize=FONT, va="top", linespacing=1.35)
    return fig


# --------------------------------------------------------------------------- page 8


def sample_period_page(table: RunTable) -> Figure:
    """Page 8: error against a finer run for each step, and the observed orders."""
    meta = table.meta
    fig = _page(
        "sample_period",
        "lesson section 8.2: compare decreasing sample periods to detect numerical artifacts",
    )
    rows = list(table.rows)
    orders: dict[str, Any] = {"rk4": meta.get("rk4_order"), "sampled": meta.get("sampled_order")}
    labels = {"rk4": "RK4 in dt", "sampled": "sampled forward-Euler estimator in Ts"}
    headline = (
        "Observed orders of convergence: "
        + "; ".join(
            f"{labels[m]} {float(o):.2f}" if _finite(o) else f"{labels[m]} not available"
            for m, o in orders.items()
        )
        + " (expected 4 and 1)."
    )
    fig.text(0.07, 0.875, headline, fontsize=FONT + 1.5, weight="bold", va="top")
    methods: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        methods.setdefault(str(row.get("method", "")), []).append(row)
    ax = fig.add_axes((0.08, 0.10, 0.42, 0.68))
    for k, (method, group) in enumerate(methods.items()):
        key = "sample_period" if method == "sampled" else "dt"
        good = [
            r
            for r in group
            if r.get("status") == "ok"
            and _finite(r.get("error_vs_reference"))
            and float(r["error_vs_reference"]) > 0
        ]
        if not good:
            continue
        x = [float(r[key]) for r in good]
        y = [float(r["error_vs_reference"]) for r in good]
        order: Any = orders.get(method)
        label = labels.get(method, method) + (
            f", observed order {float(order):.2f}" if _finite(order) else ""
        )
        ax.loglog(x, y, marker="o", ms=4, color=COLORS[k % len(COLORS)], lw=1.2, label=label)
    unstable: Any = meta.get("first_unstable_sample_period")
    if _finite(unstable):
        ax.axvline(
            float(unstable),
            color=FAILED,
            lw=0.9,
            ls=":",
            label=f"sampled loop non-finite from Ts = {float(unstable):g} s",
        )
    _axes(
        ax,
        "Max-norm error of [x, xm, thetahat] against the finer reference run (log-log)",
        "error vs reference (–)",
        xlabel="step dt or sample period Ts (s)",
    )
    ax.set_xscale("log")
    ax.set_yscale("log")
    if ax.get_legend_handles_labels()[0]:
        _legend(ax, loc="center right")
    header = ["run", "dt (s)", "Ts (s)", "error vs\nreference", "observed\norder", "status"]
    cells = [
        [
            str(r.get("run", r.get("method", ""))),
            _g(r.get("dt")),
            _g(r.get("sample_period")),
            _g(r.get("error_vs_reference")),
            _g(r.get("observed_order"), 3),
            _wrap(str(r.get("status")), 22),
        ]
        for r in rows
    ]
    failed = [i for i, r in enumerate(rows) if r.get("status") != "ok"]
    bottom = _table(
        fig,
        (0.56, 0.80, 0.41),
        header,
        cells,
        failed_rows=failed,
        font=SMALL,
        col_widths=[0.23, 0.10, 0.09, 0.16, 0.14, 0.28],
        line_height=0.0205,
    )
    lines = []
    if _finite(meta.get("reference_dt")):
        lines.append(f"Reference run: RK4 with dt = {float(meta['reference_dt']):g} s.")
    notes = meta.get("notes", ())
    lines += [str(n) for n in ([notes] if isinstance(notes, str) else notes)]
    status = _status_note(rows).replace(" (not plotted)", "")
    if status:
        lines.append(status + ".")
    fig.text(
        0.56,
        bottom - 0.025,
        _wrap(" ".join(lines), 80),
        fontsize=SMALL + 0.5,
        va="top",
        linespacing=1.3,
    )
    return fig


def _finite(value: Any) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


# --------------------------------------------------------------------------- page 9


def variants_page(table: RunTable, *, scenario: str = "") -> Figure:
    """Page 9: the robust-law comparison table and the drift of ``||thetahat||`` per law."""
    fig = _page(
        "variants",
        (f"scenario {scenario}: " if scenario else "")
        + "the same run under "
        + ", ".join(dict.fromkeys(str(row.get("law")) for row in table.rows))
        + " (lesson section 6.1)",
    )
    header = [
        "law",
        "peak\n||e||",
        "final\n||e||",
        "RMS\n||e||",
        "final\n||thetatilde||",
        "max\n||thetahat||",
        "drift rate\n(1/s)",
        "peak\n|u|",
        "status",
    ]
    metrics = (
        "peak_tracking_error",
        "final_tracking_error",
        "rms_tracking_error",
        "final_parameter_error",
        "max_theta_hat_norm",
        "drift_rate",
        "peak_control",
    )
    rows = list(table.rows)
    cells = [
        [_wrap(str(row.get("run", row.get("law"))), 30)]
        + [_g(row.get(m)) for m in metrics]
        + [_wrap(str(row.get("status")), 22)]
        for row in rows
    ]
    failed = [i for i, row in enumerate(rows) if row.get("status") != "ok"]
    bottom = _table(
        fig,
        (0.04, 0.885, 0.92),
        header,
        cells,
        failed_rows=failed,
        font=SMALL,
        col_widths=[0.20, 0.09, 0.09, 0.09, 0.12, 0.11, 0.11, 0.08, 0.11],
        line_height=0.032,
    )
    sentence = " ".join(s for s in (_variants_sentence(rows), _status_note(rows)) if s)
    fig.text(0.04, bottom - 0.015, _wrap(plain_text(sentence), 170), fontsize=FONT, va="top")
    grid = fig.add_gridspec(1, 2, left=0.07, right=0.97, top=bottom - 0.10, bottom=0.16, wspace=0.2)
    ax_th = fig.add_subplot(grid[0])
    ax_e = fig.add_subplot(grid[1])
    colors = _run_colors(table)
    for row in rows:
        label = str(row.get("run", row.get("law")))
        trajectory = table.trajectories.get(label)
        if trajectory is None:
            continue
        color = colors[label]
        ax_th.plot(
            trajectory.t,
            np.linalg.norm(trajectory.theta_hat, axis=1),
            color=color,
            lw=1.2,
            label=plain_text(label),
        )
        ax_e.plot(
            trajectory.t, _positive(trajectory.tracking_error_norm), color=color, lw=0.7, alpha=0.85
        )
    _axes(ax_th, "Estimate norm ||thetahat|| (drift shows as growth)", "||thetahat|| (–)")
    _axes(ax_e, "Tracking-error norm ||e|| (log scale)", "||e|| (–)", log=True)
    handles, labels = ax_th.get_legend_handles_labels()
    if handles:
        fig.legend(
            handles,
            labels,
            loc="lower center",
            bbox_to_anchor=(0.5, 0.045),
            ncol=min(len(labels), 5),
            fontsize=FONT,
            frameon=False,
        )
    return fig


def _variants_sentence(rows: Sequence[Mapping[str, Any]]) -> str:
    ok = [r for r in rows if r.get("status") == "ok" and _finite(r.get("drift_rate"))]
    if not ok:
        return ""
    worst = max(ok, key=lambda r: float(r["max_theta_hat_norm"]))
    calm = min(ok, key=lambda r: abs(float(r["drift_rate"])))
    return (
        f"Largest estimate: {worst.get('run', worst.get('law'))} (max ||thetahat|| = "
        f"{float(worst['max_theta_hat_norm']):.3g}, drift rate {float(worst['drift_rate']):.3g}"
        f" /s over the second half); smallest drift: {calm.get('run', calm.get('law'))} "
        f"({float(calm['drift_rate']):.3g} /s)."
    )


# --------------------------------------------------------------------------- fallback


def unavailable_page(key: str, reason: str) -> Figure:
    """A page that says clearly why its content is missing."""
    fig = _page(key)
    fig.text(0.07, 0.80, "not available", fontsize=14, color=FAILED, weight="bold", va="top")
    fig.text(
        0.07, 0.74, _wrap(plain_text(f"not available: {reason}"), 120), fontsize=FONT + 1, va="top"
    )
    return fig
