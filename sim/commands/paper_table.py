"""``cislunar paper-table [--config FILE] [--set KEY=VALUE ...] [--json] [--out DIR]``: the paper's open-loop
policy comparison.

Reads the scenario parameters (physical units) from a YAML file (default the shipped
``configs/paper-table.yaml``, found from any working directory), each ``--set`` changing one key,
runs :func:`sim.paper.table.run_paper_table`, and writes ``table.md``, ``table.csv``, ``result.json``
and one allocation figure per policy (``allocation-<policy>.png``) under ``--out`` (default
``runs/paper-table``), each written atomically. Without ``--json`` the Markdown table goes to stdout;
with it, exactly one JSON document (solver output is kept off stdout at the file-descriptor level).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from sim.commands.options import add_set_option, find_config, parse_sets

DEFAULT_CONFIG = Path("configs/paper-table.yaml")
DEFAULT_OUT = Path("runs/paper-table")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``paper-table`` subcommand."""
    parser = subparsers.add_parser(
        "paper-table",
        help="the paper's open-loop comparison of myopic, predictive-max and predictive-maxmin",
        description="One planning window of the catalog scenario: the paper's four metrics of the Fisher "
        "information projected to t_L (sum/min trace, max/min sigma_max, nondimensional) per policy, "
        "as Markdown, CSV, JSON and allocation figures.",
    )
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), metavar="FILE",
                        help=f"scenario parameters, YAML (default {DEFAULT_CONFIG}, found from any folder)")
    add_set_option(parser)
    parser.add_argument("--json", action="store_true", help="print only the JSON result on stdout")
    parser.add_argument("--out", default=str(DEFAULT_OUT), metavar="DIR",
                        help=f"output folder (default {DEFAULT_OUT})")
    parser.set_defaults(handler=_handle)


def load_parameters(path: Path, overrides: dict[str, Any] | None = None):
    """Read and validate a paper-table YAML file, each key in ``overrides`` replaced first; a UserError
    with one line naming the file (with the ``--set`` keys) and the field."""
    from pydantic import ValidationError

    from sim.config.loading import check_schema_path, format_validation_error, read_yaml, set_path
    from sim.config.schema import PaperTableParameters
    from sim.errors import UserError
    from sim.orbits.catalog import load_catalog

    source = str(path)
    doc = read_yaml(path)
    if not isinstance(doc, dict):
        raise UserError(f"{source}: expected a mapping of parameters (sigma_arcsec, exposure_s, buffer_s, steps, ...)")
    for key, value in (overrides or {}).items():
        check_schema_path(key, "--set", PaperTableParameters)
        set_path(doc, key, value)
    if overrides:
        source = f"{source} with --set {', '.join(overrides)}"
    try:
        params = PaperTableParameters.model_validate(doc)
    except ValidationError as exc:
        raise UserError(format_validation_error(exc, source, PaperTableParameters)) from None
    catalog = load_catalog()
    for role, ids, rows in (("observers", params.observers, catalog.observers), ("targets", params.targets, catalog.targets)):
        valid = [r.id for r in rows]
        bad = [i for i in ids if i not in valid]
        if bad or len(set(ids)) != len(ids):
            raise UserError(f"{source}: {role}: ids must be distinct catalog ids from {valid}, got {list(ids)}")
    return params


def allocation_figure(result: Any, policy: str, path: Path) -> None:
    """The paper's allocation chart of one policy: observer x time, log colour = information of the chosen look."""
    import numpy as np

    from sim.records.figures import allocation_panels
    from sim.records.runfolder import save_figure_atomic

    out = result.outcome(policy)
    params = result.parameters
    times = result.window.grid.decision_times - params.t0_tu
    chosen = out.schedule.targets()
    obs_idx, steps = np.nonzero(chosen >= 0)
    when = "at the measurement time" if policy.startswith("myopic") else "projected to t_L"
    fig = allocation_panels(
        times[steps], np.asarray(params.observers)[obs_idx], np.asarray(params.targets)[chosen[obs_idx, steps]],
        out.look_info[obs_idx, steps], params.observers, params.targets,
        title=f"{policy}: allocation, colour = tr(information) of the chosen look {when}",
        time_label=f"time since t0 = {params.t0_tu:g} TU, TU (t_L = {params.t_l_tu - params.t0_tu:.3f} TU)",
        info_label="tr(I), nondimensional (LU, TU, rad)",
    )
    save_figure_atomic(fig, path, dpi=110)


def _handle(args: argparse.Namespace) -> int:
    from policies.highs_direct import quiet_stdout
    from sim.errors import UserError
    from sim.paper.table import POLICIES, csv_text, markdown_table, run_paper_table
    from sim.records.runfolder import write_json_atomic, write_text_atomic

    params = load_parameters(find_config(args.config), parse_sets(args.sets))
    out_dir = Path(args.out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {out_dir}: cannot create the folder ({exc.strerror})") from None
    with quiet_stdout():
        result = run_paper_table(params)
        doc = result.to_json()
        markdown = markdown_table(result)
        write_text_atomic(out_dir / "table.md", markdown)
        write_text_atomic(out_dir / "table.csv", csv_text(result))
        write_json_atomic(out_dir / "result.json", doc)
        for name in POLICIES:
            allocation_figure(result, name, out_dir / f"allocation-{name}.png")
    if args.json:
        sys.stdout.write(json.dumps(doc) + "\n")
    else:
        sys.stdout.write(markdown)
        sys.stdout.write(f"wrote table.md, table.csv, result.json and {len(POLICIES)} figures to {out_dir}\n")
    warn = [n for n, p in doc["policies"].items() if n != "myopic" and not p["n_min_met"]]
    if warn:
        print(f"cislunar: warning: n_min = {params.n_min} not met by {', '.join(warn)}", file=sys.stderr)
    return 0
