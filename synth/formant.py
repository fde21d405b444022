"""The built-in formant voice: a Klatt-style cascade/parallel formant synthesiser in NumPy/SciPy.

Three steps, each vectorised:

1. :func:`control_tracks`: the Timeline and ``rules/formants.rules`` give per-phone targets
   (formants, bandwidths, source levels) placed as keypoints and interpolated across phone
   boundaries at the control rate (:data:`CONTROL_PERIOD_S`); source levels are interpolated at the
   sample rate so bursts are sharp. F0 comes from :mod:`synth.prosody`.
2. Sources: a KLGLOTT88-style glottal flow derivative at the F0 contour (phase accumulation over all
   samples at once), aspiration and frication noise from a seeded generator, stop bursts.
3. Filters: the cascade (nasal zero, nasal pole, F1..F5) and the parallel frication branch (F2, F3,
   F4 and two fixed noise resonators plus a bypass) run as second-order sections whose coefficients
   change every control frame: each frame is one ``scipy.signal.lfilter`` call whose initial state is
   rebuilt from the section's last two inputs and outputs (direct-form-I continuity), so coefficient
   changes cause no clicks and there is no Python loop over samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.signal import lfilter

from rules import read_rule_text, rule_file
from synth import phoneset
from synth.errors import IntraoralError
from synth.prosody import f0_contour, intensity_offset_db
from synth.types import TimedPhone, Timeline

CONTROL_PERIOD_S = 0.005
"""Control rate of the formant and bandwidth tracks (one frame per 5 ms, as in Klatt 1980)."""
SEED = 20031
"""Seed of the noise generator: the same Timeline always gives the same samples."""
OPEN_QUOTIENT = 0.6
"""Fraction of each glottal period the glottis is open."""
TILT_POLE = 0.2
"""One-pole low-pass on the glottal source (spectral tilt)."""
JITTER = 0.006
"""Relative size of the slow random F0 perturbation."""
SHIMMER = 0.03
"""Relative standard deviation of the amplitude of successive glottal pulses."""
INTRINSIC_F0_HZ = {"close": 5.0, "near-close": 3.5, "close-mid": 2.0, "mid": 0.0, "open-mid": -1.5,
                   "near-open": -3.0, "open": -4.0}
"""Intrinsic F0 of stressed vowels by height: close vowels are spoken on a slightly higher pitch."""
UNDERSHOOT_TIME_S = 0.035
"""Time constant of vowel undershoot: a 70 ms vowel gets 86 % of the way to its target."""
UNSTRESSED_DB = -4.0
"""Voicing level of phones in unstressed syllables, relative to the rule file's AV."""
OUTPUT_PEAK = 0.8
"""The waveform is scaled so its largest sample is this (full scale is 1.0)."""
PARALLEL_KEYS = ("A2", "A3", "A4", "A5", "A6", "AB")
_OFF_DB = -60.0
_SETTING_KEYS = {"AV", "AH", "AF", *PARALLEL_KEYS, "end_F1", "end_F2", "end_F3", "burst", "burst_ms", "vot_ms", "coart", "nasal", "tap", "hf"}
_GLOBAL_KEYS = {"F5", "B5", "F6", "B6", "F7", "B7", "N5", "NB5", "N6", "NB6", "HV5", "HV6", "FNP", "BNP", "BNZ",
                "vowel_transition_ms", "consonant_transition_ms", "smoothing_ms", "unaspirated_vot_ms"}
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


def _number(token: str, where: str, what: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise IntraoralError(f"{where}: expected a number for {what}, found {token!r}") from None
    if not math.isfinite(value):
        raise IntraoralError(f"{where}: expected a finite number for {what}, found {token!r}")
    return value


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
            for c, token in tokens[1:]:
                name, eq, value = token.partition("=")
                where = f"{path}:{number}:{c}"
                if not eq or name not in _GLOBAL_KEYS:
                    raise IntraoralError(f"{where}: expected NAME=VALUE with NAME one of "
                                         f"{', '.join(sorted(_GLOBAL_KEYS))}, found {token!r}")
                settings[name] = _number(value, where, name)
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
        for c, token in tokens[9:]:
            name, eq, value = token.partition("=")
            where = f"{path}:{number}:{c}"
            if not eq or name not in _SETTING_KEYS:
                raise IntraoralError(f"{where}: expected key=value with key one of "
                                     f"{', '.join(sorted(_SETTING_KEYS))}, found {token!r}")
            values[name] = _number(value, where, name)
            if name == "coart" and not 0.0 <= values[name] <= 1.0:
                raise IntraoralError(f"{where}: coart must be between 0 and 1, found {value}")
        if feats.is_vowel and None in formants:
            raise IntraoralError(f"{path}:{number}:{col}: vowel {first!r} needs all four formants")
        phones[first] = PhoneAcoustics(first, tuple(formants), tuple(bandwidths), values, number)
    missing = [s for s in table if s not in phones]
    if missing:
        raise IntraoralError(f"{path}: no line for phone(s) {' '.join(missing)} of rules/phones.txt")
    absent = _GLOBAL_KEYS - settings.keys()
    if absent:
        raise IntraoralError(f"{path}: missing global setting(s) {', '.join(sorted(absent))} (set NAME=VALUE)")
    return FormantRules(phones=phones, settings=settings, path=path)


@lru_cache(maxsize=1)
def load_formant_rules() -> FormantRules:
    """The shipped ``rules/formants.rules``, parsed once."""
    return parse_formant_rules(read_rule_text(RULE_FILE), str(rule_file(RULE_FILE)))


def acoustics(rules: FormantRules, symbol: str) -> PhoneAcoustics:
    """Targets of ``symbol`` (a long consonant uses its base's line)."""
    return rules.phones[phoneset.base_symbol(symbol)]


# --------------------------------------------------------------------------------------------------
# Control tracks


@dataclass
class ControlTracks:
    """Synthesis parameters over time.

    Frame-rate tracks (one row per control frame of ``hop`` samples, value at the frame centre):
    ``formants_hz`` and ``bandwidths_hz`` [shape=(n_frames, 4)] F1..F4, ``nasal_zero_hz`` and
    ``high_voice_db`` (the phone's ``hf`` level) [shape=(n_frames,)], ``parallel_db`` [shape=(n_frames, 6)] A2..A6, AB, ``f0_hz``
    [shape=(n_frames,)]. Sample-rate tracks [shape=(n_samples,)] in dB (60 full, 0 off):
    ``voicing_db``, ``aspiration_db``, ``frication_db``.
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
    voicing_db: np.ndarray
    aspiration_db: np.ndarray
    frication_db: np.ndarray

    @property
    def frame_times_s(self) -> np.ndarray:
        n_frames = self.formants_hz.shape[0]
        return (np.arange(n_frames) * self.hop + 0.5 * self.hop) / self.sample_rate


class _Keys:
    """Keypoints ``(time_s, value)`` of one parameter, collected phone by phone."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.values: list[float] = []

    def add(self, t: float, v: float) -> None:
        self.times.append(t)
        self.values.append(v)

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


def _unaspirated(symbols: list[str], i: int) -> bool:
    """A voiceless stop is unaspirated after a voiceless fricative in its cluster ('sk', 'st', 'sp')
    and before an obstruent ('kt', 'ps'), as in Swedish."""
    def obstruent(j: int) -> bool:
        if not 0 <= j < len(symbols) or symbols[j] == phoneset.PAUSE:
            return False
        f = phoneset.features(symbols[j])
        return f.manner in ("stop", "fricative") and f.voicing == "voiceless" and symbols[j] != "h"

    return obstruent(i + 1) or (obstruent(i - 1) and phoneset.features(symbols[i - 1]).manner == "fricative")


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


def control_tracks(timeline: Timeline, sample_rate: int, rules: FormantRules | None = None) -> ControlTracks:
    """Parameter tracks of ``timeline`` at ``sample_rate`` Hz (see :class:`ControlTracks`).

    Each phone places its targets as keypoints a little inside its interval (vowels reach theirs
    ``vowel_transition_ms`` in, consonants ``consonant_transition_ms``); linear interpolation between
    neighbours' keypoints makes the transitions, and a moving average rounds them.
    """
    rules = rules or load_formant_rules()
    g = rules.settings
    n_samples = int(round(timeline.duration_s * sample_rate))
    hop = max(2, int(round(sample_rate * CONTROL_PERIOD_S)))
    n_frames = max(1, -(-n_samples // hop))
    frame_t = (np.arange(n_frames) * hop + 0.5 * hop) / sample_rate
    sample_t = np.arange(n_samples) / sample_rate

    # gaps between phones (and before the first) are silence, as if they were pauses
    phones: list[TimedPhone] = []
    previous_end = 0.0
    for phone in timeline.phones:
        if phone.start > previous_end + 1e-3:
            phones.append(TimedPhone(phoneset.PAUSE, previous_end, phone.start))
        phones.append(phone)
        previous_end = max(previous_end, phone.end)
    symbols = [p.phone for p in phones]
    table = [None if s == phoneset.PAUSE else acoustics(rules, s) for s in symbols]
    schwa = rules.phones["ə"]

    formant_keys = [_Keys() for _ in range(4)]
    bandwidth_keys = [_Keys() for _ in range(4)]
    nasal_keys = _Keys()
    high_voice_keys = _Keys()
    intrinsic = _Keys()
    parallel_keys = [_Keys() for _ in PARALLEL_KEYS]
    av, ah, af = _Keys(), _Keys(), _Keys()
    vowel_tr = g["vowel_transition_ms"] / 1000.0
    cons_tr = g["consonant_transition_ms"] / 1000.0

    for i, (phone, ac) in enumerate(zip(phones, table)):
        s, e = phone.start, phone.end
        d = e - s
        if d <= 0:
            continue
        if ac is None:  # pause: silence; formants hold their neighbours' values
            edge = min(0.01, 0.3 * d)
            for keys in (av, ah, af):
                keys.add(s + edge, 0.0)
                keys.add(e - edge, 0.0)
            continue
        is_vowel = phoneset.is_vowel(phone.phone)
        manner = phoneset.features(phone.phone).manner
        # formant targets: consonants pulled towards their vowel, short vowels towards their consonants
        if is_vowel:
            targets = _vowel_targets(ac, d, symbols, i, table, schwa)
        else:
            targets = _consonant_targets(ac, symbols, i, table, schwa)
        edge = min(vowel_tr if is_vowel else cons_tr, 0.35 * d)
        vot = min(ac.get("vot_ms") / 1000.0, 0.45 * d) if manner == "stop" else 0.0
        aspiration = ac.get("AH")
        if manner == "stop" and ac.get("AV") == 0.0 and _unaspirated(symbols, i):
            vot = min(vot, g["unaspirated_vot_ms"] / 1000.0)
            aspiration = 0.0
        release = e - vot
        hold_end = max(s + edge, release) if manner == "stop" else e - edge
        glide = [ac.settings.get(f"end_F{k + 1}") for k in range(3)] + [None]
        for k in range(4):
            formant_keys[k].add(s + edge, targets[k])
            if is_vowel and glide[k] is not None and d > 0.08:
                # an offglide: the target holds to mid-vowel, then moves to the end value
                formant_keys[k].add(s + max(edge, 0.5 * d), targets[k])
                formant_keys[k].add(hold_end, glide[k])
            else:
                formant_keys[k].add(hold_end, targets[k])
            bandwidth_keys[k].add(s + edge, ac.bandwidths_hz[k])
            bandwidth_keys[k].add(hold_end, ac.bandwidths_hz[k])
        zero = ac.get("nasal", g["FNP"]) or g["FNP"]
        nasal_keys.add(s + edge, zero)
        nasal_keys.add(e - edge, zero)
        high_voice_keys.add(s + edge, ac.get("hf"))
        stressed = (phone.syllable is not None and phone.syllable < len(timeline.syllables)
                    and timeline.syllables[phone.syllable].stress > 0)
        if is_vowel and stressed:  # intrinsic F0 shows mostly in stressed vowels
            bump = INTRINSIC_F0_HZ.get(phoneset.features(phone.phone).height, 0.0)
            intrinsic.add(s + edge, bump)
            intrinsic.add(e - edge, bump)
        high_voice_keys.add(e - edge, ac.get("hf"))

        # source levels (sample rate), edges of a few ms
        src = min(0.006, 0.25 * d)
        level = ac.get("AV")
        if level > 0 and phone.syllable is not None and phone.syllable < len(timeline.syllables) \
                and timeline.syllables[phone.syllable].stress == 0:
            level += UNSTRESSED_DB
        av.add(s + src, level)
        if ac.get("tap") and d > 0.03:
            av.add(s + 0.3 * d, level)
            av.add(s + 0.5 * d, ac.get("tap"))
            av.add(s + 0.7 * d, level)
        if manner == "stop" and level == 0.0:
            av.add(e - 0.001, 0.0)
        else:
            av.add(e - src, level)

        noisy = False
        if manner == "stop":
            burst = ac.get("burst")
            burst_s = min(ac.get("burst_ms") / 1000.0, 0.5 * max(vot, 0.004))
            af.add(s + src, 0.0)
            if burst > 0 and release > s + src:
                af.add(release - 0.0005, 0.0)
                af.add(release, burst)
                af.add(release + 0.6 * burst_s, burst)
                af.add(release + burst_s, 0.0)
                noisy = True
            af.add(e - 0.0005, 0.0)
            asp = aspiration
            ah.add(s + src, 0.0)
            if asp > 0 and vot > 0.005:
                ah.add(release, 0.0)
                ah.add(release + 0.5 * burst_s, asp)
                ah.add(e - 0.003, asp)
            else:
                ah.add(e - src, 0.0)
        else:
            fr = ac.get("AF")
            f_edge = min(0.015, 0.25 * d) if fr > 0 else src
            af.add(s + f_edge, fr)
            af.add(e - f_edge, fr)
            noisy = fr > 0
            asp = ac.get("AH")
            ah.add(s + src, asp)
            ah.add(e - src, asp)
        if noisy:
            for k, key in enumerate(PARALLEL_KEYS):
                parallel_keys[k].add(s, ac.get(key, _OFF_DB))
                parallel_keys[k].add(e, ac.get(key, _OFF_DB))

    smooth = int(round(g["smoothing_ms"] / 1000.0 / CONTROL_PERIOD_S))
    defaults = schwa.formants_hz
    formants = np.stack([formant_keys[k].track(frame_t, defaults[k]) for k in range(4)], axis=1)
    bandwidths = np.stack([bandwidth_keys[k].track(frame_t, schwa.bandwidths_hz[k]) for k in range(4)], axis=1)
    nasal_zero = nasal_keys.track(frame_t, g["FNP"])
    high_voice = high_voice_keys.track(frame_t, 0.0)
    parallel = np.stack([parallel_keys[k].track(frame_t, _OFF_DB) for k in range(len(PARALLEL_KEYS))], axis=1)
    f0 = f0_contour(timeline, frame_t) + _smooth(intrinsic.track(frame_t, 0.0), 4)
    level = np.interp(sample_t, frame_t, intensity_offset_db(timeline, frame_t, f0)) if n_samples else np.zeros(0)
    voicing_db = av.track(sample_t, 0.0)
    voicing_db = np.where(voicing_db > 0.5, np.maximum(voicing_db + level, 1.0), voicing_db)
    return ControlTracks(
        sample_rate=sample_rate, hop=hop, n_samples=n_samples,
        formants_hz=_smooth(formants, smooth), bandwidths_hz=_smooth(bandwidths, smooth),
        nasal_zero_hz=_smooth(nasal_zero, smooth), high_voice_db=_smooth(high_voice, smooth), parallel_db=_smooth(parallel, 2), f0_hz=f0,
        voicing_db=voicing_db, aspiration_db=ah.track(sample_t, 0.0),
        frication_db=af.track(sample_t, 0.0),
    )


# --------------------------------------------------------------------------------------------------
# Filters


def resonator_coefficients(freq_hz: np.ndarray, bw_hz: np.ndarray, sample_rate: int):
    """Klatt's resonator ``y[n] = A x[n] + B y[n-1] + C y[n-2]`` (unity gain at 0 Hz).

    Returns ``(b, a)`` [shape=(n, 3)] each, for :func:`scipy.signal.lfilter`.
    """
    t = 1.0 / sample_rate
    c = -np.exp(-2.0 * np.pi * bw_hz * t)
    b_ = 2.0 * np.exp(-np.pi * bw_hz * t) * np.cos(2.0 * np.pi * freq_hz * t)
    a_ = 1.0 - b_ - c
    zeros = np.zeros_like(a_)
    return np.stack([a_, zeros, zeros], axis=1), np.stack([np.ones_like(a_), -b_, -c], axis=1)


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


def time_varying_section(x: np.ndarray, b: np.ndarray, a: np.ndarray, hop: int,
                         *, chunk_frames: int = 1024) -> np.ndarray:
    """Filter ``x`` [shape=(n,)] by a second-order section whose coefficients change every ``hop`` samples.

    ``b``, ``a`` [shape=(n_frames, 3)] (``a[:, 0] == 1``); frame ``k`` covers samples
    ``[k*hop, (k+1)*hop)``. The result is the direct-form-I recursion
    ``y[n] = b0 x[n] + b1 x[n-1] + b2 x[n-2] - a1 y[n-1] - a2 y[n-2]`` with each frame's coefficients,
    the state carried across coefficient changes, computed without a loop over samples: all frames
    run in parallel (a loop over the ``hop`` positions inside a frame, each step a vector operation
    over frames), giving each frame's zero-state response and its responses to a unit initial state;
    the true initial states then follow from an associative (log-depth) scan of the frames' affine
    state maps. ``chunk_frames`` bounds the memory used.
    """
    n = x.shape[0]
    n_frames = -(-n // hop)
    if b.shape[0] < n_frames:
        raise ValueError("fewer coefficient frames than the signal needs")
    padded = np.zeros(n_frames * hop + 2)
    padded[2:n + 2] = x
    out = np.empty(n_frames * hop)
    state = np.zeros(2)  # (y[-1], y[-2]) before the chunk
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
        vec[0] += mat[0] @ state
        # inclusive scan of affine maps: after it, vec[k] is the state after frame k
        step = 1
        while step < m:
            mat_new = mat.copy()
            vec_new = vec.copy()
            mat_new[step:] = mat[step:] @ mat[:-step]
            vec_new[step:] = np.einsum("kij,kj->ki", mat[step:], vec[:-step]) + vec[step:]
            mat, vec = mat_new, vec_new
            step *= 2
        initial = np.vstack([state[None, :], vec[:-1]])  # state before each frame
        y = zs + h1 * initial[:, 0] + h2 * initial[:, 1]
        out[lo:lo + m * hop] = y.T.reshape(-1)
        state = vec[-1]
    return out[:n]


# --------------------------------------------------------------------------------------------------
# Sources and synthesis


def _db_to_amplitude(db: np.ndarray) -> np.ndarray:
    """Klatt levels to linear amplitude: 60 dB is 1.0, 0 dB (or less) is silence."""
    amp = np.power(10.0, (db - 60.0) / 20.0)
    return np.where(db > 0.5, amp, 0.0)


def glottal_source(f0_hz: np.ndarray, sample_rate: int, rng: np.random.Generator):
    """KLGLOTT88-style glottal flow derivative [shape=(n,)] for F0 ``f0_hz`` [shape=(n,)] per sample.

    Also returns the open-phase mask used to modulate breath noise. Flow over the open phase is
    ``t^2 (1 - t)``; its derivative ends in the sharp closure that excites the vocal tract.
    """
    n = f0_hz.shape[0]
    # slow jitter: smoothed noise, a few Hz bandwidth
    wobble = rng.standard_normal(n // 200 + 2)
    wobble = np.interp(np.arange(n) / 200.0, np.arange(wobble.size), wobble)
    f0 = f0_hz * (1.0 + JITTER * wobble)
    phase = np.cumsum(f0) / sample_rate
    frac = phase - np.floor(phase)
    t = frac / OPEN_QUOTIENT
    open_phase = t < 1.0
    derivative = np.where(open_phase, 2.0 * t - 3.0 * t * t, 0.0) * (27.0 / 4.0)
    # shimmer: each glottal period gets its own small random amplitude
    period = np.floor(phase).astype(np.int64)
    shimmer = 1.0 + SHIMMER * rng.standard_normal(int(period[-1]) + 1 if n else 1)
    derivative = derivative * shimmer[period]
    derivative = lfilter([1.0 - TILT_POLE], [1.0, -TILT_POLE], derivative)
    return derivative, open_phase


def synthesise(tracks: ControlTracks, rules: FormantRules | None = None, *, seed: int = SEED) -> np.ndarray:
    """Waveform [shape=(n_samples,)] float64 in [-1, 1] from control tracks (see module docstring)."""
    rules = rules or load_formant_rules()
    g = rules.settings
    sr, hop, n = tracks.sample_rate, tracks.hop, tracks.n_samples
    if n == 0:
        return np.zeros(0)
    rng = np.random.default_rng(seed)
    nyquist_cap = 0.45 * sr
    frame_t = tracks.frame_times_s
    sample_t = np.arange(n) / sr

    f0 = np.interp(sample_t, frame_t, tracks.f0_hz)
    voice, open_phase = glottal_source(f0, sr, rng)
    noise = rng.standard_normal((2, n))
    # aspiration is turbulence at the glottis: spectrally tilted upwards (+6 dB/octave)
    hiss = np.diff(noise[0], prepend=0.0)
    voicing = _db_to_amplitude(tracks.voicing_db)
    aspiration = _db_to_amplitude(tracks.aspiration_db)
    frication = _db_to_amplitude(tracks.frication_db)
    # breathy component of voicing, stronger while the glottis is open
    breath = 0.02 * voicing * np.where(open_phase, 1.0, 0.3)
    excitation = voicing * voice + (aspiration + breath) * hiss

    # cascade: nasal zero, nasal pole, F1..F4, fixed F5
    n_frames = tracks.formants_hz.shape[0]
    ones = np.ones(n_frames)
    fnp = np.minimum(g["FNP"] * ones, nyquist_cap)
    zero = np.minimum(tracks.nasal_zero_hz, nyquist_cap)
    y = excitation
    y = time_varying_section(y, *antiresonator_coefficients(zero, g["BNZ"] * ones, sr), hop)
    y = time_varying_section(y, *resonator_coefficients(fnp, g["BNP"] * ones, sr), hop)
    formants = np.minimum(tracks.formants_hz, nyquist_cap)
    for k in range(4):
        y = time_varying_section(y, *resonator_coefficients(formants[:, k], tracks.bandwidths_hz[:, k], sr), hop)
    # fixed higher poles: F5 and the resonances above it that a wide-band voice needs
    for fname, bname in (("F5", "B5"), ("F6", "B6"), ("F7", "B7")):
        freq = g[fname]
        if freq >= nyquist_cap:
            continue
        b_hi, a_hi = resonator_coefficients(np.array([freq]), np.array([g[bname]]), sr)
        y = lfilter(b_hi[0], a_hi[0], y)
    # lip radiation beyond the glottal derivative: a gentle +6 dB/octave tilt above about 1 kHz
    cascade = lfilter([1.0, -0.5], [1.0], y)

    # parallel frication branch: F2..F4 tracking, two fixed noise resonators, bypass
    source = frication * noise[1]
    # voiced fricatives: frication modulated by the glottal cycle
    source = source * np.where((voicing > 0.05) & ~open_phase, 0.5, 1.0)
    gains = np.power(10.0, tracks.parallel_db / 20.0)
    gains = np.where(tracks.parallel_db > _OFF_DB + 1, gains, 0.0)
    sample_gain = [np.interp(sample_t, frame_t, gains[:, k]) for k in range(gains.shape[1])]
    parallel = np.zeros(n)
    for k in range(3):  # A2..A4 on F2..F4
        if not np.any(sample_gain[k] * frication):
            continue
        b, a = resonator_coefficients(formants[:, k + 1], np.maximum(tracks.bandwidths_hz[:, k + 1], 150.0), sr)
        b = peak_normalised(b, a, formants[:, k + 1], sr)
        parallel += sample_gain[k] * time_varying_section(source, b, a, hop)
    # the fixed resonators N5, N6 take frication (A5, A6) and, at the fixed levels HV5, HV6, the
    # voicing source: the high-frequency energy of voiced sounds that the cascade's poles roll off
    voiced = voicing * voice * np.interp(sample_t, frame_t, np.power(10.0, tracks.high_voice_db / 20.0))
    for k, (fname, bname, hv) in ((3, ("N5", "NB5", "HV5")), (4, ("N6", "NB6", "HV6"))):
        if g[fname] >= nyquist_cap:
            continue
        freq = np.array([g[fname]])
        b, a = resonator_coefficients(freq, np.array([g[bname]]), sr)
        b = peak_normalised(b, a, freq, sr)
        parallel += lfilter(b[0], a[0], sample_gain[k] * source + 10.0 ** (g[hv] / 20.0) * voiced)
    parallel += sample_gain[5] * source * 0.5

    out = cascade * 0.5 + parallel * 1.4
    out = lfilter([1.0, -1.0], [1.0, -0.995], out)  # remove DC
    peak = float(np.max(np.abs(out))) if n else 0.0
    if peak > 0:
        out *= OUTPUT_PEAK / peak
    return out
