"""Campaign specification: the YAML schema, its expansion into runs and their seeds.

Monte Carlo campaigns: a base run config swept over policies, seeds and a parameter grid.

A campaign YAML holds a base run config (inline or by path), optional ``overrides`` applied to
every run, and a ``sweep`` of policies, a number of Monte Carlo seeds and an optional grid over
dotted config paths::

    name: paper                      # default: the file stem
    base: paper.yaml                 # path (relative to this file) or an inline mapping
    seed: 2024                       # campaign seed: entropy of the numpy SeedSequence
    overrides: {run.duration_days: 0.25}
    sweep:
      policies: [myopic, predictive-max, predictive-maxmin]
      seeds: 20
      grid:                          # optional; cartesian product, YAML order
        sensor.sigma_arcsec: [1, 5]  # a list of values ...
        scenario.observers:          # ... or a mapping label -> value
          three: [a, b, c]
          two: [a, b]
    output: runs/paper               # default: runs/<name>

:func:`expand` turns it into one :class:`RunSpec` per (policy, grid point, seed index). Seed index
``i`` gets the integer seed of ``SeedSequence(seed).spawn(...)[i]``, the same for every policy and
grid point, so runs with one seed index share truth and noise draws (paired comparison); adding seeds
later keeps the existing ones. Run ids are ``<policy>__<grid-label>__s<iii>`` (no grid label
without a grid) and depend only on the sweep entries, never on their count.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict, field_validator

from sim.config.loading import (
    check_schema_path,
    dotted_paths,
    load_yaml_model,
    read_yaml,
    set_path,
)
from sim.errors import UserError

RUN_CONFIG_FILE = "run-config.yaml"
"""Each run folder's config, the file its replay command runs."""

RunFunction = Callable[[dict, int, str, Path], dict]
"""``run(config, seed, policy, out_dir) -> summary``: writes one run's files into ``out_dir``."""
DEFAULT_RUNNER = "sim.campaign.worker:execute_run"


class SweepSpec(BaseModel):
    """What varies between runs."""

    model_config = ConfigDict(extra="forbid")

    policies: list[str] = Field(description="Policy ids, each run with every seed and grid point.")
    seeds: Annotated[int, Strict()] = Field(description="Number of Monte Carlo seeds (> 0).")
    grid: dict[str, list[Any] | dict[str, Any]] = Field(
        default_factory=dict,
        description="Dotted config path -> list of values, or mapping label -> value.",
    )

    @field_validator("policies")
    @classmethod
    def _policies_nonempty(cls, value: list[str]) -> list[str]:
        if not value:
            raise ValueError("empty sweep: list at least one policy id, e.g. [myopic]")
        if len(set(value)) != len(value):
            raise ValueError(f"policy ids repeat in {value}; list each once")
        return value

    @field_validator("seeds")
    @classmethod
    def _seeds_positive(cls, value: int) -> int:
        if value <= 0:
            raise ValueError("must be a positive number of Monte Carlo seeds")
        return value

    @field_validator("grid")
    @classmethod
    def _grid_nonempty(cls, value: dict[str, list | dict]) -> dict[str, list | dict]:
        for path, values in value.items():
            if len(values) == 0:
                raise ValueError(f"empty sweep: grid entry {path!r} has no values; give at least one")
        return value


class CampaignSpec(BaseModel):
    """A campaign file (see the module docstring)."""

    model_config = ConfigDict(extra="forbid")

    name: str | None = Field(default=None, description="Campaign name; default: the file stem.")
    base: str | dict[str, Any] = Field(description="Base run config: a path or an inline mapping.")
    seed: Annotated[int, Strict()] = Field(default=0, ge=0, description="Campaign seed (>= 0).")
    overrides: dict[str, Any] = Field(default_factory=dict, description="Dotted path -> value, all runs.")
    sweep: SweepSpec = Field(description="Policies, seeds and grid.")
    output: str | None = Field(default=None, description="Campaign folder; default runs/<name>.")
    runner: str = Field(default=DEFAULT_RUNNER, description="Run function as 'module:function'.")

    @field_validator("name")
    @classmethod
    def _name_is_slug(cls, value: str | None) -> str | None:
        if value is not None and not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", value):
            raise ValueError(f"{value!r} is not a folder name; use letters, digits, '.', '_', '-'")
        return value


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: the config to run, with which policy and seed.

    ``grid`` maps each grid path to its label (the value itself for scalars); ``config`` is the base
    config with the overrides and this grid point applied, before the policy is set.
    """

    run_id: str
    policy: str
    seed_index: int
    seed: int
    grid_label: str
    grid: dict[str, str] = field(hash=False)
    config: dict[str, Any] = field(hash=False)

    def fingerprint(self) -> str:
        """Hash of what determines the run's result (config, policy, seed)."""
        blob = json.dumps([self.config, self.policy, self.seed], sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def record(self) -> dict[str, Any]:
        """The ``run.json`` content: enough to replay the run alone."""
        return {
            "run_id": self.run_id,
            "policy": self.policy,
            "seed_index": self.seed_index,
            "seed": self.seed,
            "grid_label": self.grid_label,
            "grid": self.grid,
            "fingerprint": self.fingerprint(),
            "replay": f"cislunar run {RUN_CONFIG_FILE} --seed {self.seed} --policy {self.policy}",
        }


@dataclass(frozen=True)
class Campaign:
    """An expanded campaign: its folder, run function and runs in a stable order."""

    name: str
    root: Path
    runner: str
    seed: int
    runs: tuple[RunSpec, ...]
    source: dict[str, Any] = field(hash=False)


# ----------------------------------------------------------------------------- loading, expansion


def load_campaign(path: str | Path, output: str | Path | None = None) -> Campaign:
    """Read, validate and expand a campaign file; ``output`` overrides its output folder.

    Raises UserError (one line naming the file and field) on any bad input.
    """
    path = Path(path)
    spec = load_yaml_model(path, CampaignSpec, "campaign keys (name, base, seed, overrides, sweep, ...)")
    if isinstance(spec.base, str):
        base_path = (path.parent / spec.base).resolve()
        base = read_yaml(base_path)
        if not isinstance(base, dict):
            raise UserError(f"{path}: base: {base_path} does not hold a run config mapping")
    else:
        base_path, base = None, spec.base
    name = spec.name or path.stem
    root = Path(output) if output is not None else Path(spec.output or Path("runs") / name)
    runs = expand(spec, base, where=str(path))
    source = {"file": str(path), "spec": spec.model_dump(), "base": base,
              "base_path": str(base_path) if base_path else None}
    return Campaign(name=name, root=root, runner=spec.runner, seed=spec.seed, runs=runs, source=source)


def expand(spec: CampaignSpec, base: dict[str, Any], where: str = "campaign") -> tuple[RunSpec, ...]:
    """The campaign's runs: policies x grid points x seed indices, in that nesting order.

    Every dotted path (overrides and grid) must exist in the base config or, with the default
    runner, in the run-config schema; otherwise UserError names the path.
    """
    for kind, paths in (("overrides", spec.overrides), ("sweep.grid", spec.sweep.grid)):
        _check_paths(base, list(paths), spec.runner, f"{where}: {kind}")
    common = copy.deepcopy(base)
    for dotted, value in spec.overrides.items():
        set_path(common, dotted, value)
    seeds = _run_seeds(spec.seed, spec.sweep.seeds)
    axes = [_grid_axis(dotted, values) for dotted, values in spec.sweep.grid.items()]
    runs: list[RunSpec] = []
    for policy in spec.sweep.policies:
        for point in itertools.product(*axes) if axes else [()]:
            config = copy.deepcopy(common)
            for dotted, _, value in point:
                set_path(config, dotted, copy.deepcopy(value))
            grid = {dotted: label for dotted, label, _ in point}
            label = "_".join(f"{dotted}={label}" for dotted, label, _ in point)
            for index, seed in enumerate(seeds):
                run_id = "__".join(p for p in (_slug(policy), label, f"s{index:03d}") if p)
                runs.append(RunSpec(run_id, policy, index, seed, label, grid, config))
    if spec.runner == DEFAULT_RUNNER:
        _validate_with_schema(runs, where)
    return tuple(runs)


def _check_paths(base: dict[str, Any], paths: list[str], runner: str, where: str) -> None:
    """Each dotted path must exist in the base config or, with the default runner, in the schema."""
    known = set(dotted_paths(base))
    for dotted in paths:
        if dotted in known:
            continue
        if runner == DEFAULT_RUNNER:
            check_schema_path(dotted, where)
            continue
        raise UserError(f"{where}: unknown config path {dotted!r}; valid paths include "
                        f"{_path_hint(dotted, known)}")


def _run_seeds(campaign_seed: int, count: int) -> list[int]:
    """Integer run seeds: child ``i`` of ``SeedSequence(campaign_seed)`` as a uint32."""
    children = np.random.SeedSequence(campaign_seed).spawn(count)
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in children]


def _grid_axis(dotted: str, values: list | dict) -> list[tuple[str, str, Any]]:
    """(path, label, value) per grid value; labels from mapping keys, scalars or a content hash."""
    if isinstance(values, dict):
        items = [(_slug(str(key)), value) for key, value in values.items()]
    else:
        items = [(_value_label(value), value) for value in values]
    seen: dict[str, Any] = {}
    for label, value in items:
        if label in seen:
            same = seen[label] == value
            raise UserError(
                f"sweep.grid: {dotted!r} lists {value!r} twice; list each once" if same else
                f"sweep.grid: {dotted!r}: values {seen[label]!r} and {value!r} get the same run label {label!r}; "
                "give them as a mapping label -> value"
            )
        seen[label] = value
    return [(dotted, label, value) for label, value in items]


def _value_label(value: Any) -> str:
    if isinstance(value, int | float) and not isinstance(value, bool) and len(str(value)) <= 24:
        return ("-" if value < 0 else "") + _slug(str(value))  # the sign survives the slug: -30 is not 30
    if isinstance(value, bool | str) and len(str(value)) <= 24:
        return _slug(str(value))
    blob = json.dumps(value, sort_keys=True, default=str)
    return "h" + hashlib.sha1(blob.encode()).hexdigest()[:8]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-") or "x"


def _path_hint(dotted: str, known: set[str]) -> str:
    head = dotted.rsplit(".", 1)[0] + "." if "." in dotted else ""
    near = sorted(p for p in known if p.startswith(head) and p.count(".") == dotted.count("."))
    near = near or sorted(p for p in known if "." not in p)
    return ", ".join(near[:8]) + (", ..." if len(near) > 8 else "")


def _validate_with_schema(runs: Iterable[RunSpec], where: str) -> None:
    """Validate each (policy, grid point) config with the run-config schema before any run starts."""
    from sim.api import config_from_dict
    from sim.config.loading import apply_overrides

    seen: set[tuple[str, str]] = set()
    for run in runs:
        if (run.policy, run.grid_label) in seen:
            continue
        seen.add((run.policy, run.grid_label))
        config = apply_overrides(run.config, {"planner.policy": run.policy, "run.seed": run.seed},
                                            source=where)
        config_from_dict(config, source=f"{where} [{run.run_id}]")


@dataclass(frozen=True)
class RunOutcome:
    """What a worker returns: the run's files (relative path -> bytes) or its error."""

    run_id: str
    ok: bool
    files: dict[str, bytes] = field(hash=False)
    error: str | None
    traceback: str | None
    wall_s: float
