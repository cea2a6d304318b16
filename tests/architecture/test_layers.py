"""Imports run one way: a lower layer never imports a higher one, and io sits beside the core.

The layers, bottom to top: geometry < data < features < calib / denoise / sim / fusion < evaluate < report /
segment < cli.
``io`` may import only geometry and data; no core package imports io. Imports inside functions count too: a
lazy import is still a dependency.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

import fls3d

PACKAGE_ROOT = Path(fls3d.__file__).parent

LAYER = {
    "geometry": 0,
    "data": 1,
    "features": 2,
    "calib": 3,
    "denoise": 3,
    "fusion": 3,
    "sim": 3,
    "evaluate": 4,
    "report": 5,
    "segment": 5,
    "cli": 6,
}
IO_MAY_IMPORT = {"geometry", "data", "io"}
SHARED = {"errors", "__init__", "_version"}


def _subpackage(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "fls3d" or len(parts) < 2:
        return None
    return parts[1]


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
    return found


def _violations() -> list[str]:
    problems: list[str] = []
    for path in sorted(PACKAGE_ROOT.rglob("*.py")):
        relative = path.relative_to(PACKAGE_ROOT)
        if len(relative.parts) < 2:
            continue
        own = relative.parts[0]
        for lineno, module in _imports(path):
            target = _subpackage(module)
            if target is None or target == own or target in SHARED:
                continue
            where = f"{relative}:{lineno} imports {module}"
            if own == "io":
                if target not in IO_MAY_IMPORT:
                    problems.append(f"{where}: io may import only geometry and data")
            elif target == "io":
                if own != "cli":
                    problems.append(f"{where}: only the CLI uses io; the core takes fls3d.data types")
            elif own in LAYER and target in LAYER and LAYER[target] >= LAYER[own]:
                problems.append(f"{where}: layer {own} ({LAYER[own]}) may not import {target} ({LAYER[target]})")
            elif own in LAYER and target not in LAYER:
                problems.append(f"{where}: {target} has no layer; add it to the layer table")
    return problems


def test_no_import_runs_upwards() -> None:
    assert _violations() == []


def test_every_subpackage_has_a_layer() -> None:
    packages = {p.name for p in PACKAGE_ROOT.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert packages - set(LAYER) - {"io"} == set()


@pytest.mark.parametrize(
    ("own", "module", "allowed"),
    [("calib", "fls3d.io.native", False), ("geometry", "fls3d.data", False), ("cli", "fls3d.io", True)],
)
def test_rule_itself(own: str, module: str, allowed: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The checker flags an upward import planted in a scratch tree, so the real test can fail."""
    fake = tmp_path / "fls3d"
    (fake / own).mkdir(parents=True)
    (fake / own / "bad.py").write_text(f"import {module}\n", encoding="utf-8")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE_ROOT", fake)
    assert (_violations() == []) is allowed
