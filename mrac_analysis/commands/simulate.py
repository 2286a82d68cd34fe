"""``mrac-analysis simulate``: run a scenario and write the seed-schema CSV."""

from __future__ import annotations

import argparse

from . import add_scenario_argument, check_output_file, path_argument


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a scenario and write the seed-schema CSV",
        description="Simulate the closed loop and print, like the seed programs, "
        "the final tracking-error norm and parameter estimates.",
    )
    add_scenario_argument(p)
    p.add_argument("--out", type=path_argument, default=None, help="CSV file to write (atomically)")
    p.set_defaults(handler=run)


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
    return 0
