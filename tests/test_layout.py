"""The package layout: one folder per pipeline stage, imports run only downward (CONTRIBUTING)."""

from __future__ import annotations

import ast
from pathlib import Path

import acmpc_lib

ROOT = Path(acmpc_lib.__file__).parent

# Lower rank = lower stage. A module may import its own folder or any folder of lower rank.
RANK = {
    "errors": 0, "komo": 1, "arm": 1, "solvers": 2, "tasks": 3, "mpc": 4, "controllers": 5,
    "studies": 6, "plots": 7, "bench": 8, "exercises": 9, "course": 10, "cli": 11, "__main__": 12,
}


def _stage(module: str) -> str:
    """``acmpc_lib.mpc.controller`` -> ``mpc``; ``acmpc_lib`` itself -> ``errors`` (its API)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "errors"


def _imports(path: Path, root: Path) -> list[tuple[int, str]]:
    """Every ``acmpc_lib...`` module imported in ``path`` (top level, lazy and relative)."""
    tree = ast.parse(path.read_text())
    package = ".".join(("acmpc_lib",) + path.relative_to(root).with_suffix("").parts[:-1])
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("acmpc_lib")]
        elif isinstance(node, ast.ImportFrom):
            name = node.module or ""
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([name] if name else []))
            if name == "acmpc_lib":
                found += [(node.lineno, f"acmpc_lib.{a.name}") for a in node.names]
            elif name.startswith("acmpc_lib."):
                found.append((node.lineno, name))
    return found


def test_root_holds_only_the_stage_packages():
    files = {p.name for p in ROOT.iterdir() if p.suffix == ".py"}
    assert files == {"__init__.py", "__main__.py", "errors.py"}
    folders = {p.name for p in ROOT.iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert folders <= set(RANK), f"a folder without a stage rank: {folders - set(RANK)}"
    for folder in folders:
        assert (ROOT / folder / "__init__.py").exists(), f"{folder}/ has no __init__.py"


def upward_imports(root: Path) -> list[str]:
    """``file:line`` of every import in the package at ``root`` that runs up or sideways."""
    upward = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        own = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        if own == "__init__":
            continue
        for line, module in _imports(path, root):
            target = _stage(module)
            if target != own and RANK[target] >= RANK[own]:
                upward.append(f"{rel}:{line} ({own}) imports {module} ({target})")
    return upward


def test_imports_only_run_downward():
    upward = upward_imports(ROOT)
    assert not upward, "imports that run upward or sideways:\n" + "\n".join(upward)


def test_the_checker_finds_upward_and_relative_imports(tmp_path):
    """The rule is not vacuous: a fake package with an upward, a lazy and a relative import."""
    (tmp_path / "arm").mkdir()
    (tmp_path / "mpc").mkdir()
    (tmp_path / "arm" / "robot.py").write_text(
        "from acmpc_lib.errors import ACMPCError\n"
        "def f():\n    from acmpc_lib.mpc.controller import ACMPC\n")
    (tmp_path / "arm" / "seam.py").write_text("from ..studies import scenarios\n")
    (tmp_path / "mpc" / "step.py").write_text("from acmpc_lib.arm import robot\n")
    found = upward_imports(tmp_path)
    assert found == ["arm/robot.py:3 (arm) imports acmpc_lib.mpc.controller (mpc)",
                     "arm/seam.py:1 (arm) imports acmpc_lib.studies (studies)"]
