"""Runtime dependencies are what the package imports; the package ships its type marker."""

from __future__ import annotations

import ast
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: distribution name → import name, where they differ
IMPORT_NAME = {"rerun-sdk": "rerun", "tomli-w": "tomli_w"}
OPTIONAL = {"ray"}  # imported lazily behind --backend ray (the "ray" extra)


def _imports() -> set[str]:
    names = set()
    for f in (ROOT / "ftsmc_mj").glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != "ftsmc_mj"}


def test_runtime_dependencies_are_the_package_imports():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    deps = {d.split(">")[0].split("<")[0].split("=")[0].strip()
            for d in meta["dependencies"]}
    declared = {IMPORT_NAME.get(d, d) for d in deps}
    used = _imports() - OPTIONAL
    assert declared == used, (declared - used, used - declared)
    assert any(d.startswith("scipy") for d in meta["optional-dependencies"]["test"])


def test_py_typed_is_shipped():
    assert (ROOT / "ftsmc_mj" / "py.typed").exists()
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "py.typed" in cfg["tool"]["setuptools"]["package-data"]["ftsmc_mj"]
