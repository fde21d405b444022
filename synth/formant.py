"""The built-in formant voice: a Klatt-style cascade/parallel formant synthesiser in NumPy/SciPy.

Three steps, each vectorised:

1. :func:`control_tracks`: the Timeline and ``rules/formants.rules`` give per-phone targets
   (formants, bandwidths, source levels) placed as keypoints and interpolated across phone
   boundaries at the control rate (:data:`CONTROL_PERIOD_S`); source levels are interpolated at the
   sample rate so bursts are sharp. F0 comes from :mod:`synth.prosody`.
2. Sources: a KLGLOTT88-style glottal flow derivative at the F0 contour (phase accumulation over all
   samples at once) with jitter and shimmer, aspiration and frication noise from a seeded generator,
   stop bursts.
3. Filters: the cascade (nasal zero, nasal pole, F1..F4, fixed F5..F7) and the parallel branch
   (F2, F3, F4, two fixed noise resonators N5 and N6 that also carry the voice above 4 kHz, and a
   bypass) are second-order sections whose coefficients change every control frame.
   :func:`time_varying_section` computes the direct-form-I recursion with the state carried across
   frames without a Python loop over samples: all frames run side by side, and the state each frame
   starts from comes out of an associative scan (equal to filtering frame by frame with
   ``scipy.signal.lfilter`` and a rebuilt ``zi``; tested), so coefficient changes cause no clicks.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from synth import phoneset
from synth.errors import IntraoralError
from synth.prosody import f0_contour, intensity_offset_db
from synth.timing import voice_onset_times, with_gaps_as_pauses
from synth.types import TimedPhone, Timeline

CONTROL_PERIOD_S = 0.005
"""Control rate of the formant and bandwidth tracks (one frame per 5 ms, as in Klatt 1980)."""
SEED = 20031
"""Seed of the noise generator: the same Timeline always gives the same samples."""
OPEN_QUOTIENT = 0.6
"""Fraction of each glottal period the glottis is open."""
TILT_POLE = 0.2
"""One-pole low-pass on the glottal source (spectral tilt)."""
JITTER = 0.0
"""Relative size of the slow random F0 perturbation (0: none). Natural voices have some (0.006 was
used, with SHIMMER 0.03), but the speech recogniser of the intelligibility benchmark understood the
voices better without either: articulatory voice, 70 sentences x 3 seeds, WER 79.3 % against 81.6 %
(CER 43.1 against 45.4 %); without jitter alone 79.5 %, without shimmer alone 80.3 %."""
SHIMMER = 0.0
"""Relative standard deviation of the amplitude of successive glottal pulses (0: none; see JITTER)."""
BREATH_NOISE = 0.02
"""Amplitude of the breathy noise that goes with voicing (relative to the voicing amplitude), while
the glottis is open; 30 % of it while it is closed."""
INTRINSIC_F0_HZ = {"close": 5.0, "near-close": 3.5, "close-mid": 2.0, "mid": 0.0, "open-mid": -1.5,
                   "near-open": -3.0, "open": -4.0}
"""Intrinsic F0 of stressed vowels by height: close vowels are spoken on a slightly higher pitch."""
UNDERSHOOT_TIME_S = 0.035
"""Time constant of vowel undershoot: a 70 ms vowel gets 86 % of the way to its target."""
UNSTRESSED_DB = -4.0
"""Voicing level of phones in unstressed syllables, relative to the rule file's AV."""
OUTPUT_PEAK = 0.8
"""The waveform is scaled so its largest sample is this (full scale is 1.0)."""
NOISE_HIGHPASS_FRACTION = 0.5
"""The fixed noise resonators N5 and N6 (sibilant frication, the voice above 4 kHz) are preceded by a
second-order high-pass at this fraction of their frequency: a sibilant has little energy below its
main resonance (the spectrum of /s/ rises steeply to its peak above 4 kHz); with the resonators
alone /s/ was only 13-16 dB weaker at 1-2 kHz than at its peak, with the high-pass 25-35 dB."""
PARALLEL_KEYS = ("A2", "A3", "A4", "A5", "A6", "AB", "ABH")
"""The parallel branch's noise spectrum keys of a phone: A2..A4 (tracking resonators), A5, A6 (fixed
noise resonators), AB (the flat bypass) and ABH (the bypass through a second-order high-pass at the
global BHP: frication at the lips, /f v/, has no cavity in front of it and little energy below 1-2
kHz, while a labial burst keeps its low frequencies)."""
BYPASS_HIGHPASS_DEFAULT_HZ = 1500.0
"""BHP where a formants.rules file has none (files written before the key existed)."""
DEVOICED_SONORANT_DEFAULT_MS = 0.0
"""devoiced_sonorant_ms where a formants.rules file has none: no devoicing (files written before
the key existed sound as they did)."""
DEVOICED_AFTER_ASPIRATION = ("lateral",)
"""Manners of the consonants whose start an aspirated stop before them devoices (Swedish /kl pl/:
the aspiration runs on through the lateral, [kʰl̥]). Not /r/: its tract is an alveolar
constriction, and aspiration through it was heard as a /t/ release (krita -> treta)."""
_OFF_DB = -60.0
_SETTING_KEYS = {"AV", "AH", "AF", *PARALLEL_KEYS, "end_F1", "end_F2", "end_F3", "burst", "burst_ms", "vot_ms",
                 "coart", "nasal", "tap", "hf", "sublingual_F3"}
_GLOBAL_KEYS = {"F5", "B5", "F6", "B6", "F7", "B7", "N5", "NB5", "N6", "NB6", "HV5", "HV6", "FNP", "BNP", "BNZ", "BHP",
                "vowel_transition_ms", "consonant_transition_ms", "smoothing_ms", "unaspirated_vot_ms",
                "devoiced_sonorant_ms"}
RULE_FILE = "formants.rules"


# --------------------------------------------------------------------------------------------------
# Rule file


@dataclass(frozen=True)
class PhoneAcoustics:
    """Acoustic targets of one phone from ``rules/formants.rules``."""

    symbol: str
    formants_hz: tuple[float | None, float | None, float | None, float | None]
    """F1..F4 targets (vowels) or loci (consonants); ``None`` = the nearest vowel's value."""
    bandwidths_hz: tuple[float, float, float, float]
    settings: dict = field(default_factory=dict)
    """The ``key=value`` settings of the line (dB, ms, Hz or a 0..1 factor)."""
    line: int = 0

    def get(self, key: str, default: float = 0.0) -> float:
        return float(self.settings.get(key, default))


@dataclass(frozen=True)
class FormantRules:
    """All phones' acoustic targets and the global settings."""

    phones: dict
    settings: dict
    path: str


def _assignments(tokens, path, number: int, keys, form: str):
    """Yield ``(where, name, value)`` for ``NAME=number`` tokens [(column, text)], NAME from ``keys``;
    anything else is an :class:`IntraoralError` at ``path:line:column`` naming the expected ``form``."""
    for column, token in tokens:
        name, eq, value = token.partition("=")
        where = f"{path}:{number}:{column}"
        if not eq or name not in keys:
            raise IntraoralError(f"{where}: expected {form} one of {', '.join(sorted(keys))}, found {token!r}")
        yield where, name, _number(value, where, name)


def _number(token: str, where: str, what: str) -> float:
    from synth.textfile import finite_number

    return finite_number(token, where, f"a number for {what}")


def _columns(raw: str) -> list[tuple[int, str]]:
    """Tokens of a line with their 1-based columns (comments removed)."""
    text = raw.split("#", 1)[0]
    tokens, col = [], 0
    for part in text.split():
        col = text.index(part, col)
        tokens.append((col + 1, part))
        col += len(part)
    return tokens


def parse_formant_rules(text: str, path: str = RULE_FILE) -> FormantRules:
    """Parse the text of a formant rule file (syntax in the file's header).

    Raises :class:`IntraoralError` ``path:line:column: what was expected`` on any error, and when
    a phone of ``rules/phones.txt`` has no line.
    """
    phones: dict[str, PhoneAcoustics] = {}
    settings: dict[str, float] = {}
    table = phoneset.phone_table()
    for number, raw in enumerate(text.splitlines(), start=1):
        tokens = _columns(raw)
        if not tokens:
            continue
        col, first = tokens[0]
        if first == "set":
            if len(tokens) == 1:
                raise IntraoralError(f"{path}:{number}:{col}: expected NAME=VALUE after 'set'")
            for _, name, value in _assignments(tokens[1:], path, number, _GLOBAL_KEYS, "NAME=VALUE with NAME"):
                settings[name] = value
            continue
        if first not in table:
            raise IntraoralError(f"{path}:{number}:{col}: unknown phone {first!r} "
                                 "(expected a symbol of rules/phones.txt or 'set')")
        if first in phones:
            raise IntraoralError(f"{path}:{number}:{col}: phone {first!r} already has a line "
                                 f"(line {phones[first].line})")
        if len(tokens) < 9:
            c = tokens[-1][0] + len(tokens[-1][1])
            raise IntraoralError(f"{path}:{number}:{c}: expected 4 formants and 4 bandwidths after "
                                 f"{first!r}, found {len(tokens) - 1} values")
        formants: list[float | None] = []
        for c, token in tokens[1:5]:
            if token == "-":
                formants.append(None)
                continue
            value = _number(token, f"{path}:{number}:{c}", "a formant frequency (Hz)")
            if not 50.0 <= value <= 8000.0:
                raise IntraoralError(f"{path}:{number}:{c}: formant frequency {value:g} Hz outside 50..8000")
            formants.append(value)
        bandwidths = []
        for c, token in tokens[5:9]:
            value = _number(token, f"{path}:{number}:{c}", "a bandwidth (Hz)")
            if not 10.0 <= value <= 3000.0:
                raise IntraoralError(f"{path}:{number}:{c}: bandwidth {value:g} Hz outside 10..3000")
            bandwidths.append(value)
        feats = table[first]
        values: dict[str, float] = {"AV": 60.0 if feats.voicing == "voiced" else 0.0}
        for where, name, value in _assignments(tokens[9:], path, number, _SETTING_KEYS, "key=value with key"):
            values[name] = value
            if name == "coart" and not 0.0 <= values[name] <= 1.0:
                raise IntraoralError(f"{where}: coart must be between 0 and 1, found {value}")
        if feats.is_vowel and None in formants:
            raise IntraoralError(f"{path}:{number}:{col}: vowel {first!r} needs all four formants")
        phones[first] = PhoneAcoustics(first, tuple(formants), tuple(bandwidths), values, number)
    missing = [s for s in table if s not in phones]
    if missing:
        raise IntraoralError(f"{path}: no line for phone(s) {' '.join(missing)} of rules/phones.txt")
    settings.setdefault("BHP", BYPASS_HIGHPASS_DEFAULT_HZ)
    settings.setdefault("devoiced_sonorant_ms", DEVOICED_SONORANT_DEFAULT_MS)
    absent = _GLOBAL_KEYS - settings.keys()
    if absent:
        raise IntraoralError(f"{path}: missing global setting(s) {', '.join(sorted(absent))} (set NAME=VALUE)")
    return FormantRules(phones=phones, settings=settings, path=path)


def load_formant_rules(path: str | os.PathLike | None = None) -> FormantRules:
    """Parse ``formants.rules``: ``path``, else the shipped file. Cached until the file changes.
    (A whole rule folder is read with :meth:`rules.ruleset.RuleSet.load`.)"""
    from rules import rule_file

    target = Path(path) if path is not None else rule_file(RULE_FILE)
    try:
        stat = target.stat()
    except OSError as exc:
        raise IntraoralError(f"{target}: cannot read formant rules: {exc.strerror}") from None
    return _parse_cached(str(target), (stat.st_mtime_ns, stat.st_size))


@lru_cache(maxsize=4)
def _parse_cached(path: str, _version: tuple) -> FormantRules:
    from synth.textfile import read_text_file

    return parse_formant_rules(read_text_file(path, "formant rules"), path)


def _default_formant_rules() -> FormantRules:
    from rules.ruleset import default_rules

    return default_rules().formants


def acoustics(rules: FormantRules, symbol: str) -> PhoneAcoustics:
    """Targets of ``symbol`` (a long consonant uses its base's line)."""
    return rules.phones[phoneset.base_symbol(symbol)]


# --------------------------------------------------------------------------------------------------
# Control tracks


@dataclass(frozen=True)
class Curve:
    """A piecewise-linear curve through keypoints (``times_s`` ascending, s), held flat outside them."""

    times_s: np.ndarray
    values: np.ndarray
    default: float = 0.0

    def at(self, times_s: np.ndarray) -> np.ndarray:
        """Values [shape=(n,)] at ``times_s`` [shape=(n,)]."""
        if self.times_s.size == 0:
            return np.full(np.shape(times_s), self.default, dtype=float)
        return np.interp(times_s, self.times_s, self.values)


@dataclass
class ControlTracks:
    """Synthesis parameters over time.

    Frame-rate tracks (one row per control frame of ``hop`` samples, value at the frame centre):
    ``formants_hz`` and ``bandwidths_hz`` [shape=(n_frames, 4)] F1..F4, ``nasal_zero_hz`` and
    ``high_voice_db`` (the phones' ``hf`` level) [shape=(n_frames,)], ``parallel_db``
    [shape=(n_frames, 7)] A2..A6, AB, ABH, ``f0_hz`` and ``loudness_db`` (the prosodic offset of the
    voicing level) [shape=(n_frames,)]. Source levels in dB (60 full, 0 off) are :class:`Curve` s
    evaluated at the sample rate, so bursts keep their sharp edges: ``voicing_db`` (before the
    loudness offset), ``aspiration_db``, ``frication_db``.
    """

    sample_rate: int
    hop: int
    n_samples: int
    formants_hz: np.ndarray
    bandwidths_hz: np.ndarray
    nasal_zero_hz: np.ndarray
    high_voice_db: np.ndarray
    parallel_db: np.ndarray
    f0_hz: np.ndarray
    loudness_db: np.ndarray
    voicing_db: Curve
    aspiration_db: Curve
    frication_db: Curve
    nasal_pole_hz: np.ndarray | None = None
    """Optional [shape=(n_frames,)] nasal pole track; ``None`` = the rules' fixed FNP."""
    parallel_hz: np.ndarray | None = None
    """Optional [shape=(n_frames, 3)] frequencies of the parallel branch's three tracking
    resonators; ``None`` = F2, F3, F4 (the articulatory voice puts the front cavity's here)."""

    @property
    def frame_times_s(self) -> np.ndarray:
        n_frames = self.formants_hz.shape[0]
        return (np.arange(n_frames) * self.hop + 0.5 * self.hop) / self.sample_rate

    def voicing_at(self, times_s: np.ndarray) -> np.ndarray:
        """Voicing level in dB at ``times_s`` with the loudness offset applied where voiced."""
        level = self.voicing_db.at(times_s)
        loudness = np.interp(times_s, self.frame_times_s, self.loudness_db)
        return np.where(level > 0.5, np.maximum(level + loudness, 1.0), level)


class _Keys:
    """Keypoints ``(time_s, value)`` of one parameter, collected phone by phone."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.values: list[float] = []

    def add(self, t: float, v: float) -> None:
        self.times.append(t)
        self.values.append(v)

    def curve(self, default: float) -> Curve:
        times = np.asarray(self.times, dtype=float)
        order = np.argsort(times, kind="stable")
        return Curve(times[order], np.asarray(self.values, dtype=float)[order], default)

    def track(self, at: np.ndarray, default: float) -> np.ndarray:
        if not self.times:
            return np.full(at.shape, default, dtype=float)
        times = np.asarray(self.times)
        order = np.argsort(times, kind="stable")
        return np.interp(at, times[order], np.asarray(self.values)[order])


def _nearest_vowel(phones: list[str], i: int) -> int | None:
    """Index of the vowel a consonant coarticulates with: the next vowel (CV), else the previous one."""
    for j in range(i + 1, min(i + 4, len(phones))):
        if phones[j] == phoneset.PAUSE:
            break
        if phoneset.is_vowel(phones[j]):
            return j
    for j in range(i - 1, max(i - 4, -1), -1):
        if phones[j] == phoneset.PAUSE:
            break
        if phoneset.is_vowel(phones[j]):
            return j
    return None


def _consonant_targets(ac: PhoneAcoustics, symbols: list[str], i: int, table: list, schwa: PhoneAcoustics) -> list[float]:
    """A consonant's F1..F4: its loci pulled ``coart`` of the way towards its vowel's formants."""
    j = _nearest_vowel(symbols, i)
    vowel = table[j] if j is not None else schwa
    c = ac.get("coart")
    return [v if loc is None else loc + c * (v - loc) for loc, v in zip(ac.formants_hz, vowel.formants_hz)]


def _vowel_targets(ac: PhoneAcoustics, duration_s: float, symbols: list[str], i: int, table: list,
                   schwa: PhoneAcoustics) -> list[float]:
    """A vowel's F1..F3 with undershoot: the shorter the vowel, the more it stays towards the
    consonants around it (``1 - exp(-duration / UNDERSHOOT_TIME_S)`` of the way to its target)."""
    context = []
    for j in (i - 1, i + 1):
        if 0 <= j < len(table) and table[j] is not None and not phoneset.is_vowel(symbols[j]):
            context.append(_consonant_targets(table[j], symbols, j, table, schwa))
    targets = list(ac.formants_hz)
    if not context:
        return targets
    reach = 1.0 - math.exp(-duration_s / UNDERSHOOT_TIME_S)
    for k in range(3):
        around = sum(c[k] for c in context) / len(context)
        targets[k] = around + reach * (targets[k] - around)
    return targets


def _smooth(track: np.ndarray, width: int) -> np.ndarray:
    """Moving average along axis 0 with edge padding (``width`` frames)."""
    if width <= 1 or track.shape[0] < 2:
        return track
    kernel = np.ones(width) / width
    pad = (width // 2, width - 1 - width // 2)
    padded = np.pad(track, (pad,) + ((0, 0),) * (track.ndim - 1), mode="edge")
    if track.ndim == 1:
        return np.convolve(padded, kernel, mode="valid")
    return np.stack([np.convolve(padded[:, k], kernel, mode="valid") for k in range(track.shape[1])], axis=1)


class _Keyframes:
    """The keypoints of every parameter, filled phone by phone by :func:`control_tracks`."""

    def __init__(self) -> None:
        self.formants = [_Keys() for _ in range(4)]
        self.bandwidths = [_Keys() for _ in range(4)]
        self.nasal_zero = _Keys()
        self.high_voice = _Keys()
        self.intrinsic_f0 = _Keys()
        self.parallel = [_Keys() for _ in PARALLEL_KEYS]
        self.voicing = _Keys()
        self.aspiration = _Keys()
        self.frication = _Keys()


def _stress_of(timeline: Timeline, phone: TimedPhone) -> int | None:
    if phone.syllable is None or not 0 <= phone.syllable < len(timeline.syllables):
        return None
    return timeline.syllables[phone.syllable].stress


def _place_filter_targets(keys: _Keyframes, phone: TimedPhone, ac: PhoneAcoustics, targets: list[float],
                          edge: float, hold_end: float, stress: int | None, g: dict) -> None:
    """Formant, bandwidth, nasal-zero, high-voice and intrinsic-F0 keypoints of one phone."""
    s, e = phone.start, phone.end
    d = e - s
    is_vowel = phoneset.is_vowel(phone.phone)
    glide = [ac.settings.get(f"end_F{k + 1}") for k in range(3)] + [None]
    for k in range(4):
        keys.formants[k].add(s + edge, targets[k])
        if is_vowel and glide[k] is not None and d > 0.08:
            # an offglide: the target holds to mid-vowel, then moves to the end value
            keys.formants[k].add(s + max(edge, 0.5 * d), targets[k])
            keys.formants[k].add(hold_end, glide[k])
        else:
            keys.formants[k].add(hold_end, targets[k])
        keys.bandwidths[k].add(s + edge, ac.bandwidths_hz[k])
        keys.bandwidths[k].add(hold_end, ac.bandwidths_hz[k])
    zero = ac.get("nasal", g["FNP"]) or g["FNP"]
    for t in (s + edge, e - edge):
        keys.nasal_zero.add(t, zero)
        keys.high_voice.add(t, ac.get("hf"))
    if is_vowel and stress:  # intrinsic F0 shows mostly in stressed vowels
        bump = INTRINSIC_F0_HZ.get(phoneset.features(phone.phone).height, 0.0)
        keys.intrinsic_f0.add(s + edge, bump)
        keys.intrinsic_f0.add(e - edge, bump)


def _place_sources(keys: _Keyframes, phone: TimedPhone, ac: PhoneAcoustics, release: float, vot: float,
                   aspiration_db: float, stress: int | None, devoiced: tuple[float, float] = (0.0, 0.0)) -> None:
    """Voicing, aspiration, frication/burst and noise-spectrum keypoints of one phone; ``devoiced``
    (seconds, aspiration dB): the phone's first seconds continue an aspirated stop's aspiration at
    that level, its voicing starting after them."""
    s, e = phone.start, phone.end
    d = e - s
    manner = phoneset.features(phone.phone).manner
    src = min(0.006, 0.25 * d)  # source edges of a few ms
    level = ac.get("AV")
    if level > 0 and stress == 0:
        level += UNSTRESSED_DB
    devoiced_s, devoiced_db = devoiced
    if devoiced_s > 0:
        keys.voicing.add(s + devoiced_s, 0.0)
        keys.voicing.add(s + devoiced_s + src, level)
        keys.aspiration.add(s + 0.5 * devoiced_s, devoiced_db)
        keys.aspiration.add(s + devoiced_s, 0.0)
    else:
        keys.voicing.add(s + src, level)
    if ac.get("tap") and d > 0.03:
        keys.voicing.add(s + 0.3 * d, level)
        keys.voicing.add(s + 0.5 * d, ac.get("tap"))
        keys.voicing.add(s + 0.7 * d, level)
    keys.voicing.add(e - 0.001 if manner == "stop" and level == 0.0 else e - src, level)

    noisy = False
    if manner == "stop":
        burst = ac.get("burst")
        burst_s = min(ac.get("burst_ms") / 1000.0, 0.5 * max(vot, 0.004))
        keys.frication.add(s + src, 0.0)
        if burst > 0 and release > s + src:
            keys.frication.add(release - 0.0005, 0.0)
            keys.frication.add(release, burst)
            keys.frication.add(release + 0.6 * burst_s, burst)
            keys.frication.add(release + burst_s, 0.0)
            noisy = True
        keys.frication.add(e - 0.0005, 0.0)
        keys.aspiration.add(s + src, 0.0)
        if aspiration_db > 0 and vot > 0.005:
            keys.aspiration.add(release, 0.0)
            keys.aspiration.add(release + 0.5 * burst_s, aspiration_db)
            keys.aspiration.add(e - 0.003, aspiration_db)
        else:
            keys.aspiration.add(e - src, 0.0)
    else:
        frication = ac.get("AF")
        f_edge = min(0.015, 0.25 * d) if frication > 0 else src
        keys.frication.add(s + f_edge, frication)
        keys.frication.add(e - f_edge, frication)
        noisy = frication > 0
        if devoiced_s <= 0:
            keys.aspiration.add(s + src, aspiration_db)
        keys.aspiration.add(e - src, aspiration_db)
    if noisy:
        for k, key in enumerate(PARALLEL_KEYS):
            keys.parallel[k].add(s, ac.get(key, _OFF_DB))
            keys.parallel[k].add(e, ac.get(key, _OFF_DB))


def _devoicing(phones, table, vots, unaspirated, i: int, devoiced_ms: float) -> tuple[float, float]:
    """(seconds, aspiration dB) of phone ``i``'s devoiced start: a lateral
    (:data:`DEVOICED_AFTER_ASPIRATION`) right after an aspirated voiceless stop keeps that stop's
    aspiration for ``devoiced_ms`` (at most half the phone); else (0, 0)."""
    if i == 0 or devoiced_ms <= 0 or table[i - 1] is None or table[i] is None:
        return 0.0, 0.0
    stop, phone = phones[i - 1], phones[i]
    before = phoneset.features(stop.phone)
    if (before.manner != "stop" or table[i - 1].get("AV") > 0.0 or unaspirated[i - 1] or vots[i - 1] <= 0.005
            or stop.end < phone.start - 1e-9
            or phoneset.features(phone.phone).manner not in DEVOICED_AFTER_ASPIRATION):
        return 0.0, 0.0
    return min(devoiced_ms / 1000.0, 0.5 * (phone.end - phone.start)), table[i - 1].get("AH")


def control_tracks(timeline: Timeline, sample_rate: int, rules: FormantRules | None = None) -> ControlTracks:
    """Parameter tracks of ``timeline`` at ``sample_rate`` Hz (see :class:`ControlTracks`).

    Each phone places its targets as keypoints a little inside its interval (vowels reach theirs
    ``vowel_transition_ms`` in, consonants ``consonant_transition_ms``); linear interpolation between
    neighbours' keypoints makes the transitions, and a moving average rounds them.
    """
    rules = rules or _default_formant_rules()
    g = rules.settings
    n_samples = int(round(timeline.duration_s * sample_rate))
    hop = max(2, int(round(sample_rate * CONTROL_PERIOD_S)))
    n_frames = max(1, -(-n_samples // hop))
    frame_t = (np.arange(n_frames) * hop + 0.5 * hop) / sample_rate

    # gaps between phones (and before the first) are silence, as if they were pauses
    phones, _ = with_gaps_as_pauses(timeline.phones)
    symbols = [p.phone for p in phones]
    # the stops' releases: the same rule the trajectories and contact classes use (synth.timing)
    vots, unaspirated = voice_onset_times(phones, rules)
    table = [None if s == phoneset.PAUSE else acoustics(rules, s) for s in symbols]
    schwa = rules.phones["ə"]
    keys = _Keyframes()

    for i, (phone, ac) in enumerate(zip(phones, table)):
        s, e = phone.start, phone.end
        d = e - s
        if d <= 0:
            continue
        if ac is None:  # pause: silence; formants hold their neighbours' values
            edge = min(0.01, 0.3 * d)
            for source in (keys.voicing, keys.aspiration, keys.frication):
                source.add(s + edge, 0.0)
                source.add(e - edge, 0.0)
            continue
        is_vowel = phoneset.is_vowel(phone.phone)
        is_stop = phoneset.features(phone.phone).manner == "stop"
        # formant targets: consonants pulled towards their vowel, short vowels towards their consonants
        if is_vowel:
            targets = _vowel_targets(ac, d, symbols, i, table, schwa)
        else:
            targets = _consonant_targets(ac, symbols, i, table, schwa)
        edge = min(g["vowel_transition_ms" if is_vowel else "consonant_transition_ms"] / 1000.0, 0.35 * d)
        vot = float(vots[i])
        aspiration_db = 0.0 if unaspirated[i] else ac.get("AH")
        release = e - vot
        hold_end = max(s + edge, release) if is_stop else e - edge
        stress = _stress_of(timeline, phone)
        _place_filter_targets(keys, phone, ac, targets, edge, hold_end, stress, g)
        _place_sources(keys, phone, ac, release, vot, aspiration_db, stress,
                       _devoicing(phones, table, vots, unaspirated, i, g["devoiced_sonorant_ms"]))

    smooth = int(round(g["smoothing_ms"] / 1000.0 / CONTROL_PERIOD_S))
    formants = np.stack([keys.formants[k].track(frame_t, schwa.formants_hz[k]) for k in range(4)], axis=1)
    bandwidths = np.stack([keys.bandwidths[k].track(frame_t, schwa.bandwidths_hz[k]) for k in range(4)], axis=1)
    parallel = np.stack([k.track(frame_t, _OFF_DB) for k in keys.parallel], axis=1)
    f0 = f0_contour(timeline, frame_t) + _smooth(keys.intrinsic_f0.track(frame_t, 0.0), 4)
    return ControlTracks(
        sample_rate=sample_rate, hop=hop, n_samples=n_samples,
        formants_hz=_smooth(formants, smooth), bandwidths_hz=_smooth(bandwidths, smooth),
        nasal_zero_hz=_smooth(keys.nasal_zero.track(frame_t, g["FNP"]), smooth),
        high_voice_db=_smooth(keys.high_voice.track(frame_t, 0.0), smooth),
        parallel_db=_smooth(parallel, 2), f0_hz=f0, loudness_db=intensity_offset_db(timeline, frame_t, f0),
        voicing_db=keys.voicing.curve(0.0), aspiration_db=keys.aspiration.curve(0.0),
        frication_db=keys.frication.curve(0.0),
    )


# --------------------------------------------------------------------------------------------------
# Filters


def resonator_coefficients(freq_hz: np.ndarray, bw_hz: np.ndarray, sample_rate: int):
    """Klatt's resonator ``y[n] = A x[n] + B y[n-1] + C y[n-2]`` (unity gain at 0 Hz).

    Returns ``(b, a)`` [shape=(n, 3)] each, as :func:`scipy.signal.lfilter` takes them.
    """
    t = 1.0 / sample_rate
    c = -np.exp(-2.0 * np.pi * bw_hz * t)
    b_ = 2.0 * np.exp(-np.pi * bw_hz * t) * np.cos(2.0 * np.pi * freq_hz * t)
    a_ = 1.0 - b_ - c
    zeros = np.zeros_like(a_)
    return np.stack([a_, zeros, zeros], axis=1), np.stack([np.ones_like(a_), -b_, -c], axis=1)


def highpass_coefficients(cutoff_hz: float, sample_rate: int) -> tuple[np.ndarray, np.ndarray]:
    """``(b, a)`` [shape=(3,)] of a second-order Butterworth high-pass (-3 dB at ``cutoff_hz``, -12
    dB/octave below it; the bilinear transform with a pre-warped cutoff)."""
    w0 = 2.0 * np.pi * min(cutoff_hz, 0.45 * sample_rate) / sample_rate
    alpha = np.sin(w0) / np.sqrt(2.0)  # Q = 1/sqrt(2)
    cos_w0 = np.cos(w0)
    b = np.array([(1.0 + cos_w0) / 2.0, -(1.0 + cos_w0), (1.0 + cos_w0) / 2.0])
    a = np.array([1.0 + alpha, -2.0 * cos_w0, 1.0 - alpha])
    return b / a[0], a / a[0]


def antiresonator_coefficients(freq_hz: np.ndarray, bw_hz: np.ndarray, sample_rate: int):
    """Klatt's antiresonator (the inverse of the resonator at the same frequency and bandwidth)."""
    b_res, a_res = resonator_coefficients(freq_hz, bw_hz, sample_rate)
    gain = b_res[:, 0]
    b = a_res / gain[:, None]
    return b, np.stack([np.ones_like(gain), np.zeros_like(gain), np.zeros_like(gain)], axis=1)


def peak_normalised(b: np.ndarray, a: np.ndarray, freq_hz: np.ndarray, sample_rate: int) -> np.ndarray:
    """``b`` of resonators rescaled so each has gain 1 at its centre frequency."""
    w = 2.0 * np.pi * freq_hz / sample_rate
    z1, z2 = np.exp(-1j * w), np.exp(-2j * w)
    gain = np.abs(b[:, 0] / (a[:, 0] + a[:, 1] * z1 + a[:, 2] * z2))
    return b / np.maximum(gain, 1e-12)[:, None]


class SectionState:
    """The carried state of a second-order section: its last two inputs and outputs."""

    __slots__ = ("x1", "x2", "y1", "y2")

    def __init__(self) -> None:
        self.x1 = self.x2 = self.y1 = self.y2 = 0.0


def time_varying_section(x: np.ndarray, b: np.ndarray, a: np.ndarray, hop: int, *,
                         state: SectionState | None = None, chunk_frames: int = 1024) -> np.ndarray:
    """Filter ``x`` [shape=(n,)] by a second-order section whose coefficients change every ``hop`` samples.

    ``b``, ``a`` [shape=(n_frames, 3)] (``a[:, 0] == 1``); frame ``k`` covers samples
    ``[k*hop, (k+1)*hop)``. The result is the direct-form-I recursion
    ``y[n] = b0 x[n] + b1 x[n-1] + b2 x[n-2] - a1 y[n-1] - a2 y[n-2]`` with each frame's coefficients,
    the state carried across coefficient changes, computed without a loop over samples: all frames
    run in parallel (a loop over the ``hop`` positions inside a frame, each step a vector operation
    over frames), giving each frame's zero-state response and its responses to a unit initial state;
    the true initial states then follow from an associative (log-depth) scan of the frames' affine
    state maps. ``state`` (updated in place) carries the filter from one call to the next, so a long
    signal can be filtered block by block; ``chunk_frames`` bounds the memory used.
    """
    state = state if state is not None else SectionState()
    n = x.shape[0]
    n_frames = -(-n // hop)
    if b.shape[0] < n_frames:
        raise ValueError("fewer coefficient frames than the signal needs")
    padded = np.zeros(n_frames * hop + 2)
    padded[0], padded[1] = state.x2, state.x1
    padded[2:n + 2] = x
    if n and not np.any(a[:n_frames, 1:]):
        # no poles in any frame (the nasal antiresonator): the section is its FIR part alone
        per_sample = [np.repeat(b[:n_frames, i], hop)[:n] for i in range(3)]
        out = per_sample[0] * padded[2:n + 2] + per_sample[1] * padded[1:n + 1] + per_sample[2] * padded[:n]
        state.x1, state.x2 = float(padded[n + 1]), float(padded[n])
        state.y1, state.y2 = float(out[-1]), (float(out[-2]) if n >= 2 else state.y1)
        return out
    out = np.empty(n_frames * hop)
    carry = np.array([state.y1, state.y2])  # (y[-1], y[-2]) before the chunk
    for first in range(0, n_frames, chunk_frames):
        last = min(first + chunk_frames, n_frames)
        m = last - first
        b0, b1, b2 = (b[first:last, i][:, None] for i in range(3))
        a1, a2 = a[first:last, 1], a[first:last, 2]
        lo = first * hop
        segment = padded[lo:lo + m * hop + 2]
        # FIR part, frames as rows: v[k, j] = b0 x[j] + b1 x[j-1] + b2 x[j-2]
        x0 = segment[2:].reshape(m, hop)
        x1 = segment[1:-1].reshape(m, hop)
        x2 = segment[:-2].reshape(m, hop)
        # One recursion y[j] = u[j] - a1 y[j-1] - a2 y[j-2] over all frames at once, on two inputs:
        # the frame's FIR output (-> zero-state response) and a unit impulse (-> impulse response g).
        drive = np.zeros((hop + 3, 2, m))
        drive[2:hop + 2, 0] = (b0 * x0 + b1 * x1 + b2 * x2).T
        drive[2, 1] = 1.0
        tmp = np.empty((2, m))
        for j in range(2, hop + 3):
            np.multiply(a1, drive[j - 1], out=tmp)
            np.subtract(drive[j], tmp, out=drive[j])
            np.multiply(a2, drive[j - 2], out=tmp)
            np.subtract(drive[j], tmp, out=drive[j])
        zs = drive[2:hop + 2, 0]
        impulse = drive[2:, 1]  # g[0..hop]
        # responses to a unit initial state: y[-1] = 1 gives g[j+1]; y[-2] = 1 gives -a2 g[j]
        h1 = impulse[1:hop + 1]
        h2 = -a2 * impulse[:hop]
        # state map of each frame: s_next = M s + c, s = (y[-1], y[-2])
        mat = np.empty((m, 2, 2))
        mat[:, 0, 0], mat[:, 0, 1] = h1[-1], h2[-1]
        mat[:, 1, 0], mat[:, 1, 1] = h1[-2], h2[-2]
        vec = np.stack([zs[-1], zs[-2]], axis=1)
        vec[0] += mat[0] @ carry
        # inclusive scan of affine maps: after it, vec[k] is the state after frame k
        step = 1
        while step < m:
            mat_new = mat.copy()
            vec_new = vec.copy()
            later, earlier = mat[step:], mat[:-step]
            # the 2 x 2 products written out: np.matmul calls BLAS once per frame here
            for i in range(2):
                for j in range(2):
                    mat_new[step:, i, j] = later[:, i, 0] * earlier[:, 0, j] + later[:, i, 1] * earlier[:, 1, j]
                vec_new[step:, i] = later[:, i, 0] * vec[:-step, 0] + later[:, i, 1] * vec[:-step, 1] + vec[step:, i]
            mat, vec = mat_new, vec_new
            step *= 2
        initial = np.vstack([carry[None, :], vec[:-1]])  # state before each frame
        y = zs + h1 * initial[:, 0] + h2 * initial[:, 1]
        out[lo:lo + m * hop] = y.T.reshape(-1)
        carry = vec[-1]
    out = out[:n]
    if n >= 2:
        state.x1, state.x2, state.y1, state.y2 = float(x[-1]), float(x[-2]), float(out[-1]), float(out[-2])
    elif n == 1:
        state.x1, state.x2, state.y1, state.y2 = float(x[-1]), state.x1, float(out[-1]), state.y1
    return out


# --------------------------------------------------------------------------------------------------
# Sources and synthesis

BLOCK_FRAMES = 2000
"""The signal is made in blocks of this many control frames (10 s), filters carrying their state,
so memory stays bounded however long the timeline is."""


def _db_to_amplitude(db: np.ndarray) -> np.ndarray:
    """Klatt levels to linear amplitude: 60 dB is 1.0, 0 dB (or less) is silence."""
    amp = np.power(10.0, (db - 60.0) / 20.0)
    return np.where(db > 0.5, amp, 0.0)


class _FixedFilter:
    """A fixed filter of order at most 2 (``b``, ``a``, ``a[0]`` not 0) applied block by block with
    its state carried: :func:`time_varying_section`'s recursion with the same coefficients in
    every frame (the same outputs as ``scipy.signal.lfilter`` to rounding, tested; importing
    scipy.signal cost 1.5-4 s of every process's start-up)."""

    HOP = 24
    """Samples per frame of the recursion (:func:`_fixed_all_pole`): its loop runs over the positions in a frame."""

    def __init__(self, b, a) -> None:
        b, a = np.asarray(b, dtype=float), np.asarray(a, dtype=float)
        if len(b) > 3 or len(a) > 3:
            raise ValueError("a fixed filter of order at most 2")
        self.b, self.a = np.zeros(3), np.zeros(3)
        self.b[:len(b)], self.a[:len(a)] = b / a[0], a / a[0]
        self.state = SectionState()

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        n, state = x.shape[0], self.state
        if n == 0:
            return np.zeros(0)
        (b0, b1, b2), a1, a2 = self.b, self.a[1], self.a[2]
        padded = np.empty(n + 2)
        padded[0], padded[1], padded[2:] = state.x2, state.x1, x
        y = b0 * x
        if b1:
            y += b1 * padded[1:-1]
        if b2:
            y += b2 * padded[:-2]
        if a1 or a2:
            y = _fixed_all_pole(y, a1, a2, state.y1, state.y2, self.HOP)
        state.x1, state.x2 = float(padded[-1]), float(padded[-2])
        state.y1, state.y2 = float(y[-1]), (float(y[-2]) if n >= 2 else state.y1)
        return y


def _fixed_all_pole(v: np.ndarray, a1: float, a2: float, y1: float, y2: float, hop: int) -> np.ndarray:
    """``y[n] = v[n] - a1 y[n-1] - a2 y[n-2]`` [shape=(n,)] from the state ``y1 = y[-1]``,
    ``y2 = y[-2]``: :func:`time_varying_section`'s method with one set of coefficients, so the
    impulse response and the frames' state map are computed once and the scan multiplies by its
    powers (a handful of whole-array operations per ``hop`` samples)."""
    n = v.shape[0]
    n_frames = -(-n // hop)
    frames = np.zeros(n_frames * hop)
    frames[:n] = v
    zs = np.ascontiguousarray(frames.reshape(n_frames, hop).T)      # positions as rows
    tmp = np.empty(n_frames)
    for j in range(1, hop):
        np.multiply(zs[j - 1], a1, out=tmp)
        zs[j] -= tmp
        if j >= 2 and a2:
            np.multiply(zs[j - 2], a2, out=tmp)
            zs[j] -= tmp
    g = np.zeros(hop + 1)                                           # impulse response g[0..hop]
    g[0] = 1.0
    for j in range(1, hop + 1):
        g[j] = -a1 * g[j - 1] - (a2 * g[j - 2] if j >= 2 else 0.0)
    h1, h2 = g[1:], -a2 * g[:hop]                                   # responses to y[-1] = 1, y[-2] = 1
    power = np.array([[h1[-1], h2[-1]], [h1[-2], h2[-2]]])          # the state map of one frame
    last, before = zs[-1].copy(), zs[-2].copy() if hop >= 2 else np.zeros(n_frames)
    last[0] += power[0, 0] * y1 + power[0, 1] * y2
    before[0] += power[1, 0] * y1 + power[1, 1] * y2
    step = 1
    while step < n_frames:   # inclusive scan: state after frame k = sum over i of map^i (frame k-i's own)
        last[step:], before[step:] = (last[step:] + power[0, 0] * last[:-step] + power[0, 1] * before[:-step],
                                      before[step:] + power[1, 0] * last[:-step] + power[1, 1] * before[:-step])
        power = power @ power
        step *= 2
    start_last = np.concatenate([[y1], last[:-1]])
    start_before = np.concatenate([[y2], before[:-1]])
    zs += h1[:, None] * start_last
    zs += h2[:, None] * start_before
    return zs.T.reshape(-1)[:n]


class _GlottalSource:
    """KLGLOTT88-style glottal flow derivative, made block by block with phase carried.

    Flow over the open phase is ``t^2 (1 - t)``; its derivative ends in the sharp closure that
    excites the vocal tract. Slow jitter (:data:`JITTER`) perturbs F0, each period gets its own
    amplitude (:data:`SHIMMER`), and a one-pole low-pass gives the spectral tilt.
    """

    def __init__(self, n_samples: int, max_f0_hz: float, sample_rate: int, rng: np.random.Generator) -> None:
        self.sample_rate = sample_rate
        self.wobble = rng.standard_normal(n_samples // 200 + 2)  # one value per 200 samples
        self.shimmer = 1.0 + SHIMMER * rng.standard_normal(
            int(max_f0_hz * (1.0 + 10 * JITTER) * n_samples / sample_rate) + 2)
        self.phase = 0.0
        self.tilt = _FixedFilter([1.0 - TILT_POLE], [1.0, -TILT_POLE])

    def __call__(self, f0_hz: np.ndarray, first_sample: int) -> tuple[np.ndarray, np.ndarray]:
        """(flow derivative, open-phase mask) [shape=(n,)] for per-sample F0 from ``first_sample`` on."""
        index = np.arange(first_sample, first_sample + f0_hz.shape[0]) / 200.0
        wobble = np.interp(index, np.arange(self.wobble.size), self.wobble)
        phase = self.phase + np.cumsum(f0_hz * (1.0 + JITTER * wobble)) / self.sample_rate
        if phase.size:
            self.phase = float(phase[-1])
        frac = phase - np.floor(phase)
        t = frac / OPEN_QUOTIENT
        open_phase = t < 1.0
        derivative = np.where(open_phase, 2.0 * t - 3.0 * t * t, 0.0) * (27.0 / 4.0)
        period = np.minimum(np.floor(phase).astype(np.int64), self.shimmer.size - 1)
        return self.tilt(derivative * self.shimmer[period]), open_phase


def synthesise(tracks: ControlTracks, rules: FormantRules | None = None, *, seed: int = SEED,
               block_frames: int = BLOCK_FRAMES) -> np.ndarray:
    """Waveform [shape=(n_samples,)] float32 with peak :data:`OUTPUT_PEAK`, from control tracks.

    Made in blocks of ``block_frames`` control frames; every filter and the glottal phase carry
    their state from block to block, and each noise stream is drawn in order, so the result does
    not depend on the block size (tested) and memory is bounded.
    """
    out = np.empty(tracks.n_samples, dtype=np.float32)
    filled = 0
    for block in synthesise_blocks(tracks, rules, seed=seed, block_frames=block_frames):
        out[filled:filled + len(block)] = block
        filled += len(block)
    out *= output_gain(out)
    return out


def output_gain(samples: np.ndarray, peak: float | None = None) -> np.float32:
    """The factor (float32) that brings the raw waveform's peak to :data:`OUTPUT_PEAK` (1 for silence);
    ``peak`` (the largest absolute sample) when it is known already."""
    if peak is None:
        peak = float(np.max(np.abs(samples))) if len(samples) else 0.0
    return np.float32(OUTPUT_PEAK / peak) if peak > 0 else np.float32(1.0)


def synthesise_blocks(tracks: ControlTracks, rules: FormantRules | None = None, *, seed: int = SEED,
                      block_frames: int = BLOCK_FRAMES):
    """The raw waveform of :func:`synthesise` before its peak is normalised, as consecutive float32
    blocks [shape=(<= block_frames * hop,)]; multiplied by :func:`output_gain` of the whole they
    give :func:`synthesise`'s samples exactly."""
    from synth.allocator import reuse_freed_memory

    reuse_freed_memory()  # the blocks' megabyte temporaries reuse freed pages instead of fresh ones
    rules = rules or _default_formant_rules()
    g = rules.settings
    sr, hop, n = tracks.sample_rate, tracks.hop, tracks.n_samples
    if n == 0:
        return
    seeds = np.random.SeedSequence(seed).spawn(3)
    glottis = _GlottalSource(n, float(np.max(tracks.f0_hz)), sr, np.random.default_rng(seeds[0]))
    aspiration_noise = np.random.default_rng(seeds[1])
    frication_noise = np.random.default_rng(seeds[2])
    nyquist_cap = 0.45 * sr
    frame_t = tracks.frame_times_s
    n_frames = tracks.formants_hz.shape[0]
    formants = np.minimum(tracks.formants_hz, nyquist_cap)

    # The time-varying sections' coefficients are made per block (their arrays for a whole long
    # utterance were most of the voice's memory: ~90 MB for 10 minutes).
    def nasal_sections(frames: slice) -> list:
        """Nasal zero and nasal pole (time-varying) for the control frames ``frames``."""
        ones = np.ones(formants[frames].shape[0])
        return [antiresonator_coefficients(np.minimum(tracks.nasal_zero_hz[frames], nyquist_cap), g["BNZ"] * ones, sr),
                resonator_coefficients(np.minimum(g["FNP"] * ones if tracks.nasal_pole_hz is None
                                                  else tracks.nasal_pole_hz[frames], nyquist_cap),
                                       g["BNP"] * ones, sr)]

    def cascade_sections(frames: slice) -> list:
        """Nasal zero, nasal pole, F1..F4 (time-varying) for the control frames ``frames``."""
        return nasal_sections(frames) + [resonator_coefficients(formants[frames, k], tracks.bandwidths_hz[frames, k], sr)
                                         for k in range(4)]

    # cascade: the sections above; then the fixed F5..F7 and the lips
    cascade_states = [SectionState() for _ in range(6)]
    fixed_cascade = []
    for fname, bname in (("F5", "B5"), ("F6", "B6"), ("F7", "B7")):
        if g[fname] < nyquist_cap:
            b_hi, a_hi = resonator_coefficients(np.array([g[fname]]), np.array([g[bname]]), sr)
            fixed_cascade.append(_FixedFilter(b_hi[0], a_hi[0]))
    # lip radiation beyond the glottal derivative: a gentle +6 dB/octave tilt above about 1 kHz
    fixed_cascade.append(_FixedFilter([1.0, -0.5], [1.0]))

    # parallel branch: F2..F4 tracking (A2..A4), fixed N5, N6 (A5, A6 and the voice's HV5, HV6), bypass
    # flat (AB) and high-passed (ABH)
    gains = np.where(tracks.parallel_db > _OFF_DB + 1, np.power(10.0, tracks.parallel_db / 20.0), 0.0)
    tracking = formants[:, 1:4] if tracks.parallel_hz is None else np.minimum(tracks.parallel_hz, nyquist_cap)

    def parallel_sections(frames: slice) -> list:
        """The parallel branch's three tracking resonators (F2..F4, or the front cavity's where the
        tracks give them), peak-normalised, for the control frames ``frames``."""
        sections = []
        for k in range(3):
            bw = np.maximum(tracks.bandwidths_hz[frames, k + 1], 150.0)
            b, a = resonator_coefficients(tracking[frames, k], bw, sr)
            sections.append((peak_normalised(b, a, tracking[frames, k], sr), a))
        return sections

    parallel_states = [SectionState() for _ in range(3)]
    high_voice_nasal_states = [SectionState() for _ in range(2)]
    pole_hz = g["FNP"] if tracks.nasal_pole_hz is None else np.asarray(tracks.nasal_pole_hz)
    nasal_active = (np.ones(n_frames, bool) if g["BNZ"] != g["BNP"]
                    else np.broadcast_to(tracks.nasal_zero_hz != pole_hz, (n_frames,)))
    noise_resonators = []
    for k, (fname, bname, hv) in ((3, ("N5", "NB5", "HV5")), (4, ("N6", "NB6", "HV6"))):
        if g[fname] < nyquist_cap:
            freq = np.array([g[fname]])
            b, a = resonator_coefficients(freq, np.array([g[bname]]), sr)
            # below the resonance a second-order section's skirt levels off only 13-16 dB under its
            # peak, so a sibilant's noise reached 1-2 kHz nearly as loud as above 4 kHz: a
            # second-order high-pass at half the resonance takes the skirt to 25-40 dB down there
            highpass = _FixedFilter(*highpass_coefficients(NOISE_HIGHPASS_FRACTION * g[fname], sr))
            resonator = _FixedFilter(peak_normalised(b, a, freq, sr)[0], a[0])
            noise_resonators.append((k, 10.0 ** (g[hv] / 20.0), highpass, resonator))
    high_voice = np.power(10.0, tracks.high_voice_db / 20.0)
    dc_blocker = _FixedFilter([1.0, -1.0], [1.0, -0.995])
    bypass_highpass = _FixedFilter(*highpass_coefficients(min(g["BHP"], nyquist_cap), sr))
    bypass_highpassed = bool(np.any(gains[:, 6] > 0.0))

    def parallel_branch(frames: slice, t: np.ndarray, voice: np.ndarray, open_phase: np.ndarray,
                        voicing: np.ndarray) -> np.ndarray:
        """The parallel branch of one block: frication (modulated by the glottal cycle in voiced
        fricatives) through the tracking and fixed noise resonators, and the voice above 4 kHz."""
        frication = _db_to_amplitude(tracks.frication_db.at(t))
        source = frication * frication_noise.standard_normal(t.size)
        source *= np.where((voicing > 0.05) & ~open_phase, 0.5, 1.0)
        gain = [np.interp(t, frame_t, gains[:, k]) for k in range(gains.shape[1])]
        parallel = gain[5] * source * 0.5
        if bypass_highpassed:
            parallel += bypass_highpass(gain[6] * source) * 0.5
        silent = not np.any(source)
        for k, ((b, a), state) in enumerate(zip(parallel_sections(frames), parallel_states)):
            if silent and max(abs(state.x1), abs(state.x2), abs(state.y1), abs(state.y2)) < 1e-12:
                continue  # no frication in this block and nothing ringing: the section stays at rest
            parallel += gain[k] * time_varying_section(source, b, a, hop, state=state)
        voiced = voicing * voice * np.interp(t, frame_t, high_voice)
        # the voice above 4 kHz leaves through the same tract as the cascade's: the nasal pole-zero
        # pair shapes it too (a murmur's antiformant above F4, that of /ŋ/). A block where the pair
        # cancels throughout (no nasal) leaves it out, and the next block starts it from rest
        if np.any(nasal_active[frames]):
            for (b, a), state in zip(nasal_sections(frames), high_voice_nasal_states):
                voiced = time_varying_section(voiced, b, a, hop, state=state)
        else:
            high_voice_nasal_states[:] = [SectionState() for _ in high_voice_nasal_states]
        for k, level, highpass, resonator in noise_resonators:
            parallel += resonator(highpass(gain[k] * source + level * voiced))
        return parallel

    # The parallel branch of a block is made in a second thread while this one runs the cascade:
    # they share only their sources, each noise generator is drawn by one of them in block order, so
    # the samples are the same with or without the thread.
    from concurrent.futures import ThreadPoolExecutor

    workers = ThreadPoolExecutor(max_workers=1) if min(2, os.cpu_count() or 1) > 1 else None
    try:
        previous_noise = 0.0
        for first_frame in range(0, n_frames, block_frames):
            frames = slice(first_frame, min(first_frame + block_frames, n_frames))
            lo, hi = first_frame * hop, min((first_frame + block_frames) * hop, n)
            if lo >= hi:
                break
            t = np.arange(lo, hi) / sr
            voice, open_phase = glottis(np.interp(t, frame_t, tracks.f0_hz), lo)
            voicing = _db_to_amplitude(tracks.voicing_at(t))
            branch = (workers.submit(parallel_branch, frames, t, voice, open_phase, voicing) if workers
                      else None)
            aspiration = _db_to_amplitude(tracks.aspiration_db.at(t))
            # aspiration is turbulence at the glottis: spectrally tilted upwards (+6 dB/octave)
            noise = aspiration_noise.standard_normal(hi - lo)
            hiss = np.diff(noise, prepend=previous_noise)
            previous_noise = float(noise[-1])
            # breathy component of voicing, stronger while the glottis is open
            breath = BREATH_NOISE * voicing * np.where(open_phase, 1.0, 0.3)
            y = voicing * voice + (aspiration + breath) * hiss
            for (b, a), state in zip(cascade_sections(frames), cascade_states):
                y = time_varying_section(y, b, a, hop, state=state)
            for fixed in fixed_cascade:
                y = fixed(y)
            parallel = branch.result() if branch else parallel_branch(frames, t, voice, open_phase, voicing)
            yield dc_blocker(y * 0.5 + parallel * 1.4).astype(np.float32)
    finally:
        if workers:
            workers.shutdown(wait=True)
