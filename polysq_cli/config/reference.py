"""Reference of case and sweep files, generated from the pydantic schema (plain Python, no numba).

Contract
--------
``pydantic_schema()`` is the JSON Schema that pydantic derives from ``config.schema.Case`` and
``config.schema.Sweep`` (draft 2020-12, every model under ``$defs``). Two documents are built
from it, so they cannot drift from what the loader accepts:

- ``json_schema()``: the schema of ``polysq.schema.json`` for editors, in draft-07 (the dialect
  the YAML language server and VS Code support fully; the 2020-12 keywords are rewritten). One
  schema serves both kinds of file: a mapping with a ``base`` key is checked as a sweep file,
  like ``polysq validate`` does, any other as a case file.
- ``markdown()``: ``docs/reference/config.md``, one table per model (key, type, unit, default,
  allowed values, meaning), models in the order a case file nests them.

What is read from the schema: each field's ``description`` is one sentence of meaning ending with
its unit in brackets (``[m]``, ``[-]`` for dimensionless, none for text and switches); allowed
ranges come from the constraints (``ge``/``gt``/``le``/``lt``, lengths, patterns), choices from
``Literal`` types and from discriminated unions. Rules that tie several fields together (exactly
one of ``dt`` or ``rayleigh_fraction``, ...) live in model validators and ``config.checks``; the
model docstrings state them and the reference prints them.
"""

from __future__ import annotations

import copy
import json
import re
import textwrap
from typing import Any

from pydantic.json_schema import models_json_schema

from polysq_cli.config.schema import Case, Sweep

MARKDOWN_COMMAND = "polysq schema --markdown --output docs/reference/config.md"
JSON_COMMAND = "polysq schema --json --output polysq.schema.json"
DRAFT_07 = "http://json-schema.org/draft-07/schema#"
DIMENSIONLESS = "-"
_UNIT = re.compile(r"\s*\[([^\[\]]+)\]\s*$")
_SWEEP_KEY = "base"


def pydantic_schema() -> dict:
    """Case and Sweep with all their sub-models under ``$defs`` (draft 2020-12, pydantic's)."""
    _, schema = models_json_schema([(Case, "validation"), (Sweep, "validation")],
                                   ref_template="#/$defs/{model}")
    return schema


def split_description(text: str | None) -> tuple[str, str | None]:
    """(meaning, unit) of a field description "Meaning [unit]"; unit None when there is none."""
    text = " ".join((text or "").split())
    match = _UNIT.search(text)
    if match is None:
        return text, None
    return text[:match.start()], match.group(1)


# -- JSON Schema for editors ----------------------------------------------------------------------
def _to_draft07(node: Any) -> Any:
    """Rewrite pydantic's 2020-12 keywords into their draft-07 equivalents, recursively."""
    if isinstance(node, list):
        return [_to_draft07(v) for v in node]
    if not isinstance(node, dict):
        return node
    out: dict[str, Any] = {}
    for key, value in node.items():
        if key == "$defs":
            out["definitions"] = {k: _to_draft07(v) for k, v in value.items()}
        elif key == "$ref":
            out["$ref"] = value.replace("#/$defs/", "#/definitions/")
        elif key == "prefixItems":
            out["items"] = _to_draft07(value)
        elif key == "items" and "prefixItems" in node:
            out["additionalItems"] = _to_draft07(value)
        elif key == "discriminator":
            continue  # OpenAPI's keyword; the oneOf beside it already decides
        elif key in ("properties", "patternProperties", "definitions"):
            out[key] = {k: _to_draft07(v) for k, v in value.items()}
        elif key in ("default", "const", "enum", "examples"):
            out[key] = value  # data, not schemas
        else:
            out[key] = _to_draft07(value)
    if "$ref" in out and len(out) > 1:
        # Draft-07 ignores everything beside a $ref: keep the description and default visible.
        ref = out.pop("$ref")
        out = {"allOf": [{"$ref": ref}], **out}
    if "patternProperties" in out and "properties" not in out \
            and "additionalProperties" not in out:
        # A dict with constrained keys (material names, dotted paths): pydantic refuses others.
        out["additionalProperties"] = False
    return out


def json_schema() -> dict:
    """The schema of polysq.schema.json (draft-07): a sweep file when ``base`` is given, else a
    case file; ``#/definitions/Case`` and ``#/definitions/Sweep`` are the two on their own."""
    body = _to_draft07(pydantic_schema())
    return {
        "$schema": DRAFT_07,
        "$comment": f"Generated from polysq_cli/config/schema.py by `{JSON_COMMAND}`; "
                    "do not edit by hand.",
        "title": "polysq case or sweep file",
        "description": "A polysq case file, or a sweep file (one with a 'base' key). SI units: "
                       "m, kg, s, Pa; angles in degrees.",
        "type": "object",
        "if": {"required": [_SWEEP_KEY]},
        "then": {"$ref": "#/definitions/Sweep"},
        "else": {"$ref": "#/definitions/Case"},
        "definitions": body["definitions"],
    }


def json_text() -> str:
    """``json_schema()`` as the text of polysq.schema.json."""
    return json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"


# -- Markdown reference ---------------------------------------------------------------------------
def _num(x) -> str:
    """A number as a reader writes it: 0.075, 5e8, 1e-12, 2^63."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int) and x > 2**32 and x & (x - 1) == 0:
        return f"2^{x.bit_length() - 1}"
    x = float(x)
    if x != 0.0 and not 1e-4 <= abs(x) < 1e5:
        mantissa, exponent = f"{x:.12e}".split("e")
        return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"
    return f"{x:.12g}"


def _flow(value) -> str:
    """A JSON value in YAML flow style."""
    if value is None:
        return "null"
    if isinstance(value, (bool, int, float)):
        return _num(value)
    if isinstance(value, str):
        return json.dumps(value) if value == "" or not re.fullmatch(r"[\w./<>-]+", value) \
            else value
    if isinstance(value, list):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in value.items()) + "}"


def _text(text: str) -> str:
    """Plain text for a Markdown table cell or paragraph."""
    text = " ".join(text.split())
    for raw, escaped in (("&", "&amp;"), ("<", "&lt;"), (">", "&gt;"), ("|", "\\|"),
                         ("*", "\\*")):
        text = text.replace(raw, escaped)
    return text


def _paragraph(text: str) -> str:
    return textwrap.fill(_text(text), width=100, break_long_words=False, break_on_hyphens=False)


def _code(text: str) -> str:
    return "`" + text.replace("|", "\\|") + "`"


def _anchor(root: str, path: str, qualifier: str) -> str:
    words = re.findall(r"[A-Za-z0-9]+", f"{root} {path} {qualifier}")
    return "-".join(w.lower() for w in words)


def _ref_name(schema: dict) -> str | None:
    ref = schema.get("$ref")
    return ref.rsplit("/", 1)[-1] if ref else None


def _interval(s: dict) -> str:
    lo = ("[", s["minimum"]) if "minimum" in s else ("(", s.get("exclusiveMinimum"))
    hi = ("]", s["maximum"]) if "maximum" in s else (")", s.get("exclusiveMaximum"))
    if lo[1] is None and hi[1] is None:
        return ""
    if hi[1] is None:
        return (">= " if lo[0] == "[" else "> ") + _num(lo[1])
    if lo[1] is None:
        return ("<= " if hi[0] == "]" else "< ") + _num(hi[1])
    return f"{lo[0]}{_num(lo[1])}, {_num(hi[1])}{hi[0]}"


class _Reference:
    """Walks the models depth first, one section per model, each documented once."""

    def __init__(self, defs: dict):
        self.defs = defs
        self.lines: list[str] = []
        self.done: dict[str, str] = {}  # model -> anchor of its section

    # One field's schema -> (type, allowed, children); children: (model, path, qualifier).
    def describe(self, s: dict, path: str, qualifier: str, root: str):
        name = _ref_name(s)
        if name is not None:
            anchor = self.done.get(name) or _anchor(root, path, qualifier)
            return (f"mapping ([{_code(path)}](#{anchor}))", "",
                    [(name, path, qualifier)])
        if "anyOf" in s:
            parts = [p for p in s["anyOf"] if p.get("type") != "null"]
            nullable = len(parts) < len(s["anyOf"])
            types, allowed, children = [], [], []
            for p in parts:
                t, a, c = self.describe(p, path, qualifier, root)
                types.append(t)
                allowed += [a] if a else []
                children += c
            if nullable:
                types.append("null")
            return " or ".join(types), "; ".join(allowed), children
        if "oneOf" in s:
            key = s.get("discriminator", {}).get("propertyName", "kind")
            links, children = [], []
            for member in s["oneOf"]:
                model = _ref_name(member)
                tag = self.defs[model]["properties"][key]["const"]
                q = f"{key}: {tag}"
                anchor = self.done.get(model) or _anchor(root, path, q)
                links.append(f"[{_code(tag)}](#{anchor})")
                children.append((model, path, q))
            return f"mapping, by {_code(key)}: " + " or ".join(links), "", children
        kind = s.get("type")
        if kind == "array":
            if "prefixItems" in s:
                items = [self.describe(p, path, qualifier, root) for p in s["prefixItems"]]
                allowed = {a for _, a, _ in items}
                text = "[" + ", ".join(t for t, _, _ in items) + "]"
                return (text, ("each " + allowed.pop()) if len(allowed) == 1 and "" not in allowed
                        else "; ".join(a for _, a, _ in items if a), [])
            t, a, c = self.describe(s.get("items", {}), path + "[]", qualifier, root)
            count = []
            if "minItems" in s:
                count.append(f"at least {s['minItems']} item" + "s" * (s["minItems"] != 1))
            if "maxItems" in s:
                count.append(f"at most {s['maxItems']}")
            return f"list of {t}", "; ".join(count + ([f"each: {a}"] if a else [])), c
        if kind == "object" and ("patternProperties" in s or "additionalProperties" in s):
            pattern, value = next(iter(s.get("patternProperties", {"": s.get(
                "additionalProperties", {})}).items()))
            label = "dotted path" if "\\." in pattern else "name"
            t, a, c = self.describe(value, f"{path}.<{label}>", qualifier, root)
            allowed = [f"{label}s match {_code(pattern)}"] if pattern else []
            if "minProperties" in s:
                allowed.append(f"at least {s['minProperties']} entry")
            if a:
                allowed.append(f"values: {a}")
            return f"mapping: {label} → {t}", "; ".join(allowed), c
        if "const" in s:
            return "text", _code(str(s["const"])), []
        if "enum" in s:
            return "text", "one of " + ", ".join(_code(str(v)) for v in s["enum"]), []
        if kind in ("number", "integer"):
            return kind, _interval(s), []
        if kind == "string":
            allowed = []
            if "minLength" in s or "maxLength" in s:
                lo, hi = s.get("minLength", 0), s.get("maxLength")
                allowed.append(f"{lo} to {hi} characters" if hi is not None
                               else f"at least {lo} character" + "s" * (lo != 1))
            if "pattern" in s:
                allowed.append(f"matches {_code(s['pattern'])}")
            return "text", "; ".join(allowed), []
        if kind == "boolean":
            return "true or false", "", []
        return "any value", "", []

    def default(self, s: dict) -> str:
        value = s["default"]
        model = _ref_name(s) or next((_ref_name(p) for p in s.get("anyOf", [])
                                      if _ref_name(p)), None)
        if model is not None and isinstance(value, dict):
            own = {k: p.get("default") for k, p in self.defs[model]["properties"].items()}
            value = {k: v for k, v in value.items() if k not in own or own[k] != v}
            if not value:
                return "the defaults of its fields"
        return _code(_flow(value))

    def section(self, model: str, path: str, qualifier: str, root: str, title: str) -> None:
        s = self.defs[model]
        anchor = _anchor(root, path, qualifier)
        self.done[model] = anchor
        # The comment names the model for tools (and the tests); it does not show.
        self.lines += [f'<a id="{anchor}"></a>', f"<!-- model: {model} -->", "",
                       f"### {title}", ""]
        if s.get("description"):
            self.lines += [_paragraph(s["description"]), ""]
        self.lines += ["| key | type | unit | default | allowed | meaning |",
                       "|---|---|---|---|---|---|"]
        required = set(s.get("required", []))
        children = []
        for key, prop in s["properties"].items():
            sub = f"{path}.{key}" if path else key
            kind, allowed, kids = self.describe(prop, sub, qualifier, root)
            meaning, unit = split_description(prop.get("description"))
            unit = "" if unit is None else ("–" if unit == DIMENSIONLESS else _text(unit))
            default = "required" if key in required else (
                self.default(prop) if "default" in prop else "")
            self.lines.append(f"| {_code(key)} | {kind} | {unit} | {default} | {allowed} | "
                              f"{_text(meaning)} |")
            children += kids
        self.lines.append("")
        for child, sub, q in children:
            if child not in self.done:
                heading = _code(sub) + (f" with {_code(q)}" if q else "")
                self.section(child, sub, q, root, heading)


def _wrap(text: str) -> str:
    return textwrap.fill(text, width=100, break_long_words=False, break_on_hyphens=False)


def markdown() -> str:
    """The text of docs/reference/config.md."""
    schema = pydantic_schema()
    ref = _Reference(copy.deepcopy(schema["$defs"]))
    ref.lines += [
        "# Case and sweep file reference",
        "",
        _wrap(f"Generated from `polysq_cli/config/schema.py` by `{MARKDOWN_COMMAND}`; do not "
              "edit by hand (a test checks that it is up to date)."),
        "",
        _wrap("Units are SI throughout (m, kg, s, Pa, kg/m^3, J); angles are in degrees. In the "
              "unit column – means dimensionless. Intervals: `(0, 1]` excludes 0 and includes 1. "
              "Unknown keys are errors in every mapping. `polysq validate` also checks the rules "
              "that tie fields together (the bed fits the container, the orifice is smaller "
              "than the container, named materials exist, ...) and warns about risky values; "
              "see [Contacts, time step and damping](../physics.md). The same schema as JSON "
              "Schema, for editors: `polysq.schema.json` (README, \"Editor support\")."),
        "",
        "## Case files",
        "",
    ]
    ref.section("Case", "", "", "case", "Case file: top level")
    ref.lines += [
        "## Sweep files",
        "",
        _wrap("A file with a `base` key is a sweep file. The keys of `set`, `grid` and "
              "`cases[].set` are dotted paths into the base case "
              "(`geometry.hopper.base_angle_deg`, `species.0.shape` or `species[0].shape`); each "
              "value is checked as the case field it sets."),
        "",
    ]
    ref.section("Sweep", "", "", "sweep", "Sweep file: top level")
    while ref.lines[-1] == "":
        ref.lines.pop()
    return "\n".join(ref.lines) + "\n"
