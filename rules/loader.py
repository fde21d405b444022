"""Parser for the timing and trajectory rule files (``durations.rules``, ``targets.rules``,
``lags.rules``); the syntax is documented with examples in ``rules/README.md``.

Every rule remembers where it came from (``RuleRef``: ``file:line`` plus an optional name), so the
durations and trajectories it produces can say which rule made them. Any syntax or semantic error
(unknown phone, feature, parameter or condition, value out of range, duplicate rule) raises
:class:`IntraoralError` with ``file:line:column: what was expected``.

A whole folder of rule files (the shipped one, or the CLI's ``--rules DIR``) is read into one
:class:`rules.ruleset.RuleSet`; the stages take their rules from it, never from the environment.

Matching model, shared by all three files: a rule has a *selector* (which phones), an optional
*context* ``/ LEFT _ RIGHT`` (neighbouring phones, feature bundles and boundaries) and *conditions*
(``key=value``: stress, accent, place in syllable, word and phrase, clusters). Rules are tried in
file order; for targets, lags and inherent durations the last matching rule wins (write the general
rule first, then the refinements), duration factors all multiply.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Iterable, Sequence

from rules import rule_file
from synth.errors import IntraoralError
from synth.phoneset import LENGTH_MARK, PAUSE, base_symbol, features, is_phone, phone_table

WORD_BOUNDARY = "|"
PHRASE_BOUNDARY = "||"

TARGET_LIMIT = 1.5
"""Targets may overshoot the parameter range [-1, 1] up to this magnitude (virtual targets for full
closure); the trajectory is clamped to [-1, 1] with a warning naming the rule."""
LAG_LIMIT_MS = 150.0
DURATION_LIMIT_MS = 2000.0
FACTOR_LIMIT = 5.0

PSEUDO_FEATURES = ("stressed", "unstressed", "pause")
"""Bundle features that are not phone-set columns: the syllable's stress and the pause ``_``."""

CONDITIONS: dict[str, tuple[str, ...]] = {
    "stress": ("0", "1", "2", "stressed", "unstressed"),
    "accent": ("1", "2", "none"),
    "in": ("onset", "nucleus", "coda"),
    "word": ("initial", "medial", "final", "mono", "nonfinal"),
    "phrase": ("initial", "final", "nonfinal"),
    "cluster": ("yes", "no"),
}
"""Condition keys and their allowed values (see rules/README.md)."""


# --------------------------------------------------------------------------------------------------
# Where rule files come from


def _read(path: Path) -> str:
    from synth.textfile import read_text_file

    return read_text_file(path, "rule file")


def parameter_names() -> tuple[str, ...]:
    """The parameters rules may name: the active articulator table's (``articulators.txt``)."""
    from rules.articulators import load_articulator_table

    return load_articulator_table().names


# --------------------------------------------------------------------------------------------------
# Tokens and positions


@dataclass(frozen=True)
class Token:
    text: str
    line: int
    column: int
    """1-based column of the token's first character."""


@dataclass(frozen=True)
class RuleRef:
    """Where a rule is written: ``file:line`` and its optional name."""

    file: str
    line: int
    name: str = ""

    def __str__(self) -> str:
        return f"{self.file}:{self.line}" + (f" ({self.name})" if self.name else "")


class _Source:
    """One rule file being parsed: its name for messages and its lines as token lists."""

    def __init__(self, path: Path, text: str):
        self.path = path
        self.short = path.name
        self.lines: list[tuple[int, str, list[Token]]] = []
        for number, raw in enumerate(text.splitlines(), start=1):
            tokens = self._tokenise(raw, number)
            if tokens:
                self.lines.append((number, raw, tokens))
        self.last_line = max(1, len(text.splitlines()))

    def error(self, where: Token | int, expected: str) -> IntraoralError:
        if isinstance(where, Token):
            return IntraoralError(f"{self.path}:{where.line}:{where.column}: {expected}")
        return IntraoralError(f"{self.path}:{where}:1: {expected}")

    def ref(self, line: int, name: str = "") -> RuleRef:
        return RuleRef(self.short, line, name)

    def _tokenise(self, raw: str, number: int) -> list[Token]:
        tokens: list[Token] = []
        i, n = 0, len(raw)
        while i < n:
            ch = raw[i]
            if ch.isspace():
                i += 1
            elif ch == "#":
                break
            elif ch == "[":
                close = raw.find("]", i)
                if close < 0:
                    raise IntraoralError(f"{self.path}:{number}:{i + 1}: expected ']' closing the feature bundle")
                tokens.append(Token(raw[i:close + 1], number, i + 1))
                i = close + 1
            else:
                j = i
                while j < n and not raw[j].isspace() and raw[j] not in "#[":
                    j += 1
                tokens.append(Token(raw[i:j], number, i + 1))
                i = j
        return tokens


# --------------------------------------------------------------------------------------------------
# Phones in context: what rules match against


@dataclass
class Slot:
    """One phone (or pause) of an utterance with everything a rule condition can ask about."""

    symbol: str
    feats: frozenset
    stress: int | None = None
    accent: int | None = None
    in_syllable: str | None = None
    """``onset``, ``nucleus`` or ``coda``."""
    syllable_in_word: tuple[int, int] | None = None
    """(index, count) of the phone's syllable within its word."""
    phrase_position: tuple[bool, bool] = (False, False)
    """(first syllable of its phrase, last syllable of its phrase)."""
    cluster: bool = False
    """A consonant next to another consonant in the same word."""

    @property
    def base(self) -> str:
        return self.symbol if self.symbol == PAUSE else base_symbol(self.symbol)


@lru_cache(maxsize=None)
def phone_features(symbol: str) -> frozenset:
    """The feature words of ``symbol`` (columns of rules/phones.txt, ``-`` left out)."""
    if symbol == PAUSE:
        return frozenset({"pause"})
    f = features(symbol)
    values = (f.phone_class, f.place, f.manner, f.voicing, f.rounding, f.height, f.backness, f.length)
    return frozenset(v for v in values if v != "-")


@lru_cache(maxsize=1)
def feature_vocabulary() -> frozenset:
    """Every feature word a bundle may use."""
    words = set(PSEUDO_FEATURES)
    for symbol in phone_table():
        words |= phone_features(symbol)
    words |= {"long", "short"}
    return frozenset(words)


@dataclass(frozen=True)
class Element:
    """One selector or context element: phones, a feature bundle, any phone, or a boundary."""

    kind: str
    """``phones``, ``bundle``, ``any``, ``word`` (``|``) or ``phrase`` (``||``)."""
    text: str
    phones: frozenset = frozenset()
    required: frozenset = frozenset()
    forbidden: frozenset = frozenset()

    def matches(self, slot: Slot) -> bool:
        if self.kind == "any":
            return slot.symbol != PAUSE
        if self.kind == "phones":
            return slot.symbol in self.phones or (slot.symbol != PAUSE and slot.base in self.phones
                                                  and slot.symbol != slot.base
                                                  and not features(slot.symbol).is_vowel)
        if self.kind == "bundle":
            feats = slot.feats
            if slot.stress is not None:
                feats = feats | {"stressed" if slot.stress > 0 else "unstressed"}
            return self.required <= feats and not (self.forbidden & feats)
        return False


def _parse_element(src: _Source, tok: Token, allow_pause: bool, allow_boundary: bool) -> Element:
    text = tok.text
    if allow_boundary and text == WORD_BOUNDARY:
        return Element("word", text)
    if allow_boundary and text == PHRASE_BOUNDARY:
        return Element("phrase", text)
    if text == "*":
        return Element("any", text)
    if text.startswith("["):
        words = text[1:-1].split()
        if not words:
            raise src.error(tok, "expected feature words inside [ ]")
        required, forbidden = set(), set()
        vocab = feature_vocabulary()
        for word in words:
            negated = word.startswith("!")
            name = word[1:] if negated else word
            if name not in vocab:
                raise src.error(tok, f"unknown feature {name!r}; expected one of {', '.join(sorted(vocab))}")
            (forbidden if negated else required).add(name)
        return Element("bundle", text, required=frozenset(required), forbidden=frozenset(forbidden))
    phones = set()
    column = tok.column
    for part in text.split(","):
        if part == PAUSE and allow_pause:
            phones.add(PAUSE)
        elif not part or not is_phone(part):
            raise IntraoralError(f"{src.path}:{tok.line}:{column}: unknown phone {part!r}; expected a phone "
                                 "of rules/phones.txt, a [feature bundle], or *"
                                 + (", | or ||" if allow_boundary else ""))
        else:
            phones.add(part)
        column += len(part) + 1
    return Element("phones", text, phones=frozenset(phones))


@dataclass(frozen=True)
class Condition:
    key: str
    values: frozenset

    def holds(self, slot: Slot) -> bool:
        key, values = self.key, self.values
        if slot.symbol == PAUSE:
            return False
        if key == "stress":
            if slot.stress is None:
                return False
            return (str(slot.stress) in values or ("stressed" in values and slot.stress > 0)
                    or ("unstressed" in values and slot.stress == 0))
        if key == "accent":
            return ("none" if slot.accent is None else str(slot.accent)) in values
        if key == "in":
            return slot.in_syllable in values
        if key == "word":
            if slot.syllable_in_word is None:
                return False
            index, count = slot.syllable_in_word
            have = {"initial"} if index == 0 else set()
            if index == count - 1:
                have.add("final")
            else:
                have.add("nonfinal")
            if count == 1:
                have.add("mono")
            if 0 < index < count - 1:
                have.add("medial")
            return bool(have & values)
        if key == "phrase":
            first, last = slot.phrase_position
            have = ({"initial"} if first else set()) | ({"final"} if last else {"nonfinal"})
            return bool(have & values)
        if key == "cluster":
            return ("yes" if slot.cluster else "no") in values
        return False


def _parse_condition(src: _Source, tok: Token) -> Condition:
    key, _, value = tok.text.partition("=")
    if key not in CONDITIONS:
        raise src.error(tok, f"unknown condition {key!r}; expected one of {', '.join(CONDITIONS)}")
    values = value.split(",")
    for v in values:
        if v not in CONDITIONS[key]:
            raise src.error(tok, f"unknown value {v!r} for {key}=; expected one of {', '.join(CONDITIONS[key])}")
    return Condition(key, frozenset(values))


@dataclass(frozen=True)
class Header:
    """Selector, context and conditions of one rule."""

    selector: Element
    left: tuple[Element, ...] = ()
    right: tuple[Element, ...] = ()
    conditions: tuple[Condition, ...] = ()
    text: str = ""
    """The header as written (whitespace normalised): the identity used to detect duplicates."""

    @property
    def is_plain(self) -> bool:
        return not self.left and not self.right and not self.conditions

    def matches(self, stream: Sequence, position: int) -> bool:
        slot = stream[position]
        if not self.selector.matches(slot):
            return False
        if not all(c.holds(slot) for c in self.conditions):
            return False
        return (_match_side(self.left[::-1], stream, position, -1)
                and _match_side(self.right, stream, position, +1))


def _match_side(elements: Sequence[Element], stream: Sequence, position: int, step: int) -> bool:
    """Match context elements outward from ``position``: each element matches the next token.

    A phone element matches only the neighbouring phone in the same word (write ``|`` to reach across
    a word boundary: ``_ | [vowel]``); ``|`` matches a word boundary, a pause or an utterance edge;
    ``||`` only a pause or an utterance edge.
    """
    i = position + step
    n = len(stream)
    for element in elements:
        if element.kind in ("word", "phrase"):
            if not (0 <= i < n) or _is_phrase_boundary(stream[i]):
                i += step  # utterance edges and pauses are phrase boundaries (and word boundaries)
                continue
            if stream[i] == WORD_BOUNDARY and element.kind == "word":
                i += step
                continue
            return False
        if not (0 <= i < n) or stream[i] == WORD_BOUNDARY or _is_phrase_boundary(stream[i]) \
                or not element.matches(stream[i]):
            return False
        i += step
    return True


def _is_phrase_boundary(token) -> bool:
    return token == PHRASE_BOUNDARY or (isinstance(token, Slot) and token.symbol == PAUSE)


def _parse_header(src: _Source, tokens: list[Token], start: int, stop_words: Iterable[str],
                  allow_pause: bool) -> tuple[Header, int]:
    """Parse ``SELECTOR [/ LEFT _ RIGHT] {key=value}`` from ``tokens[start:]``; return it and the next index."""
    stop = set(stop_words)
    if start >= len(tokens):
        raise src.error(tokens[-1], "expected a phone selector (a phone, phones joined by commas, "
                                    "a [feature bundle] or *) after it")
    selector = _parse_element(src, tokens[start], allow_pause, allow_boundary=False)
    i = start + 1
    left: list[Element] = []
    right: list[Element] = []
    if i < len(tokens) and tokens[i].text == "/":
        i += 1
        side = left
        seen_focus = False
        while i < len(tokens) and tokens[i].text not in stop and "=" not in tokens[i].text:
            tok = tokens[i]
            if tok.text == "_":
                if seen_focus:
                    raise src.error(tok, "expected only one _ (the phone's place) in the context")
                seen_focus = True
                side = right
            else:
                side.append(_parse_element(src, tok, allow_pause=False, allow_boundary=True))
            i += 1
        if not seen_focus:
            where = tokens[i] if i < len(tokens) else tokens[-1]
            raise src.error(where, "expected _ marking the phone's place in the context (LEFT _ RIGHT)")
    conditions: list[Condition] = []
    while i < len(tokens) and "=" in tokens[i].text and tokens[i].text not in stop:
        conditions.append(_parse_condition(src, tokens[i]))
        i += 1
    keys = [c.key for c in conditions]
    if len(set(keys)) != len(keys):
        raise src.error(tokens[i - 1], "expected each condition key at most once")
    text = " ".join(t.text for t in tokens[start:i])
    return Header(selector, tuple(left), tuple(right), tuple(conditions), text), i


def _number(src: _Source, tok: Token | None, what: str, low: float, high: float, after: Token) -> float:
    from synth.textfile import finite_number

    if tok is None:
        raise IntraoralError(f"{src.path}:{after.line}:{after.column + len(after.text) + 1}: expected {what}")
    value = finite_number(tok.text, f"{src.path}:{tok.line}:{tok.column}", what)
    if not (low <= value <= high):
        raise src.error(tok, f"value {tok.text} out of range: expected {what} in [{low:g}, {high:g}]")
    return value


def _at(tokens: list[Token], i: int) -> Token | None:
    return tokens[i] if i < len(tokens) else None


def _expect_end(src: _Source, tokens: list[Token], i: int) -> None:
    if i < len(tokens):
        raise src.error(tokens[i], f"expected the end of the line, found {tokens[i].text!r}")


def _expect_word(src: _Source, tokens: list[Token], i: int, word: str) -> int:
    tok = _at(tokens, i)
    if tok is None or tok.text != word:
        where = tok or tokens[-1]
        found = f", found {tok.text!r}" if tok else ""
        if tok is None:
            raise IntraoralError(f"{src.path}:{where.line}:{where.column + len(where.text) + 1}: expected {word!r}")
        raise src.error(where, f"expected {word!r}{found}")
    return i + 1


class _Index:
    """Rules indexed by the base phone symbols their selector can match (fast lookup per phone)."""

    def __init__(self, items: list):
        self.items = items
        self._by_symbol: dict[str, list] = {}
        self._free: dict[str, bool] = {}

    def context_free(self, symbol: str) -> bool:
        """True when no candidate rule for ``symbol`` looks beyond the phone symbol itself."""
        free = self._free.get(symbol)
        if free is None:
            free = all(item.header.is_plain and (item.header.selector.kind != "bundle" or not (
                (item.header.selector.required | item.header.selector.forbidden) & {"stressed", "unstressed"}))
                for item in self.candidates(symbol))
            self._free[symbol] = free
        return free

    def candidates(self, symbol: str) -> list:
        found = self._by_symbol.get(symbol)
        if found is None:
            probe = Slot(symbol, phone_features(symbol) if symbol == PAUSE or is_phone(symbol) else frozenset())
            found = []
            for item in self.items:
                sel = item.header.selector
                if sel.kind == "bundle":
                    # stress pseudo-features depend on the slot: keep, decide when matching
                    req = sel.required - {"stressed", "unstressed"}
                    if req <= probe.feats and not (sel.forbidden - {"stressed", "unstressed"}) & probe.feats:
                        found.append(item)
                elif sel.matches(probe):
                    found.append(item)
            self._by_symbol[symbol] = found
        return found


# --------------------------------------------------------------------------------------------------
# targets.rules


@dataclass(frozen=True)
class Target:
    """One phone's target for one parameter: onset value, offset value (== onset when not given),
    coarticulation resistance 0..1, and the rule it comes from. ``onset is None``: unspecified."""

    onset: float | None
    offset: float | None
    resistance: float
    ref: RuleRef
    offset_given: bool = False


@dataclass
class TargetBlock:
    header: Header
    ref: RuleRef
    targets: dict[str, Target] = field(default_factory=dict)


@dataclass
class TargetRules:
    """The parsed ``targets.rules``: blocks in file order."""

    path: Path
    blocks: list[TargetBlock]

    def __post_init__(self):
        self._index = _Index(self.blocks)
        self._plain_cache: dict[str, dict[str, Target]] = {}

    def resolve(self, stream: Sequence, position: int) -> dict[str, Target]:
        """Targets per parameter for the phone at ``stream[position]`` (missing key: unspecified)."""
        slot = stream[position]
        candidates = self._index.candidates(slot.symbol)
        if self._index.context_free(slot.symbol):
            cached = self._plain_cache.get(slot.symbol)
            if cached is None:
                cached = {}
                for block in candidates:
                    if block.header.selector.matches(slot):
                        cached.update(block.targets)
                self._plain_cache[slot.symbol] = cached
            return cached
        result: dict[str, Target] = {}
        for block in candidates:
            if block.header.matches(stream, position):
                result.update(block.targets)
        return result


def parse_target_rules(path: Path, text: str, names=None) -> TargetRules:
    """Parse the text of a target rule file (see rules/README.md); ``names``: the parameters it may
    name (default: the shipped articulator table's)."""
    src = _Source(path, text)
    names = tuple(names) if names is not None else parameter_names()
    blocks: list[TargetBlock] = []
    seen_headers: dict[str, int] = {}
    current: TargetBlock | None = None
    for number, _raw, tokens in src.lines:
        head = tokens[0]
        if head.text == "phone":
            header, i = _parse_header(src, tokens, 1, ("as",), allow_pause=True)
            name = ""
            if i < len(tokens) and tokens[i].text == "as":
                if i + 1 >= len(tokens):
                    raise src.error(tokens[i], "expected a rule name after 'as'")
                name = tokens[i + 1].text
                i += 2
            _expect_end(src, tokens, i)
            if header.text in seen_headers:
                raise src.error(head, f"duplicate rule: a block 'phone {header.text}' is already at line "
                                      f"{seen_headers[header.text]}")
            seen_headers[header.text] = number
            current = TargetBlock(header, src.ref(number, name))
            blocks.append(current)
            continue
        if head.text in names:
            if current is None:
                raise src.error(head, "expected a 'phone SELECTOR' line before parameter lines")
            if head.text in current.targets:
                raise src.error(head, f"duplicate rule: {head.text} is already given for 'phone "
                                      f"{current.header.text}' at line {current.targets[head.text].ref.line}")
            current.targets[head.text] = _parse_target_line(src, tokens, current.ref.name)
            continue
        if head.text[:2].isupper() or re.fullmatch(r"[A-Z]{2,}", head.text):
            raise src.error(head, f"unknown parameter {head.text!r}; expected one of {' '.join(names)}")
        raise src.error(head, f"expected 'phone SELECTOR' or a parameter line ({' '.join(names)}), "
                              f"found {head.text!r}")
    table = phone_table()
    plain = {b.header.selector.text for b in blocks if b.header.is_plain}
    covered = set()
    for b in blocks:
        if b.header.is_plain and b.header.selector.kind == "phones":
            covered |= set(b.header.selector.phones)
    missing = [p for p in table if p not in covered]
    if missing and "*" not in plain:
        raise src.error(src.last_line, f"expected a 'phone' block for every phone of the set; missing: "
                                       f"{' '.join(missing)}")
    return TargetRules(path, blocks)


def _parse_target_line(src: _Source, tokens: list[Token], block_name: str) -> Target:
    head = tokens[0]
    ref = src.ref(head.line, block_name)
    tok = _at(tokens, 1)
    if tok is not None and tok.text == "unspecified":
        _expect_end(src, tokens, 2)
        return Target(None, None, 0.0, ref)
    what = f"a target value (activation in [{-TARGET_LIMIT:g}, {TARGET_LIMIT:g}]) or 'unspecified'"
    onset = _number(src, tok, what, -TARGET_LIMIT, TARGET_LIMIT, head)
    i = 2
    offset, offset_given = onset, False
    if _at(tokens, i) is not None and tokens[i].text == "->":
        offset = _number(src, _at(tokens, i + 1), "an offset value after '->'", -TARGET_LIMIT, TARGET_LIMIT,
                         tokens[i])
        offset_given = True
        i += 2
    resistance = 1.0
    if _at(tokens, i) is not None:
        if tokens[i].text != "resist":
            raise src.error(tokens[i], f"expected '-> OFFSET', 'resist R' or the end of the line, "
                                       f"found {tokens[i].text!r}")
        resistance = _number(src, _at(tokens, i + 1), "a coarticulation resistance", 0.0, 1.0, tokens[i])
        i += 2
    _expect_end(src, tokens, i)
    return Target(onset, offset, resistance, ref, offset_given)


# --------------------------------------------------------------------------------------------------
# lags.rules


@dataclass(frozen=True)
class LagRule:
    header: Header
    parameter: str
    onset_ms: float
    offset_ms: float
    ref: RuleRef


@dataclass(frozen=True)
class ReachRule:
    header: Header
    onset: float
    offset: float
    ref: RuleRef


@dataclass
class LagRules:
    """The parsed ``lags.rules``: per-parameter lags and where in a phone its targets are reached."""

    path: Path
    lags: list[LagRule]
    reaches: list[ReachRule]

    def __post_init__(self):
        self._lag_index = _Index(self.lags)
        self._reach_index = _Index(self.reaches)
        self._lag_cache: dict[str, dict[str, LagRule]] = {}
        self._reach_cache: dict[str, ReachRule | None] = {}

    def lags_for(self, stream: Sequence, position: int) -> dict[str, LagRule]:
        """The matching lag rule per parameter (last in the file wins; missing: no lag)."""
        slot = stream[position]
        free = self._lag_index.context_free(slot.symbol)
        if free and slot.symbol in self._lag_cache:
            return self._lag_cache[slot.symbol]
        result: dict[str, LagRule] = {}
        for rule in self._lag_index.candidates(slot.symbol):
            if rule.header.matches(stream, position):
                result[rule.parameter] = rule
        if free:
            self._lag_cache[slot.symbol] = result
        return result

    def reach_for(self, stream: Sequence, position: int) -> ReachRule | None:
        """Where in the phone its onset and offset targets are reached (last match wins)."""
        slot = stream[position]
        free = self._reach_index.context_free(slot.symbol)
        if free and slot.symbol in self._reach_cache:
            return self._reach_cache[slot.symbol]
        found = None
        for rule in self._reach_index.candidates(slot.symbol):
            if rule.header.matches(stream, position):
                found = rule
        if free:
            self._reach_cache[slot.symbol] = found
        return found


def parse_lag_rules(path: Path, text: str, names=None) -> LagRules:
    """Parse the text of a lag rule file (see rules/README.md); ``names`` as for targets."""
    src = _Source(path, text)
    names = tuple(names) if names is not None else parameter_names()
    lags: list[LagRule] = []
    reaches: list[ReachRule] = []
    seen: dict[tuple, int] = {}
    for number, _raw, tokens in src.lines:
        head = tokens[0]
        if head.text == "lag":
            header, i = _parse_header(src, tokens, 1, names, allow_pause=True)
            tok = _at(tokens, i)
            if tok is None:
                raise src.error(tokens[-1], f"expected a parameter ({' '.join(names)}) after the selector")
            if tok.text not in names:
                raise src.error(tok, f"unknown parameter {tok.text!r}; expected one of {' '.join(names)}")
            key = ("lag", header.text, tok.text)
            if key in seen:
                raise src.error(head, f"duplicate rule: lag {header.text} {tok.text} is already at line {seen[key]}")
            seen[key] = number
            i = _expect_word(src, tokens, i + 1, "onset")
            onset = _number(src, _at(tokens, i), "an onset lag in ms", -LAG_LIMIT_MS, LAG_LIMIT_MS, tokens[i - 1])
            i = _expect_word(src, tokens, i + 1, "offset")
            offset = _number(src, _at(tokens, i), "an offset lag in ms", -LAG_LIMIT_MS, LAG_LIMIT_MS,
                             tokens[i - 1])
            _expect_end(src, tokens, i + 1)
            lags.append(LagRule(header, tok.text, onset, offset, src.ref(number)))
        elif head.text == "reach":
            header, i = _parse_header(src, tokens, 1, ("onset",), allow_pause=True)
            key = ("reach", header.text)
            if key in seen:
                raise src.error(head, f"duplicate rule: reach {header.text} is already at line {seen[key]}")
            seen[key] = number
            i = _expect_word(src, tokens, i, "onset")
            onset = _number(src, _at(tokens, i), "the fraction of the phone at which its onset target is reached",
                            0.0, 0.5, tokens[i - 1])
            i = _expect_word(src, tokens, i + 1, "offset")
            offset = _number(src, _at(tokens, i), "the fraction of the phone before its end at which its "
                             "offset target is reached", 0.0, 0.5, tokens[i - 1])
            _expect_end(src, tokens, i + 1)
            reaches.append(ReachRule(header, onset, offset, src.ref(number)))
        else:
            raise src.error(head, f"expected 'lag' or 'reach' at the start of the line, found {head.text!r}")
    return LagRules(path, lags, reaches)


# --------------------------------------------------------------------------------------------------
# durations.rules


@dataclass(frozen=True)
class InherentRule:
    header: Header
    inherent_ms: float
    minimum_ms: float
    ref: RuleRef


@dataclass(frozen=True)
class FactorRule:
    header: Header
    factor: float
    ref: RuleRef


PAUSE_KINDS = ("phrase", "sentence", "edge")


@dataclass
class DurationRules:
    """The parsed ``durations.rules``: inherent/minimum durations, context factors and pauses."""

    path: Path
    inherent: list[InherentRule]
    factors: list[FactorRule]
    pauses_ms: dict[str, float]
    pause_refs: dict[str, RuleRef]

    def __post_init__(self):
        self._inherent_index = _Index(self.inherent)
        self._factor_index = _Index(self.factors)

    def inherent_for(self, stream: Sequence, position: int) -> InherentRule:
        slot = stream[position]
        found = None
        for rule in self._inherent_index.candidates(slot.symbol):
            if rule.header.matches(stream, position):
                found = rule
        if found is None:
            raise IntraoralError(f"{self.path}: no inherent duration rule matches phone {slot.symbol!r}")
        return found

    def factors_for(self, stream: Sequence, position: int) -> list[FactorRule]:
        return [r for r in self._factor_index.candidates(stream[position].symbol)
                if r.header.matches(stream, position)]


def parse_duration_rules(path: Path, text: str) -> DurationRules:
    """Parse the text of a duration rule file (see rules/README.md)."""
    src = _Source(path, text)
    inherent: list[InherentRule] = []
    factors: list[FactorRule] = []
    pauses: dict[str, float] = {}
    pause_refs: dict[str, RuleRef] = {}
    seen: dict[tuple, int] = {}
    for number, _raw, tokens in src.lines:
        head = tokens[0]
        if head.text == "inherent":
            header, i = _parse_header(src, tokens, 1, (), allow_pause=False)
            key = ("inherent", header.text)
            if key in seen:
                raise src.error(head, f"duplicate rule: inherent {header.text} is already at line {seen[key]}")
            seen[key] = number
            inh = _number(src, _at(tokens, i), "an inherent duration in ms", 1.0, DURATION_LIMIT_MS, tokens[i - 1])
            low = _number(src, _at(tokens, i + 1), "a minimum duration in ms", 1.0, DURATION_LIMIT_MS, tokens[i])
            if low > inh:
                raise src.error(tokens[i + 1], f"value {tokens[i + 1].text} out of range: expected a minimum "
                                               f"duration not above the inherent {tokens[i].text} ms")
            _expect_end(src, tokens, i + 2)
            inherent.append(InherentRule(header, inh, low, src.ref(number)))
        elif head.text == "rule":
            name_tok = _at(tokens, 1)
            if name_tok is None or not re.fullmatch(r"[\w\-.]+", name_tok.text):
                raise src.error(name_tok or head, "expected a rule name (letters, digits, - _ .) after 'rule'")
            key = ("rule", name_tok.text)
            if key in seen:
                raise src.error(name_tok, f"duplicate rule: a rule named {name_tok.text!r} is already at line "
                                          f"{seen[key]}")
            header, i = _parse_header(src, tokens, 2, ("factor",), allow_pause=False)
            hkey = ("rule-header", header.text)
            if hkey in seen:
                raise src.error(tokens[2], f"duplicate rule: the same selector, context and conditions are "
                                           f"already at line {seen[hkey]}")
            seen[key] = seen[hkey] = number
            i = _expect_word(src, tokens, i, "factor")
            factor = _number(src, _at(tokens, i), "a duration factor", 0.01, FACTOR_LIMIT, tokens[i - 1])
            _expect_end(src, tokens, i + 1)
            factors.append(FactorRule(header, factor, src.ref(number, name_tok.text)))
        elif head.text == "pause":
            kind = _at(tokens, 1)
            if kind is None or kind.text not in PAUSE_KINDS:
                raise src.error(kind or head, f"expected a pause kind ({', '.join(PAUSE_KINDS)}) after 'pause'")
            if kind.text in pauses:
                raise src.error(kind, f"duplicate rule: pause {kind.text} is already at line "
                                      f"{pause_refs[kind.text].line}")
            pauses[kind.text] = _number(src, _at(tokens, 2), "a pause duration in ms", 0.0, DURATION_LIMIT_MS, kind)
            pause_refs[kind.text] = src.ref(number, f"pause {kind.text}")
            _expect_end(src, tokens, 3)
        else:
            raise src.error(head, f"expected 'inherent', 'rule' or 'pause' at the start of the line, "
                                  f"found {head.text!r}")
    rules = DurationRules(path, inherent, factors, pauses, pause_refs)
    missing = []
    for symbol in phone_table():
        stream = [Slot(symbol, phone_features(symbol), stress=1)]
        if not any(r.header.selector.matches(stream[0]) for r in inherent):
            missing.append(symbol)
    if missing:
        raise src.error(src.last_line, f"expected an inherent duration for every phone; missing: {' '.join(missing)}")
    for kind in PAUSE_KINDS:
        if kind not in pauses:
            raise src.error(src.last_line, f"expected a 'pause {kind} MS' line")
    return rules


# --------------------------------------------------------------------------------------------------
# Loading one file (a whole folder: rules.ruleset.RuleSet.load)


def _cached(parse, name: str, path: str | os.PathLike | None):
    resolved = Path(path) if path is not None else rule_file(name)
    try:
        stat = resolved.stat()
    except OSError as exc:
        raise IntraoralError(f"{resolved}: cannot read rule file: {exc.strerror}") from None
    # the parameter names rules may use come from the articulator table: a new table re-parses
    return _parse_cached(parse, str(resolved), (stat.st_ino, stat.st_mtime_ns, stat.st_ctime_ns, stat.st_size,
                                                parameter_names()))


@lru_cache(maxsize=32)
def _parse_cached(parse, path: str, _version: tuple):
    return parse(Path(path), _read(Path(path)))


def load_target_rules(path: str | os.PathLike | None = None) -> TargetRules:
    """Parse a ``targets.rules`` (default: the shipped file); cached until edited."""
    return _cached(parse_target_rules, "targets.rules", path)


def load_lag_rules(path: str | os.PathLike | None = None) -> LagRules:
    """Parse a ``lags.rules`` (default: the shipped file); cached until edited."""
    return _cached(parse_lag_rules, "lags.rules", path)


def load_duration_rules(path: str | os.PathLike | None = None) -> DurationRules:
    """Parse a ``durations.rules`` (default: the shipped file); cached until edited."""
    return _cached(parse_duration_rules, "durations.rules", path)


# --------------------------------------------------------------------------------------------------
# Target table for tuning (the EPG fitter): read, vary in memory, rewrite a file


def _target_rules(rules) -> TargetRules:
    """The TargetRules of ``rules``: a RuleSet, TargetRules, a file path, or ``None`` (shipped)."""
    if isinstance(rules, TargetRules):
        return rules
    if rules is None or not isinstance(rules, (str, os.PathLike)):
        from rules.ruleset import resolve

        return resolve(rules).targets
    return load_target_rules(rules)


def target_table(rules=None) -> dict[str, dict[str, tuple[float, float | None]]]:
    """The current per-phone targets of the plain (context-free) blocks of a ``targets.rules``.

    ``rules``: a :class:`rules.ruleset.RuleSet`, :class:`TargetRules`, a file path, or ``None``
    (shipped). Returns ``{phone: {parameter: (onset, offset_or_None)}}``; ``offset`` is ``None``
    when the rule gives one value; unspecified parameters are left out. Context blocks (``phone ɕ /
    ʊ _``) are not included. Same shape as :func:`rewrite_targets` and
    :meth:`rules.ruleset.RuleSet.with_targets` take.
    """
    rules = _target_rules(rules)
    table: dict[str, dict[str, tuple[float, float | None]]] = {}
    for block in rules.blocks:
        if not block.header.is_plain or block.header.selector.kind != "phones":
            continue
        for phone in sorted(block.header.selector.phones):
            entry = table.setdefault(phone, {})
            for parameter, target in block.targets.items():
                if target.onset is None:
                    entry.pop(parameter, None)
                else:
                    entry[parameter] = (target.onset, target.offset if target.offset_given else None)
    return table


def _own_block(rules: TargetRules, phone: str) -> TargetBlock | None:
    return next((b for b in rules.blocks if b.header.is_plain and b.header.selector.kind == "phones"
                 and b.header.selector.phones == frozenset({phone})), None)


def _shared_blocks(rules: TargetRules, phone: str) -> list[TargetBlock]:
    return [b for b in rules.blocks if b.header.is_plain and b.header.selector.kind == "phones"
            and phone in b.header.selector.phones]


def targets_with_changes(rules: TargetRules, changes) -> TargetRules:
    """New TargetRules with ``changes`` ``{phone: {parameter: (onset, offset_or_None)}}`` applied,
    as :func:`rewrite_targets` would write them (same values, same blocks), without any file.

    A phone's own plain block gets the new values (resistance kept), and so does a context block
    written ``... as NAME`` whose name is the key; a phone that shares a block (``phone p,b,m``)
    gets its own block right after the group's last one (resistances inherited).
    """
    blocks = [TargetBlock(b.header, b.ref, dict(b.targets)) for b in rules.blocks]
    copy = TargetRules(rules.path, blocks)
    for phone, params in changes.items():
        block = _own_block(copy, phone) or next((b for b in copy.blocks if b.ref.name == phone), None)
        if block is None:
            group = _shared_blocks(copy, phone)
            if not group:
                raise IntraoralError(f"{rules.path}: no block 'phone {phone}' to vary")
            parent = group[-1]
            element = Element("phones", phone, phones=frozenset({phone}))
            block = TargetBlock(Header(element, text=phone), RuleRef(parent.ref.file, parent.ref.line, "tuned"))
            blocks.insert(blocks.index(parent) + 1, block)
            inherited = parent.targets
        else:
            inherited = block.targets
        for parameter, values in params.items():
            _checked_values(rules.path, phone, parameter, values)
            onset, offset = float(values[0]), None if values[1] is None else float(values[1])
            old = inherited.get(parameter)
            resistance = old.resistance if old is not None and old.onset is not None else 1.0
            ref = old.ref if old is not None and block.targets is inherited else block.ref
            block.targets[parameter] = Target(onset, onset if offset is None else offset, resistance, ref,
                                              offset is not None)
    return TargetRules(rules.path, blocks)


def _format_value(value: float) -> str:
    text = f"{value:.2f}"
    if float(text) != round(value, 4):
        text = f"{value:.4f}".rstrip("0")
    return text


def rewrite_targets(path: str | os.PathLike | None,
                    changes: dict[str, dict[str, tuple[float, float | None]]]) -> None:
    """Rewrite target values in a target rule file in place, keeping comments and layout.

    ``changes`` is ``{phone: {parameter: (onset, offset_or_None)}}``; each phone must have a plain
    block ``phone SYMBOL`` (a block listing only that phone), or the key is the name of a block
    written ``... as NAME``. An existing parameter line keeps its
    resistance and comment; a missing one is added after the block's last parameter line.
    ``path=None`` rewrites the shipped file. The result is re-parsed before it replaces the file
    (temporary file + rename), so a bad value leaves the file untouched.
    """
    target_path = Path(path) if path is not None else rule_file("targets.rules")
    _write_target_text(target_path, _rewritten_target_text(target_path, changes))


def target_file_to_write(rules=None) -> Path:
    """The file a tuner's ``--write`` writes (``fit epg``, ``fit formants``): ``targets.rules`` in the
    ``--rules`` folder of ``rules`` (a RuleSet), whether the folder has one or not (without one it
    is made from the shipped file and the tuned rows), else the shipped ``rules/targets.rules``
    (``rules`` ``None`` or the shipped RuleSet)."""
    from rules.ruleset import resolve

    rules = resolve(rules)
    return rules.folder / "targets.rules" if rules.folder is not None else rules.paths["targets.rules"]


def write_tuned_targets(changes: dict[str, dict[str, tuple[float, float | None]]], rules=None) -> Path:
    """Write ``changes`` (as :func:`rewrite_targets` takes them) into :func:`target_file_to_write` of
    ``rules`` (a RuleSet; ``None``: shipped) in one step, and return that file.

    The new text is the ``targets.rules`` the rules were read from (a ``--rules`` folder's own, or
    the shipped one when the folder has none) with only the values of the changed parameter lines
    replaced (comments, resistances, layout and every other line stay byte for byte), checked
    against the rules' articulator table, then written to a temporary file beside the destination
    and renamed onto it: an interrupted or failed run leaves the old file (or none), never a
    half-written one, and the shipped file is never touched when ``rules`` has a folder."""
    from rules.ruleset import resolve

    rules = resolve(rules)
    destination = target_file_to_write(rules)
    names = rules.articulators.names if rules.articulators is not None else None
    _write_target_text(destination, _rewritten_target_text(rules.paths["targets.rules"], changes, names))
    return destination


def _write_target_text(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` atomically and forget every parse of the old file."""
    from rules.ruleset import forget_default_rules
    from synth.atomic import write_text_atomic

    write_text_atomic(path, text)
    _parse_cached.cache_clear()  # even within one timestamp tick, the next load sees the new values
    forget_default_rules()


def _rewritten_target_text(source: Path, changes: dict[str, dict[str, tuple[float, float | None]]],
                           names=None) -> str:
    """The text of the target rule file ``source`` with ``changes`` applied (see
    :func:`rewrite_targets`), parsed again (``names``: the parameters it may name) so that a bad
    value raises :class:`IntraoralError` naming ``source`` before anything is written."""
    text = _read(source)
    rules = parse_target_rules(source, text, names)
    lines = text.split("\n")
    inserts: dict[int, list[str]] = {}
    for phone, params in changes.items():
        block = next((b for b in rules.blocks if b.header.is_plain and b.header.selector.kind == "phones"
                      and b.header.selector.phones == frozenset({phone})), None)
        if block is None:       # a context block written `... as NAME` is rewritten by its name
            block = next((b for b in rules.blocks if b.ref.name == phone), None)
        if block is None:
            group = [b for b in rules.blocks if b.header.is_plain and b.header.selector.kind == "phones"
                     and phone in b.header.selector.phones]
            if not group:
                raise IntraoralError(f"{source}: no block 'phone {phone}' to rewrite")
            # the phone shares a block (phone p,b,m): add its own block after it, which overrides it
            after = _block_end(rules, group[-1], len(lines))
            new_lines = [f"phone {phone}              # tuned: refines 'phone {group[-1].header.text}' above"]
            for parameter, values in params.items():
                value_text = _checked_values(source, phone, parameter, values, names)
                line = f"  {parameter}  {'' if value_text.startswith('-') else ' '}{value_text}"
                inherited = group[-1].targets.get(parameter)
                if inherited is not None and inherited.onset is not None and inherited.resistance != 1.0:
                    line = f"{line:<21}resist {inherited.resistance:.2f}"
                new_lines.append(line)
            inserts.setdefault(after, []).extend(new_lines)
            continue
        for parameter, values in params.items():
            new_values = _checked_values(source, phone, parameter, values, names)
            target = block.targets.get(parameter)
            if target is not None and _line_gives(target, values):
                continue        # the value did not move: its text (0.710, not 0.71) stays as it was
            if target is not None:
                index = target.ref.line - 1
                lines[index] = _replace_values(lines[index], parameter, new_values)
            else:
                last = max([t.ref.line for t in block.targets.values()] + [block.ref.line])
                indent = "  "
                if block.targets:
                    sample = lines[max(t.ref.line for t in block.targets.values()) - 1]
                    indent = sample[: len(sample) - len(sample.lstrip())]
                sign_pad = "" if new_values.startswith("-") else " "
                inserts.setdefault(last, []).append(f"{indent}{parameter}  {sign_pad}{new_values}")
    for after in sorted(inserts, reverse=True):
        lines[after:after] = inserts[after]
    new_text = "\n".join(lines)
    parse_target_rules(source, new_text, names)
    return new_text


def _line_gives(target: Target, values) -> bool:
    """Whether the parsed parameter line ``target`` already gives ``(onset, offset_or_None)`` (an
    offset only where the line writes one)."""
    onset, offset = values
    written_offset = target.offset if target.offset_given else None
    return (target.onset is not None and target.onset == float(onset)
            and written_offset == (None if offset is None else float(offset)))


def _checked_values(path: Path, phone: str, parameter: str, values, names=None) -> str:
    """Validate ``(onset, offset_or_None)`` and format it as the rule file writes it (``names``: the
    parameters allowed, default the shipped articulator table's)."""
    names = tuple(names) if names is not None else parameter_names()
    if parameter not in names:
        raise IntraoralError(f"{path}: unknown parameter {parameter!r}; expected one of {' '.join(names)}")
    onset, offset = values
    for v in (onset, offset):
        if v is not None and not (-TARGET_LIMIT <= float(v) <= TARGET_LIMIT):
            raise IntraoralError(f"{path}: {phone} {parameter}: value {v} out of range "
                                 f"[{-TARGET_LIMIT:g}, {TARGET_LIMIT:g}]")
    return _format_value(float(onset)) + (f" -> {_format_value(float(offset))}" if offset is not None else "")


def _block_end(rules: TargetRules, block: TargetBlock, n_lines: int) -> int:
    """The 1-based line number of a block's last parameter line (or its header)."""
    return max([t.ref.line for t in block.targets.values()] + [block.ref.line])


def _replace_values(line: str, parameter: str, new_values: str) -> str:
    """Replace the value part (``ONSET [-> OFFSET]`` or ``unspecified``) of a parameter line."""
    match = re.match(r"(\s*" + parameter + r"\s+)(unspecified|[-+.\d]+(?:\s*->\s*[-+.\d]+)?)(.*)$", line,
                     flags=re.S)
    if match is None:  # pragma: no cover - parse succeeded, so the shape is known
        raise IntraoralError(f"cannot rewrite line {line!r}")
    head, old, rest = match.groups()
    replacement = new_values
    if rest.strip() and len(replacement) < len(old):
        replacement = replacement.ljust(len(old))
    elif rest and not rest[:1].isspace():
        replacement += " "
    return head + replacement + rest
