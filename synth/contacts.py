"""Contact classes: what each phone's tongue-palate contact must look like, and when (rules/contacts.rules).

A *class* is a list of tests on one EPG frame (8 x 8 grid, row 1 front .. row 8 back, column 1 the
speaker's left); a frame shows the class when every test holds. A *phone rule* gives a phone (in a
context, with the selector syntax of the other rule files) its class and the part of its interval
over which every frame must show it (``during A-B``: fractions of the phone's interval, ``at F``:
the frame nearest that fraction). Tests count *violations* per frame (0 = holds), so a tuner can
move towards the class as well as test it.

All tests work on every frame at once: ``contacts`` [shape=(n, 62)] bool -> [shape=(n,)] int.
:func:`check_timeline` applies the rules to a synthesised timeline; :func:`context_battery` and
:func:`run_battery` are the contexts of issue 13 (every consonant between each pair of the nine
long vowels, asymmetric /iCɑ/ /ɑCi/ /uCi/, clusters, normal and fast rate) in one batched run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from rules.loader import (Header, RuleRef, Token, _at, _expect_end, _Index, _number, _parse_header,
                          _Source)
from synth.errors import IntraoralError
from synth.tuning import ElectrodeLayout

N_ROWS = 8
N_COLUMNS = 8
LEFT_SIDE = (0, 1)
"""Columns 1-2 (0-based): the speaker's left margin of the palate."""
RIGHT_SIDE = (6, 7)
"""Columns 7-8: the right margin."""
CENTRE = (3, 4)
"""Columns 4-5: the midline."""

TESTS = ("closure", "no-closure", "seal", "groove", "contact", "no-contact", "lateral-channel", "sides")


# --------------------------------------------------------------------------------------------------
# Electrode grid


Grid = ElectrodeLayout
"""Where the 62 electrodes sit in the 8 x 8 grid (:class:`synth.tuning.ElectrodeLayout`)."""


def closed_rows(cells: np.ndarray, present: np.ndarray) -> np.ndarray:
    """[shape=(n, 8)] True where every electrode of the row is contacted (a complete closure)."""
    return (cells | ~present[None]).all(axis=2)


def complete_closure(cells: np.ndarray, present: np.ndarray) -> np.ndarray:
    """[shape=(n,)] True where some row is closed across the palate."""
    return closed_rows(cells, present).any(axis=1)


def _side_touched(cells: np.ndarray, side) -> np.ndarray:
    return cells[:, :, list(side)].any(axis=2)                          # (n, 8)


def central_channel_width(cells: np.ndarray, present: np.ndarray) -> np.ndarray:
    """[shape=(n, 8)] electrodes in the open run through the midline of each row (0 = the midline is
    closed: neither column 4 nor 5 is free). The run is counted over present electrodes only."""
    free = ~cells & present[None]
    n = cells.shape[0]
    # grow the run outwards from columns 4 and 5 while the next electrode is free
    centre_free = free[:, :, CENTRE[0]] | free[:, :, CENTRE[1]]
    left_run = np.zeros((n, N_ROWS), dtype=int)
    alive = free[:, :, CENTRE[0]].copy()
    for column in range(CENTRE[0], -1, -1):
        alive &= free[:, :, column]
        left_run += alive
    right_run = np.zeros((n, N_ROWS), dtype=int)
    alive = free[:, :, CENTRE[1]].copy()
    for column in range(CENTRE[1], N_COLUMNS):
        alive &= free[:, :, column]
        right_run += alive
    return np.where(centre_free, left_run + right_run, 0)


# --------------------------------------------------------------------------------------------------
# The tests


@dataclass(frozen=True)
class Test:
    """One test of a class: ``kind`` (see :data:`TESTS`), rows (1-based, inclusive), options."""

    kind: str
    rows: tuple[int, int]
    columns: tuple[int, int] = (1, 8)
    width: tuple[int, int] | None = None
    count: int = 1
    ref: RuleRef | None = None

    def violations(self, cells: np.ndarray, present: np.ndarray) -> np.ndarray:
        """[shape=(n,)] how far each frame is from passing (0 = passes)."""
        r0, r1 = self.rows[0] - 1, self.rows[1]
        c0, c1 = self.columns[0] - 1, self.columns[1]
        kind = self.kind
        if kind == "closure":        # some row of the range closed: the open electrodes of the best row
            open_count = (~cells & present[None])[:, r0:r1].sum(axis=2)
            return open_count.min(axis=1)
        if kind == "no-closure":     # no row of the range closed
            return closed_rows(cells, present)[:, r0:r1].sum(axis=1)
        if kind == "seal":           # both margins touched in every row of the range
            missing = (~_side_touched(cells, LEFT_SIDE)).astype(int) + (~_side_touched(cells, RIGHT_SIDE))
            return missing[:, r0:r1].sum(axis=1)
        if kind == "groove":         # the midline free in every row; the narrowest run within the width
            width = central_channel_width(cells, present)[:, r0:r1]
            closed = (width == 0).sum(axis=1)
            narrowest = width.min(axis=1)
            low, high = self.width if self.width is not None else (1, N_COLUMNS)
            outside = np.where(closed > 0, 0, np.maximum(low - narrowest, 0) + np.maximum(narrowest - high, 0))
            return closed + outside
        if kind == "contact":        # some electrode of the region contacted
            return (~cells[:, r0:r1, c0:c1].any(axis=(1, 2))).astype(int)
        if kind == "no-contact":     # no electrode of the region contacted
            return cells[:, r0:r1, c0:c1].sum(axis=(1, 2))
        if kind == "lateral-channel":  # in some row of the range one margin entirely free
            gap = ~_side_touched(cells, LEFT_SIDE) | ~_side_touched(cells, RIGHT_SIDE)
            return (~gap[:, r0:r1].any(axis=1)).astype(int)
        if kind == "sides":          # both margins touched in at least `count` rows of the range
            both = _side_touched(cells, LEFT_SIDE) & _side_touched(cells, RIGHT_SIDE)
            return np.maximum(self.count - both[:, r0:r1].sum(axis=1), 0)
        raise AssertionError(kind)

    def describe(self) -> str:
        rows = f"rows {self.rows[0]}-{self.rows[1]}" if self.rows[0] != self.rows[1] else f"row {self.rows[0]}"
        extra = ""
        if self.columns != (1, 8):
            extra += f" columns {self.columns[0]}-{self.columns[1]}"
        if self.width is not None:
            extra += f" width {self.width[0]}-{self.width[1]}"
        if self.kind == "sides":
            extra += f" at least {self.count}"
        return f"{self.kind} {rows}{extra}"


@dataclass(frozen=True)
class ContactClass:
    """A named list of tests; a frame shows the class when all of them pass."""

    name: str
    tests: tuple[Test, ...]
    ref: RuleRef

    def violations(self, cells: np.ndarray, present: np.ndarray) -> np.ndarray:
        """[shape=(n,)] summed violations of all tests (0 = the frame shows the class)."""
        total = np.zeros(cells.shape[0], dtype=int)
        for test in self.tests:
            total += test.violations(cells, present)
        return total

    def describe(self) -> str:
        return "; ".join(t.describe() for t in self.tests)


@dataclass(frozen=True)
class PhoneRule:
    """``phone SELECTOR [/ context] class NAME during A-B`` (or ``at F``)."""

    header: Header
    contact_class: ContactClass
    window: tuple[float, float]
    """Fractions of the phone's interval; equal ends mean the one frame nearest that fraction."""
    ref: RuleRef


@dataclass
class ContactRules:
    """The parsed ``contacts.rules``: classes by name and phone rules in file order."""

    path: Path
    classes: dict[str, ContactClass]
    rules: list[PhoneRule] = field(default_factory=list)

    def __post_init__(self):
        self._index = _Index(self.rules)
        self._plain: dict[str, PhoneRule | None] = {}

    def resolve(self, stream, position: int) -> PhoneRule | None:
        """The phone rule for ``stream[position]`` (the last matching one), or ``None``."""
        symbol = stream[position].symbol
        free = self._index.context_free(symbol)
        if free and symbol in self._plain:
            return self._plain[symbol]
        found = None
        for rule in self._index.candidates(symbol):
            if rule.header.matches(stream, position):
                found = rule
        if free:
            self._plain[symbol] = found
        return found

    def context_free(self, phone: str) -> PhoneRule | None:
        """The rule a phone gets without context (its plain ``phone`` lines), or ``None``."""
        from rules.loader import Slot, phone_features

        stream = ["||", Slot(phone, phone_features(phone)), "||"]
        found = None
        for rule in self.rules:
            if rule.header.is_plain and rule.header.selector.matches(stream[1]):
                found = rule
        return found


# --------------------------------------------------------------------------------------------------
# Parsing


def _row_range(src: _Source, tok: Token | None, after: Token, what: str = "rows") -> tuple[int, int]:
    if tok is None:
        raise IntraoralError(f"{src.path}:{after.line}:{after.column + len(after.text) + 1}: "
                             f"expected {what} as N or N-M (1-8)")
    low, sep, high = tok.text.partition("-")
    try:
        a = int(low)
        b = int(high) if sep else a
    except ValueError:
        raise src.error(tok, f"expected {what} as N or N-M (1-8), found {tok.text!r}") from None
    if not (1 <= a <= b <= 8):
        raise src.error(tok, f"{what} {tok.text} out of range: expected 1 <= N <= M <= 8")
    return a, b


def _parse_test(src: _Source, tokens: list[Token]) -> Test:
    head = tokens[0]
    if head.text not in TESTS:
        raise src.error(head, f"unknown test {head.text!r}; expected one of {', '.join(TESTS)} "
                              "(or 'class NAME' / 'phone ...')")
    i = 1
    tok = _at(tokens, i)
    if tok is None or tok.text not in ("rows", "row"):
        where = tok or head
        raise (src.error(tok, f"expected 'rows' after {head.text!r}") if tok else
               IntraoralError(f"{src.path}:{where.line}:{where.column + len(where.text) + 1}: expected 'rows'"))
    rows = _row_range(src, _at(tokens, i + 1), tok)
    i += 2
    columns, width, count = (1, 8), None, 1
    while i < len(tokens):
        tok = tokens[i]
        if tok.text == "columns" and head.text in ("contact", "no-contact"):
            columns = _row_range(src, _at(tokens, i + 1), tok, "columns")
        elif tok.text == "width" and head.text == "groove":
            width = _row_range(src, _at(tokens, i + 1), tok, "a width in electrodes")
        elif tok.text == "at-least" and head.text == "sides":
            count = int(_number(src, _at(tokens, i + 1), "a number of rows", 1, 8, tok))
        else:
            options = {"contact": "columns C-D", "no-contact": "columns C-D", "groove": "width A-B",
                       "sides": "at-least N"}.get(head.text)
            raise src.error(tok, f"unexpected {tok.text!r}" + (f"; expected {options} or the end of the line"
                                                               if options else "; expected the end of the line"))
        i += 2
    return Test(head.text, rows, columns, width, count, src.ref(head.line))


def _parse_window(src: _Source, tokens: list[Token], i: int) -> tuple[tuple[float, float], int]:
    tok = _at(tokens, i)
    if tok is None or tok.text not in ("during", "at"):
        where = tok or tokens[-1]
        if tok is None:
            raise IntraoralError(f"{src.path}:{where.line}:{where.column + len(where.text) + 1}: expected "
                                 "'during A-B' or 'at F' (fractions of the phone's interval)")
        raise src.error(tok, f"expected 'during A-B' or 'at F', found {tok.text!r}")
    value = _at(tokens, i + 1)
    if tok.text == "at":
        f = _number(src, value, "a fraction of the phone's interval", 0.0, 1.0, tok)
        return (f, f), i + 2
    if value is None or "-" not in value.text:
        if value is None:
            raise IntraoralError(f"{src.path}:{tok.line}:{tok.column + len(tok.text) + 1}: expected A-B "
                                 "(fractions 0..1 of the phone's interval)")
        raise src.error(value, f"expected A-B (fractions 0..1 of the phone's interval), found {value.text!r}")
    a_text, _, b_text = value.text.partition("-")
    try:
        a, b = float(a_text), float(b_text)
    except ValueError:
        raise src.error(value, f"expected A-B (fractions 0..1 of the phone's interval), found {value.text!r}") from None
    if not (0.0 <= a < b <= 1.0):
        raise src.error(value, f"window {value.text}: expected 0 <= A < B <= 1")
    return (a, b), i + 2


def parse_contact_rules(path: Path, text: str) -> ContactRules:
    """Parse the text of a contact rule file (syntax: rules/README.md)."""
    src = _Source(Path(path), text)
    classes: dict[str, ContactClass] = {}
    class_lines: dict[str, int] = {}
    rules: list[PhoneRule] = []
    seen_headers: dict[str, int] = {}
    current: tuple[str, int, list[Test]] | None = None

    def close_class():
        if current is not None:
            name, line, tests = current
            if not tests:
                raise src.error(line, f"class {name!r} has no tests")
            classes[name] = ContactClass(name, tuple(tests), src.ref(line, name))

    for number, _raw, tokens in src.lines:
        head = tokens[0]
        if head.text == "class":
            close_class()
            name_tok = _at(tokens, 1)
            if name_tok is None:
                raise IntraoralError(f"{src.path}:{number}:{head.column + 6}: expected a class name after 'class'")
            if name_tok.text in classes or (current and current[0] == name_tok.text):
                raise src.error(name_tok, f"duplicate class {name_tok.text!r}: already at line "
                                          f"{class_lines[name_tok.text]}")
            _expect_end(src, tokens, 2)
            class_lines[name_tok.text] = number
            current = (name_tok.text, number, [])
        elif head.text == "phone":
            close_class()
            current = None
            header, i = _parse_header(src, tokens, 1, ("class",), allow_pause=False)
            if header.text in seen_headers:
                raise src.error(head, f"duplicate rule: 'phone {header.text}' is already at line "
                                      f"{seen_headers[header.text]}")
            seen_headers[header.text] = number
            tok = _at(tokens, i)
            if tok is None or tok.text != "class":
                where = tok or tokens[-1]
                if tok is None:
                    raise IntraoralError(f"{src.path}:{number}:{where.column + len(where.text) + 1}: "
                                         "expected 'class NAME'")
                raise src.error(tok, f"expected 'class NAME', found {tok.text!r}")
            name_tok = _at(tokens, i + 1)
            if name_tok is None:
                raise IntraoralError(f"{src.path}:{number}:{tok.column + 6}: expected a class name after 'class'")
            if name_tok.text not in classes:
                known = ", ".join(classes) or "none yet"
                raise src.error(name_tok, f"unknown class {name_tok.text!r} (define it above; known: {known})")
            window, i = _parse_window(src, tokens, i + 2)
            _expect_end(src, tokens, i)
            rules.append(PhoneRule(header, classes[name_tok.text], window, src.ref(number)))
        else:
            if current is None:
                raise src.error(head, f"expected 'class NAME' or 'phone ...' at the start of the line, "
                                      f"found {head.text!r}")
            current[2].append(_parse_test(src, tokens))
    close_class()
    return ContactRules(src.path, classes, rules)


def load_contact_rules(rules=None) -> ContactRules:
    """The contact classes of ``rules`` (a :class:`rules.ruleset.RuleSet`; ``None``: the shipped
    rules), parsed from its ``contacts.rules`` when the RuleSet was made."""
    from rules.ruleset import resolve

    return resolve(rules).contacts


# --------------------------------------------------------------------------------------------------
# Checking a synthesised timeline


@dataclass
class PhoneCheck:
    """One phone of a timeline against its contact class."""

    index: int
    """Timeline phone index."""
    phone: str
    start: float
    end: float
    rule: PhoneRule
    frames: np.ndarray
    """Frame indices the class must hold at."""
    failing: np.ndarray
    """The frames (indices) where it does not."""
    closure_frames: int
    """Frames of complete closure (some row closed) within [start, end)."""
    interval_frames: int
    first_closure: float | None
    """Where the first closed frame lies in the phone's articulation (fraction of ``begin`` to
    ``release``), ``None`` without closure."""
    worst: np.ndarray | None = None
    """The contacts [shape=(62,)] of the first failing frame (else of the window's middle frame)."""
    middle: np.ndarray | None = None
    """The contacts [shape=(62,)] of the frame nearest the middle of the interval."""
    release: float | None = None
    """The end of the phone's articulation (s): a stop's release, else its end."""
    begin: float | None = None
    """The start of the phone's articulation (s): the release of a stop before it, else its start."""

    @property
    def held(self) -> bool:
        return self.failing.size == 0


def window_frames(times_s: np.ndarray, start: float, end: float, window: tuple[float, float]) -> np.ndarray:
    """Indices of the frames at ``times_s`` [shape=(n,)] within the window of the interval [start, end):
    ``start + a*dur <= t < start + b*dur``; a one-point window (or one with no frame) gives the frame
    nearest its middle."""
    dur = end - start
    a, b = window
    if a != b:
        inside = np.flatnonzero((times_s >= start + a * dur - 1e-9) & (times_s < start + b * dur - 1e-9))
        if inside.size:
            return inside
    middle = start + 0.5 * (a + b) * dur
    return np.array([int(np.argmin(np.abs(times_s - middle)))])


def check_timeline(timeline, times_s: np.ndarray, contacts: np.ndarray, grid: Grid,
                   rules: ContactRules | None = None, phones: set[int] | None = None,
                   rule_set=None) -> list[PhoneCheck]:
    """Check every phone of ``timeline`` that has a contact rule against the EPG frames
    (``times_s`` [shape=(n,)] s, ``contacts`` [shape=(n, 62)] bool); ``phones`` limits the check to
    those timeline indices. A rule's window is a fraction of the phone's articulation, the interval
    the trajectories reach its targets in (:func:`synth.timing.articulatory_intervals` with
    ``rule_set``'s formants.rules): a stop's from its start to its release (its VOT before its end),
    a phone after a stop's from that release to its end."""
    from synth.timing import articulatory_intervals
    from synth.trajectory import timeline_slots

    rules = rules or load_contact_rules(rule_set)
    stream, where = timeline_slots(timeline)
    art_starts, releases = articulatory_intervals(timeline, rule_set)
    cells = grid.grid(contacts)
    present = grid.present
    closure = complete_closure(cells, present)
    checks = []
    cache: dict[int, np.ndarray] = {}
    for i, p in enumerate(timeline.phones):
        if phones is not None and i not in phones:
            continue
        if p.phone == "_":
            continue
        rule = rules.resolve(stream, where[i])
        if rule is None:
            continue
        begin, release = float(art_starts[i]), float(releases[i])
        frames = window_frames(times_s, begin, release, rule.window)
        key = id(rule.contact_class)
        if key not in cache:
            cache[key] = rule.contact_class.violations(cells, present)
        failing = frames[cache[key][frames] > 0]
        interval = np.flatnonzero((times_s >= p.start - 1e-9) & (times_s < p.end - 1e-9))
        closed = interval[closure[interval]]
        first = None if closed.size == 0 else float((times_s[closed[0]] - begin) / max(release - begin, 1e-9))
        shown = failing[0] if failing.size else frames[len(frames) // 2]
        middle = int(np.argmin(np.abs(times_s - 0.5 * (p.start + p.end))))
        checks.append(PhoneCheck(i, p.phone, p.start, p.end, rule, frames, failing, int(closed.size),
                                 int(interval.size), first, np.asarray(contacts[shown], dtype=bool),
                                 np.asarray(contacts[middle], dtype=bool), release, begin))
    return checks


# --------------------------------------------------------------------------------------------------
# The contexts of issue 13, batched into one run

LONG_VOWELS = ("iː", "yː", "ʉː", "eː", "øː", "ɛː", "ɑː", "oː", "uː")
"""The nine long vowels of Swedish."""
ASYMMETRIC = (("iː", "ɑː"), ("ɑː", "iː"), ("uː", "iː"))
CONTACT_CONSONANTS = ("t", "d", "n", "ʈ", "ɖ", "ɳ", "s", "ʂ", "l", "ɭ", "k", "ɡ", "ŋ", "ɕ", "j", "r")
"""The consonants with tongue-palate contact (ɧ, h and the labials have a class only when the rules give one)."""
CLUSTER_WORDS = (
    ("kasta", 2, ("k a sː", "t a")), ("fest", 1, ("f ɛ sː t",)),        # /st/
    ("klo", 1, ("k l uː",)), ("cykla", 2, ("s ʏ kː", "l a")),           # /kl/
    ("karta", 2, ("k ɑː", "ʈ a")), ("borta", 2, ("b ɔ ʈː", "a")),       # /rt/ -> ʈ
    ("anka", 2, ("a ŋː", "k a")), ("bank", 1, ("b a ŋː k",)),           # /nk/ -> ŋk
)
PALATOGRAM_WORDS = (
    ("tatt", 1, ("t a tː",)), ("sass", 1, ("s a sː",)), ("kack", 1, ("k a kː",)),
    ("lalla", 2, ("l a lː", "a")), ("kjol", 1, ("ɕ uː l",)), ("jaja", 2, ("j ɑː", "j a")),
    ("barn", 1, ("b ɑː ɳ",)), ("fors", 1, ("f ɔ ʂː",)),
)
"""The words of docs/epg-classes.png: word-initial consonants after a pause, long ones before it."""
FRONT_END_WORDS = (
    ("ala", 2, ("ɑː", "l a")), ("alla", 2, ("a lː", "a")), ("illa", 2, ("ɪ lː", "a")), ("ulla", 2, ("ɵ lː", "a")),
    ("aka", 2, ("ɑː", "k a")), ("iki", 2, ("iː", "k ɪ")), ("uku", 2, ("ʉː", "k ɵ")), ("ata", 2, ("ɑː", "t a")),
)
"""The words of issue 13's done-when items as a user types them (/l/ of ala alla illa ulla, the stops
of aka iki uku ata): the front end gives their vowels quantity and stress, so they are not the
battery's /VCV/ contexts (a tuned /l/ once kept its lateral channel in ɑː.lɑː but lost it in "ala")."""
WORDS = CLUSTER_WORDS + PALATOGRAM_WORDS + FRONT_END_WORDS
"""The cluster, palatogram and front-end words as the front end transcribes them (text, accent,
syllables; the first syllable stressed): its retroflexion and place assimilation turn /rt/ into ʈ
and /nk/ into ŋk (tests/test_contacts.py checks that the front end still gives these)."""
INITIAL_CONSONANTS = ("t", "d", "n", "s", "l", "k", "ɡ", "ɕ", "j", "r")
"""The contact consonants Swedish words begin with (ʈ ɖ ɳ ʂ ɭ ŋ do not)."""
INITIAL_VOWELS = ("ɑː", "iː", "uː")
"""The vowels after an utterance-initial consonant in the battery (`_Cɑː`, ...): there the consonant's
knots mix its targets with the track from the rest position, which no /VCV/ context reaches (a
tuned /d/ tip once overshot the model's range there and was clamped with a warning)."""
RATES = (1.0, 1.5)


@dataclass(frozen=True)
class Context:
    """One test word: a label, its word (phones, syllables, stress) and the phone indices to check
    within the word (``None``: every phone that has a contact rule)."""

    label: str
    word: object
    focus: tuple[int, ...] | None = None
    vcv: bool = False
    """A /V1 C V2/ context of :func:`vcv_word` (whose consonant's midpoint the electrode error takes)."""


def vcv_word(consonant: str, before: str, after: str):
    """The word /V1 C V2/: a stressed first syllable (accent 2, as most Swedish disyllables) and C
    as the onset of the unstressed second one."""
    from synth.types import Syllable, Word

    return Word(text=f"{before}{consonant}{after}", accent=2,
                syllables=[Syllable([before], stress=1), Syllable([consonant, after], stress=0)])


ANCHOR_VOWEL = "a"
"""/aCa/ with the short /a/: the one context the paper-style tuning used (and the reference of the
electrode error reported before issue 13); kept in the battery so both measures stay comparable."""


def initial_word(consonant: str, vowel: str):
    """The one-syllable word /C V/ (stressed, accent 1): in the battery the consonant begins an
    utterance (a phrase of its own, after a pause)."""
    from synth.types import Syllable, Word

    return Word(text=f"{consonant}{vowel}", accent=1, syllables=[Syllable([consonant, vowel], stress=1)])


def context_battery(consonants=CONTACT_CONSONANTS, vowels=LONG_VOWELS, asymmetric=ASYMMETRIC,
                    words=WORDS, anchor: str | None = ANCHOR_VOWEL, initial=INITIAL_VOWELS) -> list[Context]:
    """Every consonant between each pair of equal long vowels, in the asymmetric pairs and in
    /aCa/ (labelled ``V1.CV2``; the consonant and both vowels are checked), then the cluster,
    palatogram and front-end words (:data:`WORDS`), then each of :data:`INITIAL_CONSONANTS` among
    ``consonants`` utterance-initially before each ``initial`` vowel (labelled ``_CV``)."""
    from synth.types import Syllable, Word

    contexts = []
    pairs = [(v, v) for v in vowels] + list(asymmetric) + ([(anchor, anchor)] if anchor else [])
    for c in consonants:
        for before, after in pairs:
            contexts.append(Context(f"{before}.{c}{after}", vcv_word(c, before, after), vcv=True))
    for text, accent, syllables in words:
        word = Word(text=text, accent=accent,
                    syllables=[Syllable(s.split(), stress=1 if k == 0 else 0) for k, s in enumerate(syllables)])
        contexts.append(Context(text, word))
    for c in consonants:      # last: the contexts above keep the frame times they had before these
        if c in INITIAL_CONSONANTS:
            for vowel in initial:
                contexts.append(Context(f"_{c}{vowel}", initial_word(c, vowel)))
    return contexts


@dataclass
class BatteryRow:
    """One checked phone of the battery."""

    context: str
    rate: float
    check: PhoneCheck


def battery_timeline(contexts: list[Context], rate: float, rule_set=None):
    """One timeline holding every context word in a phrase of its own (pauses between them, so no
    context coarticulates with the next) and, per context, the timeline indices of its phones."""
    from synth.timing import build_timeline
    from synth.types import Utterance

    words = [c.word for c in contexts]
    utterance = Utterance(text=" , ".join(w.text for w in words), words=words,
                          phrases=[(i, i + 1) for i in range(len(words))])
    timeline = build_timeline(utterance, rate=rate, rules=rule_set)
    members: list[list[int]] = [[] for _ in contexts]
    for i, p in enumerate(timeline.phones):
        if p.word is not None:
            members[p.word].append(i)
    return timeline, members


def run_battery(contexts: list[Context] | None = None, rates=RATES, *, model=None,
                rules: ContactRules | None = None, trajectories_for=None, rule_set=None) -> list[BatteryRow]:
    """Synthesise all contexts at all rates in one trajectory/shape/EPG run and check every phone
    with a contact rule. ``trajectories_for(timeline) -> Trajectories`` replaces the rule-based
    trajectories (a tuner's candidate); default :func:`synth.trajectory.build_trajectories` with
    ``rule_set`` (``None``: the shipped rules), whose timing and releases the checks use as well."""
    import warnings

    from synth.collision import resolve_collisions
    from synth.epg import virtual_epg
    from synth.model import deform, load_model
    from synth.trajectory import TrajectoryClampWarning, build_trajectories

    contexts = context_battery() if contexts is None else contexts
    model = load_model() if model is None else model
    grid = Grid.of_model(model)
    rules = rules or load_contact_rules(rule_set)
    build = trajectories_for or (lambda timeline: build_trajectories(timeline, rules=rule_set))
    runs = []
    for rate in rates:
        timeline, members = battery_timeline(contexts, rate, rule_set)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TrajectoryClampWarning)
            trajectories = build(timeline)
        runs.append((rate, timeline, members, trajectories))
    # only the frames inside the words are needed (not the pauses between them): one batch for all
    needed = []
    for rate, timeline, members, trajectories in runs:
        times = trajectories.times_s
        keep = np.zeros(times.shape[0], dtype=bool)
        for indices in members:
            if indices:
                start, end = timeline.phones[indices[0]].start, timeline.phones[indices[-1]].end
                keep[np.searchsorted(times, start - 1e-9):np.searchsorted(times, end + 1e-9)] = True
        needed.append(np.flatnonzero(keep))
    values = np.concatenate([r[3].values[k] for r, k in zip(runs, needed)], axis=0)
    found = np.asarray(virtual_epg(model, resolve_collisions(model, deform(model, values))).contacts, bool)
    rows: list[BatteryRow] = []
    first = 0
    for (rate, timeline, members, trajectories), keep in zip(runs, needed):
        part = np.zeros((trajectories.values.shape[0], found.shape[1]), dtype=bool)
        part[keep] = found[first:first + keep.size]
        first += keep.size
        owner = {}
        for k, (context, indices) in enumerate(zip(contexts, members)):
            chosen = indices if context.focus is None else [indices[j] for j in context.focus]
            for i in chosen:
                owner[i] = k
        for check in check_timeline(timeline, trajectories.times_s, part, grid, rules, set(owner), rule_set):
            rows.append(BatteryRow(contexts[owner[check.index]].label, rate, check))
    return rows


def battery_table(rows: list[BatteryRow], *, failures_only: bool = False) -> str:
    """The table: phone, context, rate, class, held, closure frames / interval frames, first closure."""
    head = f"{'phone':<6}{'context':<12}{'rate':>5}  {'class':<26}{'window':<10}{'held':<6}{'closed':>8}{'first':>7}"
    lines = [head, "-" * len(head)]
    for row in rows:
        c = row.check
        if failures_only and c.held:
            continue
        a, b = c.rule.window
        window = f"at {a:g}" if a == b else f"{a:g}-{b:g}"
        first = "-" if c.first_closure is None else f"{100 * c.first_closure:.0f}%"
        held = "yes" if c.held else f"NO {len(c.failing)}/{len(c.frames)}"
        lines.append(f"{c.phone:<6}{row.context:<12}{row.rate:>5g}  {c.rule.contact_class.name:<26}{window:<10}"
                     f"{held:<6}{c.closure_frames:>4}/{c.interval_frames:<3}{first:>7}")
    held = sum(r.check.held for r in rows)
    lines.append("-" * len(head))
    lines.append(f"{held} of {len(rows)} phone checks hold their class")
    by_phone: dict[str, list[int]] = {}
    for r in rows:
        counts = by_phone.setdefault(r.check.phone, [0, 0])
        counts[0] += r.check.held
        counts[1] += 1
    lines.append("per phone: " + ", ".join(f"{p} {h}/{n}" for p, (h, n) in by_phone.items()))
    return "\n".join(lines) + "\n"


def electrode_errors(rows: list[BatteryRow], natural: dict[str, np.ndarray]) -> dict[str, tuple[float, float]]:
    """Per phone with a natural pattern ``natural`` {phone: [shape=(62,)] bool}: the electrode error
    (missing + false contacts, count of 62) at its midpoint in /aCa/ and its mean over the /VCV/
    contexts (NaN without such a context), at normal rate, in the order the phones come."""
    found: dict[str, tuple[list, list]] = {}
    for row in rows:
        phone = row.check.phone
        if phone not in natural or row.rate != 1.0 or row.check.middle is None:
            continue
        vowels = row.context.split(".")
        if len(vowels) != 2 or not vowels[1].startswith(phone):
            continue            # /VCV/ labels are 'V1.CV2'
        error = int((row.check.middle != natural[phone]).sum())
        anchor, vcv = found.setdefault(phone, ([], []))
        vcv.append(error)
        if vowels[0] == ANCHOR_VOWEL and vowels[1] == phone + ANCHOR_VOWEL:
            anchor.append(error)
    return {p: (float(np.mean(a)) if a else float("nan"), float(np.mean(v))) for p, (a, v) in found.items()}


def errors_table(errors: dict[str, tuple[float, float]]) -> str:
    """The electrode error per phone (% of 62) in /aCa/ and over the /VCV/ contexts, and the mean /aCa/ error."""
    lines = ["electrode error against the natural pattern at the midpoint (% of 62 electrodes, rate 1)",
             f"{'phone':<6}{'/aCa/':>8}{'/VCV/':>8}"]
    for phone, (anchor, vcv) in errors.items():
        shown = "-" if np.isnan(anchor) else f"{100 * anchor / 62:.1f}"
        lines.append(f"{phone:<6}{shown:>8}{100 * vcv / 62:>8.1f}")
    anchored = [a for a, _ in errors.values() if not np.isnan(a)]
    if anchored:
        lines.append(f"mean /aCa/ error {100 * float(np.mean(anchored)) / 62:.1f} % "
                     f"({' '.join(p for p, (a, _) in errors.items() if not np.isnan(a))})")
    return "\n".join(lines) + "\n"


def run_contacts_command(args, rule_set=None) -> int:
    """``intraoral contacts``: run the battery and print the table; exit 1 when a class fails.
    ``rule_set`` (a :class:`rules.ruleset.RuleSet`) times and moves the phones; the contact classes
    are the RuleSet's (``contacts.rules`` of ``--rules DIR`` when it has one, else the shipped file)."""
    import sys

    from synth.model import load_model
    from synth.timing import check_rate

    rates = tuple(check_rate(r) for r in (args.rate or list(RATES)))
    model = load_model(args.model) if getattr(args, "model", None) else load_model()
    natural = None
    if getattr(args, "errors", False):      # a bad reference fails before the battery runs
        from synth.tuning import CONTACT_THRESHOLD, DEFAULT_REFERENCE, read_reference

        reference = Path(args.reference) if getattr(args, "reference", None) else DEFAULT_REFERENCE
        natural = {p: v >= CONTACT_THRESHOLD for p, v in read_reference(reference, Grid.of_model(model)).items()}
    contexts = context_battery()
    if args.phones:
        wanted = [p.strip() for p in args.phones.split(",") if p.strip()]
        from synth.phoneset import is_phone

        for p in wanted:
            if not is_phone(p):
                raise IntraoralError(f"--phones: unknown phone {p!r}")
        contexts = [c for c in contexts if any(q.rstrip("ː") in wanted or q in wanted for q in c.word.phones)]
        if not contexts:
            raise IntraoralError(f"--phones {args.phones}: no context of the battery has these phones")
    from synth.trajectory import build_trajectories

    contact_rules = load_contact_rules(rule_set)
    rows = run_battery(contexts, rates, model=model, rules=contact_rules, rule_set=rule_set,
                       trajectories_for=lambda timeline: build_trajectories(timeline, rules=rule_set))
    if args.phones:
        rows = [r for r in rows if r.check.phone in wanted or r.check.phone.rstrip("ː") in wanted]
    text = battery_table(rows, failures_only=args.failures)
    if natural is not None:
        text += "\n" + errors_table(electrode_errors(rows, natural))
    sys.stdout.write(text)
    return 0 if all(r.check.held for r in rows) else 1
