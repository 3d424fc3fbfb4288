"""The distribution: every package listed, one top-level import name, the command."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ImportError:                    # Python 3.10
    tomllib = pytest.importorskip("tomli")

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_is_listed_in_pyproject():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for p in (ROOT / "screwerr").rglob("__init__.py")}
    assert found | {"screwerr.cli"} == listed, (found - listed, listed - found)
    assert cfg["package-dir"] == {"screwerr.cli": "cli"}
    assert all(p == "screwerr" or p.startswith("screwerr.") for p in listed)


def test_python_m_screwerr_and_the_cli_package():
    import subprocess

    import screwerr.cli.main as m

    assert Path(m.__file__).resolve() == ROOT / "cli" / "main.py"
    r = subprocess.run([sys.executable, "-m", "screwerr", "--version"],
                       capture_output=True, text=True, cwd="/")
    assert r.returncode == 0 and r.stdout.startswith("screwerr "), r.stderr
