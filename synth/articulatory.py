"""The articulatory voice: the sound computed from the vocal tract's shape.

    Timeline ─trajectory─> Trajectories ─model+collision─> Shapes ─area─> AreaFunction
    AreaFunction ─acoustics─> Formants (peaks, bandwidths, nasal zero, front cavity, constriction)
    Formants + Timeline (voicing, bursts, aspiration, F0) ─formant synthesiser─> waveform

The filter is computed, the sources are timed: the transfer function of the lossy tube gives F1..F4,
their bandwidths, the nasal pole-zero pair (when the velopharyngeal port is open) and the front
cavity's resonances at the narrowest constriction; these drive the cascade/parallel synthesiser of
:mod:`synth.formant` in place of the per-phone formant rules. Voicing, F0, aspiration and the
release bursts come from the timeline as in the formant voice; frication is injected through the
front-cavity resonances at the constriction and is weakened when the constriction is too wide to
make turbulence. Why a formant synthesiser rather than a time-domain tube (Kelly-Lochbaum): the
cascade runs vectorised at 5 ms control frames (tens of times faster than real time), it keeps the
glottal source, noise sources and prosody of the tested formant voice, and a reflection-type tube at
22 kHz with ~50 sections would need a Python loop over samples or a compiled kernel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synth import phoneset
from synth.types import Timeline, Trajectories

ACOUSTIC_FRAME_STEP = 2
"""The tract (lips, velum, area function, acoustics) is analysed on every 2nd trajectory frame
(50 Hz, 20 ms apart); the formant tracks are interpolated between. Every 3rd frame (33 Hz) was
measured less intelligible (Whisper, 10 sentences: 84 % against 80 % WER), though 20 % faster."""
NASAL_PORT_CM2 = 0.05
"""Port area above which the nasal pole-zero pair is taken from the computed transfer function."""
NASAL_MIN_BANDWIDTH_HZ = 150.0
"""Narrowest formant bandwidth while the port is open: the nasal cavities' large, soft, convoluted
surfaces damp every resonance of the coupled tract (nasal murmur formants are 100-300 Hz wide,
Fujimura 1962), more than the tube model's losses give; narrower, the murmur rings loudly."""
NASAL_MURMUR_UPPER_BANDWIDTH_HZ = 300.0
"""Narrowest bandwidth of a nasal murmur's formants above its first (the mouth closed, the sound
leaving through the nose): a nasal's formants are several times wider than a vowel's (Johnson,
Acoustic and Auditory Phonetics, ch. 8: F1 about 200 Hz wide in a nasal against 60 Hz in schwa;
Fujimura 1962: 100-300 Hz) and its spectrum has little energy above the first, more than the tube's
nasal losses give (45-80 Hz at 1-3 kHz): narrower, /n ŋ/ sound like vowels (under half their energy
below 500 Hz, now about 70 %)."""
NASAL_FILL_BANDWIDTH_HZ = 300.0
"""Bandwidth of an upper formant a nasal frame lacks (see :func:`synthesis_formants`)."""
TRUE_ZERO_MAX_BANDWIDTH_HZ = 150.0
"""A murmur's dip counts as an antiformant only this sharp: a zero of the transfer function (the
oral cavity behind the lips of /m/ gives one 40 Hz wide) against the broad trough between two peaks
(300-500 Hz wide where the lowered velum seals the oral cavity, /n ŋ/ here). A trough taken as an
antiformant added a zero the tube does not have, whose gain rising as f² above it made the murmur of
/n ŋ/ as loud at 1.5-4 kHz as below 500 Hz (26 dB more than without it): vowel-like nasals."""
MURMUR_ZERO_MAX_HZ = 7000.0
"""Highest antiformant a nasal murmur takes: the oral cavity behind the velar closure of /ŋ/ is so
short that its zero lies above 5 kHz (Fujimura 1962: above 3 kHz for /ŋ/, /m/ 750-1250, /n/ 1450-2200)."""
F4_BELOW_FIXED_F5_HZ = 400.0
"""The computed F4 is kept this far below the synthesiser's fixed F5 (4500 Hz, which stands for the
resonances above F4): a short front cavity (an /l/'s oral tract) can put its fourth peak near 4.9
kHz, and F4 and F5 together there rang as one loud peak and clicked where F4 jumped up."""
CLOSED_CM2 = 0.02
"""A constriction narrower than this (and no open port) is a closure: no formants to hear."""
FRICATION_FULL_CM2 = 0.5
FRICATION_NONE_CM2 = 1.5
FRICATION_GATE_DB = -15.0
"""Frication is at its rule level where the constriction is at most FRICATION_FULL_CM2, falls
linearly in dB to FRICATION_GATE_DB at FRICATION_NONE_CM2 and wider (DESIGN: turbulence needs a
constriction of a few tenths of a cm²)."""


@dataclass
class TractAnalysis:
    """Every stage from trajectories to formants, kept for inspection, plotting and the CLI."""

    trajectories: Trajectories
    shapes: object
    tract: object
    """:class:`synth.anatomy.TractShapes` (lips, velum, port) of the analysed frames."""
    area: object
    formants: object
    """:class:`synth.acoustics.Formants` at the acoustic frames (``formants.times_s``)."""


def analyse_tract(trajectories: Trajectories, timeline: Timeline | None = None, *, model=None,
                  frame_step: int = 1) -> TractAnalysis:
    """Trajectories -> shapes, lips and velum, area functions and formants, on every
    ``frame_step``-th trajectory frame (the voice uses :data:`ACOUSTIC_FRAME_STEP`).

    ``model`` a TongueModel, a path or ``None`` (shipped speaker). The lips and the velum are the
    speaker model's (:func:`synth.anatomy.tract_shapes`), moved by the trajectories' LA LW LP VO
    columns; ``timeline`` is not needed (kept for callers that pass it).
    """
    from synth.acoustics import formants
    from synth.anatomy import tract_shapes
    from synth.area import area_function
    from synth.collision import resolve_collisions
    from synth.model import deform
    from synth.pipeline import _load_model

    del timeline
    model = _load_model(model)
    step = max(1, int(frame_step))
    values = trajectories.values[::step]
    times = trajectories.times_s[::step]
    shapes = resolve_collisions(model, deform(model, values, times, parameters=trajectories.parameters, warn=False))
    shapes.times_s = times
    tract = tract_shapes(model, shapes)
    area = area_function(model, shapes, tract)
    return TractAnalysis(trajectories=trajectories, shapes=shapes, tract=tract, area=area, formants=formants(area))


ANALYSIS_CHUNK_FRAMES = 500
"""Trajectory frames analysed at a time by the voice (:func:`tract_formants`): the shapes, lips and
area functions of one chunk are dropped before the next is made, so memory does not grow with the
utterance (the frames are independent: the result does not depend on the chunk size)."""


def _distinct_formants(trajectories: Trajectories, model, step: int):
    """(Formants, port area cm²) of every ``step``-th frame of ``trajectories``, each distinct row of
    articulator values analysed once (pauses and held articulators repeat rows exactly: a quarter of
    the frames of running speech) and its results given to every frame that has it."""
    values = trajectories.values[::step]
    times = trajectories.times_s[::step]
    if values.shape[0] == 0:
        analysis = analyse_tract(trajectories, model=model, frame_step=step)
        return analysis.formants, analysis.area.port_area_cm2
    distinct, first, inverse = np.unique(values, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    part = Trajectories(times_s=times[first], values=distinct, parameters=trajectories.parameters)
    analysis = analyse_tract(part, model=model)
    formants = analysis.formants.take(inverse)
    formants.times_s = np.asarray(times, float)
    return formants, analysis.area.port_area_cm2[inverse]


def tract_formants(trajectories: Trajectories, *, model=None, frame_step: int = ACOUSTIC_FRAME_STEP,
                   chunk_frames: int = ANALYSIS_CHUNK_FRAMES, threads: int | None = None):
    """(:class:`synth.acoustics.Formants`, port area cm² [shape=(n,)]) of every ``frame_step``-th
    trajectory frame, computed :data:`ANALYSIS_CHUNK_FRAMES` trajectory frames at a time and joined;
    equal to :func:`analyse_tract`'s ``formants`` and ``area.port_area_cm2``. Up to ``threads``
    chunks (default: one per CPU, at most 2) are analysed at once, in threads (NumPy's loops
    release the GIL); every distinct row of articulator values is analysed once per chunk."""
    import os

    from synth.acoustics import join_formants
    from synth.allocator import reuse_freed_memory
    from synth.pipeline import _load_model
    from synth.stream import in_order

    reuse_freed_memory()
    model = _load_model(model)
    step = max(1, int(frame_step))
    chunk = max(step, (int(chunk_frames) // step) * step)
    if threads is None:
        threads = min(2, os.cpu_count() or 1)

    def analyse(bounds: tuple[int, int]):
        frames = slice(*bounds)
        part = Trajectories(times_s=trajectories.times_s[frames], values=trajectories.values[frames],
                            parameters=trajectories.parameters)
        return _distinct_formants(part, model, step)

    # the first piece (made in this thread, filling the model's caches) is one frame, so that all
    # the chunks after it are made two at a time
    n = trajectories.n_frames
    starts = [0] + list(range(min(step, n), n, chunk))
    pieces = [(lo, min(hi, n)) for lo, hi in zip(starts, starts[1:] + [n]) if lo < n]
    results = list(in_order(analyse, pieces, threads))
    if not results:
        return join_formants([]), np.zeros(0)
    return join_formants([r[0] for r in results]), np.concatenate([r[1] for r in results])


def _fill_gaps(times: np.ndarray, values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Columns of ``values`` [shape=(n, k)] with the rows not ``valid`` interpolated over time."""
    out = values.copy()
    for k in range(values.shape[1]):
        good = valid & np.isfinite(values[:, k])
        if good.any():
            out[:, k] = np.interp(times, times[good], values[good, k])
        else:
            out[:, k] = np.nan
    return out


def synthesis_formants(formants, port_area_cm2: np.ndarray, fixed_pole_hz: float,
                       defaults_hz=(500.0, 1500.0, 2500.0, 3500.0), *, highest_f4_hz: float | None = None) -> dict:
    """Formant-synthesiser tracks at the acoustic frames from computed resonances.

    Returns ``F`` and ``B`` [shape=(n, 4)], ``nasal_zero``/``nasal_pole`` [shape=(n,)] and
    ``parallel`` [shape=(n, 3)] (Hz). Where the nasal branch is coupled and the mouth is open (a
    nasalised vowel, an /l/ after a nasal) F1..F4 are the oral tract's own formants (the peaks with
    the port shut) and the nasal branch adds one pole-zero pair: the zero is the sharpest dip of the
    coupled tract, the pole its peak nearest that dip which is not an oral formant moved by the
    coupling; so the pair never takes the place of an oral formant. Where the mouth is closed and the port open (a nasal murmur) the dip
    of the transfer function is the nasal zero, the peak nearest it the nasal pole, and F1..F4 are
    the other peaks. Closed frames (no sound comes out) take their neighbours' values; the front
    cavity's resonances feed the parallel branch where they exist (else F2..F4). ``highest_f4_hz``
    (default: none) caps F4, below the synthesiser's fixed F5.
    """
    from synth.acoustics import OPEN_PORT_CM2

    peaks, bws = formants.frequencies_hz, formants.bandwidths_hz
    n = peaks.shape[0]
    nasal = port_area_cm2 > NASAL_PORT_CM2
    mouth_open = formants.constriction_cm2 >= CLOSED_CM2
    nasalised = (port_area_cm2 > OPEN_PORT_CM2) & mouth_open
    murmur = nasal & ~mouth_open
    zero = np.full(n, fixed_pole_hz)
    pole = np.full(n, fixed_pole_hz)
    f = np.where(nasalised[:, None], formants.oral_hz[:, :4], peaks[:, :4])
    b = np.where(nasalised[:, None], formants.oral_bandwidths_hz[:, :4], bws[:, :4])
    dips = formants.zeros_hz
    _nasal_pair_of_nasalised_frames(peaks, formants.oral_hz, dips, formants.zero_bandwidths_hz, nasalised, pole, zero)
    sharp = formants.zero_bandwidths_hz < TRUE_ZERO_MAX_BANDWIDTH_HZ
    candidate = np.where((dips > 350.0) & (dips < MURMUR_ZERO_MAX_HZ) & sharp, dips, np.nan)
    first_dip = np.where(np.isfinite(candidate[:, 0]), candidate[:, 0], candidate[:, 1])
    rows = np.flatnonzero(murmur & np.isfinite(first_dip))
    for r in rows:  # only the nasal frames, a few per nasal
        distance = np.abs(peaks[r] - first_dip[r])
        if not np.isfinite(distance).any():
            continue
        j = int(np.nanargmin(distance))
        zero[r], pole[r] = first_dip[r], peaks[r, j]
        rest = [k for k in range(peaks.shape[1]) if k != j and np.isfinite(peaks[r, k])][:4]
        f[r, :] = np.nan
        b[r, :] = np.nan
        f[r, :len(rest)] = peaks[r, rest]
        b[r, :len(rest)] = bws[r, rest]
        # the nasal pair took one of the peaks: a missing upper formant is placed above the others
        # (with a wide bandwidth), so the frame keeps its own murmur instead of being bridged over
        # from the vowels around it
        for k in range(len(rest), 4):
            f[r, k] = max(defaults_hz[k], (f[r, k - 1] if k else 0.0) + 500.0)
            b[r, k] = NASAL_FILL_BANDWIDTH_HZ
    closed = ~mouth_open & ~nasal
    valid = ~closed & np.isfinite(f).all(axis=1)
    times = formants.times_s
    f = _fill_gaps(times, f, valid)
    b = _fill_gaps(times, b, valid)
    for k in range(4):
        f[:, k] = np.where(np.isfinite(f[:, k]), f[:, k], defaults_hz[k])
    if highest_f4_hz is not None:
        f[:, 3] = np.minimum(f[:, 3], highest_f4_hz)
    f[:, 0] = np.maximum(f[:, 0], 150.0)
    for k in range(1, 4):
        f[:, k] = np.maximum(f[:, k], f[:, k - 1] + 150.0)
    b = np.clip(np.where(np.isfinite(b), b, 100.0), 40.0, 600.0)
    b[nasal] = np.maximum(b[nasal], NASAL_MIN_BANDWIDTH_HZ)
    b[murmur, 1:] = np.maximum(b[murmur, 1:], NASAL_MURMUR_UPPER_BANDWIDTH_HZ)
    front = formants.front_hz[:, :3]
    parallel = np.where(np.isfinite(front), front, f[:, 1:4])
    return {"F": f, "B": b, "nasal_zero": zero, "nasal_pole": pole, "parallel": parallel}


NASAL_POLE_MIN_SEPARATION = 0.05
"""A coupled peak within this (relative, ``|ln(f / F)|``) of an oral formant is that formant moved by
the coupling, not the nasal branch's extra pole; where every coupled peak is that close, the frame
gets no nasal pair."""


def _nasal_pair_of_nasalised_frames(peaks: np.ndarray, oral: np.ndarray, dips: np.ndarray,
                                    dip_bandwidths: np.ndarray, rows: np.ndarray, pole: np.ndarray,
                                    zero: np.ndarray) -> None:
    """Set ``pole`` and ``zero`` [shape=(n,)] Hz in the frames ``rows`` (bool [shape=(n,)]): the zero
    is the sharpest dip (``dips``/``dip_bandwidths`` [shape=(n, 2)], above 150 Hz: the dip below
    every peak is the yielding walls', not the nasal branch's), the pole the coupled peak
    (``peaks`` [shape=(n, 5)], below 4 kHz) nearest it that is not an oral formant moved by the
    coupling (more than :data:`NASAL_POLE_MIN_SEPARATION` from every one of ``oral``
    [shape=(n, 5)]); frames without such a dip or peak keep theirs (pole and zero equal: they
    cancel)."""
    n = peaks.shape[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        distance = np.abs(np.log(peaks[:, :, None] / oral[:, None, :]))                       # (n, 5, 5)
    separation = np.where(np.isfinite(distance), distance, np.inf).min(axis=2)                  # (n, 5)
    extra = np.isfinite(peaks) & (peaks < 4000.0) & (separation > NASAL_POLE_MIN_SEPARATION)
    usable = np.isfinite(dips) & (dips > 150.0) & (dips < 4000.0)
    sharpest = np.argmin(np.where(usable, np.nan_to_num(dip_bandwidths, nan=np.inf), np.inf), axis=1)
    dip = dips[np.arange(n), sharpest]
    has_dip = usable[np.arange(n), sharpest]
    gap = np.where(extra, np.abs(peaks - dip[:, None]), np.inf)
    nearest = np.argmin(gap, axis=1)
    use = rows & has_dip & np.isfinite(gap[np.arange(n), nearest])
    pole[use] = peaks[np.arange(n), nearest][use]
    zero[use] = dip[use]


class _OffsetCurve:
    """A source-level curve plus a dB offset track (e.g. frication weakened by a wide constriction)."""

    def __init__(self, base, times_s: np.ndarray, offset_db: np.ndarray) -> None:
        self.base, self.times_s, self.offset_db = base, times_s, offset_db

    def at(self, times_s: np.ndarray) -> np.ndarray:
        level = self.base.at(times_s)
        return np.where(level > 0.5, level + np.interp(times_s, self.times_s, self.offset_db), level)


def _frames_of(times_s: np.ndarray, phone) -> slice:
    """The frames of ``times_s`` (ascending, s) with ``phone.start <= t < phone.end``, found by
    bisection: per-phone work stays proportional to the phone, not the utterance."""
    lo, hi = np.searchsorted(times_s, [phone.start, phone.end], side="left")
    return slice(int(lo), int(hi))


def frication_offset_db(timeline: Timeline, times_s: np.ndarray, constriction_cm2: np.ndarray) -> np.ndarray:
    """dB added to the frication level of fricatives (not /h/, whose noise is at the glottis) from the
    area of the narrowest constriction at ``times_s``; 0 elsewhere (bursts keep their level)."""
    area = np.asarray(constriction_cm2, float)
    span = np.log(FRICATION_NONE_CM2 / FRICATION_FULL_CM2)
    fraction = np.clip(np.log(np.maximum(area, 1e-6) / FRICATION_FULL_CM2) / span, 0.0, 1.0)
    gate = FRICATION_GATE_DB * fraction
    inside = np.zeros(times_s.shape, bool)
    for phone in timeline.phones:
        if phone.phone == phoneset.PAUSE or phoneset.base_symbol(phone.phone) == "h":
            continue
        if phoneset.features(phone.phone).manner == "fricative":
            inside[_frames_of(times_s, phone)] = True
    return np.where(inside, gate, 0.0)


SUBLINGUAL_RAMP_FRACTION = 0.2
"""A phone's ``sublingual_F3`` is reached this fraction of its duration after its start and left as
long before its end (linear ramps from the tract's F3)."""


def sublingual_f3(timeline: Timeline, times_s: np.ndarray, formants_hz: np.ndarray, rules) -> np.ndarray:
    """``formants_hz`` [shape=(n, 4)] Hz at ``times_s`` with F3 moved to the ``sublingual_F3`` of the
    phones whose formants.rules line has one (/r/), ramped in and out over
    :data:`SUBLINGUAL_RAMP_FRACTION` of the phone, never closer than 150 Hz above F2.

    Why: the raised tongue tip of an apical /r/ leaves a cavity under it, open to the front cavity,
    that lowers F3 (to about 1.8 kHz against the vowels' 2.3-2.6); the area function follows the
    tongue's upper surface and has no such cavity, so the tract gave /r/ the F3 of the vowels around
    it (2.0-2.5 kHz, whatever its targets) and the recogniser did not hear an /r/."""
    from synth.formant import acoustics

    weight = np.zeros(times_s.shape)
    target = np.zeros(times_s.shape)
    for phone in timeline.phones:
        if phone.phone == phoneset.PAUSE:
            continue
        hz = acoustics(rules, phone.phone).get("sublingual_F3")
        duration = phone.end - phone.start
        if hz <= 0.0 or duration <= 0.0:
            continue
        frames = _frames_of(times_s, phone)
        t = times_s[frames]
        here = np.clip(np.minimum(t - phone.start, phone.end - t) / (SUBLINGUAL_RAMP_FRACTION * duration), 0.0, 1.0)
        target[frames] = np.where(here > weight[frames], hz, target[frames])
        weight[frames] = np.maximum(weight[frames], here)
    out = formants_hz.copy()
    lowered = out[:, 2] * (1.0 - weight) + target * weight
    out[:, 2] = np.where(weight > 0.0, np.maximum(lowered, out[:, 1] + 150.0), out[:, 2])
    return out


def articulatory_tracks(timeline: Timeline, sample_rate: int, *, model=None, rules=None,
                        trajectories: Trajectories | None = None, rule_set=None):
    """(ControlTracks, Formants): the formant voice's tracks with the filter computed from the tract
    (the tract analysed in chunks, :func:`tract_formants`)."""
    from synth.formant import control_tracks, load_formant_rules
    from synth.trajectory import build_trajectories

    rules = rules or (rule_set.formants if rule_set is not None else load_formant_rules())
    if trajectories is None:
        trajectories = build_trajectories(timeline, rules=rule_set)
    fm, port = tract_formants(trajectories, model=model)
    tracks = control_tracks(timeline, sample_rate, rules)
    computed = synthesis_formants(fm, port, rules.settings["FNP"],
                                  highest_f4_hz=rules.settings["F5"] - F4_BELOW_FIXED_F5_HZ)
    t = tracks.frame_times_s
    interp = lambda column: np.interp(t, fm.times_s, column)  # noqa: E731
    tracks.formants_hz = sublingual_f3(timeline, t, np.stack([interp(computed["F"][:, k]) for k in range(4)], axis=1), rules)
    tracks.bandwidths_hz = np.stack([interp(computed["B"][:, k]) for k in range(4)], axis=1)
    tracks.nasal_zero_hz = interp(computed["nasal_zero"])
    tracks.nasal_pole_hz = interp(computed["nasal_pole"])
    tracks.parallel_hz = np.stack([interp(computed["parallel"][:, k]) for k in range(3)], axis=1)
    offset = frication_offset_db(timeline, t, interp(fm.constriction_cm2))
    tracks.frication_db = _OffsetCurve(tracks.frication_db, t, offset)
    return tracks, fm


def articulatory_voice(timeline: Timeline, *, sample_rate: int = 22050, model=None,
                       trajectories: Trajectories | None = None, rules=None, seed: int | None = None) -> np.ndarray:
    """Speak ``timeline`` with the voice computed from the vocal tract's shape.

    ``rules`` a :class:`rules.ruleset.RuleSet` (``None``: the shipped rules); ``trajectories``
    (default: built from the timeline) let a caller move the articulators (tongue, jaw, lips,
    velum); ``seed`` (default :data:`synth.formant.SEED`) draws the noise sources, jitter and
    shimmer. Returns float32 mono samples
    [shape=(round(timeline.duration_s * sample_rate),)], deterministic.
    """
    from rules.ruleset import resolve
    from synth.audio import check_voice_input
    from synth.formant import SEED, synthesise

    sample_rate = check_voice_input(timeline, sample_rate)
    rule_set = resolve(rules)
    tracks, _ = articulatory_tracks(timeline, sample_rate, model=model, rules=rule_set.formants,
                                    trajectories=trajectories, rule_set=rule_set)
    return synthesise(tracks, rule_set.formants, seed=SEED if seed is None else int(seed))
