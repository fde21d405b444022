"""Regression tests for bugs found by walking through the README as a user would.

Each test names the command that showed the bug; each fails on the code before its fix.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import run_cli


# --------------------------------------------------------------------------------------------------
# Output files


def test_output_files_get_the_usual_permissions_not_private_ones(tmp_path):
    """`intraoral timeline hej -o x.json` left x.json at mode 0600 (mkstemp's), unreadable by others."""
    out = tmp_path / "x.json"
    umask = os.umask(0o022)
    try:
        result = run_cli("timeline", "hej", "-o", str(out))
    finally:
        os.umask(umask)
    assert result.returncode == 0, result.stderr
    assert stat.S_IMODE(out.stat().st_mode) == 0o644


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc")
def test_output_folder_where_no_file_can_be_created_is_bad_input_not_an_internal_fault():
    """`intraoral epg hej -o /proc/x.png` gave 'internal error: FileNotFoundError' (exit 1)."""
    result = run_cli("timeline", "hej", "-o", "/proc/qa-cannot-write.json")
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "/proc/qa-cannot-write.json: cannot write output" in lines[0]
    assert "Traceback" not in result.stderr
