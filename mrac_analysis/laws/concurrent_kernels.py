"""The concurrent-learning law's numba functions and the indices of its packed options and state
(defined here, in the module the kernel's cache key reads, because numba freezes them into the
machine code; :mod:`~mrac_analysis.laws.concurrent_state` lays the state out from them).

``update`` adds ``-gamma_c Gamma (S thetahat - v)`` to the gradient direction, with
``S = sum_j phi_j phi_j^T`` and ``v = sum_j phi_j Delta_j`` kept as running sums in the state,
so ``S thetahat - v = sum_j phi_j eps_j``. ``post_step`` records the sample in the ring, offers
the (delayed) candidate to the stack and projects onto the ``bound`` ball; ``lambda_min`` is
computed by cyclic Jacobi rotations written into ``post_step`` itself, once for every trial
replacement and once for the stack kept (the kernel compiles a law function with the shared
helpers of :mod:`~mrac_analysis.laws._kernels` only, and numba's LAPACK bindings would add
scipy's to every compile).
"""

from __future__ import annotations

import math

from .._typing import Float1D
from ._kernels import LawContext, gamma_phi

__all__ = ["concurrent_post_step", "concurrent_update"]

# State header: [count, samples seen, ring head, events, lambda_min(S), time of the last event,
# mu (the direct form's estimate of 1/Lambda; unused with a known gain)].
H_COUNT, H_SEEN, H_HEAD, H_EVENTS, H_LAMBDA, H_LAST_EVENT, H_MU = range(7)
HEADER = 7
# Packed options: [stack_size, gamma_c, xdot, novelty, delay, n, bound, offsets of S, v, the
# last candidate's phi, the stack, the ring and the work matrix], then the model from P_MODEL.
(
    P_STACK,
    P_GC,
    P_MODE,
    P_NOV,
    P_D,
    P_N,
    P_BOUND,
    P_OFF_S,
    P_OFF_V,
    P_OFF_LAST,
    P_OFF_STACK,
    P_OFF_RING,
    P_OFF_WORK,
    P_DIRECT,
) = range(14)
P_MODEL = 14
EXACT = 1.0
JACOBI_SWEEPS = 30


def concurrent_update(ctx: LawContext, out: Float1D) -> None:
    """``out = Gamma (phi sigma - gamma_c (S w - v)[:p])`` with ``w = thetahat`` (known gain) or
    ``[thetahat; mu]`` (direct form); the gradient law while the stack is empty or the state
    absent."""
    gamma_phi(ctx.gamma, ctx.phi, ctx.sigma, out)
    st = ctx.state
    if st.shape[0] == 0 or st[H_COUNT] == 0.0:
        return
    params, theta_hat, gamma = ctx.params, ctx.theta_hat, ctx.gamma
    p = theta_hat.shape[0]
    pa = p + int(params[P_DIRECT])
    gc = params[P_GC]
    off_s = int(params[P_OFF_S])
    off_v = int(params[P_OFF_V])
    for i in range(p):
        acc = 0.0
        for k in range(p):
            w = -st[off_v + k]
            for j in range(p):
                w += st[off_s + k * pa + j] * theta_hat[j]
            if pa > p:
                w += st[off_s + k * pa + p] * st[H_MU]
            acc += gamma[i, k] * w
        out[i] -= gc * acc


def concurrent_post_step(ctx: LawContext) -> None:
    """Advance ``mu`` (direct form), record the sample, offer the candidate to the stack, then
    project (``bound``)."""
    st = ctx.state
    params = ctx.params
    n = int(params[P_N])
    if st.shape[0] == 0 or n == 0:
        return
    theta_hat = ctx.theta_hat
    p = theta_hat.shape[0]
    direct = params[P_DIRECT] != 0.0
    pa = p + 1 if direct else p
    x, phi = ctx.x, ctx.phi
    size = int(params[P_STACK])
    d = int(params[P_D])
    exact = params[P_MODE] == EXACT
    width = 1 if exact else 2 * d + 1
    row_len = n + p + 3
    off_s = int(params[P_OFF_S])
    off_v = int(params[P_OFF_V])
    off_last = int(params[P_OFF_LAST])
    off_stack = int(params[P_OFF_STACK])
    off_ring = int(params[P_OFF_RING])
    off_work = int(params[P_OFF_WORK])
    off_b = P_MODEL + n * n
    off_th = off_b + n
    off_dir = off_th + p
    if direct and st[H_COUNT] > 0.0:
        # mu_dot = gamma_c gamma_mu sum_j y_j eps_j = -gamma_c gamma_mu (S w - v)[p]
        # (forward Euler over the estimator step; the stack is constant between events).
        g = -st[off_v + p]
        for j in range(p):
            g += st[off_s + p * pa + j] * theta_hat[j]
        g += st[off_s + p * pa + p] * st[H_MU]
        st[H_MU] -= ctx.step * params[P_GC] * params[off_dir + 2] * g
    # The ring of past samples: [t, u, h, x (n), phi (p)] per row, the newest at H_HEAD.
    head = int(st[H_HEAD]) + 1
    if head >= width or st[H_SEEN] == 0.0:
        head = 0
    st[H_HEAD] = head
    row = off_ring + head * row_len
    st[row] = ctx.t
    st[row + 1] = ctx.u
    st[row + 2] = ctx.h
    for i in range(n):
        st[row + 3 + i] = x[i]
    for j in range(p):
        st[row + 3 + n + j] = phi[j]
    if st[H_SEEN] < width:
        st[H_SEEN] += 1.0
    if st[H_SEEN] >= width:
        # The candidate: the middle row (d steps old; the newest with exact derivatives).
        mid = head - (width // 2)
        if mid < 0:
            mid += width
        crow = off_ring + mid * row_len
        cphi = crow + 3 + n
        norm2 = 0.0
        diff2 = 0.0
        for j in range(p):
            f = st[cphi + j]
            norm2 += f * f
            dv = f - st[off_last + j]
            diff2 += dv * dv
        nov = params[P_NOV]
        if norm2 > 0.0 and (st[H_EVENTS] == 0.0 or diff2 >= nov * nov * norm2):
            # The candidate's stack vector psi (at off_last): phi, and with the direct form
            # -y, y = b^+ (xdot - Am x - bm r) = Lambda (u + h + w*^T phi).
            for j in range(p):
                st[off_last + j] = st[cphi + j]
            delta = 0.0
            if exact:
                for j in range(p):
                    delta += params[off_th + j] * st[cphi + j]
                if direct:
                    st[off_last + p] = -params[off_dir + 1] * (st[crow + 1] + st[crow + 2] + delta)
                    delta = -st[crow + 1] - st[crow + 2]
            else:
                # Least-squares slope over the window, centred on the candidate.
                t0 = st[off_ring + (mid - d + width) % width * row_len]
                t1 = st[off_ring + (mid + d) % width * row_len]
                step = (t1 - t0) / (2.0 * d)
                denom = 0.0
                for m in range(1, d + 1):
                    denom += 2.0 * m * m
                for i in range(n):
                    slope = 0.0
                    for m in range(1, d + 1):
                        up = off_ring + (mid + m) % width * row_len
                        down = off_ring + (mid - m + width) % width * row_len
                        slope += m * (st[up + 3 + i] - st[down + 3 + i])
                    xdot = slope / (denom * step)
                    for q in range(n):
                        xdot -= params[P_MODEL + i * n + q] * st[crow + 3 + q]
                    delta += params[off_b + i] * xdot
                if direct:
                    r_c = -st[cphi + int(params[off_dir + 3])]
                    st[off_last + p] = -(delta - params[off_dir] * r_c)
                    delta = -st[crow + 1] - st[crow + 2]
                else:
                    # Delta = b^+ (xdot - A x) - u - h: b^+ b = 1.
                    delta -= st[crow + 1]
                    delta -= st[crow + 2]
            count = int(st[H_COUNT])
            slot = count if count < size else -1
            lam_best = st[H_LAMBDA]
            # Rounds 0 .. size-1: the trial replacements (a full stack only); round size: the
            # stack kept, after the chosen point is written. One Jacobi block serves both.
            for k in range(size + 1):
                if k < size:
                    if count < size:
                        continue
                    krow = off_stack + k * (pa + 2)
                    for a in range(pa):
                        for c in range(pa):
                            st[off_work + a * pa + c] = (
                                st[off_s + a * pa + c]
                                - st[krow + a] * st[krow + c]
                                + st[off_last + a] * st[off_last + c]
                            )
                else:
                    if slot < 0:
                        break
                    srow = off_stack + slot * (pa + 2)
                    if slot < count:
                        for a in range(pa):
                            st[off_v + a] -= st[srow + a] * st[srow + pa]
                            for c in range(pa):
                                st[off_s + a * pa + c] -= st[srow + a] * st[srow + c]
                    for a in range(pa):
                        st[srow + a] = st[off_last + a]
                    st[srow + pa] = delta
                    st[srow + pa + 1] = st[crow]
                    for a in range(pa):
                        st[off_v + a] += st[srow + a] * delta
                        for c in range(pa):
                            st[off_s + a * pa + c] += st[srow + a] * st[srow + c]
                    if slot == count:
                        count += 1
                        st[H_COUNT] = count
                    st[H_EVENTS] += 1.0
                    st[H_LAST_EVENT] = st[crow]
                    if count < pa:
                        break  # rank deficient: lambda_min stays 0
                    for a in range(pa * pa):
                        st[off_work + a] = st[off_s + a]
                for _ in range(JACOBI_SWEEPS):
                    off = 0.0
                    scale = 0.0
                    for a in range(pa):
                        scale += abs(st[off_work + a * pa + a])
                        for c in range(a + 1, pa):
                            off += abs(st[off_work + a * pa + c])
                    if off == 0.0 or off <= 1e-15 * scale:
                        break
                    for a in range(pa - 1):
                        for c in range(a + 1, pa):
                            apq = st[off_work + a * pa + c]
                            if apq == 0.0:
                                continue
                            tau = (st[off_work + c * pa + c] - st[off_work + a * pa + a]) / (
                                2.0 * apq
                            )
                            t = 1.0 / (abs(tau) + math.sqrt(1.0 + tau * tau))
                            if tau < 0.0:
                                t = -t
                            cs = 1.0 / math.sqrt(1.0 + t * t)
                            sn = t * cs
                            for q in range(pa):
                                akp = st[off_work + q * pa + a]
                                akq = st[off_work + q * pa + c]
                                st[off_work + q * pa + a] = cs * akp - sn * akq
                                st[off_work + q * pa + c] = sn * akp + cs * akq
                            for q in range(pa):
                                apk = st[off_work + a * pa + q]
                                aqk = st[off_work + c * pa + q]
                                st[off_work + a * pa + q] = cs * apk - sn * aqk
                                st[off_work + c * pa + q] = sn * apk + cs * aqk
                lam = st[off_work]
                for a in range(1, pa):
                    if st[off_work + a * pa + a] < lam:
                        lam = st[off_work + a * pa + a]
                if k < size:
                    if lam > lam_best:
                        lam_best = lam
                        slot = k
                else:
                    st[H_LAMBDA] = lam if lam > 0.0 else 0.0
    bound = params[P_BOUND]
    if bound > 0.0:
        norm2 = 0.0
        for j in range(p):
            norm2 += theta_hat[j] * theta_hat[j]
        norm = math.sqrt(norm2)
        if norm > bound:
            scale = bound / norm
            for j in range(p):
                theta_hat[j] *= scale
