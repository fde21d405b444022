"""Vowel tuning against formants (the counterpart of the paper's EPG tuning): ``intraoral fit formants``.

Each vowel's articulation (JH TB TD TT TA TW) is searched within the model's ranges so that the F1-F3
computed from its vocal tract (deformation, collisions, area function, acoustics; the lips as the
vowel's lip setting) match the table ``rules/vowel_formants.tsv``. The error is
``sum_k w_k ln(F_k / T_k)²`` with weights 1, 1, 0.3 for F1, F2, F3 (relative error, F3 counting
less) plus a small pull towards the starting articulation, so among equal fits the nearest wins.
The search: seeded random draws over the whole range, then 3^6 grids around the best so far with
steps 0.2, 0.1, 0.05 and 0.025; every step is one batch of frames.

The tuned articulation is written as the vowel's target (``--write``; a vowel's target is the track
its midpoint reaches). Contact classes of the EPG-tuned consonants are kept: /iː/'s own class is a
constraint of its search, and after writing, the consonants tuned in /aCa/ (t d n s l k) are checked
in /VCV/ with the new vowel, and the whole contact battery of ``intraoral contacts`` is run: every
check of a context that holds the vowel must still hold and no tongue knot there may leave the model's
range (the trajectory stage would clamp it, with a warning); a change that breaks one is replaced by
the search's next best articulations, then pulled back towards the old targets until all hold.

Every function takes the RuleSet it works with (``rules``; ``None``: the shipped rules): the CLI's
``--rules DIR`` reaches the table, the starting targets, the contexts' timing and consonant targets
and the contact classes alike. The write step settles all vowels on RuleSets varied in memory
(:meth:`rules.ruleset.RuleSet.with_targets`) and writes the file once
(:func:`rules.loader.write_tuned_targets`, shared with ``fit epg``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from synth import phoneset
from synth.errors import IntraoralError
from synth.types import PARAMETERS, TONGUE_PARAMETERS

TABLE_FILE = "vowel_formants.tsv"
"""The rule file of the formant targets (a field of the RuleSet: ``rules.vowel_formants``)."""
WEIGHTS = np.array([1.0, 1.0, 0.3])
"""F1 and F2 count alike (the table is met when both are within 10 %), F3 less. With F1 counting
twice the search held F1 within 2-4 % and left the front vowels' F2 8-10 % low."""
PULL = 0.01
"""Weight of the squared distance from the starting articulation in the error."""
SEED = 1973
RANDOM_DRAWS = 1500
GRID_STEPS = (0.2, 0.1, 0.05, 0.025)
OPEN_TRACT_CM2 = 0.05
"""A vowel's tract stays open: an articulation with a narrower section (the tongue closing the midline
against the palate) is no vowel and is never chosen."""
CONTEXT_CONSONANTS = ("t", "d", "n", "s", "l", "k")
"""The consonants tuned by ``fit epg`` in /aCa/, whose contact classes the vowel fit keeps."""


@dataclass(frozen=True)
class VowelTarget:
    """One line of the table: F1..F3 Hz and where the figures come from."""

    vowel: str
    formants_hz: tuple[float, float, float]
    source: str


def read_vowel_table(rules=None) -> dict[str, VowelTarget]:
    """The vowel formant table ``{vowel: VowelTarget}`` of ``rules`` (a RuleSet; ``None``: shipped)."""
    from rules.ruleset import resolve

    return dict(resolve(rules).vowel_formants)


def parse_vowel_table(path: str | os.PathLike, text: str) -> dict[str, VowelTarget]:
    """Parse a vowel formant table (``vowel F1 F2 F3 source`` per line, Hz); errors name
    ``file:line:column``."""
    path = Path(path)
    table: dict[str, VowelTarget] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0]
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 5:
            raise IntraoralError(f"{path}:{number}:1: expected 'vowel F1 F2 F3 source', found {len(fields)} fields")
        vowel = fields[0]
        if not phoneset.is_phone(vowel) or not phoneset.is_vowel(vowel):
            raise IntraoralError(f"{path}:{number}:1: {vowel!r} is not a vowel of rules/phones.txt")
        values = []
        for k, token in enumerate(fields[1:4]):
            column = line.index(token, line.index(vowel) + len(vowel)) + 1
            try:
                value = float(token)
            except ValueError:
                value = math.nan
            if not 100.0 <= value <= 5000.0:
                raise IntraoralError(f"{path}:{number}:{column}: F{k + 1} {token!r}: expected Hz between 100 and 5000")
            values.append(value)
        if not values[0] < values[1] < values[2]:
            raise IntraoralError(f"{path}:{number}:1: {vowel}: expected F1 < F2 < F3")
        table[vowel] = VowelTarget(vowel, tuple(values), fields[4])
    return table


def hvd_timeline(vowel: str, rules=None):
    """The timeline of the word /hVd/ (stressed; a short vowel is followed by a long d) from the
    timing rules of ``rules`` (a RuleSet; ``None``: shipped)."""
    from synth.timing import build_timeline
    from synth.types import Syllable, Utterance, Word

    coda = "d" if phoneset.is_long(vowel) else "dː"
    word = Word(text=f"h{vowel}d", accent=1, syllables=[Syllable(["h", vowel, coda], stress=1)])
    return build_timeline(Utterance(text=word.text, words=[word], phrases=[(0, 1)]), rules=rules)


def hvd_midpoint(vowel: str, rules=None) -> tuple[np.ndarray, object]:
    """(activations [shape=(P,)] at the vowel's midpoint in /hVd/ from ``rules`` (a RuleSet; ``None``:
    shipped), in :data:`PARAMETERS` order; the timeline)."""
    from synth.trajectory import build_trajectories

    timeline = hvd_timeline(vowel, rules)
    traj = build_trajectories(timeline, rules=rules)
    phone = next(p for p in timeline.phones if p.phone == vowel)
    middle = 0.5 * (phone.start + phone.end)
    return np.array([np.interp(middle, traj.times_s, traj.values[:, g]) for g in range(len(PARAMETERS))]), timeline


def vowel_articulators(vowel: str, rules=None) -> np.ndarray:
    """The articulators other than the tongue and jaw (lips, velum) at the midpoint of ``vowel`` in
    /hVd/ with ``rules`` [shape=(P - 6,)], in :data:`PARAMETERS` order after the first six."""
    activations, _ = hvd_midpoint(vowel, rules)
    return activations[len(TONGUE_PARAMETERS):]


def static_formants(model, activations: np.ndarray, vowel: str, *, chunk: int = 1024, rules=None) -> np.ndarray:
    """F1..F3 [shape=(n, 3)] Hz computed from static articulations ``activations`` [shape=(n, 6)]
    (JH TB TD TT TA TW) with the lips and velum of ``vowel`` at its /hVd/ midpoint with ``rules``
    (the lip geometry of the speaker model, which the jaw carries) (NaN where a peak is missing, and
    where the tract is closed: a section narrower than :data:`OPEN_TRACT_CM2`)."""
    from synth.acoustics import formants
    from synth.area import area_function
    from synth.collision import resolve_collisions
    from synth.model import deform

    activations = np.atleast_2d(np.asarray(activations, float))[:, :len(TONGUE_PARAMETERS)]
    others = vowel_articulators(vowel, rules)
    out = np.full((activations.shape[0], 3), np.nan)
    for lo in range(0, activations.shape[0], chunk):
        part = activations[lo:lo + chunk]
        full = np.hstack([part, np.broadcast_to(others, (part.shape[0], others.size))])
        shapes = resolve_collisions(model, deform(model, full, parameters=PARAMETERS, warn=False))
        shapes.times_s = np.arange(part.shape[0]) / 100.0
        area = area_function(model, shapes)
        fm = formants(area)
        closed = area.areas_cm2.min(axis=1) < OPEN_TRACT_CM2
        out[lo:lo + chunk] = np.where(closed[:, None], np.nan, fm.frequencies_hz[:, :3])
    return out


def formant_error(computed: np.ndarray, target_hz) -> np.ndarray:
    """``sum_k w_k ln(F_k/T_k)²`` per row of ``computed`` [shape=(n, 3)]; inf where a formant is missing."""
    ratio = np.log(np.asarray(computed, float) / np.asarray(target_hz, float)[None, :])
    err = (WEIGHTS[None, :] * ratio ** 2).sum(axis=1)
    return np.where(np.isfinite(err), err, np.inf)


@dataclass
class VowelFit:
    """The search result of one vowel: articulations and computed formants before and after."""

    vowel: str
    target_hz: tuple
    source: str
    start: np.ndarray
    best: np.ndarray
    before_hz: np.ndarray
    after_hz: np.ndarray
    notes: list = field(default_factory=list)
    alternatives: np.ndarray | None = None
    """[shape=(k, 6)] the next best articulations of the search, best first (for the write step)."""


ALTERNATIVES = 40
"""How many of the search's next best articulations the write step may try for a vowel."""
PULL_BACK_STEPS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.25, 0.0)
"""Shares of its fit a vowel is tried at (the rest its old targets) until the consonants keep their
contact classes in its context and its own tract stays open."""
CONTEXT_MARGIN = 0.05
"""A vowel's contact class must also hold with TB and TD this much higher: in context the dorsum
overshoots the /hVd/ midpoint a little (towards a velar or palatal consonant), and a vowel that only
just stays open closes the palate there (contacts found /ʉː/ closing row 8 in every context)."""


def vowel_class_filter(model, vowel: str, rules=None):
    """Candidate filter keeping ``vowel``'s EPG contact class (``contacts.rules`` of ``rules``: no
    complete closure anywhere; /iː/ also both sides touched) at the candidate and with TB and TD raised
    by :data:`CONTEXT_MARGIN` (the class of /iː/, which asks for contact, at the candidate only)."""
    from synth.tuning import ElectrodeLayout, contact_class_ok, model_evaluator

    evaluate = model_evaluator(model)
    layout = ElectrodeLayout.of_model(model)
    raise_dorsum = np.zeros(len(TONGUE_PARAMETERS))
    raise_dorsum[[TONGUE_PARAMETERS.index("TB"), TONGUE_PARAMETERS.index("TD")]] = CONTEXT_MARGIN

    low, high = np.array(model.parameter_ranges, dtype=float)[:len(TONGUE_PARAMETERS)].T

    def keep(candidates: np.ndarray) -> np.ndarray:
        ok = contact_class_ok(vowel, evaluate(candidates), layout, rules)
        if vowel != "iː":   # a dorsum already at the top of its range cannot overshoot further
            raised = np.clip(candidates + raise_dorsum[None, :], low, high)
            ok = ok & contact_class_ok(vowel, evaluate(raised), layout, rules)
        return ok

    return keep


def vowel_bounds(model) -> np.ndarray:
    """[shape=(6, 2)] the range a vowel target may take: the model's ranges, with the tongue tip no
    further back than TA -0.85 (the retroflexes keep the most retracted tip of the corpus).

    The consonants' knots ``r * own + (1 - r) * track`` are not bounded here: the track at a knot lies
    between the neighbouring vowels (and the rest position after a pause), not at the vowel, so a
    bound that takes it to be the vowel is far too narrow (it put TB below 0.44 from the virtual
    target 1.093 of /d/ after a back vowel, while the shipped front vowels sat at TB 0.748 with all
    1524 checks of the battery holding and no knot of the battery or the benchmark sentences
    clamped). The write step checks the knots and the classes of the battery itself
    (:func:`battery_breaks`)."""
    bounds = np.array(model.parameter_ranges, dtype=float)[:len(TONGUE_PARAMETERS)]
    ta = TONGUE_PARAMETERS.index("TA")
    bounds[ta, 0] = max(bounds[ta, 0], -0.85)
    return bounds


def vcv_knots(vowel: str, rules=None) -> tuple[np.ndarray, np.ndarray]:
    """(own targets, resistances) [shape=(k, 6)] of every tongue/jaw knot of the consonants of
    rules/phones.txt between two ``vowel``s (/VCV/, a word each, as the contact battery makes them)
    with ``rules`` (a RuleSet; ``None``: shipped),
    NaN where a consonant leaves a parameter to the vowel. Between two equal vowels the vowel track
    is the vowel itself, so a knot of a candidate vowel ``v`` is ``r * own + (1 - r) * v`` exactly."""
    from synth.contacts import Context, battery_timeline, vcv_word
    from synth.trajectory import piece_table

    contexts = [Context(f"{vowel}.{c}{vowel}", vcv_word(c, vowel, vowel), vcv=True)
                for c in phoneset.consonants() if c != phoneset.PAUSE]
    timeline, _ = battery_timeline(contexts, 1.0, rules)
    table = piece_table(timeline, rules=rules)
    tongue = [table.parameters.index(name) for name in TONGUE_PARAMETERS]
    symbols = [timeline.phones[int(i)].phone for i in table.phone_index]
    consonant = np.array([p != phoneset.PAUSE and not phoneset.is_vowel(p) for p in symbols])
    consonant &= np.asarray(table.kinds) != "rest"
    own = table.targets[consonant][:, tongue].astype(float)
    resistance = np.where(np.isnan(own), 0.0, table.resistance[consonant][:, tongue])
    return own, resistance


def knots_in_range(vowel: str, rules=None):
    """Candidate filter: the /VCV/ knots of every consonant (:func:`vcv_knots` with ``rules``) with the candidate
    as the vowel stay in the model's range [-1, 1] -- else the trajectory stage clamps them, with a
    warning in ordinary synthesis (the consonants' virtual targets beyond 1 with resistances 0.9-0.97
    leave a front vowel TB up to about 0.75)."""
    own, resistance = vcv_knots(vowel, rules)
    mixed = ~np.isnan(own)

    def keep(candidates: np.ndarray) -> np.ndarray:
        knots = resistance[None] * np.where(mixed, own, 0.0)[None] + (1.0 - resistance[None]) * candidates[:, None, :]
        return np.all(np.abs(np.where(mixed[None], knots, 0.0)) <= 1.0, axis=(1, 2))

    return keep


def fit_vowel(model, vowel: str, target: VowelTarget, start: np.ndarray, *, quick: bool = False,
              candidate_filter=None, bounds: np.ndarray | None = None, rules=None) -> VowelFit:
    """Search ``vowel``'s articulation within ``bounds`` (default :func:`vowel_bounds`; see the module
    docstring); its lips and velum are those ``rules`` (a RuleSet; ``None``: shipped) give it.
    ``quick``: a third of :data:`RANDOM_DRAWS` and every other step of :data:`GRID_STEPS`."""
    ranges = vowel_bounds(model) if bounds is None else bounds
    low, high = ranges[:, 0], ranges[:, 1]
    start = np.clip(np.asarray(start, float)[:len(TONGUE_PARAMETERS)], low, high)
    rng = np.random.default_rng(SEED + sum(map(ord, vowel)))
    target_hz = np.asarray(target.formants_hz, float)

    seen_candidates, seen_errors = [], []

    def score(candidates):
        candidates = np.clip(candidates, low, high)
        err = formant_error(static_formants(model, candidates, vowel, rules=rules), target_hz)
        err = err + PULL * ((candidates - start[None, :]) ** 2).sum(axis=1)
        if candidate_filter is not None:
            err = np.where(candidate_filter(candidates), err, np.inf)
        seen_candidates.append(candidates)
        seen_errors.append(err)
        return candidates, err

    draws = RANDOM_DRAWS // (3 if quick else 1)
    candidates = np.vstack([start[None, :], low + (high - low) * rng.random((draws, len(TONGUE_PARAMETERS)))])
    candidates, err = score(candidates)
    best = candidates[int(np.argmin(err))]
    offsets = np.stack(np.meshgrid(*[[-1.0, 0.0, 1.0]] * len(TONGUE_PARAMETERS), indexing="ij"),
                       axis=-1).reshape(-1, len(TONGUE_PARAMETERS))
    for step in (GRID_STEPS[::2] if quick else GRID_STEPS):
        candidates, err = score(best[None, :] + step * offsets)
        best = candidates[int(np.argmin(err))]
    before = static_formants(model, start[None, :], vowel, rules=rules)[0]
    after = static_formants(model, best[None, :], vowel, rules=rules)[0]
    every, errors = np.vstack(seen_candidates), np.concatenate(seen_errors)
    order = [i for i in np.argsort(errors, kind="stable") if np.isfinite(errors[i])]
    _, first = np.unique(np.round(every[order], 3), axis=0, return_index=True)
    ranked = every[np.asarray(order)[np.sort(first)]] if order else np.zeros((0, len(start)))
    return VowelFit(vowel, target.formants_hz, target.source, start, best, before, after, alternatives=ranked)


def _relative_error(computed, target) -> float:
    computed, target = np.asarray(computed, float), np.asarray(target, float)
    return float(np.mean(np.abs(computed[:2] / target[:2] - 1.0)))


def context_classes_ok(model, consonants=CONTEXT_CONSONANTS, vowel: str = "a", rules=None) -> dict[str, bool]:
    """Whether each EPG-tuned consonant keeps its contact class in /VCV/ (``vowel``) with ``rules``
    (a RuleSet; ``None``: shipped)."""
    from synth.tuning import ElectrodeLayout, contact_class_ok, model_evaluator, vcv_midpoints

    evaluate = model_evaluator(model)
    layout = ElectrodeLayout.of_model(model)
    contacts = evaluate(vcv_midpoints(list(consonants), vowel, rules))
    return {c: bool(contact_class_ok(c, contacts[i:i + 1], layout, rules)[0]) for i, c in enumerate(consonants)}


def knots_keep_classes(model, vowels: np.ndarray, held: dict[str, bool], rules=None) -> np.ndarray:
    """[shape=(n,)] bool: for vowel articulations ``vowels`` [shape=(n, 6)], whether every consonant
    of ``held`` that holds (``{consonant: True}``) keeps its contact class at its knot
    ``r * own + (1 - r) * vowel`` (its onset targets and resistances in the target rules; a parameter
    it leaves out follows the vowel) -- the consonant's midpoint in /VCV/, to first order. ``rules``:
    the RuleSet of the targets and contact classes (``None``: shipped)."""
    from rules.ruleset import resolve
    from synth.tuning import ElectrodeLayout, contact_class_ok, model_evaluator

    evaluate = model_evaluator(model)
    layout = ElectrodeLayout.of_model(model)
    ok = np.ones(len(vowels), bool)
    blocks = resolve(rules).targets.blocks
    for consonant, holds in held.items():
        if not holds:
            continue
        knots = np.array(vowels, float)
        for block in blocks:
            selector = block.header.selector
            if selector.kind != "phones" or consonant not in selector.phones or block.header.left or block.header.right:
                continue
            for g, name in enumerate(TONGUE_PARAMETERS):
                target = block.targets.get(name)
                if target is None or target.onset is None:
                    continue
                knots[:, g] = target.resistance * target.onset + (1.0 - target.resistance) * vowels[:, g]
        ok &= contact_class_ok(consonant, evaluate(np.clip(knots, -1.0, 1.0)), layout, rules)  # as trajectories clamp
    return ok


def battery_breaks(model, rules=None) -> dict[str, set[str]]:
    """What fails in the contact battery of ``intraoral contacts`` (every context, both rates) with
    ``rules`` (a RuleSet; ``None``: shipped), per vowel of the contexts: ``{vowel: {"C context rate",
    "TB knot of C in context rate", ...}}`` -- the checks that do not hold their class, and the tongue
    knots that leave the model's range [-1, 1] (the trajectory stage clamps those with a warning).

    Always the whole battery, as ``intraoral contacts`` runs it: a context's place in the battery's
    timeline sets where the 100 Hz frames fall in its phones, so a check near its limit can hold in
    the whole battery and fail in a battery of fewer contexts."""
    from synth.contacts import RATES, battery_timeline, context_battery, run_battery
    from synth.trajectory import build_trajectories, piece_table

    contexts = context_battery()
    vowels_of = {c.label: {p for s in c.word.syllables for p in s.phones if phoneset.is_vowel(p)} for c in contexts}
    broken: dict[str, set[str]] = {}

    def add(label, what):
        for vowel in vowels_of[label]:
            broken.setdefault(vowel, set()).add(what)

    for row in run_battery(contexts, model=model, rule_set=rules,
                           trajectories_for=lambda timeline: build_trajectories(timeline, rules=rules)):
        if not row.check.held:
            add(row.context, f"{row.check.phone} in {row.context} at rate {row.rate:g}")
    tongue = [PARAMETERS.index(name) for name in TONGUE_PARAMETERS]
    for rate in RATES:
        timeline, _ = battery_timeline(contexts, rate, rules)
        table = piece_table(timeline, rules=rules)
        values = table.values[:, tongue]
        for k, j in zip(*np.nonzero(np.abs(values) > 1.0)):
            phone = timeline.phones[int(table.phone_index[k])]
            if phone.word is not None:
                label = contexts[phone.word].label
                add(label, f"{TONGUE_PARAMETERS[j]} of {phone.phone} in {label} at rate {rate:g} leaves the range")
    return broken


def _clip_to_ranges(model, values: np.ndarray) -> np.ndarray:
    ranges = vowel_bounds(model)
    return np.clip(values, ranges[:, 0], ranges[:, 1])


def vowel_rows(values: dict[str, np.ndarray]) -> dict[str, dict[str, tuple[float, None]]]:
    """``{vowel: {parameter: (onset, None)}}`` of articulations ``{vowel: [shape=(6,)]}``, rounded to
    the 3 decimals the rule file is written with (so what is checked is what is written)."""
    return {v: {p: (round(float(x), 3), None) for p, x in zip(TONGUE_PARAMETERS, t)} for v, t in values.items()}


def settle_vowel_targets(fits: list[VowelFit], model, rules=None, *,
                         iterations: int = 3) -> tuple[dict[str, dict[str, tuple[float, None]]], list[str]]:
    """The vowel rows to write for the fitted articulations, checked against ``rules`` (a RuleSet;
    ``None``: shipped) varied in memory: nothing is written here. Returns ``(rows, notes)``: the rows
    as :func:`vowel_rows` gives them, and notes on what was held back.

    A short vowel's midpoint falls short of its target (the half-cosine pieces), so the targets are
    corrected ``iterations`` times by what the /hVd/ midpoint still misses. Where a consonant tuned
    by ``fit epg`` (t d n s l k) then loses, in /VCV/ with that vowel, the contact class it had there
    before, or a check of the contact battery in a context of the vowel fails that held before, or
    the vowel's tract closes, the search's next best articulations are tried in order, then mixtures
    with the vowel's old targets (:data:`PULL_BACK_STEPS`). The anchor vowel of the contact tuning
    (:data:`synth.contacts.ANCHOR_VOWEL`) is not written."""
    from rules.loader import target_table
    from rules.ruleset import resolve

    from synth.contacts import ANCHOR_VOWEL

    rules = resolve(rules)
    notes = []
    old = target_table(rules)
    if any(f.vowel == ANCHOR_VOWEL for f in fits):
        notes.append(f"{ANCHOR_VOWEL}: not written: the consonants' contacts were tuned against its targets "
                     f"(fit epg, the /{ANCHOR_VOWEL}C{ANCHOR_VOWEL}/ electrode error of issue 13)")
        fits = [f for f in fits if f.vowel != ANCHOR_VOWEL]
    targets = {f.vowel: f.best.copy() for f in fits}
    before_classes = {v: context_classes_ok(model, vowel=v, rules=rules) for v in targets}
    before_battery = battery_breaks(model, rules)
    rows: dict[str, dict[str, tuple[float, None]]] = {}
    current = rules

    def vary(values: dict[str, np.ndarray]) -> None:
        """The rows so far with ``values`` replacing theirs, as a RuleSet varied from ``rules``."""
        nonlocal current
        rows.update(vowel_rows(values))
        current = rules.with_targets(rows)

    vary(targets)
    for _ in range(iterations):
        for f in fits:
            achieved, _ = hvd_midpoint(f.vowel, current)
            targets[f.vowel] = _clip_to_ranges(model, targets[f.vowel] + (f.best - achieved[:len(TONGUE_PARAMETERS)]))
        vary(targets)

    def midpoint_formants(vowel):
        return static_formants(model, hvd_midpoint(vowel, current)[0][None, :], vowel, rules=current)

    def classes_hold(vowel):
        now = context_classes_ok(model, vowel=vowel, rules=current)
        broken = [c for c, ok in now.items() if before_classes[vowel].get(c) and not ok]
        broken += sorted(battery_breaks(model, current).get(vowel, set())
                         - before_battery.get(vowel, set()))
        return broken, bool(np.all(np.isfinite(midpoint_formants(vowel))))

    by_vowel = {f.vowel: f for f in fits}

    def achieved_error(vowel):
        return float(formant_error(midpoint_formants(vowel), by_vowel[vowel].target_hz)[0])

    def settle(vowel, fitted, final: bool) -> np.ndarray | None:
        """The targets written for ``vowel`` (``None``: unsettled, another vowel of its contexts may
        be to blame; only when not ``final``)."""
        broken, open_tract = classes_hold(vowel)
        if not broken and open_tract:
            return fitted
        why = _what_breaks(broken, open_tract, vowel)
        # the next best articulations of the search, with the same /hVd/ correction, best first, if
        # what they reach in /hVd/ is no worse than the vowel's old targets
        fit = by_vowel[vowel]
        alternatives = fit.alternatives if fit.alternatives is not None else np.zeros((0, len(TONGUE_PARAMETERS)))
        if len(alternatives):  # first those whose consonant knots keep their classes (cheap, batched)
            alternatives = alternatives[knots_keep_classes(model, alternatives, before_classes[vowel],
                                                           current)][:ALTERNATIVES]
        before_error = float(formant_error(fit.before_hz[None, :], fit.target_hz)[0])
        for rank, alternative in enumerate(alternatives):
            candidate = _clip_to_ranges(model, alternative + (fitted - fit.best))
            vary({vowel: candidate})
            if classes_hold(vowel) == ([], True) and achieved_error(vowel) <= before_error:
                notes.append(f"{vowel}: the search's {rank + 2}. best articulation is written; the best breaks {why}")
                return candidate
        previous = np.array([old.get(vowel, {}).get(p, (v, None))[0] for p, v in zip(TONGUE_PARAMETERS, fitted)])
        for keep in PULL_BACK_STEPS:
            mixed = keep * fitted + (1.0 - keep) * previous
            vary({vowel: mixed})
            broken, open_tract = classes_hold(vowel)
            if not broken and open_tract:
                if keep < 1.0:
                    notes.append(f"{vowel}: kept at {keep:.0%} of its fit (the rest its old targets); the fit breaks {why}")
                return mixed
            if final:
                notes.append(f"{vowel} at {keep:.0%} of its fit breaks {_what_breaks(broken, open_tract, vowel)}")
        if not final:
            vary({vowel: fitted})
            return None
        vary({vowel: previous})
        notes.append(f"{vowel}: no mixture with its old targets keeps its contexts; its old targets are kept")
        return previous

    # two passes: a context of two vowels (an asymmetric pair, a word) may fail for the other vowel's
    # fit, which the first pass settles later
    unsettled = []
    for vowel, fitted in list(targets.items()):
        chosen = settle(vowel, fitted, final=False)
        if chosen is None:
            unsettled.append(vowel)
        else:
            targets[vowel] = chosen
    for vowel in unsettled:
        targets[vowel] = settle(vowel, targets[vowel], final=True)
    return vowel_rows(targets), notes


def _what_breaks(broken: list[str], open_tract: bool, vowel: str) -> str:
    """A note's words for what a written vowel breaks: the /VCV/ consonants (``classes_hold``'s
    bare phone names) and the battery's entries, or its own tract closing."""
    consonants = [b for b in broken if " " not in b]
    parts = ([f"{', '.join(consonants)} in /{vowel}C{vowel}/"] if consonants else []) + [b for b in broken if " " in b]
    if not open_tract:
        parts.append("its own tract (closed)")
    return "; ".join(parts[:4]) + (f" (and {len(parts) - 4} more)" if len(parts) > 4 else "")


def report_table(fits: list[VowelFit], measured_after: dict | None = None) -> str:
    """Before -> after per vowel: target F1 F2 F3, computed F1 F2 F3 and the mean F1/F2 error."""
    rows = [f"{'vowel':6s} {'target F1 F2 F3':>17s}  | {'before F1 F2 F3':>17s} {'err':>6s} | "
            f"{'after F1 F2 F3':>17s} {'err':>6s}  source"]
    for f in fits:
        after = measured_after.get(f.vowel, f.after_hz) if measured_after else f.after_hz
        rows.append(f"{f.vowel:6s} {_hz(f.target_hz)}  | {_hz(f.before_hz)} {_relative_error(f.before_hz, f.target_hz):6.1%} | "
                    f"{_hz(after)} {_relative_error(after, f.target_hz):6.1%}  {f.source}")
    before = np.mean([_relative_error(f.before_hz, f.target_hz) for f in fits])
    after = np.mean([_relative_error(measured_after.get(f.vowel, f.after_hz) if measured_after else f.after_hz,
                                     f.target_hz) for f in fits])
    rows.append(f"{'mean':6s} {'':17s}  | {'':17s} {before:6.1%} | {'':17s} {after:6.1%}")
    return "\n".join(rows)


def _hz(values) -> str:
    return " ".join(f"{v:5.0f}" if np.isfinite(v) else "    -" for v in values)


def run_fit_formants(args, rule_set=None) -> int:
    """The ``intraoral fit formants`` command. ``rule_set`` (a RuleSet; ``None``: shipped) gives every
    rule the fit uses: the formant table it aims at, the vowel targets it starts from, the timing and
    consonant targets of the contexts, the contact classes it keeps; ``--write`` writes the vowel rows
    into :func:`rules.loader.target_file_to_write` once, at the end, and the report's "after" columns are what the
    file that was written gives (read again)."""
    from rules.loader import target_file_to_write, write_tuned_targets
    from rules.ruleset import resolve
    from synth.atomic import check_writable
    from synth.pipeline import _load_model

    rules = resolve(rule_set)
    model = _load_model(getattr(args, "model", None))
    table = read_vowel_table(rules)
    vowels = [v.strip() for v in args.vowels.split(",")] if args.vowels else list(table)
    unknown = [v for v in vowels if v not in table]
    if unknown:
        raise IntraoralError(f"--vowels: {', '.join(unknown)} not in {rules.paths[TABLE_FILE]} "
                             f"(expected some of {' '.join(table)})")
    if args.write:  # what would stop the write fails before the search
        from synth.contacts import ANCHOR_VOWEL

        if set(vowels) == {ANCHOR_VOWEL}:
            raise IntraoralError(f"--vowels {args.vowels} --write: nothing to write ({ANCHOR_VOWEL} is the vowel "
                                 f"the consonants' contacts were tuned against, never rewritten)")
        check_writable(target_file_to_write(rules))
    fits = []
    bounds = vowel_bounds(model)
    for vowel in vowels:
        start, _ = hvd_midpoint(vowel, rules)
        contact_class, in_range = vowel_class_filter(model, vowel, rules), knots_in_range(vowel, rules)

        def keep(candidates, contact_class=contact_class, in_range=in_range):
            return contact_class(candidates) & in_range(candidates)

        fits.append(fit_vowel(model, vowel, table[vowel], start, quick=args.quick, candidate_filter=keep,
                              bounds=bounds, rules=rules))
    notes = []
    measured = None
    if args.write:
        import warnings

        from synth.trajectory import TrajectoryClampWarning

        with warnings.catch_warnings():  # intermediate targets may overshoot; the written ones are checked
            warnings.simplefilter("ignore", TrajectoryClampWarning)
            rows, notes = settle_vowel_targets(fits, model, rules)
        written = write_tuned_targets(rows, rules)
        rewritten = rules.read_again()
        measured = {f.vowel: static_formants(model, hvd_midpoint(f.vowel, rewritten)[0][None, :], f.vowel,
                                             rules=rewritten)[0] for f in fits}
    print(report_table(fits, measured))
    for note in notes:
        print(f"note: {note}")
    if args.write:
        print(f"wrote the vowel targets to {written} (the 'after' columns are what the rewritten rules give)")
    return 0
