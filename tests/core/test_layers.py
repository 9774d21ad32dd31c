"""The layering of pyproject.toml's import-linter contracts holds (delta_ros -> hardware -> delta_core,
and inside the core errors -> kinematics -> dynamics -> control/trajectory -> sim -> apps)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _lint_imports() -> str:
    exe = Path(sys.executable).with_name("lint-imports")
    found = str(exe) if exe.exists() else shutil.which("lint-imports")
    if found is None:
        pytest.skip("import-linter is not installed (pip install import-linter; it is in the dev extra)")
    return found


def test_import_layers_hold():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([_lint_imports(), "--no-cache"], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert "2 kept, 0 broken" in out.stdout
