"""Runtime dependencies are what the package imports; the package ships its type marker."""

from __future__ import annotations

import ast
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: distribution name → import name, where they differ
IMPORT_NAME = {"rerun-sdk": "rerun", "tomli-w": "tomli_w"}
#: declared but never imported by name: a backend another dependency loads
BACKENDS = {"cmaes"}  # Optuna's CmaEsSampler (tune --sampler cmaes)
#: imported only behind an optional extra: import name → extra
OPTIONAL = {"ray": "ray", "gymnasium": "gym"}


def _name(req: str) -> str:
    for sep in "<>=!~[; ":
        req = req.split(sep)[0]
    return req.strip()


def _imports() -> set[str]:
    names = set()
    for f in (ROOT / "ftsmc_mj").rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != "ftsmc_mj"}


def test_runtime_dependencies_are_the_package_imports():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = {IMPORT_NAME.get(n, n) for n in map(_name, meta["dependencies"])}
    used = _imports()
    assert declared - BACKENDS == used - set(OPTIONAL), (declared - used, used - declared)
    extras = meta["optional-dependencies"]
    for mod, extra in OPTIONAL.items():
        assert mod in {IMPORT_NAME.get(n, n) for n in map(_name, extras[extra])}, mod


def test_py_typed_is_shipped():
    assert (ROOT / "ftsmc_mj" / "py.typed").exists()
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "py.typed" in cfg["tool"]["setuptools"]["package-data"]["ftsmc_mj"]
