"""The text of ``<prefix>.h`` and ``<prefix>.c``: the sampled controller of a design in C99.

Every number is the one the kernel runs with (:func:`~mrac_analysis.simulation.inputs.kernel_inputs`
of the design: ``kx``, ``kr``, ``P b``, ``Gamma``, the law's packed options, ``Ad``, ``Bd``,
``Bh``, the limit, ``xm(0)``, ``thetahat(0)``), printed as ``static const`` data; the regressor
and the known terms are printed from the plant's sympy expressions (:mod:`.printing`), the law
from :mod:`.laws`. ``<prefix>_step`` is one sample of the kernel's sampled loop
(``_kernel_body.py`` with ``K_SAMPLED`` and ``K_DISCRETE_REF``; ``sample_inputs`` of
``_kernel_control.py`` with several inputs), statement for statement.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sympy

from .._version import __version__
from ..design import Design
from ..matched_inputs import command_symbols
from .concurrent import concurrent_defines
from .header import header_text
from .laws import STATE_LAWS, law_calls, law_functions
from .printing import CPrinter, c_number, helper_functions

__all__ = ["CSource", "emit"]


@dataclass(frozen=True)
class CSource:
    """The generated pair of files.

    Attributes
    ----------
    header, source : str
        The text of ``<prefix>.h`` and ``<prefix>.c``.
    prefix : str
        The names' prefix (``mrac``: ``mrac_step``, ``MRAC_N_STATES``).
    single : bool
        Single precision (``float``) instead of ``double``.
    n_states, n_inputs, n_estimates : int
        Sizes of ``x``, ``r`` / ``u`` and the estimate (all inputs' blocks).
    n_law_state : int
        Size of the law's own state (``law`` in the state struct; 0: none).
    """

    header: str
    source: str
    prefix: str
    single: bool
    n_states: int
    n_inputs: int
    n_estimates: int
    n_law_state: int = 0


def _array(values: Sequence[float] | np.ndarray, single: bool) -> str:
    flat = np.asarray(values, dtype=np.float64)
    if flat.ndim == 2:
        return "{" + ", ".join(_array(row, single) for row in flat) + "}"
    return "{" + ", ".join(c_number(float(v), single) for v in flat) + "}"


def emit(
    design: Design, prefix: str, *, single: bool = False, notes: Sequence[str] = ()
) -> CSource:
    """The C files of ``design``'s sampled controller (its simulation must be the sampled one
    with the discrete reference model: :func:`~mrac_analysis.ccode.generate.codegen_design`).
    ``notes`` are added to the header's comment."""
    from ..simulation.inputs import kernel_inputs
    from ..simulation.signature import SATURATION

    plant = design.plant
    inputs = kernel_inputs(design)
    n, ni, w = plant.n_states, plant.n_inputs, plant.channel_width
    real = "float" if single else "double"
    up = prefix.upper()
    names: dict[sympy.Symbol, str] = {x: f"x[{i}]" for i, x in enumerate(plant.states)}
    names[design.time_symbol] = "t"
    names.update({r: f"r[{k}]" for k, r in enumerate(command_symbols(ni))})
    printer = CPrinter(names, prefix, single)
    phi_lines = [f"    phi[{j}] = {printer.print(f)};" for j, f in enumerate(plant.regressor)]
    known = list(plant.h) if ni > 1 else [plant.h]
    h_texts = [printer.print(term) for term in known]
    stateful = design.law.name in STATE_LAWS  # its post-step records the sample's time
    law_state0 = inputs.law_state0
    uses_time = design.time_symbol in printer.symbols or stateful
    hedge = inputs.saturation == SATURATION["hedge"]
    freeze = inputs.saturation == SATURATION["freeze"]
    clip = bool(np.isfinite(inputs.limit))
    ts = inputs.dt * inputs.sample_ratio
    z0 = inputs.z0
    law_params = inputs.law_params

    def num(value: float) -> str:
        return c_number(float(value), single)

    data = [
        f"static const {real} {up}_TS = {num(ts)}; /* the sample period Ts */",
        f"static const {real} {up}_PB[{n * ni}] = {_array(inputs.Pb, single)};",
        f"static const {real} {up}_GAMMA[{up}_NP][{up}_NP] = {_array(inputs.gamma, single)};",
        f"static const {real} {up}_AD[{n}][{n}] = {_array(inputs.Ad, single)};",
        f"static const {real} {up}_BD[{n * ni}] = {_array(inputs.Bd, single)};",
        f"static const {real} {up}_XM0[{n}] = {_array(z0[n : 2 * n], single)};",
        f"static const {real} {up}_THETA0[{w * ni}] = "
        f"{_array(z0[2 * n : 2 * n + w * ni], single)};",
    ]
    if ni == 1:
        data.insert(1, f"static const {real} {up}_KX[{n}] = {_array(inputs.kx, single)};")
        data.insert(2, f"static const {real} {up}_KR = {num(inputs.kr)};")
    if law_params.size:
        data.append(
            f"static const {real} {up}_LAW[{law_params.size}] = {_array(law_params, single)};"
        )
    if stateful:
        data.append(
            f"static const {real} {up}_LAW_STATE0[{law_state0.size}] = "
            f"{_array(law_state0, single)};"
        )
    if hedge:
        data.append(f"static const {real} {up}_BH[{n * ni}] = {_array(inputs.Bh, single)};")
    if clip:
        data.append(f"static const {real} {up}_LIMIT = {num(inputs.limit)};")
    if uses_time:
        data.append(f"static const {real} {up}_DT = {num(inputs.dt)};")
        data.append(f"static const unsigned long {up}_RATIO = {int(inputs.sample_ratio)}UL;")

    lines = [
        f"/* {prefix}.c: generated by mrac_analysis {__version__} (mrac-analysis codegen); "
        "do not edit. See " + f"{prefix}.h. */",
        "#include <math.h>",
        "",
        f'#include "{prefix}.h"',
        "",
        f"#define {up}_N {n}",
        f"#define {up}_NI {ni}",
        f"#define {up}_NP {w}",
        *(concurrent_defines(up, single) if stateful else []),
        "",
        *data,
        "",
        *helper_functions(printer.helpers, prefix, single),
    ]
    zero = num(0.0)
    # The regressor phi(x) and the known terms h (sympy -> C, the kernel's expressions).
    if ni == 1:
        head = (
            f"static {real} {prefix}_regressor(const {real} *x, const {real} *r, {real} t, "
            f"{real} *phi)"
        )
        tail = [f"    return {h_texts[0]};"]
    else:
        head = (
            f"static void {prefix}_regressor(const {real} *x, const {real} *r, {real} t, "
            f"{real} *phi, {real} *h)"
        )
        tail = [f"    h[{c}] = {text};" for c, text in enumerate(h_texts)]
    lines += [head, "{", "    (void)x;", "    (void)r;", "    (void)t;", *phi_lines, *tail, "}", ""]
    lines += law_functions(design.law.name, prefix, single=single)
    lines += _controller(prefix, real, ni, zero)
    lines += _clip(prefix, real, clip)
    lines += _api(prefix, up, stateful)
    lines += _step(prefix, real, up, ni, hedge=hedge, freeze=freeze, uses_time=uses_time, zero=zero)
    update_call, post_call = law_calls(design.law.name, prefix, "sigma" if ni == 1 else "sigma[c]")
    source = "\n".join(lines).replace("LAW_UPDATE_CALL", update_call)
    source = source.replace("LAW_POST_CALL", post_call) + "\n"
    size = law_state0.size if stateful else 0
    header = header_text(design, prefix, real, up, n, ni, w, ts, notes, size)
    return CSource(header, source, prefix, single, n, ni, w * ni, size)


def _controller(prefix: str, real: str, ni: int, zero: str) -> list[str]:
    """The kernel's ``controller`` (one input) or ``controller_inputs`` (several)."""
    up = prefix.upper()
    if ni == 1:
        return [
            f"static {real} {prefix}_controller(const {real} *x, const {real} *r, {real} t, "
            f"const {real} *xm, const {real} *th, {real} *phi, {real} *e, {real} *sigma, "
            f"{real} *h)",
            "{",
            "    int i, j;",
            f"    {real} s = {zero};",
            f"    {real} u_cmd;",
            f"    *h = {prefix}_regressor(x, r, t, phi);",
            f"    u_cmd = {up}_KR * r[0] - *h;",
            f"    for (i = 0; i < {up}_N; ++i) {{",
            "        e[i] = x[i] - xm[i];",
            f"        s += e[i] * {up}_PB[i];",
            f"        u_cmd += {up}_KX[i] * x[i];",
            "    }",
            f"    for (j = 0; j < {up}_NP; ++j) {{",
            "        u_cmd -= th[j] * phi[j];",
            "    }",
            "    *sigma = s;",
            "    return u_cmd;",
            "}",
            "",
        ]
    return [
        f"static void {prefix}_controller(const {real} *x, const {real} *r, {real} t, "
        f"const {real} *xm, const {real} *th, {real} *phi, {real} *e, {real} *h, "
        f"{real} *u_cmd, {real} *sigma)",
        "{",
        "    int i, j, c;",
        f"    {prefix}_regressor(x, r, t, phi, h);",
        f"    for (i = 0; i < {up}_N; ++i) {{",
        "        e[i] = x[i] - xm[i];",
        "    }",
        f"    for (c = 0; c < {up}_NI; ++c) {{",
        f"        {real} s = {zero};",
        f"        {real} u;",
        f"        for (i = 0; i < {up}_N; ++i) {{",
        f"            s += e[i] * {up}_PB[i * {up}_NI + c];",
        "        }",
        "        sigma[c] = s;",
        "        u = -h[c];",
        f"        for (j = 0; j < {up}_NP; ++j) {{",
        f"            u -= th[c * {up}_NP + j] * phi[j];",
        "        }",
        "        u_cmd[c] = u;",
        "    }",
        "}",
        "",
    ]


def _clip(prefix: str, real: str, clip: bool) -> list[str]:
    up = prefix.upper()
    body = (
        f"    return v > {up}_LIMIT ? {up}_LIMIT : (v < -{up}_LIMIT ? -{up}_LIMIT : v);"
        if clip
        else "    return v; /* no actuator limit */"
    )
    return [f"static {real} {prefix}_clip({real} v)", "{", body, "}", ""]


def _api(prefix: str, up: str, stateful: bool) -> list[str]:
    return [
        f"size_t {prefix}_state_size(void)",
        "{",
        f"    return sizeof({prefix}_state);",
        "}",
        "",
        f"void {prefix}_init({prefix}_state *s)",
        "{",
        "    int i;",
        f"    for (i = 0; i < {up}_N; ++i) {{",
        f"        s->xm[i] = {up}_XM0[i];",
        "    }",
        f"    for (i = 0; i < {up}_NP * {up}_NI; ++i) {{",
        f"        s->theta[i] = {up}_THETA0[i];",
        "    }",
        f"    for (i = 0; i < {up}_NI; ++i) {{",
        "        s->u[i] = 0;",
        "    }",
        *(
            [
                f"    for (i = 0; i < {up}_LAW_STATE_SIZE; ++i) {{",
                f"        s->law[i] = {up}_LAW_STATE0[i];",
                "    }",
            ]
            if stateful
            else []
        ),
        "    s->k = 0;",
        "}",
        "",
    ]


def _step(
    prefix: str,
    real: str,
    up: str,
    ni: int,
    *,
    hedge: bool,
    freeze: bool,
    uses_time: bool,
    zero: str,
) -> list[str]:
    time = f"({real})(s->k * {up}_RATIO) * {up}_DT" if uses_time else zero  # the kernel's t = k dt
    lines = [
        f"void {prefix}_step({prefix}_state *s, const {real} *x, const {real} *r, int adapt, "
        f"{real} *u)",
        "{",
        "    int i, j, q;",
        f"    {real} t = {time};",
        f"    {real} phi[{up}_NP], e[{up}_N], thdot[{up}_NP], next[{up}_N];",
    ]
    # The reference model's update (the kernel's reference_step), its input terms below.
    reference = [
        "    /* the reference model to the next sample: xm <- Ad xm + Bd r"
        + (" + Bh (u - u_cmd)" if hedge else "")
        + " */",
        f"    for (i = 0; i < {up}_N; ++i) {{",
        f"        {real} m = {zero};",
        f"        for (q = 0; q < {up}_N; ++q) {{",
        f"            m += {up}_AD[i][q] * s->xm[q];",
        "        }",
    ]
    if ni == 1:
        freeze_test = " && !(v != u_cmd)" if freeze else ""
        lines += [
            f"    {real} sigma, sigma_after, u_cmd, v, h;",
            "    u_cmd = " + f"{prefix}_controller(x, r, t, s->xm, s->theta, phi, e, &sigma, &h);",
            f"    v = {prefix}_clip(u_cmd);",
            f"    if (adapt{freeze_test}) {{",
            f"        {real} *th = s->theta;",
            "        LAW_UPDATE_CALL",
            f"        for (j = 0; j < {up}_NP; ++j) {{",
            f"            th[j] += {up}_TS * thdot[j];",
            "        }",
            "        LAW_POST_CALL",
            f"        u_cmd = {prefix}_controller(x, r, t, s->xm, s->theta, phi, e, &sigma_after, "
            "&h);",
            f"        v = {prefix}_clip(u_cmd);",
            "    }",
            "    u[0] = v;",
            "    s->u[0] = v;",
            *reference,
            f"        m += {up}_BD[i] * r[0];",
        ]
        if hedge:
            lines.append(f"        m += {up}_BH[i] * (v - u_cmd);")
    else:
        freeze_test = (
            "            if (u[c] != u_cmd[c]) {\n                continue;\n            }"
            if freeze
            else ""
        )
        lines += [
            "    int c;",
            f"    {real} h[{up}_NI], u_cmd[{up}_NI], sigma[{up}_NI], scratch[{up}_NI];",
            f"    {prefix}_controller(x, r, t, s->xm, s->theta, phi, e, h, u_cmd, sigma);",
            f"    for (c = 0; c < {up}_NI; ++c) {{",
            f"        u[c] = {prefix}_clip(u_cmd[c]);",
            "    }",
            "    if (adapt) {",
            f"        for (c = 0; c < {up}_NI; ++c) {{",
            f"            {real} *th = s->theta + c * {up}_NP;",
            *([freeze_test] if freeze else []),
            "            LAW_UPDATE_CALL",
            f"            for (j = 0; j < {up}_NP; ++j) {{",
            f"                th[j] += {up}_TS * thdot[j];",
            "            }",
            "            LAW_POST_CALL",
            "        }",
            f"        {prefix}_controller(x, r, t, s->xm, s->theta, phi, e, h, u_cmd, scratch);",
            f"        for (c = 0; c < {up}_NI; ++c) {{",
            f"            u[c] = {prefix}_clip(u_cmd[c]);",
            "        }",
            "    }",
            f"    for (c = 0; c < {up}_NI; ++c) {{",
            "        s->u[c] = u[c];",
            "    }",
            *reference,
            f"        for (c = 0; c < {up}_NI; ++c) {{",
            f"            m += {up}_BD[i * {up}_NI + c] * r[c];",
        ]
        if hedge:
            lines.append(f"            m += {up}_BH[i * {up}_NI + c] * (u[c] - u_cmd[c]);")
        lines.append("        }")
    lines += [
        "        next[i] = m;",
        "    }",
        f"    for (i = 0; i < {up}_N; ++i) {{",
        "        s->xm[i] = next[i];",
        "    }",
        "    s->k += 1;",
        "}",
    ]
    return lines
