"""``cislunar campaign CONFIG``: run a Monte Carlo campaign (resumable) locally or on Dask."""

from __future__ import annotations

import argparse
import os
import sys

from sim.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``campaign`` subcommand."""
    parser = subparsers.add_parser(
        "campaign",
        help="run a Monte Carlo campaign (policies x grid x seeds), resumable",
        description="Run every run of a campaign file that is not finished yet. Each run is written "
        "atomically under <output>/<run-id>/; a rerun skips finished runs and retries failed ones.",
    )
    parser.add_argument("config", help="campaign YAML (base config + sweep)")
    parser.add_argument("--workers", type=int, default=None,
                        help="parallel runs (default: the CPUs available to this process)")
    parser.add_argument("--executor", choices=("local", "dask"), default="local",
                        help="local process pool (default) or dask.distributed")
    parser.add_argument("--address", default=None, metavar="HOST:PORT",
                        help="an existing dask scheduler (with --executor dask; its workers need this "
                        "package); default: a LocalCluster of --workers single-threaded workers")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="campaign folder (default: the file's output, or runs/<name>)")
    parser.set_defaults(handler=_handle)


def _handle(args: argparse.Namespace) -> int:
    from sim.campaign.driver import run_campaign
    from sim.campaign.spec import load_campaign

    if args.address is not None:
        from sim.campaign.executors import check_address

        if args.executor != "dask":
            raise UserError("--address: only with --executor dask")
        check_address(args.address)
    campaign = load_campaign(args.config, output=args.out)
    workers = args.workers if args.workers is not None else _available_cpus()
    try:
        result = run_campaign(campaign, executor=args.executor, workers=workers, address=args.address)
    except KeyboardInterrupt:
        print(f"\ncislunar: interrupted; finished runs are kept in {campaign.root}, runs in flight are "
              f"lost; run the same command again to resume", file=sys.stderr)
        return 130
    print(f"{result.root}: {result.skipped + result.done}/{result.total} runs finished "
          f"({result.skipped} earlier, {result.done} now), {len(result.failed)} failed")
    for run_id, error in result.failed.items():
        print(f"  failed {run_id}: {error}", file=sys.stderr)
    if result.failed:
        print(f"details in {result.root}/<run-id>/failed.json; run the campaign again to retry them",
              file=sys.stderr)
        return 1
    return 0


def _available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1
