"""Concurrent learning as C: :func:`~mrac_analysis.laws.concurrent_kernels.concurrent_update`
and :func:`~mrac_analysis.laws.concurrent_kernels.concurrent_post_step` statement for statement
(the same sums in the same order, the same Jacobi rotations), so the C law takes the kernel's
floating-point steps.

The law keeps a state of its own (the ring of past samples, the history stack, the running
sums ``S`` and ``v``, ``mu`` in the direct form; laid out by
:class:`~mrac_analysis.laws.concurrent_state.StateLayout`): in the C it is the array ``law`` of
``struct <prefix>_state``, sized when the code is generated and set by ``<prefix>_init`` from
the law's :meth:`~mrac_analysis.laws.AdaptiveLaw.initial_state`. The indices of the state's
header and of the packed options are ``#define`` s printed from the constants of
``concurrent_kernels`` (defined once there); the options are read from ``<PREFIX>_LAW`` as the
numba functions read ``ctx.params`` (the offsets stored in it as numbers).

As the kernel's sampled loop calls them (``_kernel_body.py``, the ``K_SAMPLED`` branch), the
update sees the sample's ``phi``, ``sigma`` and the estimate before the step and reads the state;
``post_step`` runs after the Euler step with the sample's ``t = k dt``, ``x_k``, the control
``u`` computed before the update (saturated), the known term ``h(x_k)``, ``phi_k``, the estimate
after the step (which it may project) and the estimator's step ``Ts``.
"""

from __future__ import annotations

from ..laws import concurrent_kernels as ck
from .printing import c_number

__all__ = ["CONCURRENT_POST", "CONCURRENT_UPDATE", "concurrent_defines"]

_NAMES = (
    "H_COUNT",
    "H_SEEN",
    "H_HEAD",
    "H_EVENTS",
    "H_LAMBDA",
    "H_LAST_EVENT",
    "H_MU",
    "P_STACK",
    "P_GC",
    "P_MODE",
    "P_NOV",
    "P_D",
    "P_N",
    "P_BOUND",
    "P_OFF_S",
    "P_OFF_V",
    "P_OFF_LAST",
    "P_OFF_STACK",
    "P_OFF_RING",
    "P_OFF_WORK",
    "P_DIRECT",
    "P_MODEL",
    "JACOBI_SWEEPS",
)


def concurrent_defines(up: str, single: bool) -> list[str]:
    """``#define <UP>_CL_<NAME> value`` for the state's header, the options' indices and the
    code of exact derivatives."""
    lines = [f"#define {up}_CL_{name} {int(getattr(ck, name))}" for name in _NAMES]
    return [*lines, f"#define {up}_CL_EXACT {c_number(ck.EXACT, single)}"]


# laws.concurrent_kernels.concurrent_update (the state is never empty here: the C carries it).
CONCURRENT_UPDATE = """    int i, j, k, pa, off_s, off_v;
    REAL gc;
    (void)e;
    for (i = 0; i < P_NP; ++i) {
        REAL acc = 0.0;
        for (j = 0; j < P_NP; ++j) {
            acc += P_GAMMA[i][j] * phi[j];
        }
        out[i] = acc * sigma;
    }
    if (st[CL_H_COUNT] == 0.0) {
        return;
    }
    pa = P_NP + (int)P_LAW[CL_P_DIRECT];
    gc = P_LAW[CL_P_GC];
    off_s = (int)P_LAW[CL_P_OFF_S];
    off_v = (int)P_LAW[CL_P_OFF_V];
    for (i = 0; i < P_NP; ++i) {
        REAL acc = 0.0;
        for (k = 0; k < P_NP; ++k) {
            REAL w = -st[off_v + k];
            for (j = 0; j < P_NP; ++j) {
                w += st[off_s + k * pa + j] * th[j];
            }
            if (pa > P_NP) {
                w += st[off_s + k * pa + P_NP] * st[CL_H_MU];
            }
            acc += P_GAMMA[i][k] * w;
        }
        out[i] -= gc * acc;
    }
"""

# The candidate's derivative (estimated xdot: the least-squares slope over 2 d + 1 samples).
_ESTIMATED = """                REAL t0 = st[off_ring + (mid - d + width) % width * row_len];
                REAL t1 = st[off_ring + (mid + d) % width * row_len];
                REAL step = (t1 - t0) / (2.0 * d);
                REAL denom = 0.0;
                for (m = 1; m < d + 1; ++m) {
                    denom += 2.0 * m * m;
                }
                for (i = 0; i < n; ++i) {
                    REAL slope = 0.0;
                    REAL xdot;
                    for (m = 1; m < d + 1; ++m) {
                        int up = off_ring + (mid + m) % width * row_len;
                        int down = off_ring + (mid - m + width) % width * row_len;
                        slope += m * (st[up + 3 + i] - st[down + 3 + i]);
                    }
                    xdot = slope / (denom * step);
                    for (q = 0; q < n; ++q) {
                        xdot -= P_LAW[CL_P_MODEL + i * n + q] * st[crow + 3 + q];
                    }
                    delta += P_LAW[off_b + i] * xdot;
                }
                if (direct) {
                    REAL r_c = -st[cphi + (int)P_LAW[off_dir + 3]];
                    st[off_last + P_NP] = -(delta - P_LAW[off_dir] * r_c);
                    delta = -st[crow + 1] - st[crow + 2];
                } else {
                    delta -= st[crow + 1];
                    delta -= st[crow + 2];
                }
"""

# lambda_min of the work matrix by cyclic Jacobi rotations (the kernel's JACOBI_SWEEPS).
_JACOBI = """                for (sweep = 0; sweep < CL_JACOBI_SWEEPS; ++sweep) {
                    REAL off = 0.0;
                    REAL scale = 0.0;
                    for (a = 0; a < pa; ++a) {
                        scale += FABS(st[off_work + a * pa + a]);
                        for (c = a + 1; c < pa; ++c) {
                            off += FABS(st[off_work + a * pa + c]);
                        }
                    }
                    if (off == 0.0 || off <= TINY * scale) {
                        break;
                    }
                    for (a = 0; a < pa - 1; ++a) {
                        for (c = a + 1; c < pa; ++c) {
                            REAL apq = st[off_work + a * pa + c];
                            REAL tau, tt, cs, sn;
                            if (apq == 0.0) {
                                continue;
                            }
                            tau = (st[off_work + c * pa + c] - st[off_work + a * pa + a]) / (
                                2.0 * apq);
                            tt = 1.0 / (FABS(tau) + SQRT(1.0 + tau * tau));
                            if (tau < 0.0) {
                                tt = -tt;
                            }
                            cs = 1.0 / SQRT(1.0 + tt * tt);
                            sn = tt * cs;
                            for (q = 0; q < pa; ++q) {
                                REAL akp = st[off_work + q * pa + a];
                                REAL akq = st[off_work + q * pa + c];
                                st[off_work + q * pa + a] = cs * akp - sn * akq;
                                st[off_work + q * pa + c] = sn * akp + cs * akq;
                            }
                            for (q = 0; q < pa; ++q) {
                                REAL apk = st[off_work + a * pa + q];
                                REAL aqk = st[off_work + c * pa + q];
                                st[off_work + a * pa + q] = cs * apk - sn * aqk;
                                st[off_work + c * pa + q] = sn * apk + cs * aqk;
                            }
                        }
                    }
                }
                lam = st[off_work];
                for (a = 1; a < pa; ++a) {
                    if (st[off_work + a * pa + a] < lam) {
                        lam = st[off_work + a * pa + a];
                    }
                }
"""

# Rounds 0 .. size-1: the trial replacements (a full stack only); round size: the stack kept.
_STACK = """            count = (int)st[CL_H_COUNT];
            slot = count < size ? count : -1;
            lam_best = st[CL_H_LAMBDA];
            for (k = 0; k < size + 1; ++k) {
                REAL lam;
                if (k < size) {
                    int krow;
                    if (count < size) {
                        continue;
                    }
                    krow = off_stack + k * (pa + 2);
                    for (a = 0; a < pa; ++a) {
                        for (c = 0; c < pa; ++c) {
                            st[off_work + a * pa + c] = st[off_s + a * pa + c]
                                                        - st[krow + a] * st[krow + c]
                                                        + st[off_last + a] * st[off_last + c];
                        }
                    }
                } else {
                    int srow;
                    if (slot < 0) {
                        break;
                    }
                    srow = off_stack + slot * (pa + 2);
                    if (slot < count) {
                        for (a = 0; a < pa; ++a) {
                            st[off_v + a] -= st[srow + a] * st[srow + pa];
                            for (c = 0; c < pa; ++c) {
                                st[off_s + a * pa + c] -= st[srow + a] * st[srow + c];
                            }
                        }
                    }
                    for (a = 0; a < pa; ++a) {
                        st[srow + a] = st[off_last + a];
                    }
                    st[srow + pa] = delta;
                    st[srow + pa + 1] = st[crow];
                    for (a = 0; a < pa; ++a) {
                        st[off_v + a] += st[srow + a] * delta;
                        for (c = 0; c < pa; ++c) {
                            st[off_s + a * pa + c] += st[srow + a] * st[srow + c];
                        }
                    }
                    if (slot == count) {
                        count += 1;
                        st[CL_H_COUNT] = count;
                    }
                    st[CL_H_EVENTS] += 1.0;
                    st[CL_H_LAST_EVENT] = st[crow];
                    if (count < pa) {
                        break; /* rank deficient: lambda_min stays 0 */
                    }
                    for (a = 0; a < pa * pa; ++a) {
                        st[off_work + a] = st[off_s + a];
                    }
                }
JACOBI                if (k < size) {
                    if (lam > lam_best) {
                        lam_best = lam;
                        slot = k;
                    }
                } else {
                    st[CL_H_LAMBDA] = lam > 0.0 ? lam : 0.0;
                }
            }
"""

# laws.concurrent_kernels.concurrent_post_step.
CONCURRENT_POST = (
    """    const int n = (int)P_LAW[CL_P_N];
    const int direct = P_LAW[CL_P_DIRECT] != 0.0;
    const int pa = direct ? P_NP + 1 : P_NP;
    const int size = (int)P_LAW[CL_P_STACK];
    const int d = (int)P_LAW[CL_P_D];
    const int exact = P_LAW[CL_P_MODE] == CL_EXACT;
    const int width = exact ? 1 : 2 * d + 1;
    const int row_len = n + P_NP + 3;
    const int off_s = (int)P_LAW[CL_P_OFF_S];
    const int off_v = (int)P_LAW[CL_P_OFF_V];
    const int off_last = (int)P_LAW[CL_P_OFF_LAST];
    const int off_stack = (int)P_LAW[CL_P_OFF_STACK];
    const int off_ring = (int)P_LAW[CL_P_OFF_RING];
    const int off_work = (int)P_LAW[CL_P_OFF_WORK];
    const int off_b = CL_P_MODEL + n * n;
    const int off_th = off_b + n;
    const int off_dir = off_th + P_NP;
    int i, j, k, a, c, q, m, sweep, head, row;
    REAL bound;
    if (n == 0) {
        return;
    }
    if (direct && st[CL_H_COUNT] > 0.0) {
        /* mu_dot = -gamma_c gamma_mu (S w - v)[p], forward Euler over the estimator step */
        REAL g = -st[off_v + P_NP];
        for (j = 0; j < P_NP; ++j) {
            g += st[off_s + P_NP * pa + j] * th[j];
        }
        g += st[off_s + P_NP * pa + P_NP] * st[CL_H_MU];
        st[CL_H_MU] -= P_TS * P_LAW[CL_P_GC] * P_LAW[off_dir + 2] * g;
    }
    /* the ring of past samples: [t, u, h, x (n), phi (p)] per row, the newest at H_HEAD */
    head = (int)st[CL_H_HEAD] + 1;
    if (head >= width || st[CL_H_SEEN] == 0.0) {
        head = 0;
    }
    st[CL_H_HEAD] = head;
    row = off_ring + head * row_len;
    st[row] = t;
    st[row + 1] = u;
    st[row + 2] = h;
    for (i = 0; i < n; ++i) {
        st[row + 3 + i] = x[i];
    }
    for (j = 0; j < P_NP; ++j) {
        st[row + 3 + n + j] = phi[j];
    }
    if (st[CL_H_SEEN] < width) {
        st[CL_H_SEEN] += 1.0;
    }
    if (st[CL_H_SEEN] >= width) {
        /* the candidate: the middle row (d steps old; the newest with exact derivatives) */
        int mid = head - (width / 2);
        int crow, cphi;
        REAL norm2 = 0.0;
        REAL diff2 = 0.0;
        REAL nov;
        if (mid < 0) {
            mid += width;
        }
        crow = off_ring + mid * row_len;
        cphi = crow + 3 + n;
        for (j = 0; j < P_NP; ++j) {
            REAL f = st[cphi + j];
            REAL dv;
            norm2 += f * f;
            dv = f - st[off_last + j];
            diff2 += dv * dv;
        }
        nov = P_LAW[CL_P_NOV];
        if (norm2 > 0.0 && (st[CL_H_EVENTS] == 0.0 || diff2 >= nov * nov * norm2)) {
            REAL delta = 0.0;
            REAL lam_best;
            int count, slot;
            for (j = 0; j < P_NP; ++j) {
                st[off_last + j] = st[cphi + j];
            }
            if (exact) {
                for (j = 0; j < P_NP; ++j) {
                    delta += P_LAW[off_th + j] * st[cphi + j];
                }
                if (direct) {
                    st[off_last + P_NP] = -P_LAW[off_dir + 1] * (st[crow + 1] + st[crow + 2]
                                                                 + delta);
                    delta = -st[crow + 1] - st[crow + 2];
                }
            } else {
"""
    + _ESTIMATED
    + "            }\n"
    + _STACK.replace("JACOBI", _JACOBI)
    + """        }
    }
    bound = P_LAW[CL_P_BOUND];
    if (bound > 0.0) {
        REAL norm2 = 0.0;
        REAL norm;
        for (j = 0; j < P_NP; ++j) {
            norm2 += th[j] * th[j];
        }
        norm = SQRT(norm2);
        if (norm > bound) {
            REAL scale = bound / norm;
            for (j = 0; j < P_NP; ++j) {
                th[j] *= scale;
            }
        }
    }
"""
)
