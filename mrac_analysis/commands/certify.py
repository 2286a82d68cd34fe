"""``mrac-analysis certify``: structure, Lyapunov P, LMI, PE and decrease certificates."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from ..exceptions import NonFiniteSimulationError
from . import add_command, number_argument

if TYPE_CHECKING:
    from ..design import Design


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = add_command(
        sub,
        "certify",
        help="structure, Lyapunov P, LMI, PE and decrease certificates",
        description="Exit 0 exactly when every certificate that counts verified: Lyapunov, "
        "LMI and decrease, and persistent excitation with --require-pe; 1 when one did not "
        "(or the nominal run diverged), 2 for bad input.",
        handler=run,
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument(
        "--solver",
        default=None,
        help="cvxpy solver for the LMI and PE certificates (default: CLARABEL, else SCS)",
    )
    p.add_argument(
        "--pe-window",
        type=number_argument(low=0.0),
        default=None,
        metavar="T",
        help="PE window length in seconds, between one recorded step and the scenario's "
        "t_final (default: scanned automatically)",
    )
    p.add_argument(
        "--require-pe",
        action="store_true",
        help="exit 1 unless the PE certificate verified (persistently exciting and confirmed "
        "by the cross-check)",
    )


def run(args: argparse.Namespace) -> int:
    from ..certificates import certify
    from ..scenario import load_scenario
    from ..validation import validate_pe_window

    design = load_scenario(args.scenario)
    validate_pe_window(args.pe_window, key="--pe-window", simulation=design.simulation)
    try:
        result = certify(design, solver=args.solver, pe_window=args.pe_window, control_process=True)
    except NonFiniteSimulationError as error:
        return _without_run(design, args, error)
    failed = result.failures(require_pe=args.require_pe)
    if args.json:
        document = result.to_dict()
        document["failed"] = failed
        print(json.dumps(document, indent=2, allow_nan=False))
    else:
        print(result)
        print(_verdict(failed, pe_counted=args.require_pe, pe_verified=result.pe_verified))
    return 1 if failed else 0


def _verdict(failed: list[str], *, pe_counted: bool, pe_verified: bool) -> str:
    """The line that states the exit code's reason."""
    if failed:
        return f"certify: NOT VERIFIED: {', '.join(failed)} (exit 1)"
    text = "certify: every certificate that counts is VERIFIED (exit 0)"
    if not pe_counted and not pe_verified:
        text += "; the PE certificate is not verified and does not count without --require-pe"
    return text


def _without_run(design: Design, args: argparse.Namespace, error: NonFiniteSimulationError) -> int:
    """Report the certificates that need no simulation when the nominal run is not finite.

    A badly conditioned reference model (a huge ``P``) is exactly the design whose run diverges,
    and its Lyapunov and LMI certificates are what explain why.
    """
    from ..certificates import lmi_certificate, lyapunov_certificate, to_jsonable
    from ..design_text import design_card

    lyapunov = lyapunov_certificate(design)

    lmi = lmi_certificate(design.reference.Am, solver=args.solver)
    if args.json:
        document = {
            "scenario": design.name,
            "scenario_hash": design.scenario_hash,
            "lyapunov": lyapunov.to_dict(),
            "lmi": lmi.to_dict(),
            "simulation_error": {"message": str(error), "time": error.time, "signal": error.signal},
            "stability_verified": lyapunov.verified and lmi.verified,
        }
        print(json.dumps(to_jsonable(document), indent=2, allow_nan=False))
    else:
        print("\n\n".join([design_card(design), str(lyapunov), str(lmi)]))
    print(
        f"mrac-analysis: error: {error} (no excitation or decrease certificate without a finite "
        "run)",
        file=sys.stderr,
    )
    return 1
