"""The espeak voice: libespeak-ng audio and the Timeline made from its phoneme events."""

from __future__ import annotations

import numpy as np
import pytest

from synth.errors import IntraoralError, MissingDependencyError
from synth.espeak_voice import espeak_voice, load_library, phone_for_espeak
from synth.formats import read_timeline, write_timeline
from synth.phoneset import PAUSE, is_phone

TEXT = "Sju sjösjuka sjömän"


@pytest.fixture(scope="module")
def spoken():
    return espeak_voice(TEXT)  # espeakng-loader is a declared dependency: no skip when it is missing


def test_timeline_ends_within_20_ms_of_the_audio(spoken):
    samples, rate, timeline = spoken
    assert samples.dtype == np.float32 and samples.ndim == 1 and rate > 8000
    audio_s = samples.shape[0] / rate
    assert audio_s > 0.8
    assert abs(timeline.duration_s - audio_s) <= 0.020
    last_spoken = [p for p in timeline.phones if p.phone != PAUSE][-1]
    assert audio_s - 0.3 < last_spoken.end <= audio_s


def test_phones_words_and_syllables(spoken):
    _, _, timeline = spoken
    phones = timeline.phones
    assert phones[0].start == 0.0
    assert all(a.end == b.start for a, b in zip(phones, phones[1:]))
    assert all(p.end > p.start for p in phones)
    assert all(p.phone == PAUSE or is_phone(p.phone) for p in phones)
    assert [w.text for w in timeline.words] == ["Sju", "sjösjuka", "sjömän"]
    first_word = [p.phone for p in phones if p.word == 0]
    assert first_word[0] == "ɧ" and first_word[1] == "ʉː"
    assert sum(p.phone == "ɧ" for p in phones) == 4
    # one syllable per vowel, each syllable inside its word, the first syllable of each word stressed
    vowels = [p for p in phones if p.phone != PAUSE and p.phone in ("ʉː", "œ", "øː", "a", "ɛː")]
    assert len(timeline.syllables) == len(vowels) == 6
    for s in timeline.syllables:
        word = timeline.words[s.word]
        assert word.start <= s.start < s.end <= word.end
    assert [timeline.syllables[k].stress for k in (0, 1, 4)] == [1, 1, 1]


def _band_fraction(segment: np.ndarray, rate: int, above_hz: float) -> float:
    spectrum = np.abs(np.fft.rfft(segment * np.hanning(segment.shape[0]))) ** 2
    freqs = np.fft.rfftfreq(segment.shape[0], 1.0 / rate)
    return float(spectrum[freqs > above_hz].sum() / max(spectrum.sum(), 1e-20))


def test_event_times_match_what_is_heard(spoken):
    """Where the timeline says ɧ the audio is weak fricative noise with more of its energy above 3 kHz;
    at the vowels it is loud and low; the leading pause is silent."""
    samples, rate, timeline = spoken

    def middle(p):
        a, b = int(p.start * rate), int(p.end * rate)
        margin = (b - a) // 5
        return samples[a + margin:b - margin]

    def rms(p):
        return float(np.sqrt(np.mean(middle(p) ** 2)))

    fricatives = [p for p in timeline.phones if p.phone == "ɧ"]
    vowels = [p for p in timeline.phones if p.phone in ("ʉː", "œ", "øː", "a", "ɛː")]
    assert np.median([rms(p) for p in vowels]) > 3 * max(rms(p) for p in fricatives)
    high_fricative = min(_band_fraction(middle(p), rate, 3000.0) for p in fricatives)
    high_vowel = np.median([_band_fraction(middle(p), rate, 3000.0) for p in vowels])
    assert high_fricative > 1.5 * high_vowel
    assert timeline.phones[0].phone == PAUSE
    lead = samples[: int(timeline.phones[0].end * rate)]
    assert lead.size == 0 or np.sqrt(np.mean(lead ** 2)) < 0.05 * np.median([rms(p) for p in vowels])


def test_espeak_timeline_saves_and_loads(spoken, tmp_path):
    _, _, timeline = spoken
    for suffix in (".json", ".TextGrid"):
        write_timeline(timeline, tmp_path / f"t{suffix}")
        assert read_timeline(tmp_path / f"t{suffix}") == timeline


def test_repeatable(spoken):
    """espeak varies its output by a few samples between calls; the phones and their times stay put."""
    _, _, timeline = espeak_voice(TEXT)
    assert [p.phone for p in timeline.phones] == [p.phone for p in spoken[2].phones]
    assert np.allclose([p.end for p in timeline.phones], [p.end for p in spoken[2].phones], atol=0.005)


@pytest.mark.parametrize("name, expected", [
    ("sx", ("ɧ", 0)), ("'u-", ("ʉː", 1)), (",a", ("a", 2)), ("S;", ("ɕ", 0)), ("'Y:", ("øː", 1)),
    ("W", ("œ", 0)), ("8", ("ɵ", 0)), ("s.", ("ʂ", 0)), ("N", ("ŋ", 0)), ("E-", ("ə", 0)), ("_:", ("_", 0)),
    ("R", ("r", 0)), ("'A:", ("ɑː", 1)),
])
def test_espeak_mnemonics(name, expected):
    assert phone_for_espeak(name) == expected


def test_unknown_espeak_phoneme_names_it():
    with pytest.raises(IntraoralError, match=r"espeak phoneme 'Q#' in the word 'x' has no counterpart"):
        phone_for_espeak("Q#", "x")


def test_missing_library_is_one_clear_line():
    with pytest.raises(MissingDependencyError) as info:
        load_library([("/nonexistent/libespeak-ng.so.1", None)])
    assert "pip install espeakng-loader" in str(info.value) and "/nonexistent/libespeak-ng.so.1" in str(info.value)


def test_empty_text():
    with pytest.raises(IntraoralError, match="no text given"):
        espeak_voice("   ")


def test_loan_words_and_language_switches(recwarn):
    """espeak switches to English for 'this' ('(en)' ... '(sv)'); the markers are not phones."""
    assert phone_for_espeak("(en)") is None and phone_for_espeak(";") is None
    assert phone_for_espeak("D") == ("d", 0) and phone_for_espeak("'aI") == ("a", 1)
    samples, rate, timeline = espeak_voice("Hello world, this is jazz.")
    assert abs(timeline.duration_s - samples.shape[0] / rate) <= 0.020
    assert [w.text for w in timeline.words] == ["Hello", "world", "this", "is", "jazz"]
    assert all(p.phone == PAUSE or is_phone(p.phone) for p in timeline.phones)
    assert not [w for w in recwarn if "espeak phoneme" in str(w.message)]
