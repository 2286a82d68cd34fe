# ruff: noqa: F821
"""The actuator between the controller and the plant (``K_ACTUATOR``), appended by
:mod:`~mrac_analysis.simulation.codegen` after ``_kernel_control.py``; never imported on its own.

The order, per input: the controller's ``u`` -> saturation (``actuator.limit``, as without
dynamics: the controller knows it) -> transport delay (``delay_steps`` whole steps) ->
first-order lag ``ua_dot = wa (u_delayed - ua)`` (``bandwidth`` = ``wa``; inf: none) -> input
gain (``input_gain``) -> the plant. The delay, the lag and the gain are unknown to the
controller: the law, the hedge and the record see the saturated ``u`` it commanded.

The delayed input at a stage: RK4 evaluates the control at four stages of each step (the sampled
loop holds it over the step). The ring keeps all four of the last ``delay_steps`` steps, and
stage ``s`` of step ``k`` reads what stage ``s`` of step ``k - delay_steps`` computed, i.e. the
control at ``t + c_s dt - delay`` from the state that stage saw; before ``t = delay`` it reads 0
(nothing has arrived yet). The lag's state ``ua`` (0 at ``t = 0``: the actuator at rest) is
integrated by RK4 with the plant, with the same nodes and weights: its stage value is
``ua + c_s dt ua_dot(previous stage)`` and it advances by ``dt/6`` times the weighted sum at the
first stage of the next step (before the first step the sum is zero).

With ``delay_steps = 0``, ``bandwidth = inf`` and ``input_gain = 1`` the plant receives ``1.0 *
u``, the very number it receives without ``K_ACTUATOR``: the run is bit-identical to the
kernel without it. A kernel compiled without ``K_ACTUATOR`` never calls this (numba prunes it).
"""

# Rows of the actuator buffer ``act`` (one column per input): the plant's input at this stage,
# the lag's state at the step's start, ua_dot at the previous stage, RK4's weighted sum of ua_dot
# over the step, then the ring of delayed inputs (four stages per step, delay_steps steps).
ACT_U = 0
ACT_UA = 1
ACT_KD = 2
ACT_ACC = 3
ACT_ROWS = 4


@njit(error_model="numpy")
def actuator_stage(act, act_args, s, k, u1, iv):
    """The plant's input at stage ``s`` of step ``k`` from the saturated control (``u1`` with
    one input, row ``IN_US`` of ``iv`` with several): every input's into ``act[ACT_U]``, the
    first input's returned. ``act_args = (dt, delay_steps, bandwidth, input_gain)``."""
    dt, delay, wa, gain = act_args
    for c in range(N_INPUTS):
        u = u1 if N_INPUTS == 1 else iv[IN_US, c]
        if delay > 0:
            slot = ACT_ROWS + 4 * (k % delay) + s
            arrived = act[slot, c]
            act[slot, c] = u
            u = arrived
        if wa < math.inf:
            if s == 0:
                act[ACT_UA, c] = act[ACT_UA, c] + (dt / 6.0) * act[ACT_ACC, c]
                ua = act[ACT_UA, c]
            else:
                ua = act[ACT_UA, c] + (RK4_NODES[s] * dt) * act[ACT_KD, c]
            rate = wa * (u - ua)
            act[ACT_KD, c] = rate
            act[ACT_ACC, c] = rate if s == 0 else act[ACT_ACC, c] + RK4_WEIGHTS[s] * rate
            u = ua
        act[ACT_U, c] = gain * u
    return act[ACT_U, 0]
