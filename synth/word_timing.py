"""Word timings without phones -> a :class:`~synth.types.Timeline` (speech recognisers, word tiers).

A speech recogniser (faster-whisper, WhisperX) or a TextGrid with only a words tier gives when each
word is spoken but not its phones. The front end gives each word's phones (one analysis of all the
words together, so phrasing, stress, accent and cross-word retroflexion are those of the utterance),
the duration rules give their relative durations, and each word's interval is shared out among its
phones in those proportions. Pauses are the gaps between the words (and before the first).

A word without times (WhisperX leaves numerals unaligned) is spoken within the interval of the timed
word before it (or after it, at the start).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

from synth.errors import IntraoralError, located
from synth.phoneset import PAUSE
from synth.types import Timeline, TimedPhone, TimedSyllable, TimedWord


@dataclass
class WordTime:
    """One word as a timing file gives it: its text, start and end (s, None when not aligned), line."""

    text: str
    start: float | None
    end: float | None
    line: int | None = None


def _check(words: list[WordTime], path) -> list[WordTime]:
    """The timed words in order, with untimed ones' text joined to a neighbour; IntraoralError naming
    file:line for times that go backwards, overlap or are negative."""
    timed: list[WordTime] = []
    pending: list[str] = []
    previous_end = 0.0
    for number, word in enumerate(words):
        if word.start is None or word.end is None:
            if timed:
                timed[-1].text += " " + word.text
            else:
                pending.append(word.text)
            continue
        check_interval(located(path, word.line), f"word {number} {word.text.strip()!r}", word.start, word.end,
                       previous_end, previous="the previous word", expected="words in order")
        text = " ".join(pending + [word.text])
        pending = []
        timed.append(WordTime(text, word.start, word.end, word.line))
        previous_end = word.end
    if not timed:
        raise IntraoralError(f"{located(path, words[0].line if words else 1)}: no word has a start and an end: "
                             f"expected word timings (s)")
    if pending:  # nothing timed after them: they belong to nothing we can place
        timed[-1].text += " " + " ".join(pending)
    return timed


def check_interval(where: str, name: str, start: float, end: float, previous_end: float, *,
                   previous: str = "the previous one", expected: str = "non-overlapping times in order") -> None:
    """Refuse a timed interval (s) that starts before 0, does not end after its start, or starts
    before ``previous_end``: IntraoralError ``WHERE: NAME ...`` (``where`` is file:line)."""
    if start < 0:
        raise IntraoralError(f"{where}: {name} starts at {start:g} s, expected a time >= 0")
    if end <= start:
        raise IntraoralError(f"{where}: {name}: end {end:g} s is not after start {start:g} s "
                             f"(expected increasing times)")
    if start < previous_end - 1e-9:
        raise IntraoralError(f"{where}: {name} starts at {start:g} s, before {previous} ends "
                             f"({previous_end:g} s): expected {expected}")


def timeline_from_word_times(words: list[WordTime], path, *, end_s: float | None = None, rules=None) -> Timeline:
    """The Timeline of word timings: each word's phones (front end) share its interval by the
    duration rules' proportions; gaps are pauses, and a pause runs on to ``end_s`` (the audio's end,
    s) when that is later than the last word (``rules``: a RuleSet, ``None`` for the shipped one). IntraoralError (file:line) for bad times, or when a
    word's text cannot be read."""
    from synth.frontend import analyse
    from synth.timing import explain_durations

    timed = _check(words, path)
    starts, pieces, position = [], [], 0
    for word in timed:
        starts.append(position)
        pieces.append(word.text)
        position += len(word.text) + 1
    text = " ".join(pieces)
    try:
        utterance = analyse(text, rules=rules)
    except IntraoralError as exc:
        culprit = _unreadable_word(timed, rules)
        where = located(path, culprit.line) if culprit else str(path)
        shown = f" {culprit.text.strip()!r}" if culprit else ""
        raise IntraoralError(f"{where}: word{shown}: {exc}") from None
    owner = [bisect.bisect_right(starts, word.span[0]) - 1 if word.span else None for word in utterance.words]
    durations = explain_durations(utterance, rules=rules)

    # phones of each timed word, with their rule durations (ms), utterance word and syllable
    per_word: dict[int, list] = {}
    for item in durations:
        if item.word is None or owner[item.word] is None:
            continue
        per_word.setdefault(owner[item.word], []).append(item)

    phones: list[TimedPhone] = []
    clock = 0.0
    for k, word in enumerate(timed):
        items = per_word.get(k)
        if not items:  # punctuation only: its interval is a pause
            continue
        if word.start > clock + 1e-9:
            phones.append(TimedPhone(PAUSE, clock, word.start))
        total = sum(item.duration_ms for item in items)
        elapsed = 0.0
        span = word.end - word.start
        for n, item in enumerate(items):
            start = word.start + span * elapsed / total
            elapsed += item.duration_ms
            end = word.end if n == len(items) - 1 else word.start + span * elapsed / total
            phones.append(TimedPhone(item.phone, start, end, item.word, item.syllable))
        clock = word.end
    if not phones:
        raise IntraoralError(f"{located(path, timed[0].line)}: none of the words has a phone to speak")
    if end_s is not None and end_s > clock + 1e-9:  # recognisers' last word ends before the audio does
        phones.append(TimedPhone(PAUSE, clock, end_s))

    syllable_word = [w for w, word in enumerate(utterance.words) for _ in word.syllables]
    syllable_stress = [s.stress for word in utterance.words for s in word.syllables]
    return _linked(phones, utterance, syllable_word, syllable_stress)


def _linked(phones: list[TimedPhone], utterance, syllable_word: list[int], syllable_stress: list[int]) -> Timeline:
    """The Timeline with only the words and syllables that have phones, renumbered, their times
    spanning their phones."""
    word_index: dict[int, int] = {}
    syllable_index: dict[int, int] = {}
    words: list[TimedWord] = []
    syllables: list[TimedSyllable] = []
    for p in phones:  # in time order: first sight of a word or syllable is its start
        if p.word is None:
            continue
        if p.word not in word_index:
            word_index[p.word] = len(words)
            source = utterance.words[p.word]
            words.append(TimedWord(source.text, p.start, p.end, source.accent))
        if p.syllable not in syllable_index:
            syllable_index[p.syllable] = len(syllables)
            syllables.append(TimedSyllable(p.start, p.end, word_index[syllable_word[p.syllable]],
                                           syllable_stress[p.syllable]))
        p.word, p.syllable = word_index[p.word], syllable_index[p.syllable]
        words[p.word].end = p.end
        syllables[p.syllable].end = p.end
    return Timeline(phones=phones, words=words, syllables=syllables)


def _unreadable_word(timed: list[WordTime], rules=None) -> WordTime | None:
    """The first word the front end cannot read on its own (only looked for after a failure)."""
    from synth.frontend import analyse

    for word in timed:
        try:
            analyse(word.text, rules=rules)
        except IntraoralError:
            return word
    return None
