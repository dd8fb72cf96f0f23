"""The user guide (docs/*.md, README.md) is consistent with the repository.

Links and anchors resolve; the index reaches every page; every example is shown and executed;
complete YAML examples in the pages are valid cases or sweeps; the quick-start page quotes
configs/quickstart.yaml line for line; the paper page names every study file; the shape page
shows every preset picture; the README's editor section has the modeline and the VS Code setting.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from polysq_cli.api import PRESET_NAMES
from polysq_cli.config import parse_case
from polysq_cli.config.load import load_yaml
from polysq_cli.sweep.expand import load_sweep

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.rglob("*.md"))
GUIDE = [*PAGES, ROOT / "README.md"]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return text.replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    text = page.read_text(encoding="utf-8")
    found = set(re.findall(r'<a id="([^"]+)"></a>', text))
    found |= {_slug(h) for h in re.findall(r"^#+ (.+)$", text, re.M)}
    return found


def test_pages_exist():
    names = {p.relative_to(DOCS).as_posix() for p in PAGES}
    assert {"index.md", "install.md", "quickstart.md", "cases.md", "shapes.md", "physics.md",
            "outputs.md", "sweeps.md", "cluster.md", "paper.md", "performance.md",
            "reference/config.md"} <= names


@pytest.mark.parametrize("page", GUIDE, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_links_and_anchors_resolve(page):
    text = FENCE.sub("", page.read_text(encoding="utf-8"))
    bad = []
    for target in LINK.findall(text):
        if re.match(r"[a-z]+://", target):
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target}: no such anchor")
    assert not bad, bad


def test_index_links_every_page_and_example():
    index = (DOCS / "index.md").read_text(encoding="utf-8")
    linked = {(DOCS / t.partition("#")[0]).resolve() for t in LINK.findall(index)}
    for page in PAGES:
        if page.name != "index.md":
            assert page.resolve() in linked, f"docs/index.md does not link {page.name}"
    for script in (DOCS / "examples").glob("*.py"):
        assert script.resolve() in linked, f"docs/index.md does not list {script.name}"


def test_every_example_is_executed_by_the_tests():
    runner = (Path(__file__).parent / "test_examples.py").read_text(encoding="utf-8")
    scripts = sorted(p.name for p in (DOCS / "examples").glob("*.py"))
    assert {"new_case.py", "run_tiny_case.py", "tiny_sweep.py", "render_presets.py"} <= set(scripts)
    for name in scripts:
        assert f'run_example("{name}"' in runner, f"tests/docs/test_examples.py does not run {name}"


def _yaml_blocks():
    for page in GUIDE:
        for lang, body in FENCE.findall(page.read_text(encoding="utf-8")):
            if lang == "yaml":
                yield page, body


def test_complete_yaml_examples_are_valid(tmp_path):
    checked = 0
    for page, body in _yaml_blocks():
        data = load_yaml(body)
        if not isinstance(data, dict):
            continue
        where = page.relative_to(ROOT).as_posix()
        if {"name", "materials", "species", "stages"} <= set(data):
            parse_case(body, where)          # raises CaseError with the lines
            checked += 1
        elif {"name", "base"} <= set(data):
            # A sweep's base is relative to where the page says the file lives.
            base = next((d / data["base"] for d in (ROOT / "configs" / "sweeps",
                                                    DOCS / "examples")
                         if (d / data["base"]).is_file()), None)
            assert base is not None, f"{where}: sweep base {data['base']} not found"
            data["base"] = str(base.resolve())
            data["output"] = {"directory": str(tmp_path / "sweeps")}
            path = tmp_path / f"sweep{checked}.yaml"
            path.write_text(json.dumps(data), encoding="utf-8")
            assert load_sweep(path).cases, where
            checked += 1
    assert checked >= 3


def test_quickstart_page_quotes_the_case_file_line_for_line():
    lines = (ROOT / "configs" / "quickstart.yaml").read_text(encoding="utf-8").splitlines()
    while lines and lines[0].startswith("#"):
        lines.pop(0)
    page = (DOCS / "quickstart.md").read_text(encoding="utf-8")
    case_part = page.split("## The case file", 1)[1]
    quoted = [ln for lang, body in FENCE.findall(case_part) if lang == "yaml"
              for ln in body.splitlines()]
    assert quoted == lines, ("docs/quickstart.md must quote configs/quickstart.yaml, in order, "
                             "in its yaml blocks")


def test_paper_page_names_every_study():
    page = (DOCS / "paper.md").read_text(encoding="utf-8")
    for sweep in (ROOT / "configs" / "sweeps").glob("*.yaml"):
        assert f"configs/sweeps/{sweep.name}" in page
        assert load_yaml(sweep.read_text(encoding="utf-8"))["name"] in page or \
            "--dry-run" in page
    cases = {p.stem for p in (ROOT / "configs" / "paper").glob("*.yaml")}
    assert cases == {f"{s}_theta{a}" for s in ("sphere", "pebble", "cube") for a in (30, 60)}
    assert "configs/paper/{sphere,pebble,cube}_theta{30,60}.yaml" in page
    assert "not measured" in page


def test_shapes_page_shows_every_preset():
    page = (DOCS / "shapes.md").read_text(encoding="utf-8")
    for name in PRESET_NAMES:
        assert f"](img/preset_{name}.png)" in page, name
        assert f"`{name}`" in page, name
    assert "](img/blockiness.png)" in page


def test_readme_editor_support():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Editor support", 1)[1].split("\n## ", 1)[0]
    assert "# yaml-language-server: $schema=" in section
    block = next(body for lang, body in FENCE.findall(section) if lang == "json")
    settings = json.loads(block)["yaml.schemas"]
    for schema in settings:
        assert (ROOT / schema).is_file(), schema
    assert "docs/index.md" in readme
