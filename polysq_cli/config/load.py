"""Load a case file: YAML with line numbers, pydantic validation, cross-field checks, hashing.

All failures become ``CaseError`` holding one line per problem:
``FILE:LINE: yaml.path = value: what is allowed``. The CLI prints them and exits with code 2.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import re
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
        if not isinstance(key, (str, int, float, bool)) and key is not None:
            raise yaml.constructor.ConstructorError(
                None, None, "mapping keys must be plain names, not lists or mappings",
                key_node.start_mark)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first given on line {seen[key] + 1})",
                key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _checked(construct):
    """Turn the plain errors of PyYAML's scalar constructors (``!!float five``) into marked ones."""
    def wrapper(loader, node):
        try:
            return construct(loader, node)
        except (ValueError, TypeError, AttributeError, OverflowError):
            kind = node.tag.rsplit(":", 1)[-1]
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read {node.value!r} as {kind}", node.start_mark) from None
    return wrapper


for _tag in ("int", "float", "bool", "timestamp", "binary"):
    _full = f"tag:yaml.org,2002:{_tag}"
    _Loader.add_constructor(_full, _checked(yaml.SafeLoader.yaml_constructors[_full]))
# YAML 1.1 reads 5e8 and 5.0e8 as strings; engineers write them as numbers (YAML 1.2 agrees).
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def load_yaml(text: str) -> Any:
    """Parse YAML text with the case-file rules (duplicate keys refused, 5e8 is a number)."""
    return yaml.load(text, Loader=_Loader)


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


def _non_text_keys(data: Any, path: tuple = ()):
    """Problems for mapping keys that are not text (``1:`` as a material name)."""
    if isinstance(data, dict):
        for key, value in data.items():
            if not isinstance(key, str):
                yield Problem(path + (str(key),), key,
                              "keys must be text names; quote the key if it is meant as one")
            else:
                yield from _non_text_keys(value, path + (key,))
    elif isinstance(data, list):
        for i, item in enumerate(data):
            yield from _non_text_keys(item, path + (i,))


def format_path(path: tuple) -> str:
    """``species[0].shape.n1``: integers are list indices, everything else a mapping key."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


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
        if part == "[key]":
            continue
        annotation = _unwrap(annotation)
        origin = typing.get_origin(annotation)
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            model = annotation
            part = str(part)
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
            part = str(part)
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
        msg = err["msg"].replace("Input should be", "must be").replace(
            "a valid array", "a list (YAML [a, b, ...])")
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if kind in ("float_parsing", "float_type", "int_parsing", "int_type"):
            msg += " (plain numbers in SI units: m, kg, s, Pa; angles in degrees)"
        elif kind in ("less_than_equal", "less_than") and isinstance(value, (int, float)):
            msg += " (values are SI: m, kg, s, Pa; was it given in mm or MPa?)"
        desc = _field_description(model, path)
        if desc and kind not in ("union_tag_invalid", "union_tag_not_found"):
            msg += f" ({desc})"
        if kind.startswith("union_tag"):
            msg = "stage kind must be 'packing' or 'discharge'"
            path = path + ("kind",)
            value = value.get("kind") if isinstance(value, dict) else value
        problems.append(Problem(path, value if not isinstance(value, dict) else None, msg))
    return problems


def problem_lines(source: str, problems: list[Problem],
                  line_of: dict[tuple, int] | None = None) -> list[str]:
    """One line per problem: ``SOURCE[:LINE]: path = value: message``."""
    line_of = line_of or {}
    out = []
    for p in problems:
        line = None
        for k in range(len(p.path), 0, -1):
            if p.path[:k] in line_of:
                line = line_of[p.path[:k]]
                break
        where = f"{source}:{line}" if line else source
        value = "" if p.value is None else f" = {_short(p.value)}"
        path = format_path(p.path)
        out.append(f"{where}: {path}{value}: {p.message}" if path else
                   f"{where}: {p.message}")
    return out


def read_document(text: str, source: str, what: str = "case", keys=None
                  ) -> tuple[dict, dict[tuple, int]]:
    """Parse a YAML mapping; return the data and its path -> line map, or raise ``CaseError``.

    ``what`` names the document in messages ("case", "sweep"), ``keys`` its allowed top keys."""
    try:
        node = yaml.compose(text, Loader=_Loader)
        data = load_yaml(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        problem = (exc.problem or str(exc)).strip()
        kind = "YAML error" if isinstance(exc, yaml.constructor.ConstructorError) \
            else "YAML syntax error"
        raise CaseError([f"{where}: {kind}: {problem}"]) from None
    except yaml.YAMLError as exc:
        raise CaseError([f"{source}: YAML error: {str(exc).splitlines()[0]}"]) from None
    except RecursionError:
        raise CaseError([f"{source}: YAML error: nested too deeply"]) from None
    if not isinstance(data, dict):
        kind = "empty" if data is None else f"a {type(data).__name__}"
        keys = Case.model_fields if keys is None else keys
        raise CaseError([f"{source}: the {what} file is {kind}; it must be a mapping with keys "
                         f"{', '.join(keys)}"])
    line_of = _line_map(node)
    bad_keys = list(_non_text_keys(data))
    if bad_keys:
        raise CaseError(problem_lines(source, bad_keys, line_of))
    return data, line_of


def case_problems(data: dict) -> tuple[Case | None, list[Problem], list[Problem]]:
    """Validate case data: (case or None, errors, warnings), each problem with its YAML path."""
    try:
        case = validate_data(Case, data)
    except ValidationError as exc:
        return None, validation_problems(exc), []
    errors, warnings = check_case(case)
    return (None if errors else case), errors, warnings


def parse_case(text: str, source: str = "<case>") -> tuple[Case, list[str]]:
    """Validate YAML text; return the case and warning lines, or raise ``CaseError``."""
    data, line_of = read_document(text, source)
    case, errors, warnings = case_problems(data)
    if errors:
        raise CaseError(problem_lines(source, errors, line_of))
    return case, problem_lines(source, warnings, line_of)


def read_text(path: str | Path, what: str = "case") -> str:
    """A UTF-8 text file, or ``CaseError`` saying why it cannot be read."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise CaseError([f"{path}: file not found"]) from None
    except IsADirectoryError:
        raise CaseError([f"{path}: is a directory; give a {what} file (.yaml)"]) from None
    except OSError as exc:
        raise CaseError([f"{path}: cannot read: {exc.strerror}"]) from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CaseError([f"{path}: not UTF-8 text (byte {exc.start}); save the {what} as UTF-8 "
                         "YAML"]) from None


def validate_data(model: type[BaseModel], data: Any):
    """Validate plain YAML data against ``model`` in pydantic's strict JSON mode (see
    ``schema.Strict``); YAML dates and other non-JSON scalars arrive as strings."""
    return model.model_validate_json(json.dumps(data, default=str))


def load_case(path: str | Path) -> tuple[Case, list[str]]:
    """Read and validate a case file; return the case and warning lines."""
    return parse_case(read_text(path), str(path))


# -- resolved config and hashing ----------------------------------------------------------------
def resolved(case: Case) -> dict:
    """The case with every default filled in, as plain JSON-compatible data."""
    return case.model_dump(mode="json")


def config_hash(case: Case, *, without: tuple[str, ...] = ()) -> str:
    """SHA-256 of the resolved case as sorted JSON (DESIGN.md §5), leaving out the top-level
    sections named in ``without``."""
    data = resolved(case)
    for key in without:
        data.pop(key, None)
    blob = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def run_folder_name(case: Case) -> str:
    """``<name>-<hash8>``. The guard's limits only decide when a run stops, never its numbers,
    so they are left out: a rerun with a raised limit resumes in the same folder."""
    return f"{case.name}-{config_hash(case, without=('guard',))[:8]}"


def resolved_yaml(case: Case) -> str:
    return yaml.safe_dump(resolved(case), sort_keys=False)
