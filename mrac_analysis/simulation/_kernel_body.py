# ruff: noqa: F821
"""Closed-loop kernel body, appended to each generated model module by ``codegen``.

Never imported on its own: the generated module first defines the model functions printed from
the symbolic plant, binds the law as ``law_update`` / ``law_post``, appends
``_kernel_control.py``, then this text (:func:`closed_loop`, written once for single runs and
batches: control, plant, reference model, estimator by RK4 or sampled at ``Ts``, the law's
``post_step``), then ``_kernel_entries.py`` (``run``, batches). Why it is shaped this way:
"The closed loop's shape" in docs/architecture.md.
"""

# The codes METHOD_* / SAT_*, the record columns AUX_* / N_AUX and the metric indices
# M_* / N_METRICS are printed by codegen from simulation.signature (defined once there).
# RK4 stage nodes c_s and weights w_s (the final combination is k1 + 2 k2 + 2 k3 + k4).
RK4_NODES = (0.0, 0.5, 0.5, 1.0)
RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)


# K_COMMAND_TABLE: the command may come from a table of its values at the grid's stage times
# (``command_table`` in _kernel_entries.py: one input, no jumps), shared by a batch's members.
K_COMMAND_TABLE = N_INPUTS == 1 and not K_CMD_JUMPS
# K_RECORD_PHI: the control at each step's start computed phi at (z, r, t), the trajectory's
# phi(x) (one input, RK4, no noise): columns of rec_aux past the AUX_* ones receive it.
K_RECORD_PHI = N_INPUTS == 1 and not K_SAMPLED and not K_HAS_NOISE


@njit(error_model="numpy")
def closed_loop(table, RUN_INPUTS, rec_t, rec_z, rec_aux, metrics, status):
    """The closed loop (``run``): integrate ``n_steps`` fixed steps from ``z0``.

    Every ``record_every``-th sample and the last go to ``rec_t`` / ``rec_z``
    (``[x, xm, thetahat]``) / ``rec_aux`` (the ``AUX_*`` columns); returns the number of
    recorded samples. ``status[0]`` is -1 on success, else the step index at which the state
    became non-finite and ``status[1]`` the index of the first bad signal (the record then ends
    at the last finite sample before it). Metrics are accumulated at every step (not only
    recorded ones), so a decimated record loses no peak.

    ``method``, ``saturation``, ``has_noise``, ``actuator_dynamics`` must match the structure
    compiled in (``K_SAMPLED``, ``K_SAT_MODE``, ``K_HAS_NOISE``, ``K_ACTUATOR``): checked only.
    ``table`` is empty or ``command_table``'s (the same values, read instead of computed).
    """
    if (
        (method == METHOD_SAMPLED) != K_SAMPLED
        or saturation != K_SAT_MODE
        or has_noise != K_HAS_NOISE
        or actuator_dynamics != K_ACTUATOR
        or discrete_ref != K_DISCRETE_REF
    ):
        raise ValueError("kernel inputs do not match the structure this kernel was compiled for")
    n = N_STATES
    p = N_PARAMS
    # The estimate: p entries per input (N_INPUTS > 1: one block [Theta_c; kx_c; kr_c] each).
    pw = p * N_INPUTS
    # A law with filters (K_FILTER: the MIT rule) adds N_FILTER states to [x, xm, thetahat].
    m = 2 * n + pw + N_FILTER
    z = np.zeros(m)
    for i in range(m):
        z[i] = z0[i]
    kd = np.zeros(m)
    acc = np.zeros(m)
    ztmp = np.zeros(m)
    xmeas = np.zeros(n)
    phi = np.zeros(p)
    e = np.zeros(n)
    theta_hat = np.zeros(p)
    thdot = np.zeros(p)
    filt = np.zeros(N_FILTER)
    fdot = np.zeros(N_FILTER)
    # The law's context (laws._kernels.LawContext): the state the controller saw at the last
    # sample and, for post_step after an RK4 step, that sample's error and regressor.
    x_seen = np.zeros(n)
    e_k = np.zeros(n)
    phi_k = np.zeros(p)
    state = np.zeros(law_state0.shape[0])
    for i in range(state.shape[0]):
        state[i] = law_state0[i]
    calls = np.zeros(N_CALLS)
    meas_calls = np.zeros(N_CALLS)
    # Several inputs (N_INPUTS > 1; numba prunes every use for one input): the per-input
    # signals, one row IN_* each, and the buffers the helpers of _kernel_inputs.py share.
    iv = np.zeros((N_IV, N_INPUTS))
    if N_INPUTS > 1:
        work = (xmeas, calls, meas_calls, phi, e, x_seen, e_k, phi_k, theta_hat, thdot, state, filt)
    if K_ACTUATOR:  # saturation -> delay -> lag -> gain -> plant: _kernel_actuator.py
        act = np.zeros((ACT_ROWS + 4 * delay_steps, N_INPUTS))
        act_args = (dt, delay_steps, bandwidth, input_gain)
    # The command is reused when its time repeats bitwise (RK4 evaluates the midpoint twice,
    # and a step's end is often exactly the next step's start).
    t_memo = np.nan
    use_table = K_COMMAND_TABLE and table.shape[0] > 0
    r_memo = command(0.0)  # typed as the command (a tuple with several inputs)
    r_held = r_memo  # K_DISCRETE_REF: the last sample's command
    # K_CMD_JUMPS: the command jumps at the grid steps jump_steps (sorted): the step that ends
    # on a jump reads its last stage just before it (the left limit), the step that starts on
    # one its first stage just after it, so RK4 integrates each piece as the smooth function
    # it is (jump_shift is far below dt and far above the argument's rounding).
    jump_next = 0
    u = 0.0
    u_cmd = 0.0
    sigma = 0.0
    h_k = 0.0  # the known term h(x) at the sample (LawContext.h)
    u_hold = 0.0
    ucmd_hold = 0.0
    sigma_hold = 0.0
    ts = dt * sample_ratio
    half = n_steps // 2
    n_rec = 0
    prev_e2 = 0.0
    peak_e2 = 0.0
    int_e2 = 0.0
    peak_u = 0.0
    time_sat = 0.0
    max_theta = 0.0
    fit_n = 0.0
    fit_t = 0.0
    fit_y = 0.0
    fit_tt = 0.0
    fit_ty = 0.0
    status[0] = -1
    status[1] = -1
    for k in range(n_steps + 1):
        t = k * dt
        noise_row = k if K_HAS_NOISE else 0
        starts_on_jump = False
        ends_on_jump = False
        if K_CMD_JUMPS:
            while jump_next < jump_steps.shape[0] and jump_steps[jump_next] < k:
                jump_next += 1
            if jump_next < jump_steps.shape[0]:
                starts_on_jump = jump_steps[jump_next] == k
                ends_on_jump = jump_steps[jump_next] == k + 1
        if starts_on_jump:
            r_memo = command(t + jump_shift)
            t_memo = t
        elif K_COMMAND_TABLE and use_table:
            r_memo = table[k, 0]
        elif t != t_memo:
            r_memo = command(t)
            t_memo = t
        r = r_memo
        if K_DISCRETE_REF and k % sample_ratio == 0:
            if k > 0:  # xm[k] from the last sample's xm, r, u (held since)
                reference_step(z, r_held, u_hold, ucmd_hold, iv, Ad, Bd, Bh)
            r_held = r
        model_calls(z, calls)
        if N_INPUTS > 1 and (not K_SAMPLED or k % sample_ratio == 0):
            sample_inputs(t, noise_row, r, z, iv, work, noise, Pb, gamma, law_params, limit, ts)
        elif N_INPUTS == 1 and (not K_SAMPLED or k % sample_ratio == 0):
            if K_HAS_NOISE:
                for i in range(n):
                    xmeas[i] = z[i] + noise[noise_row, i]
                model_calls(xmeas, meas_calls)
                u_cmd, sigma, h_k = controller(xmeas, t, meas_calls, z, Pb, kx, kr, r, phi, e)
            else:
                u_cmd, sigma, h_k = controller(z, t, calls, z, Pb, kx, kr, r, phi, e)
            u = limit if u_cmd > limit else (-limit if u_cmd < -limit else u_cmd)
            # K_LAW_POST: the law has a post_step (compiled in; without one nothing reads the
            # sample's copies after an RK4 step, and numba prunes them and the call).
            if K_SAMPLED or K_LAW_POST:
                for i in range(n):
                    x_seen[i] = xmeas[i] if K_HAS_NOISE else z[i]
            if not K_SAMPLED and K_LAW_POST:
                for i in range(n):
                    e_k[i] = e[i]
                for j in range(p):
                    phi_k[j] = phi[j]
            if K_SAMPLED:
                # Section 8.1 flowchart: error, regressor, estimator update, then the control.
                if not (K_SAT_MODE == SAT_FREEZE and u != u_cmd):
                    for j in range(p):
                        theta_hat[j] = z[2 * n + j]
                    # One context for the update and post_step (theta_hat changes in place).
                    ctx = LawContext(
                        t, x_seen, r, u, e, sigma, phi, theta_hat, state, gamma, law_params, ts,
                        filt, h_k,
                    )  # fmt: skip
                    law_update(ctx, thdot)
                    for j in range(p):
                        theta_hat[j] += ts * thdot[j]
                    if K_LAW_POST:
                        law_post(ctx)
                    for j in range(p):
                        z[2 * n + j] = theta_hat[j]
                    if K_HAS_NOISE:
                        u_cmd, _, _ = controller(xmeas, t, meas_calls, z, Pb, kx, kr, r, phi, e)
                    else:
                        u_cmd, _, _ = controller(z, t, calls, z, Pb, kx, kr, r, phi, e)
                    u = limit if u_cmd > limit else (-limit if u_cmd < -limit else u_cmd)
                u_hold = u
                ucmd_hold = u_cmd
                sigma_hold = sigma
        if K_SAMPLED:
            u = u_hold
            u_cmd = ucmd_hold
            sigma = sigma_hold
            for c in range(N_INPUTS if N_INPUTS > 1 else 0):
                iv[IN_U, c] = iv[IN_UH, c]
                iv[IN_UCMD, c] = iv[IN_UCMDH, c]
                iv[IN_SIGMA, c] = iv[IN_SIGMAH, c]
        # Metrics on the true tracking error e = x - xm (not the measured one).
        e2 = 0.0
        for i in range(n):
            d = z[i] - z[n + i]
            e2 += d * d
        th2 = 0.0
        for j in range(pw):
            th2 += z[2 * n + j] * z[2 * n + j]
        th_norm = math.sqrt(th2)
        # sqrt is correctly rounded and monotone: sqrt(max e2) == max sqrt(e2) exactly.
        if e2 > peak_e2:
            peak_e2 = e2
        if k > 0:
            int_e2 += 0.5 * dt * (e2 + prev_e2)
        prev_e2 = e2
        saturated = u != u_cmd
        if N_INPUTS == 1:
            if abs(u) > peak_u:
                peak_u = abs(u)
        else:
            saturated = False
            for c in range(N_INPUTS):
                if abs(iv[IN_U, c]) > peak_u:
                    peak_u = abs(iv[IN_U, c])
                saturated = saturated or iv[IN_U, c] != iv[IN_UCMD, c]
        if th_norm > max_theta:
            max_theta = th_norm
        if k < n_steps and saturated:
            time_sat += dt
        if k >= half:
            fit_n += 1.0
            fit_t += t
            fit_y += th_norm
            fit_tt += t * t
            fit_ty += t * th_norm
        if k % record_every == 0 or k == n_steps:
            rec_t[n_rec] = t
            for i in range(m):
                rec_z[n_rec, i] = z[i]
            if N_INPUTS == 1:
                rec_aux[n_rec, AUX_U] = u
                rec_aux[n_rec, AUX_U_CMD] = u_cmd
                rec_aux[n_rec, AUX_SIGMA] = sigma
                rec_aux[n_rec, AUX_R] = r
                if K_RECORD_PHI and rec_aux.shape[1] == N_AUX + p:
                    for j in range(p):
                        rec_aux[n_rec, N_AUX + j] = phi[j]
            else:
                # One column per input for each AUX_* signal, in blocks of N_INPUTS.
                for c in range(N_INPUTS):
                    rec_aux[n_rec, AUX_U * N_INPUTS + c] = iv[IN_U, c]
                    rec_aux[n_rec, AUX_U_CMD * N_INPUTS + c] = iv[IN_UCMD, c]
                    rec_aux[n_rec, AUX_SIGMA * N_INPUTS + c] = iv[IN_SIGMA, c]
                    rec_aux[n_rec, AUX_R * N_INPUTS + c] = r[c]
            n_rec += 1
        if k == n_steps:
            break
        for s in range(4):
            # Derivative of [x, xm, thetahat] at (t + c_s dt, ztmp), written inline (a helper
            # taking these ~20 arrays cost numba reference counts at every call). Stage 1 is at
            # (t, z): the command, model calls, control, regressor and error above are its own;
            # with the sampled method the control is held and the estimate does not move.
            ts_stage = t + RK4_NODES[s] * dt
            r_stage = r
            u_stage = u
            ucmd_stage = u_cmd
            sigma_stage = sigma
            h_stage = h_k
            if s == 0:
                for i in range(m):
                    ztmp[i] = z[i]
                for c in range(N_INPUTS if N_INPUTS > 1 else 0):
                    for row in range(3):  # the stage starts from the sample's values
                        iv[IN_US + row, c] = iv[IN_U + row, c]
            else:
                step = RK4_NODES[s] * dt
                for i in range(m):
                    ztmp[i] = z[i] + step * kd[i]
                if K_CMD_JUMPS and ends_on_jump and s == 3:
                    r_stage = command(ts_stage - jump_shift)
                elif K_COMMAND_TABLE and use_table:
                    r_stage = table[k, 1 if s < 3 else 2]
                else:
                    if ts_stage != t_memo:
                        r_memo = command(ts_stage)
                        t_memo = ts_stage
                    r_stage = r_memo
                model_calls(ztmp, calls)
                if N_INPUTS > 1 and not K_SAMPLED:
                    stage_inputs(ztmp, ts_stage, noise_row, r_stage, iv, work, noise, Pb, limit)
                elif N_INPUTS == 1 and not K_SAMPLED:
                    if K_HAS_NOISE:
                        for i in range(n):
                            xmeas[i] = ztmp[i] + noise[noise_row, i]
                        model_calls(xmeas, meas_calls)
                        ucmd_stage, sigma_stage, h_stage = controller(
                            xmeas, ts_stage, meas_calls, ztmp, Pb, kx, kr, r_stage, phi, e
                        )
                    else:
                        ucmd_stage, sigma_stage, h_stage = controller(
                            ztmp, ts_stage, calls, ztmp, Pb, kx, kr, r_stage, phi, e
                        )
                    u_stage = (
                        limit
                        if ucmd_stage > limit
                        else (-limit if ucmd_stage < -limit else ucmd_stage)
                    )
            if K_ACTUATOR:
                u_plant = actuator_stage(act, act_args, s, k, u_stage, iv)
            if N_INPUTS == 1:
                plant_rhs(ztmp, u_plant if K_ACTUATOR else u_stage, theta, ts_stage, calls, kd)
            else:
                plant_rhs(ztmp, act[ACT_U] if K_ACTUATOR else iv[IN_US], theta, ts_stage, calls, kd)
            for i in range(n):
                if N_INPUTS == 1:
                    model = bm[i] * r_stage
                else:
                    model = 0.0
                    for c in range(N_INPUTS):
                        model += bm[i * N_INPUTS + c] * r_stage[c]
                for q in range(n):
                    model += Am[i, q] * ztmp[n + q]
                if K_SAT_MODE == SAT_HEDGE:
                    if N_INPUTS == 1:
                        model += b[i] * (u_stage - ucmd_stage)
                    else:
                        for c in range(N_INPUTS):
                            model += b[i * N_INPUTS + c] * (iv[IN_US, c] - iv[IN_UCMDS, c])
                kd[n + i] = 0.0 if K_DISCRETE_REF else model  # held between samples
            if K_FILTER and not K_SAMPLED:
                for j in range(N_FILTER):
                    filt[j] = ztmp[2 * n + pw + j]
            if N_INPUTS > 1:
                law_inputs(ts_stage, ztmp, kd, r_stage, iv, work, gamma, law_params, dt)
            elif not K_SAMPLED and not (K_SAT_MODE == SAT_FREEZE and u_stage != ucmd_stage):
                for j in range(p):
                    theta_hat[j] = ztmp[2 * n + j]
                # x is the state the controller saw at this stage; K_HAS_NOISE is a constant,
                # so numba prunes the other branch and no array is bound at run time.
                x_stage = xmeas if K_HAS_NOISE else ztmp
                law_update(
                    LawContext(
                        ts_stage,
                        x_stage,
                        r_stage,
                        u_stage,
                        e,
                        sigma_stage,
                        phi,
                        theta_hat,
                        state,
                        gamma,
                        law_params,
                        dt,
                        filt,
                        h_stage,
                    ),
                    thdot,
                )
                for j in range(p):
                    kd[2 * n + j] = thdot[j]
            else:
                for j in range(p):
                    kd[2 * n + j] = 0.0
            if K_FILTER:
                # The law's filters run with the plant (not frozen with the estimate).
                law_filter(
                    LawContext(
                        ts_stage,
                        xmeas if K_HAS_NOISE else ztmp,
                        r_stage,
                        u_stage,
                        e,
                        sigma_stage,
                        phi,
                        theta_hat,
                        state,
                        gamma,
                        law_params,
                        dt,
                        filt,
                        h_stage,
                    ),
                    fdot,
                )
                for j in range(N_FILTER):
                    kd[2 * n + pw + j] = 0.0 if K_SAMPLED else fdot[j]
            if s == 0:
                for i in range(m):
                    acc[i] = kd[i]
            else:
                weight = RK4_WEIGHTS[s]
                for i in range(m):
                    acc[i] = acc[i] + weight * kd[i]
        for i in range(m):
            z[i] = z[i] + (dt / 6.0) * acc[i]
        if N_INPUTS > 1 and K_LAW_POST:
            post_inputs(t, z, r, iv, work, gamma, law_params, dt)
        elif not K_SAMPLED and K_LAW_POST:
            for j in range(p):
                theta_hat[j] = z[2 * n + j]
            # The law's step: the sample the RK4 step started from, the estimate after it.
            law_post(
                LawContext(
                    t,
                    x_seen,
                    r,
                    u,
                    e_k,
                    sigma,
                    phi_k,
                    theta_hat,
                    state,
                    gamma,
                    law_params,
                    dt,
                    filt,
                    h_k,
                )
            )
            for j in range(p):
                z[2 * n + j] = theta_hat[j]
        bad = -1
        for i in range(m):
            if not math.isfinite(z[i]):
                bad = i
                break
        if bad >= 0:
            status[0] = k + 1
            status[1] = bad
            break
    metrics[M_PEAK_E] = math.sqrt(peak_e2)
    metrics[M_INT_E2] = int_e2
    metrics[M_PEAK_U] = peak_u
    metrics[M_TIME_SAT] = time_sat
    metrics[M_MAX_THETA] = max_theta
    metrics[M_FIT_N] = fit_n
    metrics[M_FIT_T] = fit_t
    metrics[M_FIT_Y] = fit_y
    metrics[M_FIT_TT] = fit_tt
    metrics[M_FIT_TY] = fit_ty
    return n_rec
