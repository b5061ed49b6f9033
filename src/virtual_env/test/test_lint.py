"""The package passes the workspace's ruff configuration (ruff.toml: line length 99)."""

import shutil
import subprocess
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]


def test_ruff_clean():
    ruff = shutil.which('ruff')
    assert ruff is not None, 'ruff is not on PATH; run the tests through `make test`'
    result = subprocess.run([ruff, 'check', str(PACKAGE_DIR)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
