"""The adaptive laws as C: each registered law the generated controller supports, written
statement for statement as its numba function (``mrac_analysis/laws/<law>.py``), so the C
estimator takes the kernel's floating-point steps.

A law's C reads its packed options (:meth:`~mrac_analysis.laws.AdaptiveLaw.pack`) from the
``static const`` array ``<PREFIX>_LAW`` and the adaptation gain from ``<PREFIX>_GAMMA``; the
names below are placeholders (``REAL``, ``P_``) filled in by :func:`law_functions`. A law with
a state of its own (concurrent learning: :data:`STATE_LAWS`, its C in :mod:`.concurrent`)
reads it from the controller's state in its update and changes it in its post-step, which also
sees the sample (:func:`law_calls`). A law without a translation here (the MIT rule's filters,
a plugin law) is refused by name (:func:`check_law`): adding one is a new entry of
:data:`C_LAWS` (or :data:`STATE_LAWS`) and an equivalence test.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from ..exceptions import ScenarioError
from .concurrent import CONCURRENT_POST, CONCURRENT_UPDATE
from .printing import c_number

if TYPE_CHECKING:
    from ..design import Design

__all__ = ["C_LAWS", "STATE_LAWS", "check_law", "law_calls", "law_functions"]

# out = (Gamma phi) scale, the gradient direction (laws._kernels.gamma_phi).
_GAMMA_PHI = """    for (i = 0; i < P_NP; ++i) {
        REAL acc = 0.0;
        for (j = 0; j < P_NP; ++j) {
            acc += P_GAMMA[i][j] * phi[j];
        }
        out[i] = acc * SCALE;
    }
"""
# out -= scale Gamma v (laws._kernels.subtract_gamma_times).
_SUBTRACT = """    for (i = 0; i < P_NP; ++i) {
        REAL acc = 0.0;
        for (j = 0; j < P_NP; ++j) {
            acc += P_GAMMA[i][j] * th[j];
        }
        out[i] -= SCALE * acc;
    }
"""


def _gamma_phi(scale: str) -> str:
    return _GAMMA_PHI.replace("SCALE", scale)


def _subtract(scale: str) -> str:
    return _SUBTRACT.replace("SCALE", scale)


_HEAD = "    int i, j;\n"
_UNUSED = "    (void)th;\n    (void)e;\n"

_UPDATES = {
    "gradient": _HEAD + _UNUSED + _gamma_phi("sigma"),
    "sigma": _HEAD
    + """    REAL leak = P_LAW[0];
    (void)e;
    if (P_LAW[1] != 0.0) {
        REAL m0 = P_LAW[2];
        REAL norm2 = 0.0;
        REAL norm;
        for (i = 0; i < P_NP; ++i) {
            norm2 += th[i] * th[i];
        }
        norm = SQRT(norm2);
        if (norm <= m0) {
            leak = 0.0;
        } else if (norm < 2.0 * m0) {
            leak = P_LAW[0] * (norm / m0 - 1.0);
        }
    }
"""
    + _gamma_phi("sigma")
    + _subtract("leak"),
    "e-mod": _HEAD + "    (void)e;\n" + _gamma_phi("sigma") + _subtract("(P_LAW[0] * FABS(sigma))"),
    "dead-zone": _HEAD
    + """    REAL norm2 = 0.0;
    REAL norm, width, scale;
    (void)th;
    for (i = 0; i < P_N; ++i) {
        norm2 += e[i] * e[i];
    }
    norm = SQRT(norm2);
    width = P_LAW[0];
    if (P_LAW[1] == 0.0) {
        scale = norm < width ? 0.0 : 1.0;
    } else if (norm >= 2.0 * width) {
        scale = 1.0;
    } else if (norm <= width) {
        scale = 0.0;
    } else {
        scale = norm / width - 1.0;
    }
    if (scale == 0.0) {
        for (i = 0; i < P_NP; ++i) {
            out[i] = 0.0;
        }
        return;
    }
"""
    + _gamma_phi("(sigma * scale)"),
    "normalized": _HEAD
    + _UNUSED
    + """    REAL m2 = 0.0;
    for (i = 0; i < P_NP; ++i) {
        m2 += phi[i] * phi[i];
    }
    m2 = P_LAW[0] + P_LAW[1] * m2;
"""
    + _gamma_phi("sigma")
    + """    for (i = 0; i < P_NP; ++i) {
        out[i] /= m2;
    }
""",
    "projection": _HEAD
    + """    (void)e;
"""
    + _gamma_phi("sigma")
    + """    if (P_LAW[1] != 0.0) {
        return;
    }
    if (P_LAW[0] == 0.0) {
        REAL eps = P_LAW[2];
        REAL bound2 = P_LAW[3] * P_LAW[3];
        REAL norm2 = 0.0;
        REAL outward = 0.0;
        REAL f, weight;
        for (i = 0; i < P_NP; ++i) {
            norm2 += th[i] * th[i];
            outward += th[i] * out[i];
        }
        f = ((1.0 + eps) * norm2 - bound2) / (eps * bound2);
        if (f <= 0.0 || outward <= 0.0) {
            return;
        }
        weight = 0.0;
        for (i = 0; i < P_NP; ++i) {
            for (j = 0; j < P_NP; ++j) {
                weight += th[i] * P_GAMMA[i][j] * th[j];
            }
        }
"""
    + """        for (i = 0; i < P_NP; ++i) {
            REAL acc = 0.0;
            for (j = 0; j < P_NP; ++j) {
                acc += P_GAMMA[i][j] * th[j];
            }
            out[i] -= (f * outward / weight) * acc;
        }
"""
    + """        return;
    }
    for (i = 0; i < P_NP; ++i) {
        REAL eps = P_LAW[2];
        REAL lower = P_LAW[4 + i];
        REAL upper = P_LAW[4 + P_NP + i];
        REAL offset = th[i] - 0.5 * (lower + upper);
        REAL half2 = 0.25 * (upper - lower) * (upper - lower);
        REAL f = ((1.0 + eps) * offset * offset - half2) / (eps * half2);
        if (f > 0.0 && offset * out[i] > 0.0) {
            out[i] *= 1.0 - f;
        }
    }
""",
}

# The projection's exact post-step (laws.projection.projection_post_step).
_PROJECTION_POST = """    int i, pass;
    if (P_LAW[0] == 0.0) {
        REAL bound = P_LAW[3];
        REAL norm2 = 0.0;
        REAL norm, scale;
        for (i = 0; i < P_NP; ++i) {
            norm2 += th[i] * th[i];
        }
        norm = SQRT(norm2);
        if (!(norm > bound)) {
            return;
        }
        scale = bound / norm;
        for (pass = 0; pass < 64; ++pass) {
            norm2 = 0.0;
            for (i = 0; i < P_NP; ++i) {
                th[i] *= scale;
                norm2 += th[i] * th[i];
            }
            if (SQRT(norm2) <= bound) {
                return;
            }
            scale = SHRINK;
        }
        return;
    }
    for (i = 0; i < P_NP; ++i) {
        REAL lower = P_LAW[4 + i];
        REAL upper = P_LAW[4 + P_NP + i];
        if (th[i] < lower) {
            th[i] = lower;
        } else if (th[i] > upper) {
            th[i] = upper;
        }
    }
"""

C_LAWS: dict[str, tuple[str, str | None]] = {
    name: (body, _PROJECTION_POST if name == "projection" else None)
    for name, body in _UPDATES.items()
}
"""Law name -> (C body of its update, C body of its post-step or None)."""

STATE_LAWS: dict[str, tuple[str, str]] = {
    "concurrent-learning": (CONCURRENT_UPDATE, CONCURRENT_POST),
}
"""Law with a state of its own -> (C body of its update, C body of its post-step): the update
also reads the state ``st``, the post-step also sees the sample ``t, x, u, h, phi``."""

_REFUSED = {
    "mit": "the MIT rule integrates sensitivity filters with the plant (continuous states the "
    "sampled controller does not carry)",
}


def check_law(design: Design) -> None:
    """Raise ScenarioError naming ``adaptation.law`` unless its C translation exists."""
    name = design.law.name
    if (name in C_LAWS or name in STATE_LAWS) and not design.law.filters:
        return
    why = _REFUSED.get(name, "it has no C translation in mrac_analysis.ccode.laws")
    raise ScenarioError(
        f"adaptation.law: codegen cannot generate law {name!r}: {why}; generated laws: "
        f"{', '.join([*C_LAWS, *STATE_LAWS])}"
    )


def law_calls(name: str, prefix: str, sigma: str) -> tuple[str, str]:
    """The C statements calling law ``name``'s update (into ``thdot``) and post-step (``""``
    without one) in ``<prefix>_step``, where the sample is ``t, x, phi, e``, ``sigma``, the
    control ``v`` computed before the update, ``h`` and the estimate ``th``."""
    update = f"{prefix}_law_update(th, phi, e, {sigma}, thdot);"
    if name in STATE_LAWS:
        update = f"{prefix}_law_update(th, phi, e, {sigma}, s->law, thdot);"
        return update, f"{prefix}_law_post(t, x, v, h, phi, th, s->law);"
    return update, "" if C_LAWS[name][1] is None else f"{prefix}_law_post(th);"


_PLACEHOLDER = re.compile(r"\bP_(NP|N|LAW|GAMMA|TS)\b")
_LITERAL = re.compile(r"(?<![\w.])(\d+\.\d+)(?![\w.])")


def law_functions(name: str, prefix: str, *, single: bool) -> list[str]:
    """The static C functions ``<prefix>_law_update`` (and ``<prefix>_law_post`` for a law
    with a post-step) of law ``name``."""
    stateful = name in STATE_LAWS
    update, post = STATE_LAWS[name] if stateful else C_LAWS[name]
    real = "float" if single else "double"
    upper = prefix.upper()
    shrink = 1.0 - 4.0 * (1.1920928955078125e-07 if single else 2.220446049250313e-16)

    def fill(text: str) -> str:
        text = _PLACEHOLDER.sub(lambda hit: f"{upper}_{hit.group(1)}", text)
        text = re.sub(r"\bCL_", f"{upper}_CL_", text)
        text = text.replace("TINY", c_number(1e-15, single))
        text = text.replace("REAL", real).replace("SHRINK", repr(shrink))
        text = text.replace("SQRT(", "sqrtf(" if single else "sqrt(")
        text = text.replace("FABS(", "fabsf(" if single else "fabs(")
        if single:
            text = _LITERAL.sub(lambda hit: hit.group(1) + "f", text)
        return text

    state = f"const {real} *st, " if stateful else ""
    lines = [
        f"static void {prefix}_law_update(const {real} *th, const {real} *phi, "
        f"const {real} *e, {real} sigma, {state}{real} *out)",
        "{",
        *fill(update).rstrip("\n").split("\n"),
        "}",
        "",
    ]
    if stateful:
        lines.append(
            f"static void {prefix}_law_post({real} t, const {real} *x, {real} u, {real} h, "
            f"const {real} *phi, {real} *th, {real} *st)"
        )
    elif post is not None:
        lines.append(f"static void {prefix}_law_post({real} *th)")
    if post is not None:
        lines += ["{", *fill(post).rstrip("\n").split("\n"), "}", ""]
    return lines
