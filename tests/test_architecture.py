"""The layered structure of docs/architecture.md, checked: import contracts, packages, privacy.

* import-linter's contracts in pyproject.toml (the layers cli > sweeps > scenario > outputs > viz
  > sim > engines > control > model > floor, control and model never import an accelerator, no
  cycles between the modules of a package), and a copy broken on purpose is caught;
* every package of adaptrack is in a layer, and says its contract in its docstring;
* no private attribute read across modules: ``x._name`` only on ``self`` / ``cls``, and no
  ``from module import _name`` (a private *module* of a package may be imported by its siblings).
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "adaptrack"
MODULES = sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def test_import_contracts_are_kept():
    command = shutil.which("lint-imports")
    if command is None:
        pytest.fail("import-linter is not installed (it is in the 'test' extra)")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(
        [command, "--config", str(ROOT / "pyproject.toml")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "0 broken" in done.stdout and "broken" not in done.stdout.split("0 broken")[0].split("Contracts")[-1]


def test_a_broken_contract_is_caught(tmp_path):
    # The same tool on a copy of the package in which a controller imports the engines.
    copy = tmp_path / "src" / "adaptrack"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    base = copy / "control" / "base.py"
    base.write_text(base.read_text() + "\nfrom adaptrack.engines import registry  # noqa\n")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "src")}
    code = "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"
    done = subprocess.run(
        [sys.executable, "-c", code, "--config", str(tmp_path / "pyproject.toml")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode != 0
    assert "model > floor BROKEN" in done.stdout.replace("\n", " ")
    assert "adaptrack.control.base -> adaptrack.engines.registry" in done.stdout


#: Standard-library names that start with one underscore yet are documented public API.
STDLIB_PUBLIC = {
    "os._exit",  # the way a forked child ends without the parent's atexit handlers
    "model._address",  # MuJoCo's bindings: the wrapped mjModel's / mjData's address, for foreign code
    "data._address",  # (engines/mujoco_plant.py hands them to the C++ stepped loop)
}


def private_reads(source: str) -> list[str]:
    """``x._name`` with ``x`` not ``self``/``cls``, and ``from m import _name`` (not a module)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            if ast.unparse(node) in STDLIB_PUBLIC:
                continue
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                found.append(f"line {node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, ast.ImportFrom) and node.module not in (None, "__future__"):
            parts = node.module.split(".")
            target = PACKAGE.joinpath(*parts[1:] if parts[0] == "adaptrack" else parts)
            for alias in node.names:
                private = alias.name.startswith("_") and not alias.name.startswith("__")
                is_module = (target / f"{alias.name}.py").exists() or (PACKAGE / f"{alias.name}.py").exists()
                if private and not is_module:
                    found.append(f"line {node.lineno}: from {node.module} import {alias.name}")
    return found


def test_the_privacy_rule_finds_what_it_should():
    assert private_reads("def f(dyn):\n    return dyn._damping\n") == ["line 2: dyn._damping"]
    assert private_reads("from adaptrack.scenario.files import _plain\n") == [
        "line 1: from adaptrack.scenario.files import _plain"
    ]
    assert private_reads("class A:\n    def f(self):\n        return self._x, cls._y\n") == []
    assert private_reads("from adaptrack.viz import _bridge\nfrom adaptrack.viz._bridge import K\n") == []
    assert private_reads("from adaptrack.viz._bridge import _k\n") == ["line 1: from adaptrack.viz._bridge import _k"]
    assert private_reads("import os\nos._exit(0)\nos._environ\n") == ["line 3: os._environ"]


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_private_attribute_read_across_modules(path):
    assert private_reads(path.read_text()) == []


def test_every_module_is_in_a_layer():
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    layers = next(c for c in config if c["type"] == "layers")["layers"]
    listed = {name.strip() for layer in layers for name in layer.replace("|", ":").split(":")}
    top = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    top |= {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    missing = sorted(f"adaptrack.{name}" for name in top if f"adaptrack.{name}" not in listed)
    assert missing == [], f"not in any layer of pyproject.toml's contract: {missing}"


PACKAGES = sorted(p.parent for p in PACKAGE.glob("*/__init__.py"))


@pytest.mark.parametrize("init", PACKAGES, ids=lambda p: p.name)
def test_every_package_states_what_it_is(init):
    doc = ast.get_docstring(ast.parse((init / "__init__.py").read_text()))
    assert doc and len(doc.split()) >= 8, f"adaptrack.{init.name} has no docstring saying what it is and imports"
