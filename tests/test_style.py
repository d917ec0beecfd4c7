"""House style, enforced: the tree is ruff-formatted and ruff-clean (the README's test command runs it)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("args", [["format", "--check"], ["check"]], ids=["format", "lint"])
def test_ruff(args):
    res = subprocess.run(
        [sys.executable, "-m", "ruff", *args, "."], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, f"ruff {' '.join(args)} found:\n{res.stdout}{res.stderr}"
