"""EPG tuning over all contexts at once (issue 13): one phone's targets against its contact class in
every context of the battery and against the natural pattern.

The paper (section 6) tunes each articulation at one static midpoint. Here the variables are the
phone's *targets* in ``targets.rules`` (onset and offset move together), and one candidate is judged
by the synthesised frames of every occurrence of the phone in :func:`synth.contacts.context_battery`
(all long vowels, asymmetric vowels, clusters; normal and fast rate):

1. frames where the phone's contact class (``rules/contacts.rules``) fails, summed over its windows;
2. the summed class violations (how far those frames are from the class: guides the search);
3. the electrode error (missing + false) at the consonant's midpoint against the natural pattern
   (``../shared/reference/``), where one exists: :data:`ANCHOR_WEIGHT` of it the error in /aCa/
   (the one context the paper-style tuning used and the error was reported in), the rest the mean
   over the /VCV/ contexts at normal rate;
4. the distance of the targets from where the search started.

Candidates are ranked by these in that order. The trajectory is linear in a consonant's targets
(a knot is ``resist * target + (1 - resist) * vowel_track`` and the half-cosine interpolation is
linear in the knots), so each frame of a candidate is ``clip(base + gain * delta)`` with ``base`` and
``gain`` [shape=(frames, 6)] computed once from the rule-based knot table: candidates cost only the
tongue model, collision handling and virtual EPG of their frames, batched. The search is the paper's
combinatorial one: three values per parameter around the best so far with shrinking steps.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from synth.errors import IntraoralError
from synth.types import TONGUE_PARAMETERS as PARAMETERS  # the tongue's six (the first columns of trajectories)

CONTEXT_LEVELS: tuple[tuple[int, float], ...] = ((3, 0.2), (3, 0.1), (3, 0.05), (3, 0.025))
"""(values per parameter, step) of the successive search steps."""
FRAMES_PER_WINDOW = 3
"""Frames of each occurrence's window judged during the search (evenly spread, ends included); the
final check uses every frame."""


@dataclass
class Occurrence:
    """One occurrence of the tuned phone in the battery: its frames and what they must show."""

    context: str
    rate: float
    contact_class: object
    frames: np.ndarray
    """Indices into the stacked frame arrays of the search (window frames)."""
    midpoint: int
    """Index of its midpoint frame in the same arrays."""
    vcv: bool
    phone: str = ""
    """The phone (length mark dropped), whose natural pattern its midpoint is compared with."""
    anchor: bool = False
    """The /aCa/ context (:data:`synth.contacts.ANCHOR_VOWEL`)."""


@dataclass
class ContextProblem:
    """Everything the search needs for one phone: frames as ``clip(base + gain * delta)``."""

    phone: str
    base: np.ndarray
    """[shape=(F, 6)] unclipped activations of the selected frames with the current targets."""
    gain: np.ndarray
    """[shape=(F, 6)] d(activation)/d(target) per frame and parameter."""
    occurrences: list[Occurrence]
    targets: dict[str, tuple[float, float | None]]
    """The current targets of the tuned block (onset, offset or None) per parameter."""
    delta_bounds: tuple[np.ndarray, np.ndarray]
    """[shape=(6,)] lowest and highest target change keeping every knot of the phone inside its range."""
    tuned: np.ndarray
    """[shape=(6,)] bool: the parameters the block sets (the others follow the vowels, not tuned)."""
    sources: np.ndarray
    """[shape=(F, 2)] int: (rate index, frame of that rate's battery timeline) of each frame."""


def _interpolation_weights(times: np.ndarray, knot_times: np.ndarray):
    """For frame times [shape=(F,)] and knot times [shape=(K,)]: left knot index and the weight of
    the right knot (half-cosine), as :func:`synth.trajectory.half_cosine` interpolates."""
    k = knot_times.shape[0]
    idx = np.clip(np.searchsorted(knot_times, times, side="right") - 1, 0, k - 2)
    t0 = knot_times[idx]
    span = knot_times[idx + 1] - t0
    u = np.clip((times - t0) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    return idx, 0.5 - 0.5 * np.cos(np.pi * u)


def _spread(frames: np.ndarray, count: int) -> np.ndarray:
    if frames.size <= count:
        return frames
    return frames[np.unique(np.round(np.linspace(0, frames.size - 1, count)).astype(int))]


def find_block(target_rules, name: str):
    """The target block ``name`` stands for and the phones whose occurrences it moves: the plain block
    ``phone NAME`` of a phone (its own, not a shared one), or the block written ``... as NAME``."""
    if not name:
        raise IntraoralError("expected a phone or a block name to tune")
    named = [b for b in target_rules.blocks if b.ref.name == name]
    if named:
        block = named[0]
        if block.header.selector.kind != "phones":
            raise IntraoralError(f"{block.ref}: block {name!r} selects phones by class; only blocks that "
                                 f"list their phones (phone k,ɡ,ŋ / ... as {name}) can be tuned")
        return block, frozenset(p.rstrip("ː") for p in block.header.selector.phones)
    block = next((b for b in target_rules.blocks if b.header.is_plain and b.header.selector.kind == "phones"
                  and b.header.selector.phones == frozenset({name})), None)
    if block is None:
        raise IntraoralError(f"{target_rules.path}: no block 'phone {name}' of its own and no block "
                             f"'... as {name}' to tune (give {name} a block of its own first)")
    return block, frozenset({name.rstrip("ː")})


def build_problem(phone: str, *, contexts=None, rates=None, contact_rules=None, targets=None,
                  resistance: dict[str, float] | None = None, ranges=None, rule_set=None,
                  frames_per_window: int = FRAMES_PER_WINDOW) -> ContextProblem:
    """Collect the frames of every occurrence of ``phone`` in the battery, with their base activations
    and gains for changes of the targets of its plain block ``phone X`` in the target rules. ``phone``
    may instead name a context block (``phone k,ɡ,ŋ / [back] _ as NAME``, a context-dependent target):
    then the occurrences are those of its phones whose frames that block moves (:func:`find_block`).
    ``resistance`` {parameter: R} replaces the block's resistances (the knots are recomputed from the
    vowel track: ``R * target + (1 - R) * track``). ``ranges`` (lowest, highest) [shape=(6,)] bound
    the phone's knots (default the model's parameter ranges: the jaw never closes past occlusion).
    ``rule_set`` (a RuleSet; ``None``: shipped) gives the timing, and the targets and contact classes
    where ``targets`` (TargetRules) and ``contact_rules`` are not given."""
    from rules.ruleset import resolve
    from synth.contacts import (ANCHOR_VOWEL, RATES, battery_timeline, context_battery, load_contact_rules,
                                window_frames)
    from synth.timing import articulatory_intervals
    from synth.trajectory import TrajectoryClampWarning, half_cosine, piece_table, timeline_slots

    contact_rules = contact_rules or load_contact_rules(rule_set)
    target_rules = targets or resolve(rule_set).targets
    if ranges is None:
        from synth.ema import parameter_ranges
        from synth.model import load_model

        ranges = parameter_ranges(load_model())
    knot_low, knot_high = (np.maximum(np.asarray(r, dtype=float), -1.0) if k == 0 else
                           np.minimum(np.asarray(r, dtype=float), 1.0) for k, r in enumerate(ranges))
    block, phones = find_block(target_rules, phone)
    refs = {name: str(t.ref) for name, t in block.targets.items() if t.onset is not None}
    tuned = np.array([name in refs for name in PARAMETERS])
    current = {name: (t.onset, t.offset if t.offset_given else None)
               for name, t in block.targets.items() if t.onset is not None}
    all_contexts = context_battery() if contexts is None else contexts
    chosen = [c for c in all_contexts if any(p.rstrip("ː") in phones for p in c.word.phones)]
    if not chosen:
        raise IntraoralError(f"no context of the battery has /{'/ /'.join(sorted(phones))}/")
    bases, gains, occurrences, sources = [], [], [], []
    low = np.full(len(PARAMETERS), -np.inf)
    high = np.full(len(PARAMETERS), np.inf)
    offset = 0
    for rate_index, rate in enumerate(RATES if rates is None else rates):
        # the whole battery's timeline, so every frame falls where `intraoral contacts` samples it
        timeline, members = battery_timeline(all_contexts, rate, rule_set)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TrajectoryClampWarning)
            table = piece_table(timeline, targets=target_rules, rules=rule_set)
        stream, where = timeline_slots(timeline)
        art_starts, releases = articulatory_intervals(timeline, rule_set)   # the windows' intervals
        n_frames = int(np.floor(timeline.duration_s * 100.0 + 1e-9)) + 1
        times = np.arange(n_frames) / 100.0
        affected = np.zeros(table.values.shape, dtype=bool)
        knot_values = table.values.copy()
        knot_resist = table.resistance.copy()
        for j, name in enumerate(PARAMETERS):
            if name not in refs:
                continue
            affected[:, j] = table.rules[:, j] == refs[name]
            rows = np.flatnonzero(affected[:, j])
            if not rows.size:
                continue
            under = half_cosine(table.times_s[rows, j], *table.track[j])
            own = table.targets[rows, j]
            r = knot_resist[rows, j] if resistance is None or name not in resistance else \
                np.full(rows.size, float(resistance[name]))
            knot_resist[rows, j] = r
            knot_values[rows, j] = r * own + (1.0 - r) * under
            # every knot of the phone stays inside the parameter's range: bounds on the target change
            low[j] = max(low[j], float(np.max((knot_low[j] - knot_values[rows, j]) / r)))
            high[j] = min(high[j], float(np.min((knot_high[j] - knot_values[rows, j]) / r)))
        wanted: list[int] = []
        local: list[tuple[Occurrence, list[int], int]] = []
        wanted_contexts = {id(c) for c in chosen}
        for context, indices in zip(all_contexts, members):
            if id(context) not in wanted_contexts:
                continue
            for i in indices:
                p = timeline.phones[i]
                if p.phone.rstrip("ː") not in phones:
                    continue
                rule = contact_rules.resolve(stream, where[i])
                window = window_frames(times, art_starts[i], releases[i], rule.window) if rule else np.array([], int)
                picked = _spread(window, frames_per_window).tolist()
                middle = int(np.argmin(np.abs(times - 0.5 * (p.start + p.end))))
                vcv = context.vcv     # not "ala" of the front end: its /ɑː/ is no /VCV/ context
                occ = Occurrence(context.label, rate, rule.contact_class if rule else None, np.array([], int), -1,
                                 vcv=vcv, phone=p.phone.rstrip("ː"), anchor=vcv and context.word.phones[0] == ANCHOR_VOWEL
                                 and context.word.phones[2] == ANCHOR_VOWEL)
                local.append((occ, picked, middle))
                wanted += picked + [middle]
        frames = np.array(sorted(set(wanted)), dtype=int)
        position = {f: offset + n for n, f in enumerate(frames)}
        base = np.empty((frames.size, len(PARAMETERS)))
        gain = np.zeros((frames.size, len(PARAMETERS)))
        for j in range(len(PARAMETERS)):
            idx, s = _interpolation_weights(times[frames], table.times_s[:, j])
            left, right = knot_values[idx, j], knot_values[idx + 1, j]
            base[:, j] = left + (right - left) * s
            gain[:, j] = ((1 - s) * knot_resist[idx, j] * affected[idx, j]
                          + s * knot_resist[idx + 1, j] * affected[idx + 1, j])
        for occ, picked, middle in local:
            occ.frames = np.array([position[f] for f in picked], dtype=int)
            occ.midpoint = position[middle]
            moved = np.abs(gain[[position[f] - offset for f in picked + [middle]]]).max() > 0
            if moved:   # a context block moves only the occurrences in its context
                occurrences.append(occ)
        bases.append(base)
        gains.append(gain)
        sources.append(np.stack([np.full(frames.size, rate_index), frames], axis=1))
        offset += frames.size
    low = np.where(np.isfinite(low), low, -3.0)
    high = np.where(np.isfinite(high), high, 3.0)
    return ContextProblem(phone, np.concatenate(bases), np.concatenate(gains), occurrences, current,
                          (low, high), tuned, np.concatenate(sources))


@dataclass
class CandidateScores:
    failing: np.ndarray
    """[shape=(m,)] window frames failing their class, over all occurrences."""
    violations: np.ndarray
    error: np.ndarray
    """[shape=(m,)] the ranked electrode error (count of 62): :data:`ANCHOR_WEIGHT` of ``anchor_error``,
    the rest ``vcv_error`` (either alone when the other has no context)."""
    anchor_error: np.ndarray | None = None
    """[shape=(m,)] the error at the /aCa/ midpoint (normal rate), ``None`` without that context."""
    vcv_error: np.ndarray | None = None
    """[shape=(m,)] the mean error at the /VCV/ midpoints (normal rate), ``None`` without them."""


def natural_patterns(problem: ContextProblem, natural) -> list:
    """Per occurrence, the natural pattern [shape=(62,)] bool its midpoint is compared with (``None``
    where there is none): ``natural`` is one pattern for every occurrence, ``{phone: pattern}``, or
    ``None``."""
    if natural is None:
        return [None] * len(problem.occurrences)
    if isinstance(natural, dict):
        return [natural.get(o.phone) for o in problem.occurrences]
    return [natural] * len(problem.occurrences)


def _mean_error(contacts: np.ndarray, problem: ContextProblem, patterns: list, chosen: list[int]) -> np.ndarray:
    """[shape=(m,)] mean missing + false electrodes at the midpoints of the ``chosen`` occurrences;
    ``contacts`` [shape=(m, F, 62)] indexed by the problem's frames."""
    frames = [problem.occurrences[k].midpoint for k in chosen]
    reference = np.stack([patterns[k] for k in chosen])
    return (contacts[:, frames, :] != reference[None]).sum(axis=2).mean(axis=1)


def score_candidates(problem: ContextProblem, deltas: np.ndarray, evaluate, grid,
                     natural: np.ndarray | None) -> CandidateScores:
    """Scores of target changes ``deltas`` [shape=(m, 6)] (see the module docstring)."""
    deltas = np.atleast_2d(deltas)
    m, f = deltas.shape[0], problem.base.shape[0]
    values = np.clip(problem.base[None] + problem.gain[None] * deltas[:, None, :], -1.0, 1.0)
    contacts = np.asarray(evaluate(values.reshape(m * f, -1)), dtype=bool).reshape(m, f, -1)
    cells = grid.grid(contacts.reshape(m * f, -1))
    present = grid.present
    failing = np.zeros(m, dtype=int)
    violations = np.zeros(m, dtype=int)
    by_class: dict[int, np.ndarray] = {}
    for occ in problem.occurrences:
        if occ.contact_class is None or occ.frames.size == 0:
            continue
        key = id(occ.contact_class)
        if key not in by_class:
            by_class[key] = occ.contact_class.violations(cells, present).reshape(m, f)
        v = by_class[key][:, occ.frames]
        failing += (v > 0).sum(axis=1)
        violations += v.sum(axis=1)
    error = np.zeros(m)
    anchor_error = vcv_error = None
    patterns = natural_patterns(problem, natural)
    mids = [k for k, o in enumerate(problem.occurrences) if o.vcv and o.rate == 1.0 and patterns[k] is not None]
    anchors = [k for k in mids if problem.occurrences[k].anchor]
    if mids:
        error = vcv_error = _mean_error(contacts, problem, patterns, mids)
    if anchors:         # most weight on /aCa/, the context the error was always reported in
        anchor_error = _mean_error(contacts, problem, patterns, anchors)
        error = (1 - ANCHOR_WEIGHT) * error + ANCHOR_WEIGHT * anchor_error
    return CandidateScores(failing, violations, error, anchor_error, vcv_error)


ANCHOR_WEIGHT = 0.8
"""Share of the /aCa/ error in the electrode error term (the rest: the mean over the /VCV/ contexts)."""
SEEK_SAMPLES = 6000
"""Seeded random articulations searched for a class-keeping re-centring (one frame each)."""


def _seek_class(problem: ContextProblem, evaluate, grid, low: np.ndarray, high: np.ndarray,
                samples: int, seed: int = 0) -> tuple[np.ndarray | None, int]:
    """The target change that moves the phone's mean midpoint articulation onto the nearest of
    ``samples`` seeded random articulations (within the change bounds) that show the class of most
    of its occurrences, or ``None``; and the number of frames evaluated."""
    classes = [o.contact_class for o in problem.occurrences if o.contact_class is not None]
    if not classes:
        return None, 0
    main = max(set(classes), key=classes.count)
    mids = np.array([o.midpoint for o in problem.occurrences])
    core = np.clip(problem.base[mids], -1, 1).mean(axis=0)
    gain = problem.gain[mids].mean(axis=0)
    safe_gain = np.where(np.abs(gain) > 1e-6, gain, 1.0)
    lo = np.clip(core + gain * low, -1, 1)
    hi = np.clip(core + gain * high, -1, 1)
    rng = np.random.default_rng(seed)
    draws = lo + rng.random((samples, len(PARAMETERS))) * (hi - lo)
    contacts = np.asarray(evaluate(draws), dtype=bool)
    ok = main.violations(grid.grid(contacts), grid.present) == 0
    if not ok.any():
        return None, samples
    keeping = draws[ok]
    # the most robust near ones first: among the 20 nearest, the one farthest from failing draws
    order = np.argsort(np.linalg.norm(keeping - core[None], axis=1))[:20]
    failing = draws[~ok]
    margin = [np.min(np.linalg.norm(failing - keeping[i][None], axis=1)) if failing.size else 1.0 for i in order]
    chosen = keeping[order[int(np.argmax(margin))]]
    delta = np.where(problem.tuned, (chosen - core) / safe_gain, 0.0)
    return np.clip(delta, low, high), samples


def _standing(scores: CandidateScores, k: int = 0) -> tuple:
    """Candidate ``k``'s (failing, violations, ranked error, /aCa/ error, /VCV/ error)."""
    def part(values):
        return float("nan") if values is None else float(values[k])

    return (int(scores.failing[k]), int(scores.violations[k]), float(scores.error[k]),
            part(scores.anchor_error), part(scores.vcv_error))


def _ranking(candidates: np.ndarray, scores: CandidateScores) -> np.ndarray:
    """Candidate indices best first: failing frames, violations, the /aCa/ electrode error (the
    reported figure), the mean /VCV/ error, the distance from the start."""
    m = len(candidates)
    distance = np.linalg.norm(candidates, axis=1)
    anchor = np.zeros(m) if scores.anchor_error is None else np.round(scores.anchor_error, 3)
    vcv = np.zeros(m) if scores.vcv_error is None else np.round(scores.vcv_error, 3)
    return np.lexsort((distance, vcv, anchor, scores.violations, scores.failing))


def _refine(phone, problem, best, evaluate, grid, natural, low, high, levels, rounds, progress):
    """The paper's combinatorial search around ``best``: per level 3 (or ``points``) values per tuned
    parameter, the best of the grid the next centre; ``rounds`` repeats the levels while it moves."""
    evaluations = 0
    for round_index in range(rounds):
        moved_from = best.copy()
        for points, step in levels:
            offsets = (np.arange(points) - (points - 1) / 2) * step
            axes = [np.unique(np.clip(c + offsets, lo, hi)) if t else np.array([c])
                    for c, lo, hi, t in zip(best, low, high, problem.tuned)]
            mesh = np.meshgrid(*axes, indexing="ij")
            candidates = np.unique(np.round(np.stack([g.ravel() for g in mesh], axis=1), 6), axis=0)
            scores = score_candidates(problem, candidates, evaluate, grid, natural)
            evaluations += len(candidates)
            order = _ranking(candidates, scores)
            best = candidates[order[0]]
            if progress:
                progress(f"  /{phone}/ round {round_index + 1} step {step:g}: failing {scores.failing[order[0]]} "
                         f"frames, violations {scores.violations[order[0]]}, error {scores.error[order[0]]:.2f}")
        if np.allclose(best, moved_from):
            break
    return best, evaluations


EXPLORE_SAMPLES = 20000
"""Seeded random target changes screened by :func:`_explore`."""
ANCHOR_STEPS = (0.15, 0.08, 0.04, 0.02)
"""Spreads (standard deviation of the target change) of the steps towards the /aCa/ floor."""
ANCHOR_SEEDS = 12
ANCHOR_SAMPLES = 3000


def _explore(problem: ContextProblem, evaluate, grid, natural, low: np.ndarray, high: np.ndarray,
             samples: int, seed: int = 0, keep: tuple[int, int] = (4000, 800),
             seeds: int = 2) -> tuple[list[np.ndarray], int]:
    """A global look before the local search (which only sees +-0.375 around its start): ``samples``
    seeded uniform target changes inside the bounds, screened in stages on few frames each — the /aCa/
    midpoint (its class and electrode error, with seeded steps of :data:`ANCHOR_STEPS` round the
    best :data:`ANCHOR_SEEDS` towards the lowest error there; the best ``keep[0]`` of all), then every occurrence's midpoint
    (classes, error; the best ``keep[1]``) — before those are scored on every frame. Returns the
    best ``seeds`` changes by the full ranking (none when no candidate keeps the /aCa/ class) and
    the number of frames evaluated."""
    patterns = dict(zip(map(id, problem.occurrences), natural_patterns(problem, natural)))
    rng = np.random.default_rng(seed)
    span = np.where(problem.tuned, high - low, 0.0)
    deltas = low + rng.random((samples, len(PARAMETERS))) * span
    deltas = np.where(problem.tuned, deltas, 0.0)
    evaluated = 0

    def midpoint_scores(candidates, occurrences):
        frames = np.array([o.midpoint for o in occurrences])
        values = np.clip(problem.base[None, frames] + problem.gain[None, frames] * candidates[:, None, :], -1, 1)
        contacts = np.asarray(evaluate(values.reshape(-1, len(PARAMETERS))), bool)
        contacts = contacts.reshape(len(candidates), len(frames), -1)
        failing = np.zeros(len(candidates), dtype=int)
        for k, o in enumerate(occurrences):
            if o.contact_class is not None:
                failing += o.contact_class.violations(grid.grid(contacts[:, k]), grid.present) > 0
        chosen = [k for k, o in enumerate(occurrences) if patterns[id(o)] is not None]
        error = np.zeros(len(candidates))
        if chosen:
            reference = np.stack([patterns[id(occurrences[k])] for k in chosen])
            error = (contacts[:, chosen] != reference[None]).sum(axis=2).mean(axis=1)
        return failing, error, len(candidates) * len(frames)

    anchors = [o for o in problem.occurrences if o.anchor and o.rate == 1.0]
    if anchors and patterns[id(anchors[0])] is not None:
        failing, error, n = midpoint_scores(deltas, anchors)
        evaluated += n
        # then down to the /aCa/ floor: seeded steps round the best, on the /aCa/ midpoint alone
        pool, pool_failing, pool_error = [deltas], [failing], [error]
        for step in ANCHOR_STEPS:
            order = np.lexsort((error, failing))[:ANCHOR_SEEDS]
            centres = deltas[order]
            deltas = centres[rng.integers(0, len(centres), ANCHOR_SAMPLES)] + \
                rng.normal(0.0, step, (ANCHOR_SAMPLES, len(PARAMETERS)))
            deltas = np.where(problem.tuned, np.clip(deltas, low, high), 0.0)
            deltas = np.concatenate([centres, deltas])
            failing, error, n = midpoint_scores(deltas, anchors)
            evaluated += n
            pool.append(deltas)
            pool_failing.append(failing)
            pool_error.append(error)
        deltas, failing, error = (np.concatenate(x) for x in (pool, pool_failing, pool_error))
        deltas, unique = np.unique(np.round(deltas, 6), axis=0, return_index=True)
        failing, error = failing[unique], error[unique]
        order = np.lexsort((error, failing))[:keep[0]]
        deltas = deltas[order[failing[order] == 0]]
        if not len(deltas):
            return [], evaluated
    failing, error, n = midpoint_scores(deltas, problem.occurrences)
    evaluated += n
    deltas = deltas[np.lexsort((error, failing))[:keep[1]]]
    scores = score_candidates(problem, deltas, evaluate, grid, natural)
    evaluated += len(deltas) * problem.base.shape[0]
    return [deltas[k] for k in _ranking(deltas, scores)[:seeds]], evaluated


@dataclass
class ContextTuning:
    phone: str
    start: dict
    tuned: dict
    before: tuple
    after: tuple
    """(failing frames, violations, ranked error, /aCa/ error, mean /VCV/ error) before and after; the
    errors are counts of the 62 electrodes at the midpoints, NaN where the phone has no such context
    or no natural pattern."""
    evaluations: int
    delta: np.ndarray = field(default_factory=lambda: np.zeros(len(PARAMETERS)))
    failing_every_frame: int | None = None
    """With the written (rounded) targets, the frames failing the class over every frame of every
    window (the search judges :data:`FRAMES_PER_WINDOW` of each); ``None``: not checked."""


def tune_over_contexts(phone: str, *, model=None, natural: np.ndarray | None = None, levels=CONTEXT_LEVELS,
                       rounds: int = 2, problem: ContextProblem | None = None,
                       contexts=None, seek: bool = True, seek_samples: int = SEEK_SAMPLES,
                       explore: bool = True, explore_samples: int = EXPLORE_SAMPLES, seed: int = 0,
                       progress=None) -> ContextTuning:
    """Search ``phone``'s targets (every parameter its block sets, inside the bounds that keep its
    knots in [-1, 1]) for the best ranking over all
    contexts; ``rounds`` repeats the shrinking steps around the result while it moves. When the start
    fails some frames and ``seek`` is on, the search may start instead from the class-keeping
    articulation nearest the phone's mean midpoint (:func:`_seek_class`), if that fails fewer. With
    ``explore`` on (and the start failing frames or having an /aCa/ error), the local search also runs
    from the best of ``explore_samples`` seeded random changes (:func:`_explore`; ``seed`` makes it
    the same every run), and the best result wins."""
    from synth.contacts import Grid
    from synth.model import load_model
    from synth.tuning import model_evaluator

    model = load_model() if model is None else model
    grid = Grid.of_model(model)
    evaluate = model_evaluator(model)
    if problem is None:
        from synth.ema import parameter_ranges

        problem = build_problem(phone, contexts=contexts, ranges=parameter_ranges(model))
    # each round travels at most the sum of its steps (0.375 with the default levels, inside the
    # paper's +-0.4); the bounds keep the knots inside the parameter ranges and TA inside its range
    low = problem.delta_bounds[0].copy()
    high = problem.delta_bounds[1].copy()
    from rules.loader import TARGET_LIMIT
    from synth.tuning import TARGET_RANGES

    for j, name in enumerate(PARAMETERS):      # written targets stay inside what the rule files accept
        if name in problem.targets:            # (virtual targets to +-1.5; TA the paper's range)
            values = [v for v in problem.targets[name] if v is not None]
            lowest, highest = TARGET_RANGES.get(name, (-TARGET_LIMIT, TARGET_LIMIT))
            low[j] = max(low[j], lowest - min(values))
            high[j] = min(high[j], highest - max(values))
    high = np.maximum(high, low)            # rules already outside a range: their nearest edge
    low = np.where(problem.tuned, low, 0.0)
    high = np.where(problem.tuned, high, 0.0)
    start_scores = score_candidates(problem, np.zeros((1, len(PARAMETERS))), evaluate, grid, natural)
    before = _standing(start_scores)
    best = np.clip(np.zeros(len(PARAMETERS)), low, high)
    evaluations = 1
    if seek and before[0] > 0:
        recentred, checked = _seek_class(problem, evaluate, grid, low, high, seek_samples)
        evaluations += checked
        if recentred is not None:
            scores = score_candidates(problem, np.stack([best, recentred]), evaluate, grid, natural)
            evaluations += 2
            if (scores.failing[1], scores.violations[1]) < (scores.failing[0], scores.violations[0]):
                best = recentred
                if progress:
                    progress(f"  /{phone}/ re-centred on a class-keeping articulation: failing "
                             f"{scores.failing[1]} frames (from {scores.failing[0]})")
    starts = [best]
    # a global look pays off when the start fails frames or there is an /aCa/ error to lower
    if explore and (before[0] > 0 or not np.isnan(before[3])):
        found, checked = _explore(problem, evaluate, grid, natural, low, high, explore_samples, seed=seed)
        evaluations += checked
        starts += found
        if found and progress:
            progress(f"  /{phone}/ explored {explore_samples} seeded candidates ({checked} frames); refining "
                     f"from the best {len(found)} too")
    finishes = []
    for start in starts:
        refined, checked = _refine(phone, problem, start, evaluate, grid, natural, low, high, levels, rounds,
                                   progress)
        evaluations += checked
        finishes.append(refined)
    if len(finishes) > 1:
        scores = score_candidates(problem, np.stack(finishes), evaluate, grid, natural)
        evaluations += len(finishes)
        order = _ranking(np.stack(finishes), scores)
        best = finishes[order[0]]
    else:
        best = finishes[0]
    end_scores = score_candidates(problem, best[None], evaluate, grid, natural)
    after = _standing(end_scores)
    tuned = {}
    for j, name in enumerate(PARAMETERS):
        if name in problem.targets:
            onset, offset = problem.targets[name]
            tuned[name] = (written_target(onset, best[j], low[j], high[j]),
                           None if offset is None else written_target(offset, best[j], low[j], high[j]))
    return ContextTuning(phone, dict(problem.targets), tuned, before, after, evaluations, best)


def written_target(value: float, change: float, low: float, high: float) -> float:
    """``value + change`` rounded to the 3 decimals the rule files are written with, without leaving
    ``value + low .. value + high`` (the bounds that keep every knot inside [-1, 1]: plain rounding
    once put an utterance-initial /s/'s tip at 1.0003)."""
    written = round(value + change, 3)
    if written > value + high + 1e-12:
        written = np.floor((value + high) * 1000 + 1e-9) / 1000
    if written < value + low - 1e-12:
        written = np.ceil((value + low) * 1000 - 1e-9) / 1000
    return float(written)


def context_report(results: list[ContextTuning]) -> str:
    """Before/after per phone: frames failing the class (of those judged), summed violations, and the
    electrode error against the natural pattern at the midpoint in /aCa/ and as the mean over the
    /VCV/ contexts (% of the 62 electrodes; '-' where the phone has no natural pattern); then the
    mean /aCa/ error over the phones that have one."""
    head = (f"{'phone':<6}{'failing':>8}{'viol':>6}{'/aCa/%':>8}{'VCV%':>7}   |{'failing':>8}{'viol':>6}"
            f"{'/aCa/%':>8}{'VCV%':>7}")
    lines = ["EPG tuning over all contexts: before  |  after  (electrode error = missing + false contacts "
             "at the midpoint, % of 62)", head, "-" * len(head)]

    def percent(value):
        return f"{'-':>8}" if np.isnan(value) else f"{100 * value / 62:>8.1f}"

    def cells(s):
        return f"{s[0]:>8}{s[1]:>6}{percent(s[3])}{percent(s[4])[1:]}"

    for r in results:
        lines.append(f"{r.phone:<6}{cells(r.before)}   |{cells(r.after)}")
    checked = [r for r in results if r.failing_every_frame is not None]
    if checked:
        lines.append("failing frames over every window frame with the written targets: "
                     + ", ".join(f"{r.phone} {r.failing_every_frame}" for r in checked))
    anchored = [r for r in results if not np.isnan(r.before[3])]
    if anchored:
        def mean(k):
            return 100 * float(np.mean([getattr(r, k)[3] for r in anchored])) / 62
        lines.append("-" * len(head))
        lines.append(f"mean /aCa/ error of {' '.join(r.phone for r in anchored)}: "
                     f"{mean('before'):.1f} % before, {mean('after'):.1f} % after")
    lines.append("")
    lines.append("tuned targets (" + " ".join(PARAMETERS) + "; offsets move with their onsets):")
    for r in results:
        lines.append(f"  {r.phone:<4} " + " ".join(f"{name} {r.start[name][0]:+.3f}->{r.tuned[name][0]:+.3f}"
                                              for name in PARAMETERS if name in r.tuned))
    return "\n".join(lines) + "\n"


def failing_on_every_frame(result: ContextTuning, start: dict, model, *, contexts=None, targets=None,
                           rule_set=None) -> int:
    """Frames failing the class, over every frame of every window of ``result.phone``'s occurrences,
    with the targets as written (``result.tuned``, rounded) instead of the search's own change."""
    from synth.contacts import Grid
    from synth.ema import parameter_ranges
    from synth.tuning import model_evaluator

    problem = build_problem(result.phone, contexts=contexts, targets=targets, rule_set=rule_set,
                            ranges=parameter_ranges(model), frames_per_window=10 ** 6)
    written = np.array([result.tuned[name][0] - start[name][0] if name in result.tuned else 0.0
                        for name in PARAMETERS])
    scores = score_candidates(problem, written[None], model_evaluator(model), Grid.of_model(model), None)
    return int(scores.failing[0])


def _standing_json(standing: tuple) -> dict:
    names = ("failing_frames", "violations", "ranked_error", "anchor_error", "vcv_error")
    return {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in zip(names, standing)}


def tune_over_battery(phones: list[str], natural: dict, model, *, vowels=None, rules=None, rounds: int = 1,
                      quick: bool = False, write: bool = False, progress=None,
                      frames_per_window: int = FRAMES_PER_WINDOW):
    """``intraoral fit epg`` over all contexts: tune each phone (or named context block) in turn (the
    next one sees the previous ones' tuned targets when ``write``: carried in a RuleSet varied in
    memory); returns the :class:`synth.tuning.TuningReport`. ``natural`` {phone: reference
    probabilities [shape=(62,)]}; ``vowels``: only the /VCV/ contexts of these long vowels (and
    /aCa/); ``rules`` a RuleSet (``None``: shipped) gives the timing, targets and contact classes;
    ``write`` writes the tuned rows once, at the end, into
    :func:`rules.loader.target_file_to_write` (:func:`rules.loader.write_tuned_targets`);
    ``progress(line)`` hears what is being tuned; ``frames_per_window`` window frames of each
    occurrence are judged (a large number: every one, slower)."""
    from synth.tuning import CONTACT_THRESHOLD, TuningReport

    from synth.contacts import LONG_VOWELS, context_battery

    levels = CONTEXT_LEVELS[:2] if quick else CONTEXT_LEVELS
    explore_samples = EXPLORE_SAMPLES // 10 if quick else EXPLORE_SAMPLES
    contexts = None
    if vowels:
        from synth.phoneset import is_phone

        for v in vowels:
            if not is_phone(v) or v not in LONG_VOWELS:
                raise IntraoralError(f"--vowels: {v!r} is not one of the long vowels {' '.join(LONG_VOWELS)}")
        contexts = context_battery(vowels=list(vowels), asymmetric=(), words=())   # and /aCa/, the reported error
    from rules.loader import write_tuned_targets
    from rules.ruleset import resolve
    from synth.ema import parameter_ranges

    rules = resolve(rules)
    tuned_rows: dict[str, dict[str, tuple[float, float | None]]] = {}
    rule_set = rules
    results = []
    for phone in phones:
        if progress is not None:
            progress(f"tuning /{phone}/ over all contexts ...")
        targets = rule_set.targets
        problem = build_problem(phone, contexts=contexts, targets=targets, rule_set=rule_set,
                                ranges=parameter_ranges(model), frames_per_window=frames_per_window)
        patterns = {p: v >= CONTACT_THRESHOLD for p, v in natural.items()
                    if p in {o.phone for o in problem.occurrences}}
        result = tune_over_contexts(phone, model=model, levels=levels, rounds=max(1, rounds), problem=problem,
                                    natural=patterns or None, explore_samples=explore_samples,
                                    progress=progress)
        result.failing_every_frame = failing_on_every_frame(result, problem.targets, model, contexts=contexts,
                                                            targets=targets, rule_set=rule_set)
        results.append(result)
        if write:
            tuned_rows[phone] = {name: (float(a), None if b is None else float(b))
                                 for name, (a, b) in result.tuned.items()}
            rule_set = rules.with_targets(tuned_rows)
    text = context_report(results)
    if write:
        target_path = write_tuned_targets(tuned_rows, rules)
        text += f"\nwrote the tuned targets of {', '.join(phones)} to {target_path}\n"
    data = {"parameters": list(PARAMETERS), "phones": [
        {"phone": r.phone, "start": {k: list(v) for k, v in r.start.items()},
         "tuned": {k: list(v) for k, v in r.tuned.items()},
         "before": _standing_json(r.before), "after": _standing_json(r.after),
         "failing_every_frame": r.failing_every_frame,
         "evaluations": r.evaluations} for r in results]}
    return TuningReport(text, data)
