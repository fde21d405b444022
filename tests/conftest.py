"""Shared test helpers: drive the CLI as a user would, and locate the shared reference data."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@dataclass
class CliResult:
    """What one ``intraoral ARGS`` run gave: like :class:`subprocess.CompletedProcess` with text output."""

    args: list[str]
    returncode: int
    stdout: str
    stderr: str
    stdout_bytes: bytes = b""
    """The raw bytes written to standard output (``stdout`` is them decoded, newlines made ``\\n``)."""


def _captured(stream: io.TextIOWrapper) -> tuple[str, bytes]:
    stream.flush()
    data = stream.buffer.getvalue()
    text = data.decode("utf-8", "replace").replace("\r\n", "\n").replace("\r", "\n")  # as text=True reads it
    return text, data


def run_cli(*args: str, input: str | bytes | None = None, cwd: str | os.PathLike | None = None,
            timeout: float | None = None) -> CliResult:
    """Run ``intraoral ARGS`` in this process (``cli.main``) with standard input from ``input`` and
    standard output and error captured; the exit status comes from main's return value or SystemExit.

    ``cwd`` is the working folder for the run (restored afterwards). ``timeout`` is accepted for
    compatibility with :func:`subprocess.run` and ignored: a test that needs a real process (signals,
    start-up, a missing library) uses :func:`run_cli_process`.
    """
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))  # lazy imports inside cli keep working after a chdir
    import cli

    raw_in = input.encode("utf-8") if isinstance(input, str) else (input or b"")
    stdin = io.TextIOWrapper(io.BytesIO(raw_in), encoding="utf-8")
    stdout = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", write_through=True)
    stderr = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", write_through=True)
    saved_stdin, saved_cwd = sys.stdin, os.getcwd()
    sys.stdin = stdin
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                status = cli.main(list(args))
            except SystemExit as exc:  # argparse's usage errors and --help
                code = exc.code
                if code is None:
                    status = 0
                elif isinstance(code, int):
                    status = code
                else:
                    print(code, file=sys.stderr)
                    status = 1
    finally:
        sys.stdin = saved_stdin
        os.chdir(saved_cwd)
    out_text, out_bytes = _captured(stdout)
    err_text, _ = _captured(stderr)
    return CliResult(list(args), int(status or 0), out_text, err_text, out_bytes)


def run_cli_process(*args: str, input: str | None = None, cwd: str | os.PathLike | None = None,
                    env: dict | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``intraoral ARGS`` in a real subprocess (``python -m cli``), for the few tests where a real
    process is the point (exit codes on signals, start-up, the environment); ``env`` adds variables."""
    full_env = dict(os.environ, **(env or {}))
    full_env["PYTHONPATH"] = str(REPO) + os.pathsep + full_env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "cli", *args], input=input, capture_output=True,
                          text=True, cwd=cwd, env=full_env, timeout=timeout)


@pytest.fixture
def cli():
    """The :func:`run_cli` helper as a fixture."""
    return run_cli


@pytest.fixture
def shared_dir() -> Path:
    """``../shared`` beside the repository; tests that need it skip when it is absent."""
    if not SHARED.is_dir():
        pytest.skip("../shared (reference data) is absent")
    return SHARED


def rules_folder_copy(folder: Path, *, with_targets: bool = True) -> Path:
    """``folder`` made and filled with a copy of every rule file a ``--rules`` folder may replace
    (``targets.rules`` left out unless ``with_targets``); returns ``folder``."""
    import shutil

    from rules.ruleset import FIXED_FILES, RULE_FILES, shipped_folder

    folder.mkdir()
    for name in RULE_FILES:
        if name not in FIXED_FILES and (with_targets or name != "targets.rules"):
            shutil.copyfile(shipped_folder() / name, folder / name)
    return folder


def assert_one_clear_line(result: CliResult, *expected: str) -> None:
    """``result`` is a refusal of bad input: exit status 2, nothing on standard output, and one
    ``intraoral: error: ...`` line on standard error, without a traceback, holding each of ``expected``."""
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("intraoral: error: ")
    for part in expected:
        assert part in lines[0], lines[0]
