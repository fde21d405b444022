"""Timing: an :class:`Utterance` -> a syllable-aware :class:`Timeline` (DESIGN section 6).

Klatt-style durations from ``rules/durations.rules``: every phone has an inherent and a minimum
duration; the matching context rules (stress, quantity, position in word and phrase, clusters,
phrase-final lengthening) multiply the part above the minimum, and the speaking rate divides the
whole::

    duration_ms = (minimum + (inherent - minimum) * product(factors)) / rate

Pauses ``_`` go between phrases (longer after ``. ! ?``) and at both ends of the utterance.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from rules.loader import DurationRules
from synth.errors import IntraoralError
from synth.slots import utterance_slots
from synth import phoneset
from synth.phoneset import PAUSE
from synth.types import Timeline, TimedPhone, TimedSyllable, TimedWord, Utterance

RATE_RANGE = (0.2, 5.0)
"""Allowed speaking-rate factors (1.0 normal, 2.0 twice as fast)."""

_SENTENCE_END = re.compile(r"[.!?]")


@dataclass
class PhoneDuration:
    """How one phone's duration came about (for phoneticians' tests and debugging)."""

    phone: str
    word: int | None
    syllable: int | None
    inherent_ms: float
    minimum_ms: float
    factors: list[tuple[str, float]]
    """(rule, factor) of every matching context rule."""
    duration_ms: float
    """Final duration at the given rate."""
    rule: str
    """The inherent-duration rule (``durations.rules:LINE``) or the pause rule."""


def check_rate(rate: float) -> float:
    """Validate a speaking-rate factor; raise :class:`IntraoralError` when out of range."""
    try:
        value = float(rate)
    except (TypeError, ValueError):
        raise IntraoralError(f"rate {rate!r}: expected a number") from None
    low, high = RATE_RANGE
    if not (low <= value <= high) or math.isnan(value):
        raise IntraoralError(f"rate {rate}: expected a speaking rate between {low:g} and {high:g}")
    return value


def _pause_kind(utterance: Utterance, last_word: int, next_word: int) -> str:
    a, b = utterance.words[last_word].span, utterance.words[next_word].span
    if a is not None and b is not None and _SENTENCE_END.search(utterance.text[a[1]:b[0]]):
        return "sentence"
    return "phrase"


def explain_durations(utterance: Utterance, *, rate: float = 1.0, rules=None) -> list[PhoneDuration]:
    """Every phone's and pause's duration with the rules that made it, in timeline order.

    ``rules``: a :class:`rules.ruleset.RuleSet` (its ``durations.rules``), parsed
    :class:`~rules.loader.DurationRules`, or ``None`` for the shipped rules."""
    rate = check_rate(rate)
    if not utterance.words or not any(w.phones for w in utterance.words):
        raise IntraoralError("nothing to time: the utterance has no phones")
    if not isinstance(rules, DurationRules):
        from rules.ruleset import resolve

        rules = resolve(rules).durations
    stream, where = utterance_slots(utterance)
    phrases = utterance.phrases or [(0, len(utterance.words))]
    phrase_of_word = {}
    for p_index, (first, end) in enumerate(phrases):
        for w in range(first, end):
            phrase_of_word[w] = p_index

    def pause(kind: str) -> PhoneDuration:
        ms = rules.pauses_ms[kind] / rate
        return PhoneDuration(PAUSE, None, None, rules.pauses_ms[kind], rules.pauses_ms[kind], [], ms,
                             str(rules.pause_refs[kind]))

    out: list[PhoneDuration] = []
    if rules.pauses_ms["edge"] > 0:
        out.append(pause("edge"))
    previous_word = None
    for position, word, syllable in where:
        if previous_word is not None and phrase_of_word[word] != phrase_of_word[previous_word]:
            kind = _pause_kind(utterance, previous_word, word)
            if rules.pauses_ms[kind] > 0:
                out.append(pause(kind))
        previous_word = word
        base = rules.inherent_for(stream, position)
        factors = [(str(r.ref), r.factor) for r in rules.factors_for(stream, position)]
        product = math.prod(f for _, f in factors)
        ms = (base.minimum_ms + (base.inherent_ms - base.minimum_ms) * product) / rate
        out.append(PhoneDuration(stream[position].symbol, word, syllable, base.inherent_ms, base.minimum_ms,
                                 factors, ms, str(base.ref)))
    if rules.pauses_ms["edge"] > 0:
        out.append(pause("edge"))
    return out


def build_timeline(utterance: Utterance, *, rate: float = 1.0, rules=None) -> Timeline:
    """Time an utterance: phones and pauses with start/end in seconds, syllables and words linked.

    ``rate`` scales the speaking rate (2.0 = twice as fast: every duration, pauses included, is
    halved). ``Timeline.words`` carry the word accent, ``Timeline.syllables`` the stress; syllable
    indices are global over the utterance. Raises :class:`IntraoralError` for an empty utterance,
    an unknown phone or a rate outside :data:`RATE_RANGE`. ``rules`` is the
    :class:`rules.ruleset.RuleSet` whose ``durations.rules`` apply (``None``: shipped).
    """
    durations = explain_durations(utterance, rate=rate, rules=rules)
    phones: list[TimedPhone] = []
    clock_ms = 0.0
    for item in durations:
        start = clock_ms / 1000.0
        clock_ms += item.duration_ms
        phones.append(TimedPhone(item.phone, round(start, 6), round(clock_ms / 1000.0, 6), item.word, item.syllable))

    syllable_words = [w for w, word in enumerate(utterance.words) for _ in word.syllables]
    syllable_stress = [s.stress for word in utterance.words for s in word.syllables]
    syllables = [TimedSyllable(0.0, 0.0, syllable_words[k], syllable_stress[k]) for k in range(len(syllable_words))]
    words = [TimedWord(word.text, 0.0, 0.0, word.accent) for word in utterance.words]
    seen_syllable, seen_word = set(), set()
    for p in phones:
        if p.syllable is not None:
            s = syllables[p.syllable]
            if p.syllable not in seen_syllable:
                s.start = p.start
                seen_syllable.add(p.syllable)
            s.end = p.end
        if p.word is not None:
            w = words[p.word]
            if p.word not in seen_word:
                w.start = p.start
                seen_word.add(p.word)
            w.end = p.end
    # a word or syllable without phones gets a zero-length interval where it stands
    previous_end = phones[0].end if phones and phones[0].phone == PAUSE else 0.0
    for index, w in enumerate(words):
        if index not in seen_word:
            w.start = w.end = previous_end
        previous_end = w.end
    for index, s in enumerate(syllables):
        if index not in seen_syllable:
            earlier = [syllables[k].end for k in range(index) if syllables[k].word == s.word]
            s.start = s.end = earlier[-1] if earlier else words[s.word].start
    return Timeline(phones=phones, words=words, syllables=syllables)


# --------------------------------------------------------------------------------------------------
# Stop releases: the one convention of timing, trajectories, contact classes and sources

MAX_VOT_SHARE = 0.45
"""A stop's voice onset time is at most this share of its interval (a short stop keeps a closure)."""


def with_gaps_as_pauses(phones: list[TimedPhone]) -> tuple[list[TimedPhone], list[int]]:
    """The phones with every gap between them (and before the first) longer than 1 ms filled by a
    pause ``_`` (a gap is silence), and the index of each original phone in that list."""
    out: list[TimedPhone] = []
    index: list[int] = []
    previous_end = 0.0
    for phone in phones:
        if phone.start > previous_end + 1e-3:
            out.append(TimedPhone(PAUSE, previous_end, phone.start))
        index.append(len(out))
        out.append(phone)
        previous_end = max(previous_end, phone.end)
    return out, index


def unaspirated(symbols: list[str], i: int) -> bool:
    """A voiceless stop ``symbols[i]`` is unaspirated after a voiceless fricative of its cluster
    ('sk', 'st', 'sp') and before a voiceless obstruent ('kt', 'ps'), as in Swedish."""
    def obstruent(j: int) -> bool:
        if not 0 <= j < len(symbols) or symbols[j] == PAUSE:
            return False
        f = phoneset.features(symbols[j])
        return f.manner in ("stop", "fricative") and f.voicing == "voiceless" and symbols[j] != "h"

    return obstruent(i + 1) or (obstruent(i - 1) and phoneset.features(symbols[i - 1]).manner == "fricative")


def voice_onset_times(phones: list[TimedPhone], formants) -> tuple[np.ndarray, np.ndarray]:
    """(VOT s [shape=(n,)], unaspirated bool [shape=(n,)]) of ``phones`` (gaps already filled by
    pauses, :func:`with_gaps_as_pauses`) from ``formants`` (:class:`synth.formant.FormantRules`).

    A stop's interval is its closure and then its VOT: the closure is released ``vot_ms`` before the
    stop's end (``formants.rules``), at most :data:`MAX_VOT_SHARE` of the interval; a voiceless
    stop that is :func:`unaspirated` releases ``unaspirated_vot_ms`` before its end (if shorter).
    Every other phone has VOT 0 (its "release" is its end)."""
    symbols = [p.phone for p in phones]
    vot = np.zeros(len(phones))
    plain = np.zeros(len(phones), dtype=bool)
    short_ms = formants.settings["unaspirated_vot_ms"]
    for i, phone in enumerate(phones):
        if phone.phone == PAUSE or phoneset.features(phone.phone).manner != "stop":
            continue
        rule = formants.phones[phoneset.base_symbol(phone.phone)]
        seconds = min(rule.get("vot_ms") / 1000.0, MAX_VOT_SHARE * max(phone.end - phone.start, 0.0))
        if rule.get("AV") == 0.0 and unaspirated(symbols, i):
            seconds = min(seconds, short_ms / 1000.0)
            plain[i] = True
        vot[i] = seconds
    return vot, plain


def release_times(timeline: Timeline, rules=None) -> np.ndarray:
    """The release time (s) of every phone of ``timeline`` [shape=(n_phones,)]: a stop's closure
    ends at its release, its end minus its VOT (:func:`voice_onset_times`; the burst sounds there and
    the aspiration fills the rest of the interval); every other phone's release is its end.

    The trajectories hold a stop's closure to its release and open the tract during its VOT, the
    contact classes check the closure up to it, and the voices put the burst there: one rule for
    all. ``rules``: a :class:`rules.ruleset.RuleSet` (its ``formants.rules``), parsed
    :class:`synth.formant.FormantRules`, or ``None`` for the shipped rules."""
    from synth.formant import FormantRules

    if not isinstance(rules, FormantRules):
        from rules.ruleset import resolve

        rules = resolve(rules).formants
    filled, index = with_gaps_as_pauses(timeline.phones)
    vot, _ = voice_onset_times(filled, rules)
    ends = np.fromiter((p.end for p in timeline.phones), float, len(timeline.phones))
    return ends - vot[np.asarray(index, dtype=int)] if index else ends


def articulatory_intervals(timeline: Timeline, rules=None) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends) in s [shape=(n_phones,)] of every phone's articulation: a phone's articulation
    ends at its release (:func:`release_times`), and a phone that follows a stop without a gap begins
    its articulation at that stop's release, so during a stop's VOT (its burst and aspiration) the
    tract moves towards the next phone, as the tongue or lips do when they leave a closure. The
    intervals tile the timeline as the phones do, shifted at each stop's release."""
    ends = release_times(timeline, rules)
    starts = np.fromiter((p.start for p in timeline.phones), float, len(timeline.phones))
    phone_ends = np.fromiter((p.end for p in timeline.phones), float, len(timeline.phones))
    follows = np.zeros(starts.shape, dtype=bool)
    follows[1:] = (ends[:-1] < phone_ends[:-1]) & (np.abs(starts[1:] - phone_ends[:-1]) < 1e-6)
    starts[1:] = np.where(follows[1:], ends[:-1], starts[1:])
    return starts, ends
