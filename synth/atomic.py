"""Atomic output files: written to a temporary file beside the target and renamed when complete.

An interrupted or failed run therefore never leaves a partial output file behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterator

from synth.errors import IntraoralError


def check_writable(path: str | os.PathLike) -> Path:
    """Raise :class:`IntraoralError` unless ``path`` can be created (its folder exists and is writable)."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise IntraoralError(f"{target}: is a folder, expected an output file name")
    if not folder.is_dir():
        raise IntraoralError(f"{target}: cannot write output, folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise IntraoralError(f"{target}: cannot write output, folder {folder} is not writable")
    return target


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it to ``path``, on failure delete it.

    The temporary name keeps the target's suffix, so writers that pick a format by extension work.
    """
    target = check_writable(path)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix,
                                        dir=target.parent if str(target.parent) else ".")
    except OSError as exc:  # e.g. a read-only file system, or a folder such as /proc
        raise IntraoralError(f"{target}: cannot write output: {exc.strerror or exc}") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        _usual_permissions(tmp)
        try:
            os.replace(tmp, target)
        except OSError as exc:
            raise IntraoralError(f"{target}: cannot write output: {exc.strerror or exc}") from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def _usual_permissions(path: Path) -> None:
    """Give a finished file the permissions of a newly created one (``0666 & ~umask``): ``mkstemp``
    makes its temporary file private (``0600``), which would otherwise stay on the output."""
    umask = os.umask(0)
    os.umask(umask)
    with contextlib.suppress(OSError):
        os.chmod(path, 0o666 & ~umask)


def write_text_atomic(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding=encoding)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_output(path) as tmp:
        tmp.write_bytes(data)
