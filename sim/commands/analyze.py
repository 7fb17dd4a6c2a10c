"""``cislunar analyze deformation``: the paper's "Deformed Information" figures for one catalog target."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sim.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``analyze deformation``."""
    parser = subparsers.add_parser("analyze", help="analyses that reproduce the paper's figures")
    sub = parser.add_subparsers(dest="analyze_command", required=True, metavar="ANALYSIS")
    p = sub.add_parser(
        "deformation",
        help="deformation sigma_max(Phi Phi^T) backward from t_L, perturbed samples, Theorem 1 per observer",
    )
    p.add_argument("--target", type=int, default=7, help="catalog target id (default 7, the Dragonfly)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default runs/analysis-deformation-target<ID>/)")
    p.add_argument("--t0-tu", type=float, default=0.0, help="window start t0, TU (default 0)")
    p.add_argument("--horizon-tu", type=float, default=8.0,
                   help="window length t_L - t0, TU, rounded to whole decision steps (default 8)")
    p.add_argument("--exposure-s", type=float, default=600.0, help="exposure dt, s (default 600)")
    p.add_argument("--buffer-s", type=float, default=300.0, help="steering buffer eps, s (default 300)")
    p.add_argument("--sigma-arcsec", type=float, default=1.0, help="angle noise, arcsec (default 1)")
    p.add_argument("--samples", type=int, default=1000, help="perturbed samples at t_L (default 1000)")
    p.add_argument("--sample-sigma", type=float, default=1e-9,
                   help="isotropic 1-sigma of the perturbation at t_L, nondimensional LU and LU/TU (default 1e-9, "
                   "small enough to stay near the linear regime at a 1e10 deformation)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the samples (default 0)")
    p.set_defaults(handler=run_deformation)


def run_deformation(args: argparse.Namespace) -> int:
    """Build the setup from the catalog, write the figures and summary, print the summary."""
    import numpy as np

    from sim.paper.deformation_report import DeformationSetup, write_report
    from sim.kernels.constants import ARCSEC_RAD, s_to_tu
    from sim.orbits.catalog import load_catalog

    for name in ("horizon_tu", "exposure_s", "sigma_arcsec", "sample_sigma"):
        if not getattr(args, name) > 0.0:
            raise UserError(f"analyze deformation: --{name.replace('_', '-')} must be positive")
    if not args.buffer_s >= 0.0:
        raise UserError("analyze deformation: --buffer-s must be non-negative")
    if args.samples < 2:
        raise UserError("analyze deformation: --samples must be at least 2")
    catalog = load_catalog()
    try:
        target = catalog.get("target", args.target)
    except KeyError as exc:
        raise UserError(f"analyze deformation: --target {exc.args[0].split(': ', 1)[1]}") from None
    exposure_tu, buffer_tu = s_to_tu(args.exposure_s), s_to_tu(args.buffer_s)
    steps = max(1, int(round(args.horizon_tu / (exposure_tu + buffer_tu))))
    setup = DeformationSetup(
        target_label=f"target {target.id} ({target.label})",
        target_state0=target.start_state(args.t0_tu),
        observer_labels=tuple(f"observer {o.id} ({o.label})" for o in catalog.observers),
        observer_states0=np.stack([o.start_state(args.t0_tu) for o in catalog.observers]),
        t0=args.t0_tu,
        steps=steps,
        exposure_tu=exposure_tu,
        buffer_tu=buffer_tu,
        sigma_rad=args.sigma_arcsec * ARCSEC_RAD,
        samples=args.samples,
        sample_sigma=args.sample_sigma,
    )
    out = args.out or Path("runs") / f"analysis-deformation-target{target.id}"
    summary = write_report(setup, np.random.default_rng(args.seed), out)
    summary["out_dir"] = str(out)
    print(json.dumps(summary, indent=2))
    return 0
