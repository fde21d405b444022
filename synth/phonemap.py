"""Phone labels of other phone sets -> phones of the Swedish set (``rules/phones.txt``).

A timing file's labels are resolved in this order (the first that knows the label wins):

1. the user's ``--phone-map FILE`` (label, tab, Swedish phone or phones; see :func:`load_phone_map`);
2. ARPABET, when the file is ARPABET (``--phone-map arpabet``, or detected: every label is ARPABET
   and one is not Swedish), through ``rules/notation-arpabet.tsv`` to IPA, then as step 6;
3. the Swedish labels of ``rules/symbols.tsv``: IPA, Swedish SAMPA and X-SAMPA, aliases;
4. the Montreal Forced Aligner's Swedish labels (``rules/phonemap-mfa-swedish.tsv``; tone letters
   dropped first);
5. X-SAMPA of any language (``rules/notation-xsampa.tsv``) to IPA, then as step 6;
6. IPA outside the Swedish set: the nearest Swedish phone by the features of ``rules/ipa.txt`` and
   ``rules/phones.txt`` (the weights are in the header of ``rules/ipa.txt``). A label may be one
   phone, or two making a diphthong (``aɪ``, MFA's ``aj``) or an affricate.

Steps 1, 3 and 4 are the same sounds in another spelling and load silently. Labels that only step 6
places are approximations: :meth:`PhoneLabeler.warning` lists them in one line
(``7 phone labels mapped to Swedish phones: ɑ->ɑː, ð->d, ...``) and ``strict=True``
(``--strict-phones``) refuses the first one with its file:line:column instead.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from typing import Mapping

from synth.errors import IntraoralError, located
from synth.phoneset import (BACKNESSES, HEIGHTS, LENGTH_MARK, PAUSE, PhoneFeatures, lengthen, parse_feature_table,
                            phone_table)

BUILTIN_MAPS = ("arpabet", "xsampa", "mfa-swedish")
"""Names ``--phone-map`` accepts instead of a file."""

_TONE_LETTERS = "˥˦˧˨˩"
_MFA_DETAIL = "\u032a" "ʰ"  # dental mark and aspiration: allophonic detail of Swedish consonants
_OTHER_DIACRITICS = ("ˈˌˑʲʷˠˤ˞ʼ\u0329\u030d\u032f\u0303\u0325\u030a\u031a\u031f\u0320\u031d\u031e"
                     "\u0308\u0318\u0319\u031c\u0339\u0361\u035c")
"""Stress marks and diacritics dropped before a nearest-phone lookup (the label is then a mapping)."""
_GLIDE_AS_OFFGLIDE = {"j": "ɪ", "w": "ʊ", "ɥ": "ʏ"}
"""A glide after a vowel in one label is the diphthong's second part: MFA's ``aj`` is ``a`` + ``ɪ``."""

_HEIGHT = HEIGHTS
_BACKNESS = BACKNESSES
_PLACE = {"bilabial": 0.0, "labiodental": 1.0, "dental": 2.0, "alveolar": 3.0, "postalveolar": 3.5,
          "retroflex": 4.0, "alveolopalatal": 4.5, "palatal": 5.0, "velar": 6.0, "uvular": 7.0,
          "pharyngeal": 8.0, "glottal": 9.0}
MANNER_COST = {
    frozenset({"stop", "affricate"}): 0.5, frozenset({"affricate", "fricative"}): 0.5,
    frozenset({"stop", "fricative"}): 0.8, frozenset({"fricative", "approximant"}): 0.8,
    frozenset({"approximant", "trill"}): 0.5, frozenset({"tap", "trill"}): 0.3,
    frozenset({"tap", "approximant"}): 0.5, frozenset({"tap", "stop"}): 0.8,
    frozenset({"lateral", "lateral-fricative"}): 0.5, frozenset({"lateral-fricative", "fricative"}): 0.5,
    frozenset({"lateral", "approximant"}): 1.0, frozenset({"nasal", "stop"}): 1.5,
}
"""Cost of replacing one manner by another (pairs not listed cost 2.5)."""


class PhoneMapWarning(UserWarning):
    """Phone labels outside the Swedish set were mapped to the nearest Swedish phones."""


# --------------------------------------------------------------------------------------------------
# Maps and notation tables


@dataclass(frozen=True)
class PhoneMap:
    """A label -> Swedish phones map (a ``--phone-map`` file or a shipped one)."""

    name: str
    entries: dict[str, tuple[str, ...]]
    """label -> phones of the set (``_`` for a pause), in order."""


def _exact(label: str) -> str | None:
    from synth.formats import exact_phone  # formats imports this module: look it up when needed

    return exact_phone(label)


def _map_lines(text: str):
    """(line number, column of the second field, label, target) of each entry line of a map text."""
    for number, raw in enumerate(text.splitlines(), start=1):
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        content = re.sub(r"(?:^|\s)#.*", "", raw).rstrip()  # '#' after a blank starts a comment
        match = re.match(r"\s*(\S+)\s+(.*)", content)
        yield number, match, raw


def parse_phone_map(text: str, path, name: str | None = None) -> PhoneMap:
    """Parse a phone map: per line a label, a tab (or spaces), then one or more Swedish phones
    separated by spaces (``_`` is a pause); ``#`` starts a comment. IntraoralError with
    file:line:column for a line without a phone, an unknown phone or a label given twice."""
    entries: dict[str, tuple[str, ...]] = {}
    defined_at: dict[str, int] = {}
    for number, match, raw in _map_lines(text):
        if match is None or not match.group(2).strip():
            column = len(raw) - len(raw.lstrip()) + 1
            raise IntraoralError(f"{located(path, number, column)}: expected 'label<TAB>Swedish phone(s)', "
                                 f"found {raw.strip()!r}")
        label = match.group(1)
        phones = []
        for token in re.finditer(r"\S+", match.group(2)):
            phone = _exact(token.group())
            if phone is None:
                raise IntraoralError(f"{located(path, number, match.start(2) + token.start() + 1)}: "
                                     f"{token.group()!r} is not a Swedish phone (rules/phones.txt, or a "
                                     f"label of rules/symbols.tsv)")
            phones.append(phone)
        if label in entries:
            raise IntraoralError(f"{located(path, number, match.start(1) + 1)}: label {label!r} is mapped "
                                 f"twice (first on line {defined_at[label]})")
        if len(phones) > 1 and PAUSE in phones:
            raise IntraoralError(f"{located(path, number, match.start(2) + 1)}: a pause '_' cannot be part "
                                 f"of a phone sequence")
        entries[label] = tuple(phones)
        defined_at[label] = number
    return PhoneMap(name or str(path), entries)


def load_phone_map(source: str | os.PathLike) -> PhoneMap:
    """A shipped map by name (``arpabet``, ``xsampa``, ``mfa-swedish``: see :data:`BUILTIN_MAPS`) or a
    map file (see :func:`parse_phone_map`; UTF-8)."""
    if str(source) in BUILTIN_MAPS:
        return PhoneMap(str(source), {})  # notations: resolved by the labeler's own steps
    path = Path(source)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise IntraoralError(f"{path}: no such phone map (expected a file, or one of "
                             f"{', '.join(BUILTIN_MAPS)})") from None
    except OSError as exc:
        raise IntraoralError(f"{path}: cannot read the phone map: {exc.strerror}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise IntraoralError(f"{located(path, line)}: the phone map is not UTF-8 text") from None
    return parse_phone_map(text, path)


@dataclass(frozen=True)
class LabelTables:
    """The shipped (or ``--rules DIR``) tables that read other phone sets' labels: a field of the
    :class:`rules.ruleset.RuleSet` (``rules.phone_labels``)."""

    arpabet: Mapping[str, str]
    """``notation-arpabet.tsv``: ARPABET label -> IPA."""
    xsampa: Mapping[str, str]
    """``notation-xsampa.tsv``: X-SAMPA label -> IPA."""
    mfa_swedish: PhoneMap
    """``phonemap-mfa-swedish.tsv``: the Montreal Forced Aligner's Swedish labels."""
    foreign: Mapping[str, PhoneFeatures]
    """``ipa.txt``: features of IPA phones outside the Swedish set."""


def parse_label_tables(files: Mapping[str, tuple[Path, str]]) -> LabelTables:
    """The label tables from ``{file name: (path, text)}`` of ``ipa.txt``, ``notation-arpabet.tsv``,
    ``notation-xsampa.tsv`` and ``phonemap-mfa-swedish.tsv``; errors name file:line:column."""
    from types import MappingProxyType

    return LabelTables(
        arpabet=MappingProxyType(parse_notation_table(*files["notation-arpabet.tsv"])),
        xsampa=MappingProxyType(parse_notation_table(*files["notation-xsampa.tsv"])),
        mfa_swedish=parse_phone_map(files["phonemap-mfa-swedish.tsv"][1], files["phonemap-mfa-swedish.tsv"][0],
                                    "mfa-swedish"),
        foreign=MappingProxyType(parse_feature_table(*files["ipa.txt"])),
    )


def label_tables(rules=None) -> LabelTables:
    """The label tables of ``rules`` (a RuleSet; ``None``: the shipped rules)."""
    from rules.ruleset import resolve

    return resolve(rules).phone_labels


def mfa_swedish_map(rules=None) -> PhoneMap:
    """The map of the Montreal Forced Aligner's Swedish labels (``rules/phonemap-mfa-swedish.tsv``)."""
    return label_tables(rules).mfa_swedish


def notation_table(name: str, rules=None) -> Mapping[str, str]:
    """A notation -> IPA table (``arpabet`` or ``xsampa``: ``rules/notation-NAME.tsv``)."""
    return getattr(label_tables(rules), name)


def parse_notation_table(path, text: str) -> dict[str, str]:
    """Parse a notation table: per line a label, a tab (or spaces) and one IPA symbol."""
    table: dict[str, str] = {}
    for number, match, raw in _map_lines(text):
        if match is None or len(match.group(2).split()) != 1:
            column = len(raw) - len(raw.lstrip()) + 1 if match is None else match.start(2) + 1
            raise IntraoralError(f"{located(path, number, column)}: expected 'label<TAB>IPA', found {raw.strip()!r}")
        if match.group(1) in table:
            raise IntraoralError(f"{located(path, number, match.start(1) + 1)}: {match.group(1)!r} is listed twice")
        table[match.group(1)] = match.group(2).strip()
    return table


def _arpabet_ipa(label: str, tables: LabelTables) -> str | None:
    table = tables.arpabet
    core = label.upper()
    if core in table:
        return table[core]
    if core[-1:] in ("0", "1", "2") and len(core) > 1:
        return table.get(core[:-1])
    return None


def _is_arpabet_file(labels: list[str], tables: LabelTables) -> bool:
    """Every (non-empty) label is ARPABET and at least one cannot be Swedish (stress digit, AA...)."""
    spoken = [label.strip() for label in labels if label.strip() and _exact(label.strip()) != PAUSE]
    if not spoken or any(_arpabet_ipa(label, tables) is None or not label.isupper() for label in spoken):
        return False
    return any(label[-1] in "012" or (len(label) > 1 and _exact(label) is None) for label in spoken)


def _xsampa_ipa(label: str, tables: LabelTables) -> str | None:
    """IPA for an X-SAMPA label of up to two symbols (each may carry ':'), else None."""
    table = tables.xsampa
    longest = max(len(k) for k in table)
    parts: list[str] = []
    position = 0
    while position < len(label):
        if label[position] == ":" and parts:
            parts[-1] += LENGTH_MARK
            position += 1
            continue
        for size in range(min(longest, len(label) - position), 0, -1):
            chunk = label[position:position + size]
            if chunk in table:
                parts.append(table[chunk])
                position += size
                break
        else:
            return None
    return "".join(parts) if 0 < len(parts) <= 2 else None


# --------------------------------------------------------------------------------------------------
# Nearest Swedish phone by features


def _place_distance(a: str, b: str) -> float:
    if a == "labial-velar" or b == "labial-velar":  # w: the lips are what shows (Swedes say v for w)
        other = b if a == "labial-velar" else a
        return 0.0 if other == "labial-velar" else abs(_PLACE[other] - _PLACE["bilabial"]) + 0.5
    return abs(_PLACE[a] - _PLACE[b])


def feature_distance(a: PhoneFeatures, b: PhoneFeatures) -> float:
    """How far apart two phones are by their features (vowel to vowel or consonant to consonant;
    the weights are documented in ``rules/ipa.txt``); infinite across the two classes."""
    if a.is_vowel != b.is_vowel:
        return float("inf")
    length = 0.5 * (a.is_long != b.is_long)
    if a.is_vowel:
        return (abs(_HEIGHT.index(a.height) - _HEIGHT.index(b.height))
                + 1.5 * abs(_BACKNESS.index(a.backness) - _BACKNESS.index(b.backness))
                + 2.5 * (a.rounding != b.rounding) + length)
    manner = 0.0 if a.manner == b.manner else MANNER_COST.get(frozenset({a.manner, b.manner}), 2.5)
    return _place_distance(a.place, b.place) + manner + 0.3 * (a.voicing != b.voicing) + length


def nearest_swedish_phone(symbol: str, rules=None) -> str | None:
    """The Swedish phone nearest to an IPA ``symbol`` of ``rules/ipa.txt`` (``ː`` for length), else None
    (``rules``: a RuleSet, ``None`` for the shipped one)."""
    long = symbol.endswith(LENGTH_MARK)
    base = symbol[:-1] if long else symbol
    foreign = label_tables(rules).foreign.get(base) or phone_table().get(base)  # ɔː: a Swedish quality, made long
    if foreign is None:
        return None
    if long:
        foreign = PhoneFeatures(**{**foreign.__dict__, "length": "long"})
    best, best_cost = None, float("inf")
    for candidate, feats in phone_table().items():
        cost = feature_distance(foreign, feats if feats.is_vowel else
                                PhoneFeatures(**{**feats.__dict__, "length": foreign.length}))
        if cost < best_cost:
            best, best_cost = candidate, cost
    if best is not None and long and not phone_table()[best].is_vowel:
        best = lengthen(best)
    return best


def _segments(ipa: str, foreign: Mapping[str, PhoneFeatures]) -> list[str] | None:
    """Split an IPA string into known symbols (each with an optional ``ː``), longest match first."""
    known = set(phone_table()) | set(foreign) | {PAUSE}
    longest = max(len(k) for k in known)
    parts: list[str] = []
    position = 0
    while position < len(ipa):
        if ipa[position] in (LENGTH_MARK, ":") and parts:
            parts[-1] += LENGTH_MARK
            position += 1
            continue
        for size in range(min(longest, len(ipa) - position), 0, -1):
            if ipa[position:position + size] in known:
                parts.append(ipa[position:position + size])
                position += size
                break
        else:
            return None
    return parts


def _is_vowel_symbol(symbol: str, foreign: Mapping[str, PhoneFeatures]) -> bool:
    base = symbol.rstrip(LENGTH_MARK)
    feats = phone_table().get(symbol) or phone_table().get(base) or foreign.get(base)
    return feats is not None and feats.is_vowel


def nearest_phones(ipa: str, rules=None) -> tuple[str, ...] | None:
    """Swedish phones for an IPA label outside the set: one phone, or a diphthong's two; else None
    (``rules``: a RuleSet, ``None`` for the shipped one)."""
    foreign = label_tables(rules).foreign
    cleaned = "".join(ch for ch in ipa if ch not in _OTHER_DIACRITICS and ch not in _TONE_LETTERS
                      and ch not in _MFA_DETAIL)
    parts = _segments(cleaned, foreign) if cleaned else None
    if not parts or len(parts) > 2:
        return None
    if len(parts) == 2:
        first, second = parts
        if not _is_vowel_symbol(first, foreign):
            return None
        if second in _GLIDE_AS_OFFGLIDE:
            parts = [first, _GLIDE_AS_OFFGLIDE[second]]
        elif not _is_vowel_symbol(second, foreign):
            return None
    phones = []
    for part in parts:
        # IPA here: an ASCII symbol means its IPA sound (e is close-mid), not the SAMPA label 'e' (ɛ)
        phone = (part if part in phone_table() else None) or (None if part.isascii() else _exact(part))
        phone = phone or nearest_swedish_phone(part, rules)
        if phone is None or phone == PAUSE:
            return None
        phones.append(phone)
    return tuple(phones)


# --------------------------------------------------------------------------------------------------
# One file's labels


@dataclass
class PhoneLabeler:
    """Resolves the phone labels of one timing file (see the module docstring for the order).

    ``phone_map`` is a :class:`PhoneMap`, a file path or a name of :data:`BUILTIN_MAPS`; ``strict``
    refuses labels outside the Swedish set instead of mapping them to the nearest Swedish phone;
    ``rules`` (a :class:`rules.ruleset.RuleSet`, ``None`` for the shipped one) gives the label tables.
    """

    phone_map: PhoneMap | str | os.PathLike | None = None
    strict: bool = False
    mapped: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Labels mapped to the nearest Swedish phones so far, in the order first met."""
    notation: str | None = None
    """``arpabet`` or ``xsampa`` when the file is read in that notation first."""
    rules: object = None
    _cache: dict[str, tuple[tuple[str, ...], bool]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._tables = label_tables(self.rules)
        if self.phone_map is not None and not isinstance(self.phone_map, PhoneMap):
            self.phone_map = load_phone_map(self.phone_map)
        if isinstance(self.phone_map, PhoneMap) and self.phone_map.name in ("arpabet", "xsampa"):
            self.notation = self.phone_map.name

    def start_file(self, labels: list[str]) -> None:
        """Look at all labels of a file before resolving them (to tell ARPABET from SAMPA)."""
        if self.notation is None and _is_arpabet_file(labels, self._tables):
            self.notation = "arpabet"

    def phones(self, label: str, where: str) -> tuple[str, ...]:
        """The Swedish phones (``("_",)`` for a pause) ``label`` stands for; IntraoralError naming
        ``where`` (file:line:column) for an unknown label, or with ``strict`` one outside the set."""
        label = label.strip()
        if label not in self._cache:
            self._cache[label] = self._resolve(label)
        phones, approximate = self._cache[label]
        if not phones:
            raise IntraoralError(f"{where}: unknown phone label {label!r} (expected IPA from rules/phones.txt, "
                                 f"X-SAMPA or SAMPA from rules/symbols.tsv, ARPABET, or a --phone-map entry)")
        if approximate:
            if self.strict:
                raise IntraoralError(f"{where}: phone label {label!r} is not in the Swedish phone set "
                                     f"(nearest: {' '.join(phones)}); --strict-phones refuses it")
            self.mapped.setdefault(label, phones)
        return phones

    def _resolve(self, label: str) -> tuple[tuple[str, ...], bool]:
        """(phones, approximate): ``()`` when nothing knows the label."""
        if label == "":
            return (PAUSE,), False
        if isinstance(self.phone_map, PhoneMap) and label in self.phone_map.entries:
            return self.phone_map.entries[label], False
        if self.notation == "arpabet":
            ipa = _arpabet_ipa(label, self._tables)
            if ipa is not None:
                return self._from_ipa(ipa)
        if self.notation == "xsampa":
            ipa = _xsampa_ipa(label, self._tables)
            if ipa is not None:
                return self._from_ipa(ipa)
        exact = _exact(label)
        if exact is not None:
            return (exact,), False
        untoned = "".join(ch for ch in label if ch not in _TONE_LETTERS)
        mfa = self._tables.mfa_swedish.entries
        if untoned in mfa:
            return mfa[untoned], False
        if untoned and _exact(untoned) is not None:
            return (_exact(untoned),), False
        if label.isascii():
            ipa = _xsampa_ipa(label, self._tables)
            if ipa is not None:
                return self._from_ipa(ipa)
        return self._from_ipa(label)

    def _from_ipa(self, ipa: str) -> tuple[tuple[str, ...], bool]:
        exact = _exact(ipa)
        if exact is not None:
            return (exact,), False
        phones = nearest_phones(ipa, self.rules)
        return (phones, True) if phones else ((), False)

    def warning(self) -> str | None:
        """One line listing every label mapped to the nearest Swedish phones, or None."""
        if not self.mapped:
            return None
        count = len(self.mapped)
        noun = "phone label" if count == 1 else "phone labels"
        pairs = ", ".join(f"{label}->{' '.join(phones)}" for label, phones in self.mapped.items())
        return f"{count} {noun} mapped to Swedish phones: {pairs}"

    def warn(self) -> None:
        """Issue :meth:`warning` (if any) as one :class:`PhoneMapWarning`."""
        message = self.warning()
        if message:
            warnings.warn(PhoneMapWarning(message), stacklevel=3)
