"""matc lsp without its optional dependencies: a one-line E901, exit 2."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_without_pygls_it_says_what_to_install():
    code = "import sys; sys.modules['pygls'] = None; from matc.cli import main; main(['lsp'])"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, stdin=subprocess.DEVNULL)
    assert r.returncode == 2
    assert "pip install 'matc[lsp]'" in r.stderr and "[E901]" in r.stderr and "Traceback" not in r.stderr
