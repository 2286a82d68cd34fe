# ruff: noqa: F821
"""The controller the closed loop calls, and its pieces for several inputs (``N_INPUTS > 1``,
the direct form of :mod:`mrac_analysis.structure_inputs`), appended by
:mod:`~mrac_analysis.simulation.codegen` before ``_kernel_body.py``; never imported on its own.

:func:`controller` is one input's (the lesson's) controller; the rest is for several inputs.

Every call to these functions in ``run`` sits in a branch on ``N_INPUTS``, which numba prunes
for one input: a one-input kernel never compiles them and runs the one-input text unchanged
(the lesson's results and speed). With several inputs each input ``c`` has its block
``w_c = [Theta_c; kx_c; kr_c]`` of the estimate (``z[2n + c p : 2n + (c + 1) p]``) on the
shared regressor ``omega = [Phi; -x; -r]`` in ``phi``; the law runs once per block with its
own ``sigma_c`` and the same ``Gamma``. The per-input signals are the rows ``IN_*`` of one
array ``iv`` (``N_IV x N_INPUTS``); the helpers take many arrays, which costs numba reference
counts per call that the one-input loop avoids (see ``_kernel_body.py``).
"""


@njit(error_model="numpy")
def controller(x, t, calls, zs, Pb, kx, kr, r, phi, e):
    """The controller at the state ``x`` it sees, with the reference state and the estimate read
    from ``zs = [., xm, thetahat]`` and ``calls`` the model calls at ``x``: fills ``phi(x)`` and
    ``e = x - xm`` and returns ``(u_cmd, sigma, h)``, the commanded control
    ``u = kx^T x + kr r - h(x) - thetahat^T phi(x)`` (section 3), ``sigma = e^T P b`` and the
    known term ``h(x)``."""
    n = N_STATES
    h = regressor(x, r, t, calls, phi)
    u_cmd = kr * r - h
    sigma = 0.0
    for i in range(n):
        e[i] = x[i] - zs[n + i]
        sigma += e[i] * Pb[i]
        u_cmd += kx[i] * x[i]
    for j in range(N_PARAMS):
        u_cmd -= zs[2 * n + j] * phi[j]
    return u_cmd, sigma, h


# Rows of iv: the sample's control, commanded control and sigma; the same three at the RK4
# stage (in that order: a stage starts from a copy of the sample's); the known terms h; sigma
# at the sample for post_step; the held values of the sampled loop; h at the sample for
# post_step. The commands are the
# tuple command(t) returns. ``work`` is run's buffers: (xmeas, calls, meas_calls, phi, e,
# x_seen, e_k, phi_k, theta_hat, thdot, state, filt).
IN_U = 0
IN_UCMD = 1
IN_SIGMA = 2
IN_US = 3
IN_UCMDS = 4
IN_SIGMAS = 5
IN_H = 6
IN_SIGMAK = 7
IN_UH = 8
IN_UCMDH = 9
IN_SIGMAH = 10
IN_HK = 11
N_IV = 12


@njit(error_model="numpy")
def controller_inputs(x, t, calls, zs, Pb, r, phi, e, h, u_cmd, sigma):
    """Every input's controller at ``x``: ``u_c = -h_c(x, t) - w_c^T omega`` with ``w_c`` read
    from ``zs`` and ``omega`` into ``phi``, and ``sigma_c = e^T (P B sgn(Lambda))_c`` (``Pb``
    row-major, one entry per state and input); fills ``phi``, ``e``, ``h``, ``u_cmd``,
    ``sigma``."""
    n = N_STATES
    p = N_PARAMS
    regressor(x, r, t, calls, phi, h)
    for i in range(n):
        e[i] = x[i] - zs[n + i]
    for c in range(N_INPUTS):
        s = 0.0
        for i in range(n):
            s += e[i] * Pb[i * N_INPUTS + c]
        sigma[c] = s
        u = -h[c]
        for j in range(p):
            u -= zs[2 * n + c * p + j] * phi[j]
        u_cmd[c] = u


@njit(error_model="numpy")
def clip_inputs(u_cmd, limit, u):
    """``u`` is ``u_cmd`` clipped to ``+-limit`` entry by entry."""
    for c in range(N_INPUTS):
        v = u_cmd[c]
        u[c] = limit if v > limit else (-limit if v < -limit else v)


@njit(error_model="numpy")
def sample_inputs(t, noise_row, r, z, iv, work, noise, Pb, gamma, law_params, limit, ts):
    """The sample at ``t``: every input's control (rows ``IN_U``, ``IN_UCMD``, ``IN_SIGMA``)
    and the copies post_step reads; with the sampled estimator (section 8.1) first each
    block's Euler step over ``ts`` (held while its input saturates under freeze), then the
    control with the new estimates, held until the next sample."""
    xmeas, calls, meas_calls, phi, e, x_seen, e_k, phi_k, theta_hat, thdot, state, filt = work
    n = N_STATES
    p = N_PARAMS
    x = z
    used = calls
    if K_HAS_NOISE:
        for i in range(n):
            xmeas[i] = z[i] + noise[noise_row, i]
        model_calls(xmeas, meas_calls)
        x = xmeas
        used = meas_calls
    controller_inputs(x, t, used, z, Pb, r, phi, e, iv[IN_H], iv[IN_UCMD], iv[IN_SIGMA])
    clip_inputs(iv[IN_UCMD], limit, iv[IN_U])
    if K_SAMPLED or K_LAW_POST:
        for i in range(n):
            x_seen[i] = x[i]
    if not K_SAMPLED and K_LAW_POST:
        for i in range(n):
            e_k[i] = e[i]
        for j in range(p):
            phi_k[j] = phi[j]
        for c in range(N_INPUTS):
            iv[IN_SIGMAK, c] = iv[IN_SIGMA, c]
            iv[IN_HK, c] = iv[IN_H, c]
    if not K_SAMPLED:
        return
    for c in range(N_INPUTS):
        if K_SAT_MODE == SAT_FREEZE and iv[IN_U, c] != iv[IN_UCMD, c]:
            continue
        off = 2 * n + c * p
        for j in range(p):
            theta_hat[j] = z[off + j]
        ctx = LawContext(
            t,
            x_seen,
            r[c],
            iv[IN_U, c],
            e,
            iv[IN_SIGMA, c],
            phi,
            theta_hat,
            state,
            gamma,
            law_params,
            ts,
            filt,
            iv[IN_H, c],
        )
        law_update(ctx, thdot)
        for j in range(p):
            theta_hat[j] += ts * thdot[j]
        if K_LAW_POST:
            law_post(ctx)
        for j in range(p):
            z[off + j] = theta_hat[j]
    # The control with the updated estimates (sigma stays the sample's: IN_SIGMAS is scratch).
    controller_inputs(x, t, used, z, Pb, r, phi, e, iv[IN_H], iv[IN_UCMD], iv[IN_SIGMAS])
    clip_inputs(iv[IN_UCMD], limit, iv[IN_U])
    for c in range(N_INPUTS):
        iv[IN_UH, c] = iv[IN_U, c]
        iv[IN_UCMDH, c] = iv[IN_UCMD, c]
        iv[IN_SIGMAH, c] = iv[IN_SIGMA, c]


@njit(error_model="numpy")
def stage_inputs(ztmp, t, noise_row, r, iv, work, noise, Pb, limit):
    """Every input's control at an RK4 stage (rows ``IN_US``, ``IN_UCMDS``, ``IN_SIGMAS``)."""
    xmeas, calls, meas_calls, phi, e = work[0], work[1], work[2], work[3], work[4]
    x = ztmp
    used = calls
    if K_HAS_NOISE:
        for i in range(N_STATES):
            xmeas[i] = ztmp[i] + noise[noise_row, i]
        model_calls(xmeas, meas_calls)
        x = xmeas
        used = meas_calls
    controller_inputs(x, t, used, ztmp, Pb, r, phi, e, iv[IN_H], iv[IN_UCMDS], iv[IN_SIGMAS])
    clip_inputs(iv[IN_UCMDS], limit, iv[IN_US])


@njit(error_model="numpy")
def law_inputs(t, ztmp, kd, r, iv, work, gamma, law_params, step):
    """Each block's ``w_c_dot`` at an RK4 stage into ``kd`` (zero with the sampled estimator,
    and for a block whose input saturates under freeze)."""
    xmeas, phi, e, theta_hat, thdot = work[0], work[3], work[4], work[8], work[9]
    state, filt = work[10], work[11]
    x = xmeas if K_HAS_NOISE else ztmp
    n = N_STATES
    p = N_PARAMS
    for c in range(N_INPUTS):
        off = 2 * n + c * p
        if K_SAMPLED or (K_SAT_MODE == SAT_FREEZE and iv[IN_US, c] != iv[IN_UCMDS, c]):
            for j in range(p):
                kd[off + j] = 0.0
            continue
        for j in range(p):
            theta_hat[j] = ztmp[off + j]
        ctx = LawContext(
            t,
            x,
            r[c],
            iv[IN_US, c],
            e,
            iv[IN_SIGMAS, c],
            phi,
            theta_hat,
            state,
            gamma,
            law_params,
            step,
            filt,
            iv[IN_H, c],
        )
        law_update(ctx, thdot)
        for j in range(p):
            kd[off + j] = thdot[j]


@njit(error_model="numpy")
def post_inputs(t, z, r, iv, work, gamma, law_params, step):
    """Each block's post_step after an RK4 step (the sample the step started from)."""
    x_seen, e_k, phi_k, theta_hat = work[5], work[6], work[7], work[8]
    state, filt = work[10], work[11]
    n = N_STATES
    p = N_PARAMS
    for c in range(N_INPUTS):
        off = 2 * n + c * p
        for j in range(p):
            theta_hat[j] = z[off + j]
        ctx = LawContext(
            t,
            x_seen,
            r[c],
            iv[IN_U, c],
            e_k,
            iv[IN_SIGMAK, c],
            phi_k,
            theta_hat,
            state,
            gamma,
            law_params,
            step,
            filt,
            iv[IN_HK, c],
        )
        law_post(ctx)
        for j in range(p):
            z[off + j] = theta_hat[j]


@njit(error_model="numpy")
def reference_step(z, r, u, u_cmd, iv, Ad, Bd, Bh):
    """The controller's discrete reference model (``K_DISCRETE_REF``) over one sample period,
    in place in ``z = [., xm, .]``: ``xm <- Ad xm + Bd r`` (+ ``Bh (u - u_cmd)`` with the hedge),
    ``r``, ``u``, ``u_cmd`` the last sample's (with several inputs the held rows of ``iv``);
    ``Bd`` and ``Bh`` row-major, one entry per state and input."""
    n = N_STATES
    xm = np.zeros(n)
    for i in range(n):
        v = 0.0
        for q in range(n):
            v += Ad[i, q] * z[n + q]
        if N_INPUTS == 1:
            v += Bd[i] * r
            if K_SAT_MODE == SAT_HEDGE:
                v += Bh[i] * (u - u_cmd)
        else:
            for c in range(N_INPUTS):
                v += Bd[i * N_INPUTS + c] * r[c]
                if K_SAT_MODE == SAT_HEDGE:
                    v += Bh[i * N_INPUTS + c] * (iv[IN_UH, c] - iv[IN_UCMDH, c])
        xm[i] = v
    for i in range(n):
        z[n + i] = xm[i]
