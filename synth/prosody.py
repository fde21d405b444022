"""F0 contour of the built-in formant voice: Swedish word accents and phrase declination.

Stockholm Swedish, after Bruce's model of Swedish intonation, simplified to what a citation-style
reading needs:

- **accent 1** (``anden`` 'the duck'): one early peak: F0 is high at the onset of the stressed
  syllable and falls through its vowel (an early, pre-nuclear fall);
- **accent 2** (``anden`` 'the spirit'): two peaks: a high fall placed later in the stressed syllable,
  and a second rise later in the word (on the secondary-stressed syllable of a compound, otherwise
  on the syllable after the stressed one), falling again at the word's end;
- **declination**: within each phrase (a stretch between pauses ``_``) the baseline falls linearly,
  and the phrase ends in a final low (``L%``).

Words without an accent (unstressed function words) carry no peak. A timeline with no accents
at all (from a .pho file, say) gets accent-1 peaks on its heavy syllables. The contour is a baseline plus
accent targets (offsets in Hz above the baseline) interpolated linearly and smoothed, so it is
continuous everywhere, including through voiceless stretches and pauses.
"""

from __future__ import annotations

import numpy as np

from synth.types import Timeline

BASELINE_START_HZ = 112.0
"""Baseline F0 at the start of a phrase (a male voice)."""
DECLINATION_HZ_PER_S = 9.0
"""How fast the baseline falls within a phrase."""
BASELINE_FLOOR_HZ = 88.0
"""The baseline never falls below this."""
FINAL_LOW_HZ = 80.0
"""F0 at the end of every phrase (the boundary tone L%)."""
FINAL_FALL_S = 0.08
"""The final low is approached over this time before the phrase end."""
ACCENT_PEAK_HZ = 30.0
"""Height of an accent peak above the baseline."""
ACCENT_VALLEY_HZ = -10.0
"""Depth of the low after an accent's fall, relative to the baseline."""
SECOND_PEAK_HZ = 24.0
"""Height of accent 2's second peak above the baseline."""
DOWNSTEP = 0.85
"""Each further accented word in a phrase has its peaks scaled by this factor (the last one is not)."""
SMOOTHING_S = 0.04
"""Width of the moving average that rounds the corners of the target line."""


def _phrases(timeline: Timeline) -> list[tuple[float, float]]:
    """Time spans (s) of the stretches of speech between pauses."""
    spans: list[tuple[float, float]] = []
    start = None
    for phone in timeline.phones:
        if phone.phone == "_":
            if start is not None:
                spans.append((start, phone.start))
                start = None
        elif start is None:
            start = phone.start
    if start is not None:
        spans.append((start, timeline.duration_s))
    return spans


def _syllables_by_word(timeline: Timeline) -> dict[int, list]:
    """Each word's syllables in time order."""
    grouped: dict[int, list] = {}
    for syllable in timeline.syllables:
        grouped.setdefault(syllable.word, []).append(syllable)
    return {word: sorted(items, key=lambda s: s.start) for word, items in grouped.items()}


def accent_targets(timeline: Timeline) -> list[tuple[float, float]]:
    """Accent targets ``(time_s, offset_hz)`` above the baseline, in time order.

    Accent 1 gives one peak near the onset of the stressed syllable and a valley late in it;
    accent 2 a peak late in the stressed syllable, a valley at the next syllable's onset, a second
    peak inside the word and a valley at the word's end.
    """
    phrases = _phrases(timeline)
    targets: list[tuple[float, float]] = []
    accented = [i for i, w in enumerate(timeline.words) if w.accent in (1, 2)]
    if not accented:
        return _targets_from_quantity(timeline, phrases)
    # peaks of non-final accented words in a phrase are downstepped
    scale: dict[int, float] = {}
    word_starts = np.array([timeline.words[i].start for i in accented])
    for start, end in phrases:
        inside = [accented[j] for j in np.flatnonzero((word_starts >= start - 1e-9) & (word_starts < end))]
        for rank, i in enumerate(inside):
            scale[i] = 1.0 if rank == len(inside) - 1 else DOWNSTEP ** (len(inside) - 1 - rank)
    by_word = _syllables_by_word(timeline)
    for i in accented:
        word = timeline.words[i]
        syllables = by_word.get(i, [])
        if not syllables:
            continue
        stressed_at = next((k for k, s in enumerate(syllables) if s.stress == 1),
                           next((k for k, s in enumerate(syllables) if s.stress > 0), 0))
        syl = syllables[stressed_at]
        dur = max(syl.end - syl.start, 1e-3)
        k = scale.get(i, 1.0)
        later = syllables[stressed_at + 1:]
        if word.accent == 1 or not later:
            targets.append((syl.start + 0.12 * dur, k * ACCENT_PEAK_HZ))
            targets.append((syl.start + 0.75 * dur, ACCENT_VALLEY_HZ))
            continue
        # accent 2: high fall in the stressed syllable, then a second rise later in the word
        second = next((s for s in later if s.stress == 2), later[0])
        second_dur = max(second.end - second.start, 1e-3)
        targets.append((syl.start + 0.45 * dur, k * ACCENT_PEAK_HZ))
        valley_t = min(syl.end + 0.05 * second_dur, second.start + 0.2 * second_dur) \
            if second is later[0] else syl.end
        targets.append((valley_t, ACCENT_VALLEY_HZ))
        targets.append((second.start + 0.45 * second_dur, k * SECOND_PEAK_HZ))
        targets.append((max(word.end - 0.02, second.start + 0.85 * second_dur), ACCENT_VALLEY_HZ * 0.5))
    targets.sort(key=lambda t: t[0])
    return targets


def _targets_from_quantity(timeline: Timeline, phrases: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Accent-1 peaks for a timeline that carries no word accents (an MBROLA .pho, a bare TextGrid):
    in Swedish every stressed syllable is heavy, so each long vowel, and each short vowel followed by
    a long consonant, gets an early peak and a fall."""
    from synth import phoneset

    phones = timeline.phones
    heavy = []
    for i, p in enumerate(phones):
        if p.phone == phoneset.PAUSE or not phoneset.is_phone(p.phone) or not phoneset.is_vowel(p.phone):
            continue
        after = phones[i + 1].phone if i + 1 < len(phones) else phoneset.PAUSE
        long_after = after != phoneset.PAUSE and phoneset.is_phone(after) and not phoneset.is_vowel(after) \
            and phoneset.is_long(after)
        if phoneset.is_long(p.phone) or long_after:
            heavy.append(p)
    targets: list[tuple[float, float]] = []
    for start, end in phrases:
        inside = [p for p in heavy if start - 1e-9 <= p.start < end]
        for rank, p in enumerate(inside):
            k = DOWNSTEP ** (len(inside) - 1 - rank)
            dur = max(p.end - p.start, 1e-3)
            targets.append((p.start + 0.1 * dur, k * ACCENT_PEAK_HZ))
            targets.append((p.start + 0.8 * dur, ACCENT_VALLEY_HZ))
    targets.sort(key=lambda t: t[0])
    return targets


def f0_contour(timeline: Timeline, times_s: np.ndarray) -> np.ndarray:
    """F0 in Hz [shape=(n,)] at ``times_s`` [shape=(n,)] (seconds) for ``timeline``.

    Baseline with declination per phrase, accent peaks from :func:`accent_targets`, a final low
    at each phrase end; smoothed with a moving average of :data:`SMOOTHING_S`.
    """
    times_s = np.asarray(times_s, dtype=float)
    if times_s.size == 0:
        return np.zeros(0)
    phrases = _phrases(timeline) or [(0.0, max(timeline.duration_s, 1e-3))]
    # baseline: each phrase restarts at the top and declines; between phrases hold the last value
    starts = np.array([p[0] for p in phrases])
    which = np.clip(np.searchsorted(starts, times_s, side="right") - 1, 0, len(phrases) - 1)
    phrase_start = starts[which]
    phrase_end = np.array([p[1] for p in phrases])[which]
    elapsed = np.clip(times_s, phrase_start, phrase_end) - phrase_start
    baseline = np.maximum(BASELINE_START_HZ - DECLINATION_HZ_PER_S * elapsed, BASELINE_FLOOR_HZ)

    targets = accent_targets(timeline)
    if targets:
        t_points = np.array([t for t, _ in targets])
        v_points = np.array([v for _, v in targets])
        # back to the baseline between words far apart and at the phrase edges
        # phrase starts at the baseline; phrase ends stay low (no rise after the last accent)
        anchors_t = np.concatenate([starts, np.array([p[1] for p in phrases])])
        anchors_v = np.concatenate([np.zeros(len(phrases)), np.full(len(phrases), ACCENT_VALLEY_HZ)])
        t_all = np.concatenate([t_points, anchors_t])
        v_all = np.concatenate([v_points, anchors_v])
        order = np.argsort(t_all, kind="stable")
        offset = np.interp(times_s, t_all[order], v_all[order])
    else:
        offset = np.zeros_like(times_s)
    f0 = baseline + offset

    # final low: blend towards FINAL_LOW_HZ over the last FINAL_FALL_S of each phrase
    to_end = phrase_end - times_s
    blend = np.clip(1.0 - to_end / FINAL_FALL_S, 0.0, 1.0) * (times_s >= phrase_start)
    f0 = f0 * (1.0 - blend) + FINAL_LOW_HZ * blend

    if times_s.size > 2:
        step = float(np.median(np.diff(times_s)))
        width = int(round(SMOOTHING_S / step)) if step > 0 else 1
        if width > 1:
            kernel = np.ones(width) / width
            padded = np.pad(f0, (width // 2, width - 1 - width // 2), mode="edge")
            f0 = np.convolve(padded, kernel, mode="valid")
    return np.maximum(f0, 50.0)


INTENSITY_DECLINATION_DB_PER_S = 2.0
"""Voicing level falls this fast within a phrase (as subglottal pressure does)."""
INTENSITY_DECLINATION_MAX_DB = 6.0
FINAL_SOFTENING_DB = 5.0
"""Extra fall of the voicing level over the last FINAL_SOFTENING_S of each phrase."""
FINAL_SOFTENING_S = 0.15
F0_LOUDNESS_DB_PER_HZ = 0.12
"""A higher F0 comes with a louder voice: dB per Hz above the baseline."""


def intensity_offset_db(timeline: Timeline, times_s: np.ndarray, f0_hz: np.ndarray | None = None) -> np.ndarray:
    """Voicing level offset in dB [shape=(n,)] at ``times_s``: declination within each phrase, a
    softer phrase end, and (with ``f0_hz`` [shape=(n,)]) louder where F0 is raised by an accent."""
    times_s = np.asarray(times_s, dtype=float)
    if times_s.size == 0:
        return np.zeros(0)
    phrases = _phrases(timeline) or [(0.0, max(timeline.duration_s, 1e-3))]
    starts = np.array([p[0] for p in phrases])
    ends = np.array([p[1] for p in phrases])
    which = np.clip(np.searchsorted(starts, times_s, side="right") - 1, 0, len(phrases) - 1)
    elapsed = np.clip(times_s, starts[which], ends[which]) - starts[which]
    offset = -np.minimum(INTENSITY_DECLINATION_DB_PER_S * elapsed, INTENSITY_DECLINATION_MAX_DB)
    to_end = ends[which] - times_s
    offset -= FINAL_SOFTENING_DB * np.clip(1.0 - to_end / FINAL_SOFTENING_S, 0.0, 1.0)
    if f0_hz is not None:
        baseline = np.maximum(BASELINE_START_HZ - DECLINATION_HZ_PER_S * elapsed, BASELINE_FLOOR_HZ)
        offset += F0_LOUDNESS_DB_PER_HZ * np.clip(np.asarray(f0_hz) - baseline, -20.0, 40.0)
    return offset
