"""Sweep files: a base case plus overrides by dotted path, expanded into child cases.

A sweep file (schema ``config.schema.Sweep``) names a base case, overrides for every case
(``set``), a grid whose Cartesian product gives the cases (the first key varies slowest) and
optional extra cases. Overrides are applied to the base case's YAML data in order — ``set``, then
the grid keys in file order, then an extra case's own — so a grid over ``species.0.shape`` may be
followed by one over ``species.0.shape.blockiness``. A value replaces what is at its path
(mapping keys are created when missing; list indices must exist).

Every child case is validated like a case file before anything runs. A problem is reported at the
sweep line that set the offending value, or at the base file's line when the base is at fault.
Child runs go in ``<output.directory>/<sweep name>/`` (an absolute path, so cluster workers that
share the file system find it), each child's resolved case in ``cases/<case name>.yaml``.
"""

from __future__ import annotations

import copy
import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from polysq_cli.config.load import (CaseError, _short, case_problems, format_path,
                                    load_yaml, problem_lines, read_document, read_text, run_folder_name,
                                    validate_data, validation_problems)
from polysq_cli.config.schema import Case, Sweep


@dataclass(frozen=True)
class SweepCase:
    """One child case: its name, the overrides that made it (dotted path -> value) and the
    validated case, whose output directory is the sweep folder."""

    name: str
    params: dict[str, Any]
    case: Case

    @property
    def folder_name(self) -> str:
        return run_folder_name(self.case)


@dataclass
class SweepPlan:
    sweep: Sweep
    source: Path
    folder: Path
    parameters: list[str]
    cases: list[SweepCase]
    warnings: list[str] = field(default_factory=list)


def split_path(dotted: str) -> tuple:
    """``species.0.shape`` or ``species[0].shape`` -> ``("species", 0, "shape")``."""
    parts: list = []
    for token in re.findall(r"[^.\[\]]+", dotted):
        parts.append(int(token) if token.isdigit() else token)
    return tuple(parts)


def set_path(data: dict, path: tuple, value: Any) -> str | None:
    """Set ``data[path] = value`` in place; return why it cannot be done, or None."""
    node: Any = data
    for k, part in enumerate(path):
        last = k == len(path) - 1
        where = format_path(path[:k]) or "the case"
        if isinstance(part, int):
            if not isinstance(node, list):
                return f"{where} is not a list, so [{part}] does not apply"
            if part >= len(node):
                return f"{where} has {len(node)} item(s); index {part} is out of range"
        elif not isinstance(node, dict):
            return f"{where} is not a mapping, so '{part}' does not apply"
        if last:
            node[part] = copy.deepcopy(value)
        else:
            if isinstance(part, str) and node.get(part) is None:
                node[part] = {}
            node = node[part]
    return None


def _rows(sweep: Sweep) -> list[tuple[str | None, dict[str, Any], dict[str, tuple]]]:
    """(explicit name, params, path -> sweep-file key path of each value) per case."""
    rows = []
    keys = list(sweep.grid)
    combos = itertools.product(*(enumerate(sweep.grid[k]) for k in keys)) if keys else []
    for combo in combos:
        params = {k: v for k, (_, v) in zip(keys, combo)}
        origin = {k: ("grid", k, i) for k, (i, _) in zip(keys, combo)}
        rows.append((None, params, origin))
    for n, extra in enumerate(sweep.cases):
        rows.append((extra.name, dict(extra.set),
                     {k: ("cases", n, "set", k) for k in extra.set}))
    return rows


def _line(line_of: dict, path: tuple) -> int | None:
    for k in range(len(path), 0, -1):
        if path[:k] in line_of:
            return line_of[path[:k]]
    return None


def is_sweep_file(path: str | Path) -> bool:
    """Whether ``path`` reads as a sweep file (a mapping with a ``base`` key); False for
    anything unreadable, so that the case loader reports the problem."""
    try:
        data = load_yaml(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError, RecursionError):
        return False
    return isinstance(data, dict) and "base" in data


def load_sweep(path: str | Path) -> SweepPlan:
    """Read, expand and validate a sweep file; raise ``CaseError`` with one line per problem."""
    path = Path(path)
    source = str(path)
    data, line_of = read_document(read_text(path, "sweep"), source, "sweep",
                                  list(Sweep.model_fields))
    try:
        sweep = validate_data(Sweep, data)
    except ValidationError as exc:
        raise CaseError(problem_lines(source, validation_problems(exc, Sweep), line_of)) from None
    base_path = (path.parent / sweep.base)
    base_source = str(base_path)
    try:
        base_data, base_lines = read_document(read_text(base_path), base_source)
    except CaseError as exc:
        where = f"{source}:{line_of.get(('base',), '')}".rstrip(":")
        raise CaseError([f"{where}: base = {sweep.base!r}: {line}" for line in exc.lines]) \
            from None
    folder = (Path(sweep.output.directory) / sweep.name).resolve()

    errors: list[str] = []
    warnings: list[str] = []
    cases: list[SweepCase] = []
    names: dict[str, int] = {}
    common_origin = {k: ("set", k) for k in sweep.set}
    for number, (name, params, origin) in enumerate(_rows(sweep), start=1):
        name = name or f"{sweep.name}-{number:03d}"
        label = f"case {name}"
        child = copy.deepcopy(base_data)
        child["name"] = name
        where_set: dict[tuple, tuple] = {}
        failed = False
        for dotted, value, key in ([(k, v, common_origin[k]) for k, v in sweep.set.items()]
                                   + [(k, v, origin[k]) for k, v in params.items()]):
            target = split_path(dotted)
            why = set_path(child, target, value)
            if why:
                errors.append(f"{source}:{_line(line_of, key)}: {format_path(key)}: {why}")
                failed = True
            where_set[target] = key
        if failed:
            continue
        child.setdefault("output", {})
        if not isinstance(child["output"], dict):
            child["output"] = {}
        child["output"]["directory"] = str(folder)
        case, problems, notes = case_problems(child)
        for kind, items in (("error", problems), ("warning", notes)):
            for p in items:
                # The override at or above the culprit, else one that created its key.
                owner = next((where_set[t] for t in sorted(where_set, key=len, reverse=True)
                              if p.path[:len(t)] == t), None) or next(
                    (where_set[t] for t in where_set if t[:len(p.path)] == p.path), None)
                # A problem of the base file is the same in every case: say it once.
                if owner is not None:
                    line = f"{source}:{_line(line_of, owner)}: {label}"
                else:
                    line = f"{base_source}:{_line(base_lines, p.path) or ''}".rstrip(":")
                value = "" if p.value is None else f" = {_short(p.value)}"
                text = f"{line}: {format_path(p.path)}{value}: {p.message}"
                (errors if kind == "error" else warnings).append(text)
        if case is None:
            continue
        if name in names:
            errors.append(f"{source}: {label}: duplicate case name (also case "
                          f"{names[name]}); give the extra cases distinct names")
            continue
        names[name] = number
        cases.append(SweepCase(name, params, case))
    if errors:
        raise CaseError(list(dict.fromkeys(errors)))
    parameters = list(sweep.grid) + [k for extra in sweep.cases for k in extra.set
                                     if k not in sweep.grid]
    return SweepPlan(sweep, path, folder, list(dict.fromkeys(parameters)), cases,
                     list(dict.fromkeys(warnings)))
