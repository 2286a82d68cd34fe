# ruff: noqa: F821
"""The kernel's entry points beside the closed loop: Monte Carlo batches and regressor samples.

Appended by :mod:`mrac_analysis.simulation.codegen` after ``_kernel_body.py`` (whose ``run``,
model functions and constants these call); never imported on its own. The argument lists
``BATCH_INPUTS`` and ``MEMBER_ARGUMENTS`` are printed from ``simulation.signature``.
"""


@njit(cache=True, nogil=True, error_model="numpy")
def run(RUN_INPUTS, rec_t, rec_z, rec_aux, metrics, status):
    """One run of the closed loop, recorded (see :func:`closed_loop`; the command computed
    as it goes)."""
    return closed_loop(np.empty((0, 3)), RUN_INPUTS, rec_t, rec_z, rec_aux, metrics, status)


@njit(error_model="numpy")
def command_table(dt, n_steps):
    """``r`` at every time the closed loop evaluates it, by the same expressions: row ``k``
    holds ``command(t)``, ``command(t + dt/2)`` (RK4's stages 2 and 3) and ``command(t + dt)``
    (stage 4) with ``t = k dt``, so a member reading it computes exactly what it would have.
    Empty where ``K_COMMAND_TABLE`` is off (several inputs, a command with jumps)."""
    table = np.empty((n_steps + 1 if K_COMMAND_TABLE else 0, 3))
    if K_COMMAND_TABLE:
        for k in range(n_steps + 1):
            t = k * dt
            table[k, 0] = command(t)
            table[k, 1] = command(t + RK4_NODES[1] * dt)
            table[k, 2] = command(t + RK4_NODES[3] * dt)
    return table


@njit(error_model="numpy")
def batch_member(j, table, BATCH_INPUTS, final, metrics, status):
    """Run ``j`` of a batch: row ``j`` of every per-run array is its input.

    The record keeps only the first and the last sample (``record_every = n_steps``); the last
    becomes ``final[j]``, or NaN when the run went non-finite.
    """
    m = z0.shape[1]
    rec_t = np.zeros(2)
    rec_z = np.zeros((2, m))
    rec_aux = np.zeros((2, N_AUX * N_INPUTS))
    count = closed_loop(table, MEMBER_ARGUMENTS, rec_t, rec_z, rec_aux, metrics[j], status[j])
    for i in range(m):
        final[j, i] = rec_z[count - 1, i] if status[j, 0] < 0 else np.nan


@njit(cache=True, parallel=True, error_model="numpy")
def run_batch(BATCH_INPUTS, final, metrics, status):
    """Independent unrecorded runs on numba's threads (Monte Carlo); see :func:`batch_member`.

    ``final[j]`` receives the last state (NaN for a run that went non-finite), ``metrics[j]``
    and ``status[j]`` as in :func:`run`. Every run is the same computation as a single
    :func:`run`, so its numbers depend neither on the batching nor on the number of threads.
    """
    # The command is the same for every member: computed once, read by each.
    table = command_table(dt, n_steps)
    for j in prange(z0.shape[0]):
        batch_member(j, table, BATCH_INPUTS, final, metrics, status)


@njit(cache=True, error_model="numpy")
def run_many(BATCH_INPUTS, final, metrics, status):
    """:func:`run_batch` on the calling thread only (for callers that are themselves parallel,
    such as Dask worker threads: no threading layer is involved)."""
    table = command_table(dt, n_steps)
    for j in range(z0.shape[0]):
        batch_member(j, table, BATCH_INPUTS, final, metrics, status)


@njit(cache=True, error_model="numpy")
def regressor_samples(X, R, T, out):
    """``phi(x_k, r_k, t_k)`` for each row of ``X`` with the command ``R`` and times ``T`` (for
    excitation certificates and plots; the direct form's regressor ``[Phi; -x; -r]`` reads r)."""
    row = np.zeros(N_PARAMS)
    calls = np.zeros(N_CALLS)
    h = np.zeros(N_INPUTS)
    for k in range(X.shape[0]):
        model_calls(X[k], calls)
        if N_INPUTS == 1:
            regressor(X[k], R[k], T[k], calls, row)
        else:
            regressor(X[k], R[k], T[k], calls, row, h)
        for j in range(N_PARAMS):
            out[k, j] = row[j]


@njit(cache=True, error_model="numpy")
def known_terms(X, R, T, out):
    """The known matched term ``h(x_k, r_k, t_k)`` of each input for each row of ``X`` (``out``
    is ``N x N_INPUTS``; the replay of a law that reads ``LawContext.h``)."""
    row = np.zeros(N_PARAMS)
    calls = np.zeros(N_CALLS)
    h = np.zeros(N_INPUTS)
    for k in range(X.shape[0]):
        model_calls(X[k], calls)
        if N_INPUTS == 1:
            out[k, 0] = regressor(X[k], R[k], T[k], calls, row)
        else:
            regressor(X[k], R[k], T[k], calls, row, h)
            for c in range(N_INPUTS):
                out[k, c] = h[c]
