"""The project's Swedish phone set, read from ``rules/phones.txt`` (the one source of truth).

Phone symbols are IPA strings. A vowel's length is part of its symbol (``iː`` vs ``ɪ``); a consonant
may carry ``ː`` for length (``kː``) and then has the features of its base symbol. The pause symbol
``_`` is not a phone but is accepted wherever timelines are read.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from rules import read_rule_text, rule_file
from synth.errors import IntraoralError

LENGTH_MARK = "ː"
PAUSE = "_"
_COLUMNS = ("symbol", "phone_class", "place", "manner", "voicing", "rounding", "height", "backness", "length")
HEIGHTS = ("close", "near-close", "close-mid", "mid", "open-mid", "near-open", "open")
BACKNESSES = ("front", "central", "back")
PLACES = ("bilabial", "labiodental", "dental", "alveolar", "postalveolar", "retroflex", "alveolopalatal",
          "palatal", "velar", "uvular", "pharyngeal", "glottal", "labial-velar")
MANNERS = ("stop", "fricative", "affricate", "nasal", "approximant", "lateral", "lateral-fricative", "trill", "tap")
_VALUES = {
    "phone_class": ("vowel", "consonant"), "voicing": ("voiced", "voiceless"), "length": ("short", "long"),
    ("vowel", "place"): ("-",), ("vowel", "manner"): ("-",), ("vowel", "rounding"): ("rounded", "unrounded"),
    ("vowel", "height"): HEIGHTS, ("vowel", "backness"): BACKNESSES,
    ("consonant", "place"): PLACES, ("consonant", "manner"): MANNERS, ("consonant", "rounding"): ("-",),
    ("consonant", "height"): ("-",), ("consonant", "backness"): ("-",),
}
"""The values a feature table's columns may hold (per phone class where they differ)."""


@dataclass(frozen=True)
class PhoneFeatures:
    """Phonetic features of one phone of the set (``-`` where a feature does not apply)."""

    symbol: str
    """IPA symbol as written in the phone set (without a consonant's length mark)."""
    phone_class: str
    """``vowel`` or ``consonant``."""
    place: str
    manner: str
    voicing: str
    rounding: str
    height: str
    backness: str
    length: str
    """``long`` or ``short``; for a consonant the length of this particular symbol (``kː`` is long)."""

    @property
    def is_vowel(self) -> bool:
        return self.phone_class == "vowel"

    @property
    def is_long(self) -> bool:
        return self.length == "long"


@lru_cache(maxsize=1)
def phone_table() -> dict[str, PhoneFeatures]:
    """All phones of the set keyed by symbol, in file order (consonants without length marks)."""
    return feature_table("phones.txt")


def feature_table(name: str) -> dict[str, PhoneFeatures]:
    """The shipped feature table ``name`` (``phones.txt``) in the columns of ``rules/phones.txt``,
    keyed by symbol in file order."""
    return parse_feature_table(rule_file(name), read_rule_text(name))


def parse_feature_table(path, text: str) -> dict[str, PhoneFeatures]:
    """Parse a feature table in the columns of ``rules/phones.txt`` (``phones.txt``, or ``ipa.txt``
    for the phones of other languages), keyed by symbol in file order; errors name file:line:column."""
    table: dict[str, PhoneFeatures] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.split()
        if len(fields) != len(_COLUMNS):
            raise IntraoralError(f"{path}:{number}:1: expected {len(_COLUMNS)} columns "
                                 f"({' '.join(_COLUMNS)}), found {len(fields)}")
        if fields[0] in table:
            raise IntraoralError(f"{path}:{number}:1: phone {fields[0]!r} is listed twice")
        column = 0
        for name, value in zip(_COLUMNS, fields):
            column = raw.index(value, column)
            allowed = _VALUES.get(name) or _VALUES.get((fields[1], name))
            if name != "symbol" and value not in allowed:
                raise IntraoralError(f"{path}:{number}:{column + 1}: {name} {value!r}: expected one of "
                                     f"{', '.join(allowed)}")
            column += len(value)
        table[fields[0]] = PhoneFeatures(*fields)
    return table


def vowels() -> list[str]:
    """Vowel symbols of the set, in file order."""
    return [s for s, f in phone_table().items() if f.is_vowel]


def consonants() -> list[str]:
    """Consonant base symbols of the set (without length marks), in file order."""
    return [s for s, f in phone_table().items() if not f.is_vowel]


def base_symbol(symbol: str) -> str:
    """The symbol without a consonant's length mark (vowel symbols are returned unchanged)."""
    table = phone_table()
    if symbol in table:
        return symbol
    if symbol.endswith(LENGTH_MARK) and symbol[:-1] in table and not table[symbol[:-1]].is_vowel:
        return symbol[:-1]
    raise IntraoralError(f"unknown phone {symbol!r}: not in the Swedish phone set (rules/phones.txt)")


def is_phone(symbol: str) -> bool:
    """True when ``symbol`` is a phone of the set (a long consonant such as ``kː`` counts)."""
    try:
        base_symbol(symbol)
    except IntraoralError:
        return False
    return True


def features(symbol: str) -> PhoneFeatures:
    """Features of ``symbol``; a long consonant gets its base's features with ``length='long'``.

    Raises :class:`IntraoralError` naming the symbol when it is not in the set.
    """
    base = base_symbol(symbol)
    feats = phone_table()[base]
    if base != symbol:
        return PhoneFeatures(**{**feats.__dict__, "symbol": symbol, "length": "long"})
    return feats


def is_vowel(symbol: str) -> bool:
    """True when ``symbol`` is a vowel of the set."""
    return features(symbol).is_vowel


def is_long(symbol: str) -> bool:
    """True for long vowels and long consonants."""
    return features(symbol).is_long


def lengthen(symbol: str) -> str:
    """Long counterpart of a consonant (``k`` -> ``kː``); vowels are separate phones and are returned as is."""
    feats = features(symbol)
    if feats.is_vowel or feats.is_long:
        return symbol
    return symbol + LENGTH_MARK


def shorten(symbol: str) -> str:
    """Short counterpart of a long consonant (``kː`` -> ``k``); vowels are returned as is."""
    return base_symbol(symbol) if not features(symbol).is_vowel else symbol
