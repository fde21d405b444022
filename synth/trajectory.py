"""Trajectory rules: a :class:`Timeline` -> articulatory :class:`Trajectories` (DESIGN section 7).

Each phone gives each parameter two *knots*, its onset target and its offset target (from
``rules/targets.rules``), reached at fractions of the phone's articulation set in ``rules/lags.rules``
(``reach``). A phone's articulation (:func:`synth.timing.articulatory_intervals`) is its interval,
except that a stop's ends at its release (its VOT before its end, where the voices put the burst)
and the phone after a stop begins at that release: the closure holds up to the burst and the tract
opens while the aspiration sounds.
Between consecutive knots the curve is one half-cosine piece, so every phone contributes two pieces
per parameter (into its onset target, then from onset to offset target; six for a VCV), each join
has zero slope and the curve is continuous in value and slope. The first piece rises from the rest
position (the pause ``_`` targets) at the start of the timeline.

Coarticulation (Öhman): vowels and pauses form an underlying vowel-to-vowel track per parameter; a
vowel's gesture starts at the onset of its syllable (Krakow), not at the vowel itself. A consonant's
knot value is ``resist * own_target + (1 - resist) * track(t)``; a parameter a phone leaves
unspecified takes the track value. Lags (``lag`` rules, ms, signed) shift a phone's onset transition
(previous offset knot and its onset knot) and its offset transition (its offset knot and the next
phone's onset knot), so a transition's half-way point moves by exactly the lag (limited to
:data:`LAG_CAP` of the shorter phone of the transition, so fast speech keeps its knots in order).

Everything after the per-phone rule look-up is NumPy over all knots and frames (no per-frame loop).
"""

from __future__ import annotations

import functools
import gc
import warnings
from dataclasses import dataclass, replace

import numpy as np

from rules.articulators import ArticulatorTable, load_articulator_table
from rules.loader import PHRASE_BOUNDARY, LagRules, Slot, TargetRules, phone_features
from synth.errors import IntraoralError
from synth.phoneset import PAUSE
from synth.slots import timeline_slots  # noqa: F401  (the one stream builder; imported from here too)
from synth.timing import articulatory_intervals
from synth.types import FRAME_RATE_HZ, Timeline, Trajectories
_MIN_PIECE_S = 1e-4
"""Knots closer than this (after lags) are pushed apart so no piece has zero length."""


LAG_CAP = 0.2
"""A transition's lag shift is at most this fraction of the shorter of its two phones."""


class TrajectoryClampWarning(UserWarning):
    """A knot overshot [-1, 1]; the message names the phone, parameter, time and rule."""


@dataclass
class PieceTable:
    """Half-cosine pieces per parameter: knots ``times_s`` and ``values`` [shape=(2n+1, n_parameters)].

    Knot 0 is the rest position at the start; knots ``2i+1`` and ``2i+2`` are phone ``i``'s onset
    and offset targets. Piece ``k`` runs from knot ``k`` to knot ``k+1`` (``2n`` pieces per parameter).
    ``rules`` [shape=(2n+1, 6)] names the rule behind each knot; ``track`` holds the vowel-to-vowel
    track's own knots per parameter (times, values) for inspection.
    """

    times_s: np.ndarray
    values: np.ndarray
    rules: np.ndarray
    targets: np.ndarray
    """Own (unmixed) target per knot, NaN where the phone leaves the parameter unspecified."""
    resistance: np.ndarray
    phone_index: np.ndarray
    """Timeline phone index per knot [shape=(2n+1,)]."""
    kinds: np.ndarray
    """``rest``, ``onset`` or ``offset`` per knot."""
    track: list[tuple[np.ndarray, np.ndarray]]
    parameters: tuple[str, ...] = ()
    """The column names (the articulator table's order)."""

    @property
    def n_pieces(self) -> int:
        return int(self.times_s.shape[0] - 1)


def half_cosine(times_s: np.ndarray, knot_times: np.ndarray, knot_values: np.ndarray) -> np.ndarray:
    """Evaluate the half-cosine interpolation through knots at ``times_s`` (all 1-D, seconds).

    Constant before the first and after the last knot; between knots ``v0 + (v1-v0)(1-cos(pi u))/2``.
    """
    k = knot_times.shape[0]
    if k == 1:
        return np.full(times_s.shape, knot_values[0], dtype=float)
    idx = np.clip(np.searchsorted(knot_times, times_s, side="right") - 1, 0, k - 2)
    t0 = knot_times[idx]
    span = knot_times[idx + 1] - t0
    u = np.clip((times_s - t0) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    v0 = knot_values[idx]
    return v0 + (knot_values[idx + 1] - v0) * (0.5 - 0.5 * np.cos(np.pi * u))


def piece_table(timeline: Timeline, *, targets: TargetRules | None = None,
                lags: LagRules | None = None, rules=None,
                articulators: ArticulatorTable | None = None) -> PieceTable:
    """Build the half-cosine knot table of a timeline (see the module docstring). ``targets`` and
    ``lags`` default to those of ``rules`` (a :class:`rules.ruleset.RuleSet`; ``None``: shipped)."""
    timeline.check()
    from rules.ruleset import resolve

    rules = resolve(rules)
    targets = targets or rules.targets
    lags = lags or rules.lags
    if articulators is None:
        articulators = getattr(rules, "articulators", None) or load_articulator_table()
    names = articulators.names
    n_params = len(names)
    stream, where = timeline_slots(timeline)
    phones = timeline.phones
    n = len(phones)
    starts = np.fromiter((p.start for p in phones), float, n)
    ends = np.fromiter((p.end for p in phones), float, n)
    dur = ends - starts
    # targets are reached within each phone's articulation (synth.timing): a stop holds its closure
    # from its start to its release, and the next phone's articulation begins there, so the tract
    # opens during the stop's VOT, while the burst and the aspiration sound
    art_starts, art_ends = articulatory_intervals(timeline, rules)
    art_dur = art_ends - art_starts

    own_on = np.full((n, n_params), np.nan)
    own_off = np.full((n, n_params), np.nan)
    resist = np.zeros((n, n_params))
    lag_on = np.zeros((n, n_params))
    lag_off = np.zeros((n, n_params))
    reach_on = np.full(n, 0.15)
    reach_off = np.full(n, 0.15)
    anchor = np.zeros(n, dtype=bool)
    rule_on = np.empty((n, n_params), dtype=object)
    unspecified_ref = f"{targets.path.name}: unspecified, follows the vowel track"
    rule_on[:] = unspecified_ref
    gesture_start = starts.copy()
    syllable_start: dict[int, float] = {}
    for p in phones:
        if p.syllable is not None and p.phone != PAUSE:
            syllable_start[p.syllable] = min(syllable_start.get(p.syllable, p.start), p.start)

    target_cache: dict[int, tuple] = {}
    for i, position in enumerate(where):
        slot = stream[position]
        resolved = targets.resolve(stream, position)
        key = id(resolved)
        row = target_cache.get(key)
        if row is None or row[0] is not resolved:
            on = np.full(n_params, np.nan)
            off = np.full(n_params, np.nan)
            res = np.zeros(n_params)
            refs = [unspecified_ref] * n_params
            for j, name in enumerate(names):
                t = resolved.get(name)
                if t is not None and t.onset is not None:
                    on[j], off[j], res[j], refs[j] = t.onset, t.offset, t.resistance, str(t.ref)
            row = (resolved, on, off, res, refs)
            target_cache[key] = row
        own_on[i], own_off[i], resist[i] = row[1], row[2], row[3]
        rule_on[i] = row[4]
        for name, rule in lags.lags_for(stream, position).items():
            j = names.index(name)
            lag_on[i, j] = rule.onset_ms / 1000.0
            lag_off[i, j] = rule.offset_ms / 1000.0
        reach = lags.reach_for(stream, position)
        if reach is not None:
            reach_on[i], reach_off[i] = reach.onset, reach.offset
        is_vowel = "vowel" in slot.feats
        anchor[i] = is_vowel or slot.symbol == PAUSE
        if is_vowel and phones[i].syllable in syllable_start:
            gesture_start[i] = syllable_start[phones[i].syllable]

    # rest position: the pause targets
    rest_slot = [PHRASE_BOUNDARY, Slot(PAUSE, phone_features(PAUSE)), PHRASE_BOUNDARY]
    rest_targets = targets.resolve(rest_slot, 1)
    rest = np.array([rest_targets[a.name].onset
                     if a.name in rest_targets and rest_targets[a.name].onset is not None else a.neutral
                     for a in articulators])
    rest_refs = [str(rest_targets[p].ref) if p in rest_targets else "rest" for p in names]

    # base knot times (shared by all parameters), then per-parameter lag shifts
    base_on = art_starts + reach_on * art_dur
    base_off = art_ends - reach_off * art_dur
    shift_into = lag_on.copy()             # transition into phone i: its onset lag ...
    shift_into[1:] += lag_off[:-1]          # ... plus the offset lag of the phone it leaves
    # a lag is limited to LAG_CAP of the shorter phone of its transition, so that in fast speech
    # knots keep their order instead of piling up
    cap = dur.copy()
    cap[1:] = np.minimum(dur[1:], dur[:-1])
    cap *= LAG_CAP
    np.clip(shift_into, -cap[:, None], cap[:, None], out=shift_into)
    shift_out = np.zeros((n, n_params))
    shift_out[:-1] = shift_into[1:]
    shift_out[-1] = np.clip(lag_off[-1], -LAG_CAP * dur[-1], LAG_CAP * dur[-1])
    k = 2 * n + 1
    times = np.empty((k, n_params))
    times[0] = starts[0] + shift_into[0]
    times[1::2] = base_on[:, None] + shift_into
    times[2::2] = base_off[:, None] + shift_out
    # keep knots in order and apart: t'_k = max(t_k, t'_{k-1} + eps), as one cumulative maximum
    ramp = np.arange(k)[:, None] * _MIN_PIECE_S
    times = np.maximum.accumulate(times - ramp, axis=0) + ramp

    # vowel-to-vowel track per parameter; consonant knots mix their own target with it
    values = np.empty((k, n_params))
    values[0] = rest
    own = np.empty((k, n_params))
    own[0] = rest
    own[1::2] = own_on
    own[2::2] = own_off
    res_knots = np.ones((k, n_params))
    res_knots[1::2] = resist
    res_knots[2::2] = resist
    tracks: list[tuple[np.ndarray, np.ndarray]] = []
    anchor_knot = np.zeros(k, dtype=bool)
    anchor_knot[1::2] = anchor
    anchor_knot[2::2] = anchor
    for j in range(n_params):
        a = np.flatnonzero(anchor & ~np.isnan(own_on[:, j]))
        if a.size == 0:
            track_t = np.array([times[0, j]])
            track_v = np.array([rest[j]])
        else:
            on_t, off_t = base_on[a], base_off[a]
            start_t = np.maximum(gesture_start[a], np.concatenate(([-np.inf], off_t[:-1])))
            start_t = np.minimum(start_t, on_t)
            on_v, off_v = own_on[a, j], own_off[a, j]
            prev_v = np.concatenate(([on_v[0]], off_v[:-1]))
            track_t = np.stack([start_t, on_t, off_t], axis=1).ravel()
            track_v = np.stack([prev_v, on_v, off_v], axis=1).ravel()
            track_t = np.maximum.accumulate(track_t)
        tracks.append((track_t, track_v))
        under = half_cosine(times[:, j], track_t, track_v)
        column = own[:, j]
        specified = ~np.isnan(column)
        mix = np.where(anchor_knot, 1.0, res_knots[:, j])
        values[:, j] = np.where(specified, mix * np.where(specified, column, 0.0) + (1.0 - mix) * under, under)
        values[0, j] = rest[j]

    rules = np.empty((k, n_params), dtype=object)
    rules[0] = rest_refs
    rules[1::2] = rule_on
    rules[2::2] = rule_on
    phone_index = np.empty(k, dtype=int)
    phone_index[0] = 0
    phone_index[1::2] = np.arange(n)
    phone_index[2::2] = np.arange(n)
    kinds = np.empty(k, dtype=object)
    kinds[0] = "rest"
    kinds[1::2] = "onset"
    kinds[2::2] = "offset"
    resistance = np.where(anchor_knot[:, None], 1.0, res_knots)
    return PieceTable(times, values, rules, own, resistance, phone_index, kinds, tracks, names)


def build_trajectories(timeline: Timeline, *, frame_rate_hz: float = FRAME_RATE_HZ,
                       targets: TargetRules | None = None, lags: LagRules | None = None,
                       rules=None, articulators: ArticulatorTable | None = None) -> Trajectories:
    """Articulatory trajectories of a timeline: ``values`` [shape=(n_frames, n_parameters)] (one column per articulator, ``parameters``) at ``frame_rate_hz``.

    Frames are at ``k / frame_rate_hz`` s from 0 to the timeline's end. Values are clamped to
    [-1, 1]; each knot that overshot gives a :class:`TrajectoryClampWarning` naming its rule (and is
    marked ``clamped`` in the provenance). ``provenance`` (made on its first read) holds one dict per knot: ``phone`` (timeline
    index), ``symbol``, ``parameter``, ``kind`` (rest/onset/offset), ``time_s``, ``value`` (after
    mixing), ``target`` (own, ``None`` if unspecified), ``resistance``, ``rule`` (``file:line``).
    ``targets``/``lags`` default to those of ``rules`` (a :class:`rules.ruleset.RuleSet`;
    ``None``: the shipped rules).
    """
    if not (np.isfinite(frame_rate_hz) and 1.0 <= frame_rate_hz <= 10000.0):
        raise IntraoralError(f"frame rate {frame_rate_hz} Hz: expected 1 to 10000 Hz")
    table = piece_table(timeline, targets=targets, lags=lags, rules=rules, articulators=articulators)
    names = table.parameters
    n_params = len(names)
    end = timeline.duration_s
    n_frames = int(np.floor(end * frame_rate_hz + 1e-9)) + 1
    times = np.arange(n_frames) / frame_rate_hz
    values = np.empty((n_frames, n_params))
    for j in range(n_params):
        values[:, j] = half_cosine(times, table.times_s[:, j], table.values[:, j])

    over = np.abs(table.values) > 1.0
    clamped_knots = set()
    if over.any():
        for kk, j in zip(*np.nonzero(over)):
            clamped_knots.add((int(kk), int(j)))
            phone = timeline.phones[int(table.phone_index[kk])].phone
            warnings.warn(TrajectoryClampWarning(
                f"{names[j]} of {phone!r} (phone {int(table.phone_index[kk])}) at "
                f"{table.times_s[kk, j]:.3f} s is {table.values[kk, j]:.3f}, clamped to [-1, 1]: rule "
                f"{table.rules[kk, j]}"), stacklevel=2)
    np.clip(values, -1.0, 1.0, out=values)

    # the knots' dicts are made when the provenance is first read (synth never reads it): until
    # then only the knot table's arrays are kept, without the vowel tracks
    provenance = functools.partial(_provenance, timeline, replace(table, track=[]), frozenset(clamped_knots))
    return Trajectories(times_s=times, values=values, provenance=provenance, timeline=timeline,
                        parameters=names)


def _provenance(timeline: Timeline, table: PieceTable, clamped: set) -> list[dict]:
    # hundreds of thousands of small dicts for long texts: the cyclic GC would rescan them again and
    # again while they are built (none of them can form a cycle), so it pauses meanwhile
    enabled = gc.isenabled()
    gc.disable()
    try:
        return _provenance_entries(timeline, table, clamped)
    finally:
        if enabled:
            gc.enable()


def _provenance_entries(timeline: Timeline, table: PieceTable, clamped: set) -> list[dict]:
    symbols = [p.phone for p in timeline.phones]
    times = table.times_s.round(6).tolist()
    values = table.values.round(6).tolist()
    own = table.targets.tolist()
    res = table.resistance.tolist()
    rules = table.rules.tolist()
    phone_index = table.phone_index.tolist()
    kinds = table.kinds.tolist()
    out: list[dict] = []
    append = out.append
    for kk in range(len(times)):
        i = phone_index[kk]
        symbol = symbols[i]
        kind = kinds[kk]
        for j, name in enumerate(table.parameters):
            target = own[kk][j]
            entry = {"phone": i, "symbol": symbol, "parameter": name, "kind": kind, "time_s": times[kk][j],
                     "value": values[kk][j], "target": None if target != target else target,
                     "resistance": res[kk][j], "rule": rules[kk][j]}
            if clamped and (kk, j) in clamped:
                entry["clamped"] = True
            append(entry)
    return out
