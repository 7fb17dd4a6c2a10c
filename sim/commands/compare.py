"""``cislunar compare runs/<campaign>``: statistics of a campaign's policies against a baseline."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``compare`` subcommand."""
    parser = subparsers.add_parser(
        "compare",
        help="compare a campaign's policies: mean, std, 95%% CI, paired difference vs a baseline",
        description="One table per final-summary metric per policy (and grid point): n, mean, std, a 95% CI "
        "of the mean that stays in the metric's domain (bootstrap for positive metrics, Wilson for fractions), "
        "and the paired difference and ratio against the baseline over matching seed indices. Runs left out "
        "(unreadable files, non-finite values) are named. Markdown on stdout; CSV and PNG figures on disk.",
    )
    parser.add_argument("campaign", help="campaign folder, e.g. runs/campaign-paper")
    parser.add_argument("--baseline", default="myopic", help="policy to pair against (default myopic)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="where CSV and figures go (default: <campaign>/compare)")
    parser.add_argument("--no-figures", action="store_true", help="tables only, no PNG")
    parser.set_defaults(handler=_handle)


def _handle(args: argparse.Namespace) -> int:
    from sim.campaign.compare import compare

    report = compare(Path(args.campaign), baseline=args.baseline,
                     out=Path(args.out) if args.out else None, figures=not args.no_figures)
    print(report.markdown)
    out = report.files[0].parent if report.files else Path(args.campaign)
    print(f"wrote {len(report.files)} files to {out}")
    return 0
