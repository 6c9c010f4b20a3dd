"""``armsmc reproduce``: the command line of :mod:`armsmc.experiments.reproduce`."""

from __future__ import annotations

from pathlib import Path

from ..errors import ParameterError
from ..experiments import reproduce as experiment
from ..experiments.reproduce import Settings, check_inputs
from ..io import output_folder
from ..reports.paper import write_reproduction

__all__ = ["register_cli"]


#: Where ``armsmc reproduce`` writes by default (``runs/`` is not committed), and the
#: committed report that ``--check`` checks and ``--out reports/paper`` regenerates.
RUNS_OUT = Path("runs/paper")
RUNS_QUICK_OUT = Path("runs/paper-quick")
COMMITTED_OUT = Path("reports/paper")


def register_cli(sub) -> None:
    from .common import EXIT_CHECK_FAILED, EXIT_OK, emit_json

    p = sub.add_parser(
        "reproduce",
        help="re-run the paper's whole experiment and write runs/paper/",
        description="Derive, generate code, tune NSMC with GWO and EGWO, simulate and audit "
        "every controller, and write README.md, results.json, timings.json and the figures "
        f"into {RUNS_OUT}/ (--quick: {RUNS_QUICK_OUT}/). The committed report is "
        f"{COMMITTED_OUT}/: regenerate it with --out {COMMITTED_OUT}.",
    )
    p.add_argument(
        "--out",
        type=output_folder,
        help=f"output folder (default {RUNS_OUT}, with --quick {RUNS_QUICK_OUT}; with --check "
        f"{COMMITTED_OUT}, the committed report)",
    )
    p.add_argument("--quick", action="store_true", help="short horizon, few iterations")
    p.add_argument("--seed", type=int, help="seed of both tuning runs (default 1)")
    p.add_argument(
        "--check",
        action="store_true",
        help="exit 1 if the inputs recorded in --out differ from this version's",
    )
    p.add_argument(
        "--campaign",
        help="summary.json of an 'armsmc campaign' whose EGWO-vs-GWO test the report quotes "
        "(default reports/campaign/paper-30/summary.json if present; 'none' for no campaign)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print the claims as JSON")

    def run(args) -> int:
        if args.out is None:
            args.out = COMMITTED_OUT if args.check else (RUNS_QUICK_OUT if args.quick else RUNS_OUT)
        settings = Settings.quick_settings() if args.quick else Settings()
        if args.seed is not None:
            if args.seed < 0:
                raise ParameterError(f"--seed must be >= 0; got {args.seed}")
            import dataclasses

            settings = dataclasses.replace(settings, seed_gwo=args.seed, seed_egwo=args.seed)
        if args.campaign is not None:
            import dataclasses

            camp = None if args.campaign.lower() == "none" else args.campaign
            if camp is not None and not Path(camp).is_file():
                raise ParameterError(f"--campaign: no file {camp}")
            settings = dataclasses.replace(settings, campaign=camp)
        if args.check:
            stale = check_inputs(args.out, settings)
            if args.json:
                emit_json({"check": "stale" if stale else "fresh", "stale": stale})
            elif stale:
                import sys

                print(
                    f"stale: {', '.join(stale)} in {args.out}/results.json differ; run "
                    f"'armsmc reproduce --out {args.out}' and commit {args.out}/",
                    file=sys.stderr,
                )
            else:
                print(f"fresh: {args.out}/results.json records this version's inputs")
            return EXIT_CHECK_FAILED if stale else EXIT_OK
        progress = not args.quiet and not args.json
        results = write_reproduction(args.out, experiment.run(settings, progress=progress),
                                     progress=progress)  # fmt: skip
        if args.json:
            emit_json({"claims": results["claims"], "out": str(args.out)})
        else:
            for c in results["claims"]:
                print(f"{c['verdict']:>7}  {c['claim']}")
            print(f"report: {args.out / 'README.md'}")
        return EXIT_OK

    p.set_defaults(func=run)
