"""Reading configs: YAML files, dotted-path overrides, validation into a schema, one-line errors.

Every error raised here is a :class:`~sim.errors.UserError` whose message is one line:
``FILE: FIELD: what is wrong; what is valid``. Dotted paths (``planner.policy``, ``scenario.observers.0``)
address fields of a raw config mapping; :func:`set_path` is the one setter, used by run overrides and
campaign sweeps alike.
"""

from __future__ import annotations

import copy
import difflib
import types
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any, TypeVar, Union

import yaml
from pydantic import BaseModel, ValidationError

from sim.config.schema import RunConfig, check_consistency
from sim.errors import UserError


# ---------------------------------------------------------------- error messages


def _unwrap(annotation: Any) -> list[Any]:
    """The classes an annotation may hold (through Optional, list, dict, Annotated)."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _unwrap(typing.get_args(annotation)[0])
    if origin in (Union, types.UnionType, list, dict):
        out: list[Any] = []
        for arg in typing.get_args(annotation):
            out.extend(_unwrap(arg))
        return out
    return [annotation]


def _model_at(loc: tuple[Any, ...], root: type[BaseModel]) -> type[BaseModel] | None:
    """The schema class below ``root`` holding the last key of ``loc`` (for listing valid keys)."""
    model: type[BaseModel] = root
    for part in loc[:-1]:
        if isinstance(part, int) or part not in model.model_fields:
            continue
        candidates = [c for c in _unwrap(model.model_fields[part].annotation) if isinstance(c, type) and issubclass(c, BaseModel)]
        if not candidates:
            return None
        model = candidates[0]
    return model


def _field_path(loc: tuple[Any, ...]) -> str:
    """``a.b[2].c``; a key that would not print on one line (control characters) is shown quoted."""
    out = ""
    for part in loc:
        text = str(part) if str(part).isprintable() else repr(str(part))
        out += f"[{part}]" if isinstance(part, int) else (f".{text}" if out else text)
    return out or "(top level)"


def _describe(error: dict[str, Any], root: type[BaseModel]) -> tuple[str, str]:
    loc = tuple(p for p in error["loc"] if p not in ("function-after",))
    kind = error["type"]
    if kind == "extra_forbidden":
        model = _model_at(loc, root)
        valid = ", ".join(model.model_fields) if model is not None else "see the documentation"
        near = difflib.get_close_matches(str(loc[-1]), list(model.model_fields), n=1) if model is not None else []
        hint = f"did you mean {near[0]!r}? " if near else ""
        return _field_path(loc), f"unknown key {loc[-1]!r}; {hint}valid keys here: {valid}"
    msg = error["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if kind == "missing":
        return _field_path(loc), "required field is missing"
    got = error.get("input")
    suffix = "" if isinstance(got, (dict, list)) or got is None else f" (got {got!r})"
    return _field_path(loc), f"{msg}{suffix}"


def format_validation_error(exc: ValidationError, source: str, root: type[BaseModel] | None = None) -> str:
    """One line naming the file, the field and what is valid (first error, count of the others).

    ``root`` is the schema that was validated (default :class:`RunConfig`), for listing valid keys.
    """
    # A misspelt key shows up twice (unknown key, required field missing): the unknown key names the typo.
    errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
    field_name, message = _describe(errors[0], root or RunConfig)
    more = f" (and {len(errors) - 1} more problem(s))" if len(errors) > 1 else ""
    return f"{source}: {field_name}: {message}{more}"


# ---------------------------------------------------------------- dotted paths


def set_path(tree: dict[str, Any], dotted: str, value: Any) -> None:
    """Set ``tree[a][b][c] = value`` for ``a.b.c`` (integer segments index lists; missing mappings are made)."""
    *parents, last = dotted.split(".")
    node: Any = tree
    for key in parents:
        if isinstance(node, list):
            node = node[int(key)]
        else:
            child = node.get(key)
            if not isinstance(child, (dict, list)):
                child = {}
                node[key] = child
            node = child
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def dotted_paths(tree: Any, prefix: str = "") -> Iterator[str]:
    """Every dotted path of a raw mapping (list items by index), parents before children."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            path = f"{prefix}{key}"
            yield path
            yield from dotted_paths(value, path + ".")
    elif isinstance(tree, list):
        for index, value in enumerate(tree):
            path = f"{prefix}{index}"
            yield path
            yield from dotted_paths(value, path + ".")


def check_schema_path(dotted: str, source: str, root: type[BaseModel] = RunConfig) -> None:
    """UserError unless each segment of ``dotted`` names a field of ``root`` (below a free-form field, anything goes)."""
    model: type[BaseModel] | None = root
    for part in dotted.split("."):
        if model is None:
            return
        if part not in model.model_fields:
            raise UserError(f"{source}: {dotted}: unknown field {part!r}; valid here: {', '.join(model.model_fields)}")
        classes = [c for c in _unwrap(model.model_fields[part].annotation) if isinstance(c, type) and issubclass(c, BaseModel)]
        model = classes[0] if classes else None


# ---------------------------------------------------------------- loading


def config_from_dict(data: Any, source: str = "<config>") -> RunConfig:
    """Validate a mapping (as read from YAML) into a :class:`RunConfig`; raises UserError."""
    if not isinstance(data, dict):
        raise UserError(f"{source}: (top level): expected a mapping with keys {', '.join(RunConfig.model_fields)}")
    try:
        config = RunConfig.model_validate(data)
    except ValidationError as exc:
        raise UserError(format_validation_error(exc, source)) from None
    check_consistency(config, source)
    return config


def read_yaml(path: Path) -> Any:
    """The parsed YAML document of ``path``; a UserError naming the file (and line) when unreadable or invalid."""
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except OSError as exc:
        raise UserError(f"{path}: cannot read the file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: not a text file (byte {exc.start} is not UTF-8); give a YAML file") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark is not None else ""
        problem = str(getattr(exc, "problem", None) or exc).splitlines()[0]
        raise UserError(f"{path}: not valid YAML{line}: {problem}") from None


ModelT = TypeVar("ModelT", bound=BaseModel)


def load_yaml_model(path: Path, schema: type[ModelT], expected: str) -> ModelT:
    """Read ``path`` and validate it against ``schema``; ``expected`` says what a valid file is a mapping of.

    Every problem is a UserError of one line naming the file and the field.
    """
    doc = read_yaml(path)
    if not isinstance(doc, dict):
        raise UserError(f"{path}: expected a mapping of {expected}")
    try:
        return schema.model_validate(doc)
    except ValidationError as exc:
        raise UserError(format_validation_error(exc, str(path), schema)) from None


def load_config(path: str | Path, overrides: dict[str, Any] | None = None) -> RunConfig:
    """Read and validate a YAML run config, after applying dotted-path ``overrides`` (e.g. ``{"run.seed": 3}``)."""
    path = Path(path)
    source = str(path)
    data = read_yaml(path)
    if overrides:
        data = apply_overrides(data, overrides, source)
    return config_from_dict(data, source)


def apply_overrides(data: Any, overrides: dict[str, Any], source: str = "<config>") -> dict[str, Any]:
    """A copy of the raw mapping ``data`` with each dotted path set (paths checked against the schema)."""
    if not isinstance(data, dict):
        raise UserError(f"{source}: (top level): expected a mapping with keys {', '.join(RunConfig.model_fields)}")
    out = copy.deepcopy(data)
    for dotted, value in overrides.items():
        check_schema_path(dotted, source)
        set_path(out, dotted, value)
    return out


def config_to_yaml(config: RunConfig) -> str:
    """The resolved config as YAML (every default written out)."""
    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False)
