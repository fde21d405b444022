"""Duration rules and build_timeline: quantity, stress, phrase position, pauses and rate."""

from __future__ import annotations

import math

import pytest

from synth.errors import IntraoralError
from synth.timing import build_timeline, explain_durations
from synth.types import Syllable, Utterance, Word


def word(text: str, *syllables: tuple[str, int], accent: int | None = 1) -> Word:
    return Word(text, [Syllable(phones.split(), stress) for phones, stress in syllables], accent)


def citation(phones: str) -> Utterance:
    """A one-word, one-syllable citation utterance."""
    return Utterance(phones, [word(phones, (phones, 1))], [(0, 1)])


def durations_ms(utterance: Utterance, rate: float = 1.0) -> list[tuple[str, float]]:
    return [(p.phone, (p.end - p.start) * 1000) for p in build_timeline(utterance, rate=rate).phones]


def vowel_ms(phones: str) -> float:
    return next(ms for ph, ms in durations_ms(citation(phones)) if ph in phones.split()[1:2])


# tak/tack, vit/vitt, ful/full; the long consonant written long (kː) and left short after the
# short stressed vowel (the front end may do either: the quantity rules cover both)
PAIRS = [("t ɑː k", "t a kː"), ("t ɑː k", "t a k"), ("v iː t", "v ɪ tː"), ("v iː t", "v ɪ t"),
         ("f ʉː l", "f ɵ lː"), ("f ʉː l", "f ɵ l")]


@pytest.mark.parametrize("long_word, short_word", PAIRS, ids=[f"{a}|{b}" for a, b in PAIRS])
def test_long_vowel_is_at_least_1_4_times_the_short_vowel(long_word, short_word):
    assert vowel_ms(long_word) >= 1.4 * vowel_ms(short_word)


@pytest.mark.parametrize("long_word, short_word", PAIRS, ids=[f"{a}|{b}" for a, b in PAIRS])
def test_consonant_after_the_short_vowel_is_longer(long_word, short_word):
    after_long = durations_ms(citation(long_word))[3][1]
    after_short = durations_ms(citation(short_word))[3][1]
    assert after_short > 1.3 * after_long


@pytest.mark.parametrize("phones", ["t ɑː k", "v iː t", "f ʉː l", "h ɑː d", "h oː d"])
def test_long_stressed_vowel_in_a_citation_word_is_210_to_245_ms(phones):
    assert 210 <= vowel_ms(phones) <= 245


@pytest.mark.parametrize("phones", ["t a kː", "v ɪ tː", "f ɵ lː", "h a d"])
def test_short_stressed_vowel_in_a_citation_word_is_110_to_140_ms(phones):
    assert 110 <= vowel_ms(phones) <= 140


def test_phrase_final_lengthening():
    utterance = Utterance("tak tak", [word("tak", ("t ɑː k", 1)), word("tak", ("t ɑː k", 1))], [(0, 2)])
    vowels = [ms for ph, ms in durations_ms(utterance) if ph == "ɑː"]
    assert vowels[1] > 1.15 * vowels[0]
    # the same word ending the first of two phrases is lengthened too
    two = Utterance("tak, tak", [word("tak", ("t ɑː k", 1)), word("tak", ("t ɑː k", 1))], [(0, 1), (1, 2)])
    vowels2 = [ms for ph, ms in durations_ms(two) if ph == "ɑː"]
    assert vowels2[0] == pytest.approx(vowels[1])


def test_unstressed_vowel_is_shorter_than_stressed():
    utterance = Utterance("tala", [word("tala", ("t ɑː", 1), ("l a", 0), accent=2)], [(0, 1)])
    stressed_short = vowel_ms("t a kː")
    unstressed = [ms for ph, ms in durations_ms(utterance) if ph == "a"][0]
    assert unstressed < 0.85 * stressed_short


def test_pauses_at_phrase_breaks_longer_after_a_full_stop():
    words = [word("tak", ("t ɑː k", 1)), word("vit", ("v iː t", 1)), word("ful", ("f ʉː l", 1))]
    for w, span in zip(words, [(0, 3), (5, 8), (10, 13)]):
        w.span = span
    utterance = Utterance("tak, vit. ful", words, [(0, 1), (1, 2), (2, 3)])
    timeline = build_timeline(utterance)
    pauses = [(p.start, p.end - p.start) for p in timeline.phones if p.phone == "_"]
    assert len(pauses) == 4  # both edges, the comma, the full stop
    comma, stop = pauses[1][1], pauses[2][1]
    assert stop > comma > 0.1
    assert timeline.phones[0].phone == "_" and timeline.phones[-1].phone == "_"


def test_rate_2_halves_total_duration_within_5_percent():
    utterance = Utterance("tala tack", [word("tala", ("t ɑː", 1), ("l a", 0), accent=2),
                                        word("tack", ("t a kː", 1))], [(0, 1), (1, 2)])
    normal = build_timeline(utterance).duration_s
    fast = build_timeline(utterance, rate=2.0).duration_s
    assert fast == pytest.approx(normal / 2, rel=0.05)
    assert build_timeline(utterance, rate=0.5).duration_s == pytest.approx(normal * 2, rel=0.05)


def test_timeline_links_words_syllables_accent_and_stress():
    utterance = Utterance("tala tack", [word("tala", ("t ɑː", 1), ("l a", 0), accent=2),
                                        word("tack", ("t a kː", 1), accent=1)], [(0, 2)])
    timeline = build_timeline(utterance)
    assert [w.accent for w in timeline.words] == [2, 1]
    assert [s.stress for s in timeline.syllables] == [1, 0, 1]
    assert [s.word for s in timeline.syllables] == [0, 0, 1]
    real = [p for p in timeline.phones if p.phone != "_"]
    assert [p.syllable for p in real] == [0, 0, 1, 1, 2, 2, 2]
    assert timeline.words[0].start == real[0].start and timeline.words[1].end == real[-1].end
    assert timeline.syllables[1].start == real[2].start
    for a, b in zip(timeline.phones, timeline.phones[1:]):
        assert a.end == pytest.approx(b.start)


def test_explain_durations_names_the_rules():
    items = explain_durations(citation("t a kː"))
    k = items[3]
    assert k.phone == "kː" and k.rule.startswith("durations.rules:")
    names = " ".join(r for r, _ in k.factors)
    assert "long-consonant" in names and "phrase-final" in names
    assert k.duration_ms == pytest.approx(k.minimum_ms + (k.inherent_ms - k.minimum_ms)
                                          * math.prod(f for _, f in k.factors), rel=1e-9)


@pytest.mark.parametrize("rate", [0, -1, 10, float("nan")])
def test_bad_rate_is_rejected(rate):
    with pytest.raises(IntraoralError, match="rate"):
        build_timeline(citation("t ɑː k"), rate=rate)


def test_unknown_phone_and_empty_utterance_are_rejected():
    with pytest.raises(IntraoralError, match="unknown phone 'x'"):
        build_timeline(citation("t x k"))
    with pytest.raises(IntraoralError, match="no phones"):
        build_timeline(Utterance("", [], []))


def test_a_word_without_phones_gets_a_zero_length_interval_in_place():
    utterance = Utterance("tak - tak", [word("tak", ("t ɑː k", 1)), Word("-", [], None),
                                        word("tak", ("t ɑː k", 1))], [(0, 3)])
    timeline = build_timeline(utterance)
    empty = timeline.words[1]
    assert empty.start == empty.end == timeline.words[0].end <= timeline.words[2].start


def test_a_stop_is_released_its_vot_before_its_end_unaspirated_after_s():
    """One release rule for every stage (synth.timing.release_times): a voiceless stop's closure
    ends vot_ms (formants.rules) before its end, at most 45 % of its interval; after /s/ of its
    cluster only unaspirated_vot_ms; every other phone's release is its end; a gap is silence."""
    from synth.formant import load_formant_rules
    from synth.frontend import analyse
    from synth.timing import release_times
    from synth.types import Timeline, TimedPhone

    rules = load_formant_rules()
    vot_k = rules.phones["k"].get("vot_ms") / 1000.0
    short = rules.settings["unaspirated_vot_ms"] / 1000.0
    assert short < vot_k
    timeline = build_timeline(analyse("skaka"))
    releases = release_times(timeline)
    ks = [i for i, p in enumerate(timeline.phones) if p.phone.rstrip("ː") == "k"]
    assert len(ks) == 2
    first, second = (timeline.phones[i] for i in ks)
    assert releases[ks[0]] == pytest.approx(first.end - min(short, 0.45 * (first.end - first.start)))
    assert releases[ks[1]] == pytest.approx(second.end - min(vot_k, 0.45 * (second.end - second.start)))
    others = [i for i in range(len(timeline.phones)) if i not in ks]
    assert all(releases[i] == timeline.phones[i].end for i in others)
    # /s/ across a gap (silence) is not the stop's cluster: the stop is aspirated
    gapped = Timeline([TimedPhone("s", 0.0, 0.1), TimedPhone("k", 0.2, 0.3), TimedPhone("a", 0.3, 0.4)])
    assert release_times(gapped)[1] == pytest.approx(0.3 - min(vot_k, 0.045))


def test_the_formant_voices_burst_sounds_at_the_release():
    """The sources use the same release: silence before it, the burst level just after it."""
    from synth.formant import control_tracks, load_formant_rules
    from synth.frontend import analyse
    from synth.timing import release_times

    timeline = build_timeline(analyse("apa"))
    i = next(i for i, p in enumerate(timeline.phones) if p.phone.rstrip("ː") == "p")
    release = release_times(timeline)[i]
    tracks = control_tracks(timeline, 22050)
    burst = load_formant_rules().phones["p"].get("burst")
    level = tracks.frication_db.at(release + [-0.002, 0.0, 0.002])
    assert level[0] == 0.0 and level[1] == pytest.approx(burst) and level[2] == pytest.approx(burst)
    aspiration = tracks.aspiration_db.at([release - 0.002, 0.5 * (release + timeline.phones[i].end)])
    assert aspiration[0] == 0.0 and aspiration[1] > 0.0


def test_articulations_tile_the_timeline_shifted_at_each_stop_release():
    """A phone's articulation ends at its release; the phone after a stop begins its articulation at
    that release (the tract moves towards it during the stop's VOT); elsewhere the phone's own start."""
    from synth.frontend import analyse
    from synth.timing import articulatory_intervals, release_times

    timeline = build_timeline(analyse("kopp kaffe"))
    starts, ends = articulatory_intervals(timeline)
    assert (ends == release_times(timeline)).all()
    assert (starts[1:] == ends[:-1]).all() and starts[0] == timeline.phones[0].start
    stops = [i for i, p in enumerate(timeline.phones[:-1]) if ends[i] < p.end]
    assert len(stops) >= 3                                   # k, p, k (the second p's VOT too)
    for i, p in enumerate(timeline.phones):
        assert starts[i] == (ends[i - 1] if i - 1 in stops else p.start)
        assert starts[i] < ends[i]
