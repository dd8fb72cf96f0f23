"""Load a case file: YAML with line numbers, pydantic validation, cross-field checks, hashing.

All failures become ``CaseError`` holding one line per problem:
``FILE:LINE: yaml.path = value: what is allowed``. The CLI prints them and exits with code 2.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import types
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from polysq_cli.config.checks import Problem, check_case
from polysq_cli.config.schema import Case


class CaseError(Exception):
    """A case file that cannot be used; ``lines`` holds one message per problem."""

    def __init__(self, lines: list[str]):
        super().__init__("\n".join(lines))
        self.lines = lines


# -- YAML with duplicate-key detection and a path -> line map ----------------------------------
class _Loader(yaml.SafeLoader):
    pass


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False):
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first given on line {seen[key] + 1})",
                key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _line_map(node, path=(), out=None) -> dict[tuple, int]:
    """1-based line of every mapping key and sequence item, by YAML path."""
    out = {} if out is None else out
    if isinstance(node, yaml.MappingNode):
        for key_node, value_node in node.value:
            sub = path + (key_node.value,)
            out[sub] = key_node.start_mark.line + 1
            _line_map(value_node, sub, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            sub = path + (i,)
            out[sub] = item.start_mark.line + 1
            _line_map(item, sub, out)
    return out


def format_path(path: tuple) -> str:
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "(top level)"


def _short(value: Any) -> str:
    text = json.dumps(value, default=str) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


# -- mapping pydantic error locations back onto the YAML document ------------------------------
def _unwrap(annotation):
    """Strip Annotated / Optional wrappers; return the bare annotation."""
    while True:
        origin = typing.get_origin(annotation)
        if origin is typing.Annotated:
            annotation = typing.get_args(annotation)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(annotation) if a is not type(None)]
            if len(args) != 1:
                return annotation
            annotation = args[0]
        else:
            return annotation


def _model_at(path: tuple, root: type[BaseModel] = Case):
    """Follow ``path`` from ``root`` through the schema; return (model class of the last key's parent,
    path with pydantic's union-tag elements removed)."""
    annotation: Any = root
    clean: list = []
    model = None
    parts = list(path)
    while parts:
        part = parts.pop(0)
        annotation = _unwrap(annotation)
        origin = typing.get_origin(annotation)
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            model = annotation
            if part not in annotation.model_fields:
                clean.append(part)
                clean += parts
                return model, tuple(clean)
            annotation = annotation.model_fields[part].annotation
        elif origin in (typing.Union, types.UnionType):
            # A discriminated union: pydantic inserts the tag ('packing') into the location.
            match = [a for a in typing.get_args(annotation)
                     if isinstance(a, type) and issubclass(a, BaseModel)
                     and a.model_fields.get("kind") is not None
                     and typing.get_args(a.model_fields["kind"].annotation) == (part,)]
            if match:
                annotation = match[0]
                continue
            clean.append(part)
            clean += parts
            return None, tuple(clean)
        elif origin in (list, tuple):
            args = typing.get_args(annotation)
            annotation = args[0] if origin is list or (len(args) == 2 and args[1] is Ellipsis) \
                else (args[part] if isinstance(part, int) and part < len(args) else Any)
        elif origin is dict:
            annotation = typing.get_args(annotation)[1]
        else:
            annotation = Any
        clean.append(part)
    return model, tuple(clean)


def _field_description(model, path: tuple) -> str:
    if model is None or not path or path[-1] not in getattr(model, "model_fields", {}):
        return ""
    return model.model_fields[path[-1]].description or ""


def validation_problems(exc: ValidationError, root: type[BaseModel] = Case) -> list[Problem]:
    problems = []
    for err in exc.errors(include_url=False):
        model, path = _model_at(tuple(err["loc"]), root)
        kind = err["type"]
        value = err.get("input")
        if kind == "extra_forbidden":
            allowed = list(model.model_fields) if model is not None else []
            guess = difflib.get_close_matches(str(path[-1]), allowed, n=1)
            hint = f" (did you mean '{guess[0]}'?)" if guess else ""
            problems.append(Problem(path, None, f"unknown key{hint}; allowed keys: "
                                                f"{', '.join(allowed)}"))
            continue
        if kind == "missing":
            problems.append(Problem(path, None, "required field is missing"))
            continue
        msg = err["msg"].replace("Input should be", "must be")
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if kind in ("float_parsing", "float_type", "int_parsing", "int_type"):
            msg += " (plain numbers in SI units: m, kg, s, Pa; angles in degrees)"
        elif kind in ("less_than_equal", "less_than") and isinstance(value, (int, float)):
            msg += " (values are SI: m, kg, s, Pa; was it given in mm or MPa?)"
        desc = _field_description(model, path)
        if desc and kind not in ("union_tag_invalid", "union_tag_not_found"):
            msg += f" [{desc}]"
        if kind.startswith("union_tag"):
            msg = "stage kind must be 'packing' or 'discharge'"
            path = path + ("kind",)
            value = value.get("kind") if isinstance(value, dict) else value
        problems.append(Problem(path, value if not isinstance(value, dict) else None, msg))
    return problems


def _lines(source: str, problems: list[Problem], line_of: dict[tuple, int]) -> list[str]:
    out = []
    for p in problems:
        line = None
        for k in range(len(p.path), 0, -1):
            if p.path[:k] in line_of:
                line = line_of[p.path[:k]]
                break
        where = f"{source}:{line}" if line else source
        value = "" if p.value is None else f" = {_short(p.value)}"
        out.append(f"{where}: {format_path(p.path)}{value}: {p.message}")
    return out


def parse_case(text: str, source: str = "<case>") -> tuple[Case, list[str]]:
    """Validate YAML text; return the case and warning lines, or raise ``CaseError``."""
    try:
        node = yaml.compose(text, Loader=_Loader)
        data = yaml.load(text, Loader=_Loader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        problem = (exc.problem or str(exc)).strip()
        what = "YAML error" if isinstance(exc, yaml.constructor.ConstructorError) \
            else "YAML syntax error"
        raise CaseError([f"{where}: {what}: {problem}"]) from None
    except yaml.YAMLError as exc:
        raise CaseError([f"{source}: YAML error: {str(exc).splitlines()[0]}"]) from None
    if not isinstance(data, dict):
        kind = "empty" if data is None else f"a {type(data).__name__}"
        raise CaseError([f"{source}: the case file is {kind}; it must be a mapping with keys "
                         f"{', '.join(Case.model_fields)}"])
    line_of = _line_map(node)
    try:
        case = Case.model_validate(data)
    except ValidationError as exc:
        raise CaseError(_lines(source, validation_problems(exc), line_of)) from None
    errors, warnings = check_case(case)
    if errors:
        raise CaseError(_lines(source, errors, line_of))
    return case, _lines(source, warnings, line_of)


def load_case(path: str | Path) -> tuple[Case, list[str]]:
    """Read and validate a case file; return the case and warning lines."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise CaseError([f"{path}: file not found"]) from None
    except IsADirectoryError:
        raise CaseError([f"{path}: is a directory; give a case file (.yaml)"]) from None
    except OSError as exc:
        raise CaseError([f"{path}: cannot read: {exc.strerror}"]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CaseError([f"{path}: not UTF-8 text (byte {exc.start}); save the case as UTF-8 "
                         "YAML"]) from None
    return parse_case(text, str(path))


# -- resolved config and hashing ----------------------------------------------------------------
def resolved(case: Case) -> dict:
    """The case with every default filled in, as plain JSON-compatible data."""
    return case.model_dump(mode="json")


def config_hash(case: Case) -> str:
    """SHA-256 of the resolved case as sorted JSON (DESIGN.md §5)."""
    blob = json.dumps(resolved(case), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def run_folder_name(case: Case) -> str:
    return f"{case.name}-{config_hash(case)[:8]}"


def resolved_yaml(case: Case) -> str:
    return yaml.safe_dump(resolved(case), sort_keys=False)
