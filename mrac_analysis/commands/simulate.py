"""``mrac-analysis simulate``: run a scenario and write the seed-schema CSV."""

from __future__ import annotations

import argparse
from typing import Any

from . import add_command, add_out_argument, check_output_file


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = add_command(
        sub,
        "simulate",
        help="simulate a scenario and write the seed-schema CSV",
        description="Simulate the closed loop and print, like the seed programs, "
        "the final tracking-error norm and parameter estimates.",
        handler=run,
    )
    add_out_argument(p, "CSV file to write (atomically)")


def run(args: argparse.Namespace) -> int:
    from ..scenario import load_scenario
    from ..simulation import simulate

    design = load_scenario(args.scenario)
    if args.out is not None:
        check_output_file(args.out)
    trajectory = simulate(design)
    if args.out is not None:
        trajectory.to_csv(args.out)
        print(f"Saved {len(trajectory)} samples to {args.out}")
    metrics = trajectory.metrics()
    final = trajectory.theta_hat[-1]
    print(f"Final tracking-error norm: {metrics.final_tracking_error:.6e}")
    print("Final parameter estimates: [" + ", ".join(f"{v:.6f}" for v in final) + "]")
    if trajectory.n_inputs > 1 and trajectory.kx_hat is not None:
        assert trajectory.kr_hat is not None
        print(
            f"Final adaptive gains: Kx = {_matrix(trajectory.kx_hat[-1])}, "
            f"Kr = {_matrix(trajectory.kr_hat[-1])} (column j: input j)"
        )
    elif trajectory.kx_hat is not None and trajectory.kr_hat is not None:
        gains = ", ".join(f"{v:.6f}" for v in trajectory.kx_hat[-1])
        print(f"Final adaptive gains: kx = [{gains}], kr = {trajectory.kr_hat[-1]:.6f}")
        ideal = ", ".join(f"{v:.6f}" for v in design.gains.kx)
        print(f"Ideal gains:          kx* = [{ideal}], kr* = {design.gains.kr:.6f}")
    return 0


def _matrix(values: Any) -> str:
    """A matrix as ``[[a, b], [c, d]]`` with six decimals."""
    return "[" + ", ".join("[" + ", ".join(f"{v:.6f}" for v in row) + "]" for row in values) + "]"
