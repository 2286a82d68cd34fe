"""One design's closed loop with the actuator path compiled in, run at any delay, input gain,
bandwidth and adaptation-gain factor without recompiling.

The kernel is the design's own with ``K_ACTUATOR`` (:mod:`mrac_analysis.simulation`'s
``_kernel_actuator.py``): the delay (whole steps), the lag's bandwidth and the input gain are
kernel arguments, so a whole margin search costs one compile per law (2-3 s the first time,
then numba's on-disk cache). A probe records only the first and last samples: the criterion
reads the kernel's running metrics (peak ``||e||`` over every step) and its finiteness status.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..design import Design
from ..simulation.codegen import load_kernel, model_source
from ..simulation.inputs import KernelInputs, kernel_inputs
from ..simulation.kernels import kernel_structure
from ..simulation.run import run_kernel

__all__ = ["Outcome", "Probe", "actuator_design"]


@dataclass(frozen=True)
class Outcome:
    """One perturbed run: whether it stayed finite, and its peak ``||e||``."""

    finite: bool
    peak_error: float


def actuator_design(design: Design) -> Design:
    """``design`` with an actuator path (a delay of one step), whose kernel is the one a probe
    of ``design`` runs: for the background precompile of a report."""
    from ..scenario_build import design_with

    if design.actuator.dynamics:
        return design
    return design_with(design, {"actuator.delay": design.simulation.dt})


class Probe:
    """The design's loop, perturbed on demand (thread-safe: every run has its own inputs and
    buffers, and the kernel releases the GIL)."""

    def __init__(self, design: Design) -> None:
        self.design = design
        structure = replace(kernel_structure(design), actuator=True)
        self.kernel = load_kernel(model_source(design), design.law.name, structure)
        base = kernel_inputs(design)
        self.base: KernelInputs = replace(
            base, actuator_dynamics=True, record_every=max(base.n_steps, 1)
        )
        n, w = design.plant.n_states, design.plant.channel_width
        self._sizes = {
            "law_params_size": int(design.law.pack(w).shape[0]),
            "law_state_size": int(design.law.state_size(n, w)),
        }

    @property
    def dt(self) -> float:
        return float(self.base.dt)

    @property
    def n_steps(self) -> int:
        return int(self.base.n_steps)

    def run(
        self,
        *,
        delay_steps: int | None = None,
        gain: float = 1.0,
        bandwidth: float | None = None,
        gamma_factor: float = 1.0,
    ) -> Outcome:
        """Run with ``delay_steps`` (default: the design's own), the design's input gain times
        ``gain``, the lag ``bandwidth`` (default: the design's own) and ``Gamma`` times
        ``gamma_factor``."""
        base = self.base
        inputs = replace(
            base,
            delay_steps=base.delay_steps if delay_steps is None else int(delay_steps),
            input_gain=base.input_gain * gain,
            bandwidth=base.bandwidth if bandwidth is None else float(bandwidth),
            gamma=base.gamma * gamma_factor if gamma_factor != 1.0 else base.gamma,
        )
        raw = run_kernel(self.kernel, inputs, **self._sizes)
        peak = float(raw.metrics[self.kernel.M_PEAK_E])
        return Outcome(finite=raw.ok and math.isfinite(peak), peak_error=peak)
