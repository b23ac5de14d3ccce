"""Lint, layout and types, as configured in pyproject.toml: each tool must exit 0.

The tools run from this interpreter's environment (the test extra installs them), from the
repository's root, so that they read its pyproject.toml.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = ["src", "test", "scripts"]


def run_tool(*args: str) -> None:
    proc = subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=600)
    output = (proc.stdout + proc.stderr).strip()
    assert proc.returncode == 0, f"{' '.join(args)} exited {proc.returncode}:\n{output}"


@pytest.mark.parametrize(
    "args",
    [
        pytest.param(("ruff", "check", "--no-cache", *PATHS), id="ruff-check"),
        pytest.param(("ruff", "format", "--check", "--no-cache", *PATHS), id="ruff-format"),
        pytest.param(("mypy",), id="mypy"),  # on src/, as [tool.mypy] files says
    ],
)
def test_tool_passes(args: tuple[str, ...], tmp_path: Path) -> None:
    if args[0] == "mypy":
        args = (*args, "--cache-dir", str(tmp_path / "mypy"))  # nothing written into the tree
    run_tool(*args)
