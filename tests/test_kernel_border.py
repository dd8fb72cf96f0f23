"""DESIGN.md §1: kernels import nothing from the rest of the package and use the shared jit."""

import ast
from pathlib import Path

KERNELS = Path(__file__).resolve().parents[1] / "polysq_cli" / "kernels"


def test_kernels_import_only_numpy_numba_math_and_each_other():
    allowed_roots = {"numpy", "numba", "math"}
    for path in sorted(KERNELS.glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            for name in names:
                root = name.split(".")[0]
                assert root in allowed_roots or name.startswith("polysq_cli.kernels"), \
                    f"{path.name} imports {name}"


def test_kernels_use_the_project_jit_not_numba_directly():
    for path in sorted(KERNELS.glob("*.py")):
        if path.name == "_jit.py":
            continue
        text = path.read_text()
        assert "numba.njit" not in text and "@njit" not in text and "from numba import" \
            not in text, f"{path.name} must use polysq_cli.kernels._jit.jit"
