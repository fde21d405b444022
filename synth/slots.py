"""The rule-matching stream: the one builder of the context that duration and target rules see.

A stream holds one :class:`rules.loader.Slot` per phone (its features, stress, accent, place in
the syllable, syllable in the word, phrase edges, cluster), ``|`` between words, a pause slot
``_`` between phrases and ``||`` at both ends. The duration rules build it from an utterance (the
phrase breaks are where its pauses will go, :func:`utterance_slots`), the trajectory rules and the
contact checks from a timeline (:func:`timeline_slots`): both through :func:`phone_slots`, so a
rule sees the same context in either.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from rules.loader import PHRASE_BOUNDARY, WORD_BOUNDARY, Slot, phone_features
from synth.phoneset import PAUSE
from synth.types import Timeline, Utterance


@dataclass(frozen=True)
class _Phone:
    phone: str
    word: int | None
    syllable: int | None


@dataclass(frozen=True)
class _Syllable:
    word: int
    stress: int


@dataclass(frozen=True)
class _Word:
    accent: int | None


def phone_slots(phones: Sequence, syllables: Sequence, words: Sequence) -> tuple[list, list[int]]:
    """The rule-matching stream of ``phones`` (each with ``.phone``, ``.word``, ``.syllable``;
    pauses ``_``) whose ``syllables`` have ``.word`` and ``.stress`` and ``words`` ``.accent``,
    and the stream index of each phone. Pauses are phrase boundaries."""
    n_syl = len(syllables)
    syllable_rank: dict[int, tuple[int, int]] = {}  # syllable -> (index within its word, syllables of the word)
    by_word: dict[int, list[int]] = {}
    for k, s in enumerate(syllables):
        by_word.setdefault(s.word, []).append(k)
    for members in by_word.values():
        for rank, k in enumerate(members):
            syllable_rank[k] = (rank, len(members))
    syllable_phones: dict[int, list[int]] = {}
    for i, p in enumerate(phones):
        if p.syllable is not None:
            syllable_phones.setdefault(p.syllable, []).append(i)
    place: dict[int, str] = {}
    for members in syllable_phones.values():
        nucleus = next((i for i in members if "vowel" in phone_features(phones[i].phone)), None)
        for i in members:
            place[i] = "onset" if nucleus is None or i < nucleus else ("nucleus" if i == nucleus else "coda")
    phrase_first_syl: set = set()
    phrase_last_syl: set = set()
    run: list[int] = []
    for i, p in enumerate(list(phones) + [None]):
        if p is None or p.phone == PAUSE:
            syls = [phones[j].syllable for j in run if phones[j].syllable is not None]
            if syls:
                phrase_first_syl.add(syls[0])
                phrase_last_syl.add(syls[-1])
            run = []
        else:
            run.append(i)
    stream: list = [PHRASE_BOUNDARY]
    where: list[int] = []
    previous = None
    for i, p in enumerate(phones):
        if p.phone == PAUSE:
            slot = Slot(PAUSE, phone_features(PAUSE))
        else:
            if previous is not None and previous.phone != PAUSE and previous.word != p.word:
                stream.append(WORD_BOUNDARY)
            s = p.syllable
            syl = syllables[s] if s is not None and 0 <= s < n_syl else None
            word = words[p.word] if p.word is not None and 0 <= p.word < len(words) else None
            feats = phone_features(p.phone)
            cluster = False
            if "consonant" in feats:
                for j in (i - 1, i + 1):
                    if 0 <= j < len(phones) and phones[j].phone != PAUSE and phones[j].word == p.word \
                            and "consonant" in phone_features(phones[j].phone):
                        cluster = True
            slot = Slot(p.phone, feats, stress=syl.stress if syl else None, accent=word.accent if word else None,
                        in_syllable=place.get(i), syllable_in_word=syllable_rank.get(s) if s is not None else None,
                        phrase_position=(s in phrase_first_syl, s in phrase_last_syl), cluster=cluster)
        where.append(len(stream))
        stream.append(slot)
        previous = p
    stream.append(PHRASE_BOUNDARY)
    return stream, where


def timeline_slots(timeline: Timeline) -> tuple[list, list[int]]:
    """The rule-matching stream of a timeline and the stream index of each timeline phone (pauses
    stay in the stream as ``_`` slots)."""
    return phone_slots(timeline.phones, timeline.syllables, timeline.words)


def utterance_slots(utterance: Utterance) -> tuple[list, list[tuple[int, int, int]]]:
    """The rule-matching stream of an utterance and, per phone, (stream index, word, syllable);
    a pause slot stands between phrases, where the timeline will have its pause. Syllable indices
    are global over the utterance."""
    phrases = utterance.phrases or ([(0, len(utterance.words))] if utterance.words else [])
    phones: list[_Phone] = []
    syllables: list[_Syllable] = []
    first_syllable = []
    for w, word in enumerate(utterance.words):
        first_syllable.append(len(syllables))
        syllables.extend(_Syllable(w, s.stress) for s in word.syllables)
    for p_index, (first, end) in enumerate(phrases):
        if p_index:
            phones.append(_Phone(PAUSE, None, None))
        for w in range(first, end):
            for s_index, syllable in enumerate(utterance.words[w].syllables):
                phones.extend(_Phone(ph, w, first_syllable[w] + s_index) for ph in syllable.phones)
    stream, where = phone_slots(phones, syllables, [_Word(word.accent) for word in utterance.words])
    return stream, [(position, p.word, p.syllable) for p, position in zip(phones, where) if p.phone != PAUSE]
