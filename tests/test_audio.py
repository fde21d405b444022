"""The built-in formant voice, measured on its output signal, and WAV/FLAC reading and writing.

Formants are measured by LPC (autocorrelation method, Levinson-Durbin, roots of the predictor) on
the signal resampled to 11025 Hz; F0 by autocorrelation of the signal. Timelines are built by hand
here so the tests do not depend on the front end or the timing rules.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import find_peaks, lfilter, resample_poly

from synth import phoneset
from synth.audio import formant_voice, read_audio, write_audio
from synth.errors import IntraoralError
from synth.formant import (SectionState, antiresonator_coefficients, control_tracks, load_formant_rules,
                           parse_formant_rules, resonator_coefficients, synthesise, time_varying_section)
from synth.prosody import f0_contour
from synth.types import TimedPhone, TimedSyllable, TimedWord, Timeline

SR = 22050


# --------------------------------------------------------------------------------------------------
# Helpers: hand-made timelines and signal measurements


def hand_timeline(words, pause_s: float = 0.15) -> Timeline:
    """``words``: ``(text, accent, [(stress, [(phone, ms), ...]), ...])``; a pause before and after."""
    phones, timed_words, syllables = [TimedPhone("_", 0.0, pause_s)], [], []
    t = pause_s
    for text, accent, spec in words:
        word_start = t
        for stress, syllable_phones in spec:
            syllable_start = t
            for phone, ms in syllable_phones:
                phones.append(TimedPhone(phone, t, t + ms / 1000.0, len(timed_words), len(syllables)))
                t += ms / 1000.0
            syllables.append(TimedSyllable(syllable_start, t, len(timed_words), stress))
        timed_words.append(TimedWord(text, word_start, t, accent))
    phones.append(TimedPhone("_", t, t + pause_s))
    return Timeline(phones, timed_words, syllables)


def sustained(phone: str, ms: float = 600) -> Timeline:
    return hand_timeline([("x", 1, [(1, [(phone, ms)])])])


def lpc(frame: np.ndarray, order: int) -> np.ndarray:
    """Predictor polynomial ``[1, a1, ..., a_order]`` by the autocorrelation method (Levinson-Durbin)."""
    r = np.correlate(frame, frame, "full")[len(frame) - 1:len(frame) + order]
    a = np.zeros(order + 1)
    a[0] = 1.0
    error = r[0]
    for i in range(1, order + 1):
        k = -(r[i] + a[1:i] @ r[i - 1:0:-1]) / error
        a[1:i + 1] = a[1:i + 1] + k * np.concatenate([a[i - 1:0:-1], [1.0]])
        error *= 1.0 - k * k
    return a


def formants_by_lpc(samples: np.ndarray, sample_rate: int, start_s: float, end_s: float) -> list[float]:
    """Formant frequencies (Hz, ascending, bandwidth < 500 Hz) of a stretch, median over 30 ms frames."""
    x = resample_poly(samples[int(start_s * sample_rate):int(end_s * sample_rate)].astype(float), 1, 2)
    rate = sample_rate / 2
    x = lfilter([1.0, -0.97], [1.0], x)
    size, step = int(0.03 * rate), int(0.01 * rate)
    tracks = []
    for lo in range(0, len(x) - size, step):
        frame = x[lo:lo + size] * np.hamming(size)
        roots = np.roots(lpc(frame, 12))
        roots = roots[np.imag(roots) > 0]
        freqs = np.angle(roots) * rate / (2 * np.pi)
        bws = -np.log(np.abs(roots)) * rate / np.pi
        found = sorted(f for f, b in zip(freqs, bws) if f > 150 and b < 500)
        tracks.append(found[:4] + [np.nan] * (4 - len(found[:4])))
    tracks = np.array(tracks)
    return [float(np.median(col[np.isfinite(col)])) if np.isfinite(col).any() else float("nan") for col in tracks.T]


def f0_track(samples: np.ndarray, sample_rate: int, step_s: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """F0 (Hz; NaN where unvoiced) of the signal every ``step_s``, by normalised autocorrelation."""
    x = samples.astype(float)
    size, step = int(0.04 * sample_rate), int(step_s * sample_rate)
    lo_lag, hi_lag = int(sample_rate / 300), int(sample_rate / 60)
    level = np.sqrt(np.mean(x ** 2))
    times, f0 = [], []
    for lo in range(0, len(x) - size - hi_lag, step):
        seg = x[lo:lo + size + hi_lag]
        head = seg[:size] - seg[:size].mean()
        times.append((lo + size / 2) / sample_rate)
        if np.sqrt(np.mean(head ** 2)) < 0.1 * level:
            f0.append(np.nan)
            continue
        corr = np.array([head @ (seg[lag:lag + size] - seg[lag:lag + size].mean()) for lag in range(lo_lag, hi_lag)])
        norm = np.sqrt((head @ head) * np.array([np.sum((seg[lag:lag + size] - seg[lag:lag + size].mean()) ** 2)
                                                 for lag in range(lo_lag, hi_lag)]))
        best = int(np.argmax(corr / norm))
        if corr[best] / norm[best] < 0.5:
            f0.append(np.nan)
            continue
        # parabolic refinement of the lag
        if 0 < best < len(corr) - 1:
            c0, c1, c2 = corr[best - 1:best + 2] / norm[best - 1:best + 2]
            shift = 0.5 * (c0 - c2) / (c0 - 2 * c1 + c2) if (c0 - 2 * c1 + c2) != 0 else 0.0
        else:
            shift = 0.0
        f0.append(sample_rate / (lo_lag + best + shift))
    return np.array(times), np.array(f0)


def band_energy_fraction(samples: np.ndarray, sample_rate: int, start_s: float, end_s: float,
                         above_hz: float) -> float:
    x = samples[int(start_s * sample_rate):int(end_s * sample_rate)].astype(float)
    spectrum = np.abs(np.fft.rfft(x * np.hanning(len(x)))) ** 2
    freqs = np.fft.rfftfreq(len(x), 1 / sample_rate)
    return float(spectrum[freqs > above_hz].sum() / spectrum.sum())


# --------------------------------------------------------------------------------------------------
# Vowels by LPC


@pytest.fixture(scope="module")
def vowel_formants():
    measured = {}
    for vowel in ("iː", "uː", "ɑː", "a", "eː", "yː", "oː"):
        x = formant_voice(sustained(vowel))
        measured[vowel] = formants_by_lpc(x, SR, 0.3, 0.6)
    return measured


def test_front_vowel_iː_has_high_f2(vowel_formants):
    assert vowel_formants["iː"][1] > 1800


def test_back_rounded_uː_has_low_f2(vowel_formants):
    assert vowel_formants["uː"][1] < 1000


def test_open_ɑː_has_f1_at_least_200_hz_above_iː(vowel_formants):
    assert vowel_formants["ɑː"][0] - vowel_formants["iː"][0] >= 200


@pytest.mark.parametrize("vowel", ["iː", "uː", "ɑː", "a", "eː", "yː", "oː"])
def test_measured_f1_f2_are_near_the_rule_file_targets(vowel_formants, vowel):
    target = load_formant_rules().phones[vowel].formants_hz
    f1, f2 = vowel_formants[vowel][:2]
    assert abs(f1 - target[0]) < 0.2 * target[0] + 40
    assert abs(f2 - target[1]) < 0.15 * target[1] + 60


# --------------------------------------------------------------------------------------------------
# Consonants


@pytest.mark.parametrize("fricative", ["s", "ɕ", "ʂ"])
def test_sibilants_have_most_energy_above_3_khz(fricative):
    tl = hand_timeline([("x", 1, [(1, [("a", 200), (fricative, 250), ("a", 200)])])])
    x = formant_voice(tl)
    mid = tl.phones[2].start + 0.05, tl.phones[2].end - 0.05
    assert band_energy_fraction(x, SR, *mid, 3000) > 0.6


def test_s_has_little_energy_below_its_resonances():
    # a sibilant's spectrum falls steeply below its main peak (/s/ 20-30 dB down at 1-2 kHz); the
    # bare second-order noise resonators left it only 13-16 dB down
    from scipy.signal import welch

    tl = hand_timeline([("x", 1, [(1, [("a", 200), ("s", 250), ("a", 200)])])])
    x = formant_voice(tl).astype(float)
    seg = x[int((tl.phones[2].start + 0.05) * SR):int((tl.phones[2].end - 0.05) * SR)]
    freqs, power = welch(seg, SR, nperseg=512)
    low = power[(freqs >= 1000) & (freqs < 2000)].mean()
    high = power[(freqs >= 6000) & (freqs < 8000)].mean()
    assert 10 * np.log10(high / low) > 20


def test_highpass_coefficients_are_a_second_order_butterworth():
    from scipy.signal import freqz

    from synth.formant import highpass_coefficients

    b, a = highpass_coefficients(3000.0, SR)
    _, h = freqz(b, a, worN=2 * np.pi * np.array([750.0, 1500.0, 3000.0, 9000.0]) / SR)
    level = 20 * np.log10(np.abs(h))
    assert abs(level[2] + 3.0) < 0.1                       # -3 dB at the cutoff
    assert 10.0 < level[1] - level[0] < 13.0                # -12 dB/octave well below it
    assert abs(level[3]) < 0.5                              # flat above


def test_fricative_noise_is_highest_for_s_then_ɕ_ʂ_and_lowest_for_ɧ():
    centroids = {}
    for fricative in ("s", "ɕ", "ʂ", "ɧ"):
        tl = hand_timeline([("x", 1, [(1, [("a", 200), (fricative, 250), ("a", 200)])])])
        x = formant_voice(tl)
        seg = x[int((tl.phones[2].start + 0.05) * SR):int((tl.phones[2].end - 0.05) * SR)].astype(float)
        spectrum = np.abs(np.fft.rfft(seg * np.hanning(len(seg)))) ** 2
        freqs = np.fft.rfftfreq(len(seg), 1 / SR)
        centroids[fricative] = float((freqs * spectrum).sum() / spectrum.sum())
    assert centroids["s"] > centroids["ɕ"] > centroids["ʂ"] > centroids["ɧ"]
    assert centroids["ɧ"] < 2500  # the Swedish sj-sound is a dull, low hiss


def test_fricative_is_weaker_than_vowel_and_voiceless_closure_is_near_silent():
    tl = hand_timeline([("x", 1, [(1, [("a", 200), ("s", 200), ("a", 200), ("t", 150), ("a", 200)])])])
    x = formant_voice(tl).astype(float)

    def rms(i, trim=0.03):
        p = tl.phones[i]
        seg = x[int((p.start + trim) * SR):int((p.end - trim) * SR)]
        return np.sqrt(np.mean(seg ** 2))

    closure = x[int((tl.phones[4].start + 0.02) * SR):int((tl.phones[4].end - 0.07) * SR)]
    assert rms(2) < rms(1) and rms(2) > 0.02 * rms(1)
    assert np.sqrt(np.mean(closure ** 2)) < 0.02 * rms(1)


def _periodicity(x: np.ndarray) -> float:
    """Largest normalised autocorrelation at lags of 60..300 Hz (1 = perfectly periodic)."""
    x = x - x.mean()
    lags = range(int(SR / 300), int(SR / 60))
    size = len(x) - max(lags)
    return max(float(x[:size] @ x[lag:lag + size]) / np.sqrt((x[:size] @ x[:size]) * (x[lag:lag + size] @ x[lag:lag + size]))
               for lag in lags)


def test_voiceless_stop_release_has_burst_and_aspiration_before_voicing():
    tl = hand_timeline([("x", 1, [(1, [("a", 200), ("t", 150), ("a", 250)])])])
    x = formant_voice(tl).astype(float)
    stop, vowel = tl.phones[2], tl.phones[3]
    release = x[int((stop.end - 0.045) * SR):int((stop.end - 0.002) * SR)]
    closure = x[int((stop.start + 0.02) * SR):int((stop.start + 0.08) * SR)]
    voiced = x[int((vowel.start + 0.05) * SR):int((vowel.start + 0.1) * SR)]
    assert np.sqrt(np.mean(release ** 2)) > 5 * np.sqrt(np.mean(closure ** 2)) + 1e-6
    # the release is aspiration noise, the vowel after it is voiced
    assert _periodicity(release) < 0.5 < 0.75 < _periodicity(voiced)


def test_stop_after_s_is_unaspirated_as_in_swedish_sk():
    from rules.ruleset import default_rules

    # up to 3 ms before an unaspirated release the closure is still silent; an aspirated one is noisy here
    window_end_s = default_rules().formants.settings["unaspirated_vot_ms"] / 1000.0 + 0.003

    def release_level(phones):
        tl = hand_timeline([("x", 1, [(1, phones)])])
        x = formant_voice(tl).astype(float)
        stop = next(p for p in tl.phones if p.phone == "k")
        return np.sqrt(np.mean(x[int((stop.end - 0.045) * SR):int((stop.end - window_end_s) * SR)] ** 2))

    aspirated = release_level([("a", 200), ("k", 130), ("a", 200)])
    after_s = release_level([("a", 200), ("s", 120), ("k", 130), ("a", 200)])
    assert after_s < 0.3 * aspirated


@pytest.mark.parametrize("nasal", ["m", "n", "ŋ"])
def test_nasal_murmur_is_low_frequency_and_weaker_than_the_vowel(nasal):
    tl = hand_timeline([("x", 1, [(1, [("a", 200), (nasal, 150), ("a", 200)])])])
    x = formant_voice(tl).astype(float)
    murmur, vowel = tl.phones[2], tl.phones[1]
    murmur_high = band_energy_fraction(x, SR, murmur.start + 0.04, murmur.end - 0.04, 1000)
    vowel_high = band_energy_fraction(x, SR, vowel.start + 0.04, vowel.end - 0.04, 1000)
    assert murmur_high < 0.02 and vowel_high > 5 * murmur_high

    def rms(p):
        seg = x[int((p.start + 0.04) * SR):int((p.end - 0.04) * SR)]
        return np.sqrt(np.mean(seg ** 2))

    assert -20 < 20 * np.log10(rms(murmur) / rms(vowel)) < -3


def test_unstressed_syllable_is_quieter_than_the_stressed_one():
    tl = hand_timeline([("x", 2, [(1, [("m", 80), ("a", 200)]), (0, [("m", 80), ("a", 200)])])])
    x = formant_voice(tl).astype(float)

    def rms(p):
        return np.sqrt(np.mean(x[int((p.start + 0.05) * SR):int((p.end - 0.05) * SR)] ** 2))

    assert rms(tl.phones[4]) < 0.85 * rms(tl.phones[2])


# --------------------------------------------------------------------------------------------------
# Word accents, measured on the signal


def _accent_word(accent: int) -> Timeline:
    # a two-syllable all-voiced word, 'mɑːlan', spoken with accent 1 or accent 2
    return hand_timeline([("målan", accent, [(1, [("m", 90), ("ɑː", 230)]), (0, [("l", 80), ("a", 110), ("n", 140)])])])


def _peaks(tl: Timeline) -> np.ndarray:
    x = formant_voice(tl)
    times, f0 = f0_track(x, SR)
    word = tl.words[0]
    inside = (times > word.start) & (times < word.end) & np.isfinite(f0)
    track = f0[inside]
    assert inside.sum() > 0.7 * (word.end - word.start) / 0.01, "the all-voiced word should be voiced throughout"
    peaks, _ = find_peaks(track, prominence=4.0)
    return times[inside][peaks]


def test_accent_1_word_has_one_f0_peak_measured_on_the_signal():
    assert len(_peaks(_accent_word(1))) == 1


def test_accent_2_word_has_two_f0_peaks_measured_on_the_signal():
    peaks = _peaks(_accent_word(2))
    assert len(peaks) == 2
    tl = _accent_word(2)
    # the first on the stressed syllable, the second in the following one
    assert tl.syllables[0].start < peaks[0] < tl.syllables[0].end
    assert tl.syllables[1].start < peaks[1] < tl.syllables[1].end + 0.02


def test_accent_1_peak_comes_earlier_in_the_stressed_syllable_than_accent_2():
    assert _peaks(_accent_word(1))[0] < _peaks(_accent_word(2))[0]


@pytest.mark.parametrize("word, accent, n_peaks", [("lammen", 1, 1), ("nålen", 1, 1), ("malen", 1, 1),
                                                    ("mamma", 2, 2), ("måla", 2, 2), ("måne", 2, 2)])
def test_accents_of_real_words_through_front_end_and_timing(word, accent, n_peaks):
    from synth.frontend import analyse
    from synth.timing import build_timeline

    tl = build_timeline(analyse(word))
    assert tl.words[0].accent == accent
    assert len(_peaks(tl)) == n_peaks


def test_close_vowel_has_higher_intrinsic_f0_than_open_vowel():
    medians = {}
    for vowel in ("iː", "ɑː"):
        times, f0 = f0_track(formant_voice(sustained(vowel)), SR)
        medians[vowel] = np.nanmedian(f0[(times > 0.3) & (times < 0.6)])
    assert medians["iː"] - medians["ɑː"] > 5


def test_timeline_without_accents_gets_peaks_on_its_heavy_syllables():
    # as read from an MBROLA .pho: one word, no accents, no stress; two long vowels, one short + long consonant
    phones = [("m", 80), ("ɑː", 200), ("l", 70), ("a", 90), ("n", 80), ("ɪ", 100), ("nː", 120), ("uː", 220), ("m", 90)]
    tl = hand_timeline([("x", None, [(0, phones)])])
    times, f0 = f0_track(formant_voice(tl), SR)
    voiced = np.isfinite(f0)
    peaks, _ = find_peaks(f0[voiced], prominence=4.0)
    assert len(peaks) == 3


def test_phrase_declination_lowers_f0_over_the_phrase():
    word = ("mɑːlan", 1, [(1, [("m", 90), ("ɑː", 230)]), (0, [("l", 80), ("a", 110), ("n", 140)])])
    tl = hand_timeline([word] * 4)
    times = np.array([w.start + 0.12 for w in tl.words])
    contour = f0_contour(tl, times)
    assert np.all(np.diff(contour) < 0)
    assert f0_contour(tl, np.array([tl.words[-1].end - 0.01]))[0] < 90


def test_voice_grows_softer_over_a_phrase():
    word = ("mɑːlan", 1, [(1, [("m", 90), ("ɑː", 230)]), (0, [("l", 80), ("a", 110), ("n", 140)])])
    tl = hand_timeline([word] * 4)
    x = formant_voice(tl).astype(float)
    vowels = [p for p in tl.phones if p.phone == "ɑː"]
    levels = [np.sqrt(np.mean(x[int((p.start + 0.05) * SR):int((p.end - 0.05) * SR)] ** 2)) for p in vowels]
    assert levels[-1] < 0.8 * levels[0]


# --------------------------------------------------------------------------------------------------
# Length, determinism, filters, rule file


def test_output_length_equals_timeline_duration_exactly():
    tl = hand_timeline([("x", 1, [(1, [("s", 123.4), ("a", 201.7)])])], pause_s=0.1234)
    for rate in (16000, 22050, 44100):
        x = formant_voice(tl, sample_rate=rate)
        assert x.dtype == np.float32 and x.ndim == 1
        assert len(x) == round(tl.duration_s * rate)
        assert np.all(np.isfinite(x)) and np.max(np.abs(x)) <= 1.0


def test_two_runs_are_byte_identical():
    tl = _accent_word(2)
    assert formant_voice(tl).tobytes() == formant_voice(tl).tobytes()


def test_every_phone_of_the_set_synthesises_and_long_consonants_work():
    phones = [(p, 120) for p in phoneset.phone_table()] + [("kː", 150), ("sː", 150)]
    tl = hand_timeline([("all", 2, [(1, phones[:30]), (2, phones[30:])])])
    x = formant_voice(tl)
    assert len(x) == round(tl.duration_s * SR) and np.all(np.isfinite(x)) and np.max(np.abs(x)) > 0.1


def test_unknown_phone_and_bad_rate_are_rejected():
    with pytest.raises(IntraoralError, match="unknown phone 'x'"):
        formant_voice(sustained("x"))
    with pytest.raises(IntraoralError, match="sample rate"):
        formant_voice(sustained("a"), sample_rate=100)


def test_silence_between_phones_is_a_pause():
    tl = Timeline([TimedPhone("a", 0.1, 0.3), TimedPhone("_", 0.3, 0.5), TimedPhone("a", 0.5, 0.7)])
    x = formant_voice(tl).astype(float)

    def rms(a, b):
        return np.sqrt(np.mean(x[int(a * SR):int(b * SR)] ** 2))

    assert rms(0.0, 0.09) == 0.0
    assert rms(0.33, 0.47) < 0.001 * rms(0.15, 0.25)


def test_a_gap_or_no_phones_is_refused_as_by_every_stage():
    """Timeline.check, the one validator: the voice refuses what the writers refuse."""
    with pytest.raises(IntraoralError, match="phones must be contiguous"):
        formant_voice(Timeline([TimedPhone("a", 0.1, 0.3), TimedPhone("a", 0.5, 0.7)]))
    with pytest.raises(IntraoralError, match="no phones"):
        formant_voice(Timeline(phones=[]))


def _frame_by_frame_reference(x, b, a, hop):
    """Per-frame lfilter with the state rebuilt from the last inputs and outputs (a slow reference)."""
    out = np.empty(len(x))
    x1 = x2 = y1 = y2 = 0.0
    for k in range(-(-len(x) // hop)):
        lo, hi = k * hop, min((k + 1) * hop, len(x))
        zi = [b[k, 1] * x1 + b[k, 2] * x2 - a[k, 1] * y1 - a[k, 2] * y2, b[k, 2] * x1 - a[k, 2] * y1]
        out[lo:hi], _ = lfilter(b[k], a[k], x[lo:hi], zi=zi)
        x1, x2, y1, y2 = x[hi - 1], x[hi - 2], out[hi - 1], out[hi - 2]
    return out


@pytest.mark.parametrize("kind", ["resonator", "antiresonator"])
def test_vectorised_time_varying_filter_equals_frame_by_frame_recursion(kind):
    rng = np.random.default_rng(3)
    hop = 110
    x = rng.standard_normal(hop * 300 + 17)
    n_frames = -(-len(x) // hop)
    freq = np.linspace(300, 3000, n_frames)
    bw = np.linspace(60, 300, n_frames)
    make = resonator_coefficients if kind == "resonator" else antiresonator_coefficients
    b, a = make(freq, bw, SR)
    fast = time_varying_section(x, b, a, hop, chunk_frames=64)
    slow = _frame_by_frame_reference(x, b, a, hop)
    assert np.max(np.abs(fast - slow)) < 1e-9 * np.max(np.abs(slow))


def test_time_varying_filter_carries_its_state_across_calls():
    rng = np.random.default_rng(4)
    hop = 110
    x = rng.standard_normal(hop * 40)
    freq = np.linspace(500, 2500, 40)
    b, a = resonator_coefficients(freq, np.full(40, 80.0), SR)
    whole = time_varying_section(x, b, a, hop)
    state = SectionState()
    parts = [time_varying_section(x[lo * hop:hi * hop], b[lo:hi], a[lo:hi], hop, state=state)
             for lo, hi in ((0, 7), (7, 8), (8, 40))]
    assert np.allclose(np.concatenate(parts), whole, rtol=0, atol=1e-9 * np.max(np.abs(whole)))


@pytest.mark.parametrize("b, a", [([0.3], [1.0, -0.7]),                 # the glottal tilt (one pole)
                                  ([1.0, -0.5], [1.0]),                 # the lip tilt (FIR)
                                  ([1.0, -1.0], [1.0, -0.995]),         # the DC blocker
                                  ([0.02, 0.0, -0.02], [1.0, -1.6, 0.9]),  # a resonator
                                  ([2.0, 1.0], [2.0, -1.0])])           # a[0] != 1
def test_fixed_filter_equals_lfilter_block_by_block(b, a):
    """The fixed filters (tilt, F5..F7, lips, noise resonators, DC blocker) run NumPy's recursion
    instead of scipy.signal.lfilter, whose import cost seconds of every process's start-up."""
    from synth.formant import _FixedFilter

    x = np.random.default_rng(5).standard_normal(5000)
    fixed = _FixedFilter(b, a)
    parts = [fixed(x[lo:hi]) for lo, hi in ((0, 1), (1, 300), (300, 300), (300, 4099), (4099, 5000))]
    reference = lfilter(b, a, x)
    assert np.max(np.abs(np.concatenate(parts) - reference)) < 1e-9 * np.max(np.abs(reference))


def test_making_sound_does_not_import_scipy_signal_or_interpolate():
    """Every batch worker and every synth process paid 1.5-4 s for `import scipy.signal`, and the
    articulatory voice 0.5-0.7 s more for scipy.interpolate (the palate's midline)."""
    import subprocess
    import sys
    from pathlib import Path

    script = ("import sys; from synth.audio import formant_voice_file; from synth.frontend import analyse; "
              "from synth.timing import build_timeline; from synth.articulatory import articulatory_voice; "
              "timeline = build_timeline(analyse('Sju sjömän.')); audio = formant_voice_file(timeline); "
              "assert len(audio) > 10000 and len(articulatory_voice(timeline)) > 10000; "
              "print('scipy.signal' in sys.modules, 'scipy.interpolate' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                          cwd=Path(__file__).resolve().parents[1])
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[-2:] == ["False", "False"]


def test_signal_does_not_depend_on_the_block_size():
    tl = hand_timeline([("x", 2, [(1, [("s", 120), ("a", 150), ("t", 100)]), (2, [("m", 80), ("iː", 200), ("ɕ", 150)])])])
    tracks = control_tracks(tl, SR)
    default = synthesise(tracks)
    small_blocks = synthesise(tracks, block_frames=7)
    assert default.dtype == np.float32 and small_blocks.shape == default.shape
    assert np.max(np.abs(default - small_blocks)) < 1e-5


def test_formant_tracks_move_smoothly_between_phones():
    tl = hand_timeline([("x", 1, [(1, [("iː", 200), ("uː", 200)])])])
    tracks = control_tracks(tl, SR)
    f2 = tracks.formants_hz[:, 1]
    assert np.max(np.abs(np.diff(f2))) < 120  # Hz per 5 ms frame: a glide, not a jump
    t = tracks.frame_times_s
    assert f2[np.argmin(np.abs(t - 0.25))] > 2000 and f2[np.argmin(np.abs(t - 0.45))] < 800


def test_offglide_moves_the_long_vowel_towards_its_end_value():
    tl = sustained("uː", 300)
    tracks = control_tracks(tl, SR)
    t = tracks.frame_times_s
    f2 = tracks.formants_hz[:, 1]
    vowel = tl.phones[1]
    middle = f2[np.argmin(np.abs(t - (vowel.start + 0.45 * vowel.duration_s)))]
    late = f2[np.argmin(np.abs(t - (vowel.end - 0.03)))]
    assert middle == pytest.approx(620, abs=15)
    assert late < middle - 25


def test_short_vowel_undershoots_towards_its_consonants():
    def f2_at_middle(ms):
        tl = hand_timeline([("x", 1, [(1, [("t", 100), ("ʊ", ms), ("t", 100)])])])
        tracks = control_tracks(tl, SR)
        vowel = tl.phones[2]
        middle = np.argmin(np.abs(tracks.frame_times_s - (vowel.start + vowel.end) / 2))
        return tracks.formants_hz[middle, 1]

    target = load_formant_rules().phones["ʊ"].formants_hz[1]
    assert abs(f2_at_middle(300) - target) < 20
    assert f2_at_middle(50) > target + 100  # pulled up towards the dental locus


def test_shipped_rule_file_covers_every_phone():
    rules = load_formant_rules()
    assert set(rules.phones) == set(phoneset.phone_table())


@pytest.mark.parametrize("line, message", [
    ("iː 255 2190 3150 3700 55 90 150", r":2:\d+: expected 4 formants and 4 bandwidths"),
    ("iː 255 abc 3150 3700 55 90 150 250", r":2:8: expected a number"),
    ("xx 255 2190 3150 3700 55 90 150 250", r":2:1: unknown phone 'xx'"),
    ("iː 255 2190 3150 3700 55 90 150 250 AV=60 colour=3", r":2:43: expected key=value"),
    ("set F5=4500 Q=3", r":2:13: expected NAME=VALUE"),
], ids=["too-few-columns", "not-a-number", "unknown-phone", "unknown-key", "unknown-setting"])
def test_rule_file_syntax_errors_name_file_line_and_column(line, message):
    text = "# a broken file\n" + line + "\n"
    with pytest.raises(IntraoralError, match="broken.rules" + message):
        parse_formant_rules(text, "broken.rules")


def test_rule_file_missing_a_phone_is_rejected():
    from rules import read_rule_text

    text = "\n".join(l for l in read_rule_text("formants.rules").splitlines() if not l.startswith("ɧ "))
    with pytest.raises(IntraoralError, match="no line for phone.*ɧ"):
        parse_formant_rules(text, "formants.rules")


# --------------------------------------------------------------------------------------------------
# WAV / FLAC


@pytest.mark.parametrize("suffix", [".wav", ".flac"])
def test_write_then_read_round_trip(tmp_path, suffix):
    x = formant_voice(_accent_word(1))
    path = tmp_path / f"out{suffix}"
    write_audio(path, x, SR)
    y, rate = read_audio(path)
    assert rate == SR and len(y) == len(x)
    assert np.max(np.abs(y - x)) < 2.0 / 32768
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_stereo_file_is_read_as_mono(tmp_path):
    import soundfile

    left = np.linspace(-0.5, 0.5, 1000)
    soundfile.write(str(tmp_path / "stereo.wav"), np.stack([left, np.zeros(1000)], axis=1), 16000)
    samples, rate = read_audio(tmp_path / "stereo.wav")
    assert rate == 16000 and samples.shape == (1000,) and samples.dtype == np.float32
    assert np.allclose(samples, left / 2, atol=1e-4)


def test_unreadable_audio_names_the_file(tmp_path):
    bad = tmp_path / "noise.wav"
    bad.write_bytes(b"this is not a wav file at all")
    with pytest.raises(IntraoralError, match="noise.wav: cannot read audio"):
        read_audio(bad)
    with pytest.raises(IntraoralError, match="missing.wav: audio file not found"):
        read_audio(tmp_path / "missing.wav")


def test_write_audio_rejects_bad_suffix_and_leaves_no_file(tmp_path):
    with pytest.raises(IntraoralError, match="must end in .wav or .flac"):
        write_audio(tmp_path / "out.mp3", np.zeros(10), SR)
    with pytest.raises(IntraoralError, match="NaN"):
        write_audio(tmp_path / "out.wav", np.array([0.0, np.nan]), SR)
    with pytest.raises(IntraoralError, match="does not exist"):
        write_audio(tmp_path / "no" / "out.wav", np.zeros(10), SR)
    assert list(tmp_path.iterdir()) == []


def test_glottal_pulses_are_periodic_and_equal_at_a_steady_f0():
    """No jitter, no shimmer (synth.formant.JITTER, SHIMMER: the benchmark's recogniser understood
    both voices better without them): at a steady 100 Hz every glottal period is 10 ms long to the
    sample and every pulse as strong (to the sampling of the pulse), whatever the noise seed."""
    from synth.formant import _GlottalSource

    sr, n = 22050, 22050
    for seed in (1, 2):
        source = _GlottalSource(n, 100.0, sr, np.random.default_rng(seed))
        pulse, open_phase = source(np.full(n, 100.0), 0)
        closures = np.flatnonzero(open_phase[:-1] & ~open_phase[1:])         # the glottis closes
        periods = np.diff(closures)
        assert periods.size >= 95
        assert periods.min() >= 220 and periods.max() <= 221                # 220.5 samples
        peaks = np.array([pulse[a:b].min() for a, b in zip(closures[:-1], closures[1:])])
        assert np.ptp(peaks) < 0.03 * abs(peaks.mean())     # 1.5 %: the half-sample phase of 220.5


def test_voiced_velar_stop_has_the_longest_voice_onset_of_the_voiced_stops():
    """VOT grows as the place moves back (Cho & Ladefoged 1999): /ɡ/ (vot_ms 20) releases at
    least 8 ms before its end, earlier than /b/ and /d/ (8 and 10 ms); the recogniser heard the
    shorter /ɡ/ of 12 ms as an approximant more often (lägenhet -> lähenhet)."""
    from synth.timing import release_times

    vots = {}
    for stop in ("b", "d", "ɡ"):
        tl = hand_timeline([("x", 1, [(1, [("a", 200), (stop, 90), ("a", 200)])])])
        vots[stop] = tl.phones[2].end - release_times(tl)[2]
    assert vots["ɡ"] >= max(vots["b"], vots["d"]) + 0.008, vots
