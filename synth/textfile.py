"""Reading what users and phoneticians write: one text-file decoder and one finite-number parser.

Every reader of the project (rule files, lexicons, ``--text-file``, TextGrid, .pho, CSV, EMA) decodes
its bytes with :func:`decode_text` and reads its numbers with :func:`finite_number`, so the accepted
encodings and the messages are the same everywhere: ``file:line:column: what was expected``.
"""

from __future__ import annotations

import math
import os
import re

from synth.errors import IntraoralError, located

_UTF8_SEQUENCE = re.compile(rb"[\xc2-\xf4][\x80-\xbf]+")


def decode_text(data: bytes, path, *, latin1: bool = False) -> str:
    """Decode a text file's bytes: UTF-16 with a byte-order mark, else UTF-8 (BOM optional).

    With ``latin1`` (Praat's rule for its own text files) bytes that are UTF-8 nowhere are read as
    ISO-8859-1, and bytes that are UTF-8 in places and not elsewhere (IPA labels in UTF-8, a word in
    Latin-1) are refused where Praat would read mojibake. Anything else raises
    :class:`IntraoralError` naming the file, line and byte offset.
    """
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        try:
            return data.decode("utf-16")
        except UnicodeDecodeError as exc:
            raise IntraoralError(f"{path}: byte {exc.start}: not valid UTF-16 text") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        if not latin1:
            raise IntraoralError(f"{located(path, line)}: byte {exc.start}: not UTF-8 or UTF-16 text "
                                 f"(expected UTF-8, or UTF-16 with a byte-order mark)") from None
        if _UTF8_SEQUENCE.search(data):
            raise IntraoralError(f"{located(path, line)}: byte {exc.start}: not UTF-8 or UTF-16 text, though other "
                                 f"lines are UTF-8 (save the file in one encoding, e.g. UTF-8)") from None
        return data.decode("iso-8859-1")


def read_text_file(path: str | os.PathLike, what: str = "text file") -> str:
    """Read and decode the text file ``path`` (:func:`decode_text`); an unreadable file is an
    :class:`IntraoralError` ``PATH: cannot read WHAT: reason``."""
    try:
        with open(path, "rb") as handle:
            data = handle.read()
    except OSError as exc:
        raise IntraoralError(f"{path}: cannot read {what}: {exc.strerror}") from None
    return decode_text(data, path)


def finite_number(token: str, where: str, what: str = "a number") -> float:
    """``token`` as a finite float; else :class:`IntraoralError` ``WHERE: expected WHAT, found 'TOKEN'``.

    ``where`` is the location prefix (``file:line:column``, see :func:`synth.errors.located`);
    ``what`` says what the number is (``"a formant frequency (Hz)"``). NaN and infinities are refused.
    """
    try:
        value = float(token)
    except (TypeError, ValueError):
        raise IntraoralError(f"{where}: expected {what}, found {token!r}") from None
    if not math.isfinite(value):
        raise IntraoralError(f"{where}: expected {what} (a finite number), found {token!r}")
    return value
