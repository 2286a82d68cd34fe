"""The adaptive laws as C: each registered law the generated controller supports, written
statement for statement as its numba function (``mrac_analysis/laws/<law>.py``), so the C
estimator takes the kernel's floating-point steps.

A law's C reads its packed options (:meth:`~mrac_analysis.laws.AdaptiveLaw.pack`) from the
``static const`` array ``<PREFIX>_LAW`` and the adaptation gain from ``<PREFIX>_GAMMA``; the
names below are placeholders (``REAL``, ``P_``) filled in by :func:`law_functions`. A law
without a translation here (the MIT rule's filters, concurrent learning's memory, a plugin
law) is refused by name (:func:`check_law`): adding one is a new entry of :data:`C_LAWS` and
an equivalence test.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from ..exceptions import ScenarioError

if TYPE_CHECKING:
    from ..design import Design

__all__ = ["C_LAWS", "check_law", "law_functions"]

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

_REFUSED = {
    "mit": "the MIT rule integrates sensitivity filters with the plant (continuous states the "
    "sampled controller does not carry)",
    "concurrent-learning": "concurrent learning keeps a history stack of recorded samples",
}


def check_law(design: Design) -> None:
    """Raise ScenarioError naming ``adaptation.law`` unless its C translation exists."""
    name = design.law.name
    if name in C_LAWS and not design.law.filters:
        return
    why = _REFUSED.get(name, "it has no C translation in mrac_analysis.ccode.laws")
    raise ScenarioError(
        f"adaptation.law: codegen cannot generate law {name!r}: {why}; generated laws: "
        f"{', '.join(C_LAWS)}"
    )


_PLACEHOLDER = re.compile(r"\bP_(NP|N|LAW|GAMMA)\b")
_LITERAL = re.compile(r"(?<![\w.])(\d+\.\d+)(?![\w.])")


def law_functions(name: str, prefix: str, *, single: bool) -> list[str]:
    """The static C functions ``<prefix>_law_update`` (and ``<prefix>_law_post`` for a law
    with a post-step) of law ``name``."""
    update, post = C_LAWS[name]
    real = "float" if single else "double"
    upper = prefix.upper()
    shrink = 1.0 - 4.0 * (1.1920928955078125e-07 if single else 2.220446049250313e-16)

    def fill(text: str) -> str:
        text = _PLACEHOLDER.sub(lambda hit: f"{upper}_{hit.group(1)}", text)
        text = text.replace("REAL", real).replace("SHRINK", repr(shrink))
        text = text.replace("SQRT(", "sqrtf(" if single else "sqrt(")
        text = text.replace("FABS(", "fabsf(" if single else "fabs(")
        if single:
            text = _LITERAL.sub(lambda hit: hit.group(1) + "f", text)
        return text

    lines = [
        f"static void {prefix}_law_update(const {real} *th, const {real} *phi, "
        f"const {real} *e, {real} sigma, {real} *out)",
        "{",
        *fill(update).rstrip("\n").split("\n"),
        "}",
        "",
    ]
    if post is not None:
        lines += [f"static void {prefix}_law_post({real} *th)", "{"]
        lines += [*fill(post).rstrip("\n").split("\n"), "}", ""]
    return lines
