"""The code stays ruff- and mypy-clean, and the import boundaries hold: zenoh only in bus/, pymunk
only in sim/, pyserial and python-can only in hardware/."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ALLOWED = {"zenoh": "bus", "pymunk": "sim", "serial": "hardware", "can": "hardware"}


def imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


def test_import_boundaries() -> None:
    bad = []
    for folder in ("bus", "nodes", "hardware", "sim", "subsume"):
        for f in (ROOT / folder).rglob("*.py"):
            if f.is_symlink() or any(p.is_symlink() for p in f.relative_to(ROOT).parents if p != Path(".")):
                continue
            for mod in imports(f) & set(ALLOWED):
                if folder != ALLOWED[mod]:
                    bad.append(f"{f.relative_to(ROOT)} imports {mod} (only {ALLOWED[mod]}/ may)")
    assert not bad, "\n".join(bad)


def _tool(name: str) -> str:
    exe = Path(sys.executable).parent / name
    found = str(exe) if exe.exists() else shutil.which(name)
    if not found:
        pytest.fail(f"{name} is not installed (pip install -e '.[test]')")
    return found


def test_ruff() -> None:
    r = subprocess.run([_tool("ruff"), "check", "."], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run([_tool("ruff"), "format", "--check", "."], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_mypy() -> None:
    r = subprocess.run([_tool("mypy")], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_no_test_depends_on_a_folder_outside_the_repository() -> None:
    """A user's clone has no ../shared: test data ships in tests/data."""
    bad = [
        f.name
        for f in (ROOT / "tests").glob("*.py")
        if f.name != "test_lint.py" and ('"shared"' in f.read_text() or "parents[2]" in f.read_text())
    ]
    assert not bad, bad
