"""Praat TextGrid files: read them as Praat reads them; write the long and short text formats.

This module knows the file format only (tiers of intervals and points with their line numbers); it
knows nothing about phones. :mod:`synth.formats` turns the tiers into a :class:`~synth.types.Timeline`.

Reading follows Praat's own text reader (its ``abcio`` rules), so every variant Praat reads loads:

- the text is UTF-16 when it starts with a byte-order mark, else UTF-8 (a BOM is dropped), else
  ISO-8859-1 (Praat's default "UTF-8, then ISO Latin-1");
- the first line holds ``ooTextFile`` (``File type = "ooTextFile"``, or an old ``"ooTextFile short"``)
  and the object class is the next string; a file without that line may start with
  ``Object class = "TextGrid"`` or with the numbers themselves;
- the long and short formats are one reader: looking for the next value (a number, a ``"string"`` or
  an ``<exists>``-style flag), every word that cannot start one is free text and skipped (``xmin =``,
  ``item [1]:``, ELAN's ``item[1]:`` and ``intervals [1]`` without a colon, any remark), and ``!``
  at the start of a word comments out the rest of the line;
- a number is a word starting with a digit, ``-`` or ``+``: decimal (``-0``, ``1e-3``), hexadecimal
  (``0x3``, ``0x1.8p1``), a fraction ``1/3`` or a percentage ``50%``;
- a string runs from ``"`` to the next ``"`` not doubled (``""`` is one quote) and may hold newlines;
  its closing quote must be followed by a blank or the end of the file;
- the binary format (``ooBinaryFile``: big-endian counts and IEEE doubles, Praat's length-prefixed
  strings) is read by :func:`parse_binary_textgrid`.

Where Praat silently does something odd, this reader says what is wrong instead: a number with other
characters after it (``1,5``: Praat reads 1), ``nan``/``inf`` (Praat skips them as free text and
reads the next value), a whole number of tiers or intervals written as ``3.5``, values left after the
last tier. Every error names ``file:line:column`` and what was expected.
"""

from __future__ import annotations

import bisect
import math
import re
import struct
from dataclasses import dataclass, field

from synth.errors import IntraoralError, located
from synth.textfile import decode_text

@dataclass
class Interval:
    """One interval of an interval tier: [xmin, xmax] seconds and its label; ``line`` of its label."""

    xmin: float
    xmax: float
    text: str
    line: int
    column: int | None = None
    """1-based column where the label's string starts (None for intervals made in code)."""


@dataclass
class Point:
    """One point of a point (text) tier: time in seconds and its mark."""

    time: float
    mark: str
    line: int


@dataclass
class Tier:
    """One tier: ``kind`` is ``"IntervalTier"`` or ``"TextTier"``; ``line`` where its class is named."""

    kind: str
    name: str
    xmin: float
    xmax: float
    line: int
    intervals: list[Interval] = field(default_factory=list)
    points: list[Point] = field(default_factory=list)


@dataclass
class TextGrid:
    xmin: float
    xmax: float
    tiers: list[Tier]


_NUMBER_START = frozenset("0123456789+-")
_BLANKS = frozenset(" \t\n\r")
_WORD = re.compile(r"[^ \t\n\r]*")
_TO_VALUE = re.compile(r"(?:[ \t\n\r]+"                     # blanks
                       r"|![^\n\r]*"                          # a comment to the end of the line
                       r"|(?![-+0-9\"<!])"                     # a word that cannot start a value...
                       r"(?!(?i:[+-]?(?:nan|inf|infinity))(?:[ \t\n\r]|\Z))"  # (nan is a bad number)
                       r"[^ \t\n\r]+)*")                     # ...is free text
"""Everything Praat skips before the next value."""
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_HEXADECIMAL = re.compile(r"([+-]?)0[xX]((?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][+-]?[0-9]+)?)")
_PRAAT_NUMERIC = re.compile(r"[+-]?[0-9]")
"""What a word must start with for Praat to read it as a number at all."""
_NOT_A_NUMBER = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_KEY_WORDS = frozenset({"file", "type", "object", "class", "xmin", "xmax", "tiers", "size", "item", "name",
                        "intervals", "points", "text", "mark", "number", "time", "="})


def _is_key_word(word: str) -> bool:
    """A word of the long format's labels (``xmin``, ``=``, ``item [1]:``...), as opposed to stray text."""
    core = re.sub(r"\[\s*[0-9]*\s*\]|[:?]", "", word).lower()
    return core in _KEY_WORDS or core == ""


def decode_praat_text(data: bytes, path) -> str:
    """Text of a Praat text file: UTF-16 with a BOM, else UTF-8 (BOM optional), else ISO-8859-1
    (:func:`synth.textfile.decode_text` with ``latin1``)."""
    return decode_text(data, path, latin1=True)


def decode_text_file(data: bytes, path) -> str:
    """Decode a text file: UTF-16 (BOM), UTF-8 with or without BOM; otherwise IntraoralError
    (:func:`synth.textfile.decode_text`, the one decoder)."""
    return decode_text(data, path)


class PraatTextReader:
    """Praat's text reader over one decoded text: each ``number``/``string``/``flag`` call skips free
    text and ``!`` comments to the next value and checks its kind; errors name file:line:column."""

    def __init__(self, text: str, path) -> None:
        self.path = path
        self.text = text
        self.position = 0
        self.line_starts = [0] + [m.end() for m in re.finditer("\n", text)]

    # positions --------------------------------------------------------------------------------------
    def line_of(self, offset: int) -> int:
        return bisect.bisect_right(self.line_starts, offset)

    def column_of(self, offset: int) -> int:
        return offset - self.line_starts[self.line_of(offset) - 1] + 1

    def where(self, offset: int | None) -> str:
        offset = len(self.text) if offset is None else offset
        return located(self.path, self.line_of(offset), self.column_of(offset))

    # scanning ---------------------------------------------------------------------------------------
    def _word_end(self, start: int) -> int:
        return _WORD.match(self.text, start).end()

    def next_value(self, what: str) -> tuple[str, int]:
        """(kind, offset) of the next value: ``number``, ``string`` or ``flag``."""
        position = _TO_VALUE.match(self.text, self.position).end()
        if position >= len(self.text):
            raise IntraoralError(f"{self.where(None)}: file ends early: expected {what}")
        char = self.text[position]
        return ("string" if char == '"' else "flag" if char == "<" else "number"), position

    def _skipped_words(self, start: int, end: int) -> list[tuple[str, int]]:
        """The free-text words (and their offsets) between two offsets, comments left out (only
        looked at for an error message)."""
        words, comment_line = [], None
        for match in re.finditer(r"[^ \t\n\r]+", self.text[start:end]):
            at = start + match.start()
            line = self.line_of(at)
            if line == comment_line:
                continue
            if match.group().startswith("!"):
                comment_line = line
                continue
            words.append((match.group(), at))
        return words

    def _expect(self, kind: str, what: str, description: str) -> int:
        found, offset = self.next_value(what)
        if found == kind:
            return offset
        stray = [(word, at) for word, at in self._skipped_words(self.position, offset) if not _is_key_word(word)]
        if stray:
            word, at = stray[-1]
            raise IntraoralError(f"{self.where(at)}: expected {what}, found {_shown(word)!r}")
        if found == "string":
            shown = "a string " + _shown(self.text[offset:self._word_end(offset)])
        else:
            shown = repr(_shown(self.text[offset:self._word_end(offset)]))
        raise IntraoralError(f"{self.where(offset)}: expected {what} ({description}), found {shown}")

    # values -----------------------------------------------------------------------------------------
    def number(self, what: str) -> tuple[float, int]:
        """A real number (s): decimal, hexadecimal, ``a/b`` or ``n%``; finite."""
        offset = self._expect("number", what, "a number")
        end = self._word_end(offset)
        word = self.text[offset:end]
        self.position = end
        value = _praat_real(word)
        if value is None:
            raise IntraoralError(f"{self.where(offset)}: expected {what} (a number), found {_shown(word)!r}")
        if not math.isfinite(value):
            raise IntraoralError(f"{self.where(offset)}: {what} is {_shown(word)!r}, expected a finite number")
        return value + 0.0, offset  # + 0.0: -0 is 0

    def count(self, what: str) -> int:
        value, offset = self.number(what)
        if value != int(value) or value < 0:
            raise IntraoralError(f"{self.where(offset)}: expected {what} (a whole number >= 0), found {value:g}")
        return int(value)

    def string(self, what: str) -> tuple[str, int]:
        offset = self._expect("string", what, "a quoted string")
        text = self.text
        parts, position = [], offset + 1
        while True:
            quote = text.find('"', position)
            if quote < 0:
                raise IntraoralError(f"{self.where(offset)}: unterminated string: expected {what}")
            parts.append(text[position:quote])
            if text.startswith('""', quote):
                parts.append('"')
                position = quote + 2
                continue
            after = quote + 1
            if after < len(text) and text[after] not in _BLANKS:
                raise IntraoralError(f"{self.where(after)}: {text[after]!r} right after the closing quote of "
                                     f"{what} (a quote inside a string is written twice: \"\")")
            self.position = after
            return "".join(parts), offset

    def flag(self, what: str) -> tuple[str, int]:
        offset = self._expect("flag", what, "<exists> or <absent>")
        end = self.text.find(">", offset)
        blank = self._word_end(offset)
        if end < 0 or end > blank:
            raise IntraoralError(f"{self.where(offset)}: no closing '>' in {_shown(self.text[offset:blank])!r}: "
                                 f"expected {what}")
        self.position = end + 1
        return self.text[offset:end + 1], offset

    def rest_has_values(self) -> tuple[str, int] | None:
        """(first word, offset) of what is left after the last read when it holds a value, or None
        (free text and comments may follow the last value)."""
        try:
            _, offset = self.next_value("nothing")
        except IntraoralError:
            return None
        skipped = self._skipped_words(self.position, offset)
        offset = skipped[0][1] if skipped else offset
        return _shown(self.text[offset:self._word_end(offset)]), offset


def _shown(word: str) -> str:
    return word if len(word) <= 30 else word[:30] + "..."


def _praat_real(word: str) -> float | None:
    """A word's value by Praat's rules (``1.5``, ``-0``, ``0x3``, ``1/4``, ``50%``), or None."""
    if _DECIMAL.fullmatch(word):  # the common case first
        return float(word)
    if "/" in word:
        numerator, _, denominator = word.partition("/")
        top, bottom = _praat_real(numerator), _praat_real(denominator)
        if top is None or bottom is None or bottom == 0:
            return None
        return top / bottom
    if _NOT_A_NUMBER.fullmatch(word) or not _PRAAT_NUMERIC.match(word):
        return None
    scale = 1.0
    if word.endswith("%"):
        word, scale = word[:-1], 0.01
    hexadecimal = _HEXADECIMAL.fullmatch(word)
    if hexadecimal:
        digits = hexadecimal.group(2)
        if "p" not in digits.lower():
            digits += "p0"
        return scale * float.fromhex(hexadecimal.group(1) + "0x" + digits)
    if _DECIMAL.fullmatch(word):
        return scale * float(word)
    return None


def parse_textgrid(text: str, path) -> TextGrid:
    """Parse the text of a TextGrid as Praat reads it (see the module docstring); IntraoralError
    with file:line:column for anything malformed."""
    reader = PraatTextReader(text, path)
    if not text.strip():
        raise IntraoralError(f"{located(path, 1)}: empty file: expected a Praat TextGrid "
                             f"(File type = \"ooTextFile\")")
    first_line = text.split("\n", 1)[0]
    if "ooBinaryFile" in first_line:
        at = first_line.index("ooBinaryFile")
        at -= first_line[at - 1:at] == '"'
        raise IntraoralError(f"{reader.where(at)}: expected File type \"ooTextFile\", found 'ooBinaryFile' in a "
                             f"text file (a binary TextGrid starts with the bytes ooBinaryFile, as Praat writes it)")
    if "ooTextFile" in first_line:
        reader.position = len(first_line)
        object_class, offset = reader.string('the object class "TextGrid"')
    else:
        kind, offset = reader.next_value('a Praat TextGrid (File type = "ooTextFile")')
        object_class = reader.string('the object class "TextGrid"')[0] if kind == "string" else "TextGrid"
        if "ooTextFile" in object_class:  # the header after a first line of remarks
            object_class, offset = reader.string('the object class "TextGrid"')
    if object_class != "TextGrid":
        hint = " (File type must be \"ooTextFile\")" if "File" in object_class or "oo" in object_class else ""
        raise IntraoralError(f"{reader.where(offset)}: expected Object class \"TextGrid\", found "
                             f"{object_class!r}{hint}")
    xmin, _ = reader.number("the TextGrid's xmin")
    xmax, offset = reader.number("the TextGrid's xmax")
    if xmax < xmin:
        raise IntraoralError(f"{reader.where(offset)}: xmax {xmax:g} is before xmin {xmin:g}")
    flag, offset = reader.flag("tiers? (<exists> or <absent>)")
    tiers: list[Tier] = []
    if flag == "<exists>":
        n_tiers = reader.count("the number of tiers")
        for _ in range(n_tiers):
            tiers.append(_parse_tier(reader))
    elif flag != "<absent>":
        raise IntraoralError(f"{reader.where(offset)}: expected <exists> or <absent>, found {flag}")
    left = reader.rest_has_values()
    if left is not None:
        raise IntraoralError(f"{reader.where(left[1])}: unexpected {left[0]!r} after the last tier (is the tier "
                             f"count 'size = {len(tiers)}' right?)")
    return TextGrid(xmin, xmax, tiers)


def _parse_tier(reader: PraatTextReader) -> Tier:
    kind, offset = reader.string('a tier class ("IntervalTier" or "TextTier")')
    line = reader.line_of(offset)
    if kind not in ("IntervalTier", "TextTier"):
        raise IntraoralError(f"{reader.where(offset)}: expected a tier class \"IntervalTier\" or \"TextTier\", "
                             f"found {kind!r}")
    name, _ = reader.string("the tier name")
    xmin, _ = reader.number(f"xmin of tier {name!r}")
    xmax, offset = reader.number(f"xmax of tier {name!r}")
    if xmax < xmin:
        raise IntraoralError(f"{reader.where(offset)}: tier {name!r}: xmax {xmax:g} is before xmin {xmin:g}")
    tier = Tier(kind, name, xmin, xmax, line)
    if kind == "IntervalTier":
        n = reader.count(f"the number of intervals of tier {name!r}")
        for number in range(1, n + 1):
            start, start_offset = reader.number(f"xmin of interval {number} of tier {name!r}")
            end, end_offset = reader.number(f"xmax of interval {number} of tier {name!r}")
            label, label_offset = reader.string(f"the text of interval {number} of tier {name!r}")
            tier.intervals.append(Interval(start, end, label, reader.line_of(label_offset),
                                           reader.column_of(label_offset)))
            check_interval(tier, lambda: reader.where(start_offset), lambda: reader.where(end_offset))
        check_tier_end(tier, reader.path)
    else:
        n = reader.count(f"the number of points of tier {name!r}")
        for number in range(1, n + 1):
            time, offset = reader.number(f"the time of point {number} of tier {name!r}")
            mark, mark_offset = reader.string(f"the mark of point {number} of tier {name!r}")
            tier.points.append(Point(time, mark, reader.line_of(mark_offset)))
            check_point(tier, lambda: reader.where(offset))
    return tier


def check_interval(tier: Tier, where_start, where_end) -> None:
    """Check the last interval of ``tier``: after its start, and starting where the previous one ended;
    ``where_start``/``where_end`` give the location prefixes (called only for a message)."""
    number = len(tier.intervals)
    interval = tier.intervals[-1]
    previous_end = tier.intervals[-2].xmax if number > 1 else tier.xmin
    if interval.xmax <= interval.xmin:
        raise IntraoralError(f"{where_end()}: tier {tier.name!r} interval {number}: xmax {interval.xmax:g} "
                             f"is not after xmin {interval.xmin:g} (expected increasing times)")
    if abs(interval.xmin - previous_end) > 1e-6:
        problem = ("overlaps the previous interval" if interval.xmin < previous_end
                   else "leaves a gap after the previous interval")
        raise IntraoralError(f"{where_start()}: tier {tier.name!r} interval {number}: xmin {interval.xmin:g} "
                             f"{problem} (expected {previous_end:g})")


def check_tier_end(tier: Tier, path) -> None:
    """An interval tier's last interval must end at the tier's xmax."""
    if tier.intervals and abs(tier.intervals[-1].xmax - tier.xmax) > 1e-6:
        raise IntraoralError(f"{located(path, tier.intervals[-1].line or None)}: tier {tier.name!r}: the last "
                             f"interval ends at {tier.intervals[-1].xmax:g}, expected the tier's xmax {tier.xmax:g}")


def check_point(tier: Tier, where) -> None:
    """A point tier's times must not go backwards (``where()`` gives the location prefix)."""
    if len(tier.points) > 1 and tier.points[-1].time < tier.points[-2].time:
        raise IntraoralError(f"{where()}: tier {tier.name!r} point {len(tier.points)}: time {tier.points[-1].time:g} "
                             f"is before the previous point (expected increasing times)")


# --------------------------------------------------------------------------------------------------
# Binary TextGrids (Praat's ooBinaryFile)

BINARY_MAGIC = b"ooBinaryFile"


class _BinaryReader:
    """Big-endian reads with byte offsets in messages."""

    def __init__(self, data: bytes, path) -> None:
        self.data, self.path, self.offset = data, path, 0

    def take(self, size: int, what: str) -> bytes:
        if self.offset + size > len(self.data):
            raise IntraoralError(f"{self.path}: byte {self.offset}: binary TextGrid ends early: expected {what}")
        chunk = self.data[self.offset:self.offset + size]
        self.offset += size
        return chunk

    def byte(self, what: str) -> int:
        return self.take(1, what)[0]

    def int32(self, what: str) -> int:
        return struct.unpack(">i", self.take(4, what))[0]

    def real(self, what: str) -> float:
        at = self.offset
        value = struct.unpack(">d", self.take(8, what))[0]
        if not math.isfinite(value):
            raise IntraoralError(f"{self.path}: byte {at}: {what} is {value!r}, expected a finite number")
        return value + 0.0

    def count(self, what: str) -> int:
        at = self.offset
        value = self.int32(what)
        if value < 0:
            raise IntraoralError(f"{self.path}: byte {at}: {what} is {value}, expected a whole number >= 0")
        return value

    def string8(self, what: str) -> str:
        """Praat's w8 string: a length byte and ASCII, or 0xFF, a 16-bit length and UTF-16 units."""
        length = self.byte(what)
        if length == 0xFF:
            return self._utf16(struct.unpack(">H", self.take(2, what))[0], what)
        return self.take(length, what).decode("latin-1")

    def string16(self, what: str) -> str:
        """Praat's w16 string: a 16-bit length and ASCII, or 0xFFFF, a 16-bit length and UTF-16 units."""
        length = struct.unpack(">H", self.take(2, what))[0]
        if length == 0xFFFF:
            return self._utf16(struct.unpack(">H", self.take(2, what))[0], what)
        return self.take(length, what).decode("latin-1")

    def _utf16(self, units: int, what: str) -> str:
        at = self.offset
        try:
            return self.take(2 * units, what).decode("utf-16-be")
        except UnicodeDecodeError:
            raise IntraoralError(f"{self.path}: byte {at}: {what} is not valid UTF-16") from None


def parse_binary_textgrid(data: bytes, path) -> TextGrid:
    """Parse a binary TextGrid (``ooBinaryFile``, as Praat's "Save as binary file" writes it):
    big-endian 32-bit counts and 64-bit IEEE times, Praat's length-prefixed strings. Lines are 0 in
    the result (a binary file has none); errors name the byte offset."""
    reader = _BinaryReader(data, path)
    if reader.take(len(BINARY_MAGIC), "ooBinaryFile") != BINARY_MAGIC:
        raise IntraoralError(f"{path}: byte 0: not a binary Praat file (expected it to start with ooBinaryFile)")
    object_class = reader.string8("the object class")
    if object_class != "TextGrid":
        raise IntraoralError(f"{path}: byte {len(BINARY_MAGIC)}: a binary Praat {object_class!r}, expected a TextGrid")
    xmin = reader.real("the TextGrid's xmin")
    xmax = reader.real("the TextGrid's xmax")
    if xmax < xmin:
        raise IntraoralError(f"{path}: byte {reader.offset - 8}: xmax {xmax:g} is before xmin {xmin:g}")
    tiers: list[Tier] = []
    if reader.byte("tiers? (exists)"):
        for _ in range(reader.count("the number of tiers")):
            at = reader.offset
            kind = reader.string8("a tier class")
            if kind not in ("IntervalTier", "TextTier"):
                raise IntraoralError(f"{path}: byte {at}: expected a tier class IntervalTier or TextTier, "
                                     f"found {kind!r}")
            name = reader.string16("the tier name")
            tier = Tier(kind, name, reader.real(f"xmin of tier {name!r}"), reader.real(f"xmax of tier {name!r}"), 0)
            if kind == "IntervalTier":
                for number in range(1, reader.count(f"the number of intervals of tier {name!r}") + 1):
                    at = reader.offset
                    start = reader.real(f"xmin of interval {number} of tier {name!r}")
                    end = reader.real(f"xmax of interval {number} of tier {name!r}")
                    tier.intervals.append(Interval(start, end, reader.string16(f"the text of interval {number}"), 0))
                    check_interval(tier, lambda: f"{path}: byte {at}", lambda: f"{path}: byte {at + 8}")
                check_tier_end(tier, path)
            else:
                for number in range(1, reader.count(f"the number of points of tier {name!r}") + 1):
                    at = reader.offset
                    time = reader.real(f"the time of point {number} of tier {name!r}")
                    tier.points.append(Point(time, reader.string16(f"the mark of point {number}"), 0))
                    check_point(tier, lambda: f"{path}: byte {at}")
            tiers.append(tier)
    if reader.offset != len(data):
        raise IntraoralError(f"{path}: byte {reader.offset}: {len(data) - reader.offset} bytes left after the last "
                             f"tier (is the tier count right?)")
    return TextGrid(xmin, xmax, tiers)


def read_textgrid_bytes(data: bytes, path) -> TextGrid:
    """A TextGrid from a file's bytes: binary when they start with ``ooBinaryFile``, else text."""
    if data.startswith(BINARY_MAGIC):
        return parse_binary_textgrid(data, path)
    return parse_textgrid(decode_praat_text(data, path), path)


def format_number(value: float) -> str:
    """Shortest text that reads back as the same float (``0`` rather than ``0.0``)."""
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


def _quote(text: str) -> str:
    return '"' + text.replace('"', '""') + '"'


def format_textgrid(grid: TextGrid, *, short: bool = False) -> str:
    """The text of ``grid`` in Praat's long (default) or short text format, as Praat lays it out."""
    n = format_number
    out: list[str] = ['File type = "ooTextFile"', 'Object class = "TextGrid"', ""]
    if short:
        out += [n(grid.xmin), n(grid.xmax), "<exists>" if grid.tiers else "<absent>"]
        if grid.tiers:
            out.append(str(len(grid.tiers)))
        for tier in grid.tiers:
            out += [_quote(tier.kind), _quote(tier.name), n(tier.xmin), n(tier.xmax)]
            if tier.kind == "IntervalTier":
                out.append(str(len(tier.intervals)))
                for iv in tier.intervals:
                    out += [n(iv.xmin), n(iv.xmax), _quote(iv.text)]
            else:
                out.append(str(len(tier.points)))
                for pt in tier.points:
                    out += [n(pt.time), _quote(pt.mark)]
        return "\n".join(out) + "\n"
    out += [f"xmin = {n(grid.xmin)} ", f"xmax = {n(grid.xmax)} "]
    if not grid.tiers:
        out.append("tiers? <absent> ")
        return "\n".join(out) + "\n"
    out += ["tiers? <exists> ", f"size = {len(grid.tiers)} ", "item []: "]
    for number, tier in enumerate(grid.tiers, start=1):
        out += [f"    item [{number}]:", f"        class = {_quote(tier.kind)} ", f"        name = {_quote(tier.name)} ",
                f"        xmin = {n(tier.xmin)} ", f"        xmax = {n(tier.xmax)} "]
        if tier.kind == "IntervalTier":
            out.append(f"        intervals: size = {len(tier.intervals)} ")
            for k, iv in enumerate(tier.intervals, start=1):
                out += [f"        intervals [{k}]:", f"            xmin = {n(iv.xmin)} ",
                        f"            xmax = {n(iv.xmax)} ", f"            text = {_quote(iv.text)} "]
        else:
            out.append(f"        points: size = {len(tier.points)} ")
            for k, pt in enumerate(tier.points, start=1):
                out += [f"        points [{k}]:", f"            number = {n(pt.time)} ",
                        f"            mark = {_quote(pt.mark)} "]
    return "\n".join(out) + "\n"
