"""EPG-based tuning of articulation targets (paper section 6).

For each articulation, every parameter is searched within +-0.4 of its start value (the /VCV/
midpoint activations from the trajectory rules) in successively smaller steps: a full combinatorial
grid of five values per parameter (step 0.2), then grids of three values per parameter around the
best so far with steps 0.1, 0.05 and 0.025. Each step's candidates are evaluated as one batch of
frames (deformation, collision handling, virtual EPG). The objective is the number of missing plus
false electrode contacts against the natural pattern (reference probability >= 0.5 = contact);
among equally good candidates the one closest to the start (Euclidean) wins.

Contact classes. The natural patterns are means over whole phone intervals, so a single frame
matching them best can lose the articulation's defining contact (an /n/ without a complete front
closure). Unless switched off, a candidate whose pattern breaks the phone's class (``rules/contacts.rules``,
:mod:`synth.contacts`) is ranked below every candidate that keeps it, and the electrode error
decides among the rest.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from synth.errors import IntraoralError, located
from synth.types import TONGUE_PARAMETERS as PARAMETERS  # the tongue's six: EPG tuning moves nothing else

N_ELECTRODES = 62
CONTACT_THRESHOLD = 0.5
SEARCH_SPAN = 0.4
SEARCH_LEVELS: tuple[tuple[int, float], ...] = ((5, 0.2), (3, 0.1), (3, 0.05), (3, 0.025))
"""(values per parameter, step) for each successive search step."""
TRACK_LIMIT = 0.995
"""Tuned midpoints stay inside +-this, so rounded targets never push the trajectory into its clamp."""
SEEK_SAMPLES = 50000
"""Seeded random draws searched for the nearest class-keeping articulation when rounds cannot reach it."""
ROBUST_STEP = 0.01
"""In the last step the class must survive this change (activation) of any one parameter."""
DEFAULT_REFERENCE = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "epg_mocha_msak0.tsv"

Evaluator = Callable[[np.ndarray], np.ndarray]
"""activations [shape=(m, 6)] -> contacts [shape=(m, 62)] bool."""


# --------------------------------------------------------------------------------------------------
# Electrode layout and pattern geometry


@dataclass(frozen=True)
class ElectrodeLayout:
    """Row (1 front .. 8 back) and column (1 speaker's left .. 8 right) of each of the 62 electrodes."""

    rows: np.ndarray
    columns: np.ndarray

    @classmethod
    def reading(cls) -> "ElectrodeLayout":
        """The Reading palate order: row 1 columns 2-7, then rows 2-8 columns 1-8."""
        rows = [1] * 6 + [r for r in range(2, 9) for _ in range(8)]
        columns = list(range(2, 8)) + [c for _ in range(2, 9) for c in range(1, 9)]
        return cls(np.array(rows), np.array(columns))

    @classmethod
    def of_model(cls, model) -> "ElectrodeLayout":
        rows = getattr(model, "electrode_rows", None)
        columns = getattr(model, "electrode_columns", None)
        if rows is None or columns is None:
            return cls.reading()
        return cls(np.asarray(rows, dtype=int), np.asarray(columns, dtype=int))

    def grid(self, contacts: np.ndarray) -> np.ndarray:
        """contacts [shape=(n, 62)] -> [shape=(n, 8, 8)] bool (rows 1-8, columns 1-8; absent = False)."""
        contacts = np.atleast_2d(np.asarray(contacts, dtype=bool))
        grid = np.zeros((contacts.shape[0], 8, 8), dtype=bool)
        grid[:, self.rows - 1, self.columns - 1] = contacts
        return grid

    @property
    def present(self) -> np.ndarray:
        """[shape=(8, 8)] True where an electrode exists."""
        mask = np.zeros((8, 8), dtype=bool)
        mask[self.rows - 1, self.columns - 1] = True
        return mask


def cog_lat(contacts: np.ndarray, layout: ElectrodeLayout) -> tuple[np.ndarray, np.ndarray]:
    """COG (Eq. 9, 8 = front row) and LAT (Eq. 10, negative = left) per frame; NaN without contact."""
    contacts = np.atleast_2d(np.asarray(contacts, dtype=bool)).astype(float)
    total = contacts.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cog = contacts @ (9 - layout.rows) / total
        side = np.where(layout.columns >= 5, 1.0, -1.0)
        lat = contacts @ side / total
    return cog, lat


# --------------------------------------------------------------------------------------------------
# Contact classes: rules/contacts.rules (synth.contacts), each phone's context-free class


def _class_of(phone: str, rules=None):
    from synth.contacts import load_contact_rules
    from synth.phoneset import is_phone

    if not is_phone(phone):
        return None
    rule = load_contact_rules(rules).context_free(phone)
    return None if rule is None else rule.contact_class


def has_contact_class(phone: str, rules=None) -> bool:
    """Whether ``phone`` has a contact class (without context) in the ``contacts.rules`` of ``rules``
    (a RuleSet; ``None``: shipped)."""
    return _class_of(phone, rules) is not None


def class_violations(phone: str, contacts: np.ndarray, layout: ElectrodeLayout, rules=None) -> np.ndarray:
    """How far each frame's contacts [shape=(n, 62)] are from ``phone``'s contact class ([shape=(n,)] int;
    0 = the frame shows it). A phone without a class never violates one. ``rules``: the RuleSet whose
    ``contacts.rules`` gives the class (``None``: shipped)."""
    contact_class = _class_of(phone, rules)
    if contact_class is None:
        return np.zeros(np.atleast_2d(contacts).shape[0], dtype=int)
    return np.asarray(contact_class.violations(layout.grid(contacts), layout.present), dtype=int)


def contact_class_ok(phone: str, contacts: np.ndarray, layout: ElectrodeLayout, rules=None) -> np.ndarray:
    """Whether each frame's contacts [shape=(n, 62)] show ``phone``'s contact class ([shape=(n,)] bool;
    ``rules``: the RuleSet of the classes, ``None``: shipped)."""
    return class_violations(phone, contacts, layout, rules) == 0


def pattern_text(contacts: np.ndarray, layout: ElectrodeLayout) -> list[str]:
    """8 strings of 8 characters: '1' contact, '0' none, '.' no electrode."""
    grid = layout.grid(np.asarray(contacts)[None])[0]
    present = layout.present
    return ["".join("." if not present[r, c] else ("1" if grid[r, c] else "0") for c in range(8)) for r in range(8)]


# --------------------------------------------------------------------------------------------------
# Reference patterns


def read_reference(path: str | os.PathLike, layout: ElectrodeLayout | None = None) -> dict[str, np.ndarray]:
    """Natural EPG patterns: phone -> contact probability per electrode [shape=(62,)] in ``layout`` order.

    File: tab-separated, ``#`` comments, header ``phone occurrences row c1 .. c8``, one line per phone
    and row (1 front .. 8 back), ``.`` where the row has no electrode.
    """
    layout = layout or ElectrodeLayout.reading()
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise IntraoralError(f"{path}: no such reference EPG file (give --reference FILE)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise IntraoralError(f"{path}: cannot read reference EPG file ({exc})") from None
    header_seen = False
    grids: dict[str, np.ndarray] = {}
    for number, raw in enumerate(lines, start=1):
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        cells = raw.rstrip("\n").split("\t")
        if not header_seen:
            if [c.strip() for c in cells[:3]] != ["phone", "occurrences", "row"] or len(cells) != 11:
                raise IntraoralError(f"{located(path, number, 1)}: expected header "
                                     "'phone occurrences row c1 .. c8' (tab-separated)")
            header_seen = True
            continue
        if len(cells) != 11:
            raise IntraoralError(f"{located(path, number)}: expected 11 tab-separated columns, found {len(cells)}")
        phone = cells[0].strip()
        try:
            row = int(cells[2])
        except ValueError:
            raise IntraoralError(f"{located(path, number, 3)}: expected a row number 1-8") from None
        if not 1 <= row <= 8:
            raise IntraoralError(f"{located(path, number, 3)}: row {row} outside 1-8")
        grid = grids.setdefault(phone, np.full((8, 8), np.nan))
        for c, cell in enumerate(cells[3:]):
            cell = cell.strip()
            if cell == ".":
                continue
            try:
                value = float(cell)
            except ValueError:
                raise IntraoralError(f"{located(path, number, 4 + c)}: expected a probability or '.'") from None
            if not 0.0 <= value <= 1.0:
                raise IntraoralError(f"{located(path, number, 4 + c)}: probability {cell} outside [0, 1]")
            grid[row - 1, c] = value
    patterns = {}
    for phone, grid in grids.items():
        values = grid[layout.rows - 1, layout.columns - 1]
        if np.any(np.isnan(values)):
            raise IntraoralError(f"{path}: phone {phone!r}: some electrodes have no probability")
        patterns[phone] = values
    if not patterns:
        raise IntraoralError(f"{path}: no reference patterns")
    return patterns


# --------------------------------------------------------------------------------------------------
# The search


@dataclass
class PatternScore:
    missing: int
    false: int
    cog: float
    lat: float
    class_ok: bool
    pattern: list[str]

    @property
    def error(self) -> int:
        return self.missing + self.false

    @property
    def error_percent(self) -> float:
        return 100.0 * self.error / N_ELECTRODES


@dataclass
class TuningResult:
    """One articulation's tuning: start and tuned activations [shape=(6,)] with their scores."""

    phone: str
    start: np.ndarray
    tuned: np.ndarray
    before: PatternScore
    after: PatternScore
    evaluations: int
    reference_pattern: list[str] = field(default_factory=list)
    recentred: np.ndarray | None = None
    """Where the search was re-centred when the class was out of reach of the start (else None)."""


def score_contacts(phone: str, contacts: np.ndarray, reference: np.ndarray, layout: ElectrodeLayout,
                   rules=None) -> PatternScore:
    """Missing/false contacts of one pattern [shape=(62,)] against a boolean reference [shape=(62,)],
    and whether it keeps ``phone``'s class in ``rules``' contacts.rules (a RuleSet; ``None``: shipped)."""
    contacts = np.asarray(contacts, dtype=bool)
    cog, lat = cog_lat(contacts[None], layout)
    return PatternScore(missing=int(np.count_nonzero(reference & ~contacts)),
                        false=int(np.count_nonzero(contacts & ~reference)),
                        cog=float(cog[0]), lat=float(lat[0]),
                        class_ok=bool(contact_class_ok(phone, contacts[None], layout, rules)[0]),
                        pattern=pattern_text(contacts, layout))


def _grid_candidates(centre: np.ndarray, points: int, step: float, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    offsets = (np.arange(points) - (points - 1) / 2) * step
    axes = [np.unique(np.clip(c + offsets, lo, hi)) for c, lo, hi in zip(centre, low, high)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def tune_articulation(phone: str, start: np.ndarray, reference: np.ndarray, evaluate: Evaluator,
                      layout: ElectrodeLayout, *, ranges: tuple[np.ndarray, np.ndarray] | None = None,
                      span: float = SEARCH_SPAN, levels=SEARCH_LEVELS, keep_class: bool = True,
                      robust_mm: float = ROBUST_STEP, rules=None) -> TuningResult:
    """Search activations within ``start`` +- ``span`` minimising missing + false contacts.

    start [shape=(6,)]; reference [shape=(62,)] bool (natural contact); ``evaluate`` maps a batch of
    activations to contacts; ``ranges`` (min, max) per parameter bound the search as well; ``rules``
    (a RuleSet; ``None``: shipped) gives the contact classes.
    Ranking per candidate: class violations (when ``keep_class``), then error, then distance to start.
    In the last step a candidate whose class breaks when any parameter moves by ``robust_mm``
    (activation units, despite the name kept short) ranks after those whose class survives it, so a
    written-back (rounded) target keeps its class.
    """
    start = np.asarray(start, dtype=np.float64)
    reference = np.asarray(reference, dtype=bool)
    lows, highs = ranges if ranges is not None else (-np.ones(6), np.ones(6))
    low = np.maximum(start - span, lows)
    high = np.minimum(start + span, highs)
    start_in = np.clip(start, low, high)
    best = start_in
    best_key = None
    evaluations = 0
    for level, (points, step) in enumerate(levels):
        candidates = _grid_candidates(best, points, step, low, high)
        candidates = np.unique(np.round(np.vstack([candidates, best[None]]), 9), axis=0)
        contacts = np.asarray(evaluate(candidates), dtype=bool)
        evaluations += len(candidates)
        error = np.count_nonzero(contacts != reference[None], axis=1)
        penalty = class_violations(phone, contacts, layout, rules) if keep_class else np.zeros_like(error)
        distance = np.linalg.norm(candidates - start[None], axis=1)
        order = np.lexsort((distance, error, penalty))
        if keep_class and robust_mm > 0 and level == len(levels) - 1:
            order, checked = _robust_first(phone, candidates, order, penalty, evaluate, layout, robust_mm,
                                           low, high, rules=rules)
            evaluations += checked
        choice = order[0]
        key = (int(penalty[choice]), int(error[choice]), float(distance[choice]))
        if best_key is None or key < best_key or level == len(levels) - 1:
            best, best_key = candidates[choice], key
    start_contacts = np.asarray(evaluate(start[None]), dtype=bool)[0]
    tuned_contacts = np.asarray(evaluate(best[None]), dtype=bool)[0]
    return TuningResult(phone=phone, start=start, tuned=best,
                        before=score_contacts(phone, start_contacts, reference, layout, rules),
                        after=score_contacts(phone, tuned_contacts, reference, layout, rules),
                        evaluations=evaluations + 2, reference_pattern=pattern_text(reference, layout))


def _robust_first(phone, candidates, order, penalty, evaluate, layout, delta, low, high, batch=32, rules=None):
    """Reorder ``order`` so the best candidate whose class survives +-delta on every parameter comes first."""
    eye = np.eye(candidates.shape[1])
    offsets = np.vstack([eye * delta, -eye * delta])                     # (12, 6)
    checked = 0
    keeping = [i for i in order if penalty[i] == 0]
    for first in range(0, min(len(keeping), 8 * batch), batch):
        chunk = keeping[first:first + batch]
        probes = np.clip(candidates[chunk][:, None, :] + offsets[None], low, high).reshape(-1, candidates.shape[1])
        ok = contact_class_ok(phone, np.asarray(evaluate(probes), dtype=bool), layout, rules).reshape(len(chunk), -1)
        checked += len(probes)
        robust = np.flatnonzero(ok.all(axis=1))
        if robust.size:
            pick = chunk[robust[0]]
            return np.concatenate([[pick], [i for i in order if i != pick]]), checked
    return order, checked


def _rounds(phone, start, reference, evaluate, layout, rounds, options):
    first = result = tune_articulation(phone, start, reference, evaluate, layout, **options)
    evaluations = first.evaluations
    for _ in range(rounds - 1):
        following = tune_articulation(phone, result.tuned, reference, evaluate, layout, **options)
        evaluations += following.evaluations
        moved = not np.allclose(following.tuned, result.tuned)
        result = following
        if not moved:
            break
    return first, result, evaluations


def nearest_class_keeping(phone: str, start: np.ndarray, evaluate: Evaluator, layout: ElectrodeLayout,
                          ranges: tuple[np.ndarray, np.ndarray], *, samples: int = SEEK_SAMPLES,
                          seed: int = 0, rules=None) -> np.ndarray | None:
    """The activations closest to ``start`` that keep ``phone``'s contact class (of ``rules``, a
    RuleSet; ``None``: shipped), among ``samples`` seeded uniform draws in ``ranges`` (evaluated in
    batches); ``None`` when no draw keeps it."""
    rng = np.random.default_rng(seed)
    low, high = (np.asarray(r, dtype=np.float64) for r in ranges)
    draws = low + rng.random((samples, len(PARAMETERS))) * (high - low)
    ok = contact_class_ok(phone, np.asarray(evaluate(draws), dtype=bool), layout, rules)
    if not ok.any():
        return None
    keeping = draws[ok]
    return keeping[np.argmin(np.linalg.norm(keeping - start[None], axis=1))]


def tune_in_rounds(phone: str, start: np.ndarray, reference: np.ndarray, evaluate: Evaluator,
                   layout: ElectrodeLayout, *, rounds: int = 1, seek: bool = True, **options) -> TuningResult:
    """:func:`tune_articulation` repeated: each round searches +-0.4 around the previous round's
    result, until ``rounds`` are done or a round changes nothing. ``rounds=1`` is the paper's search;
    more rounds let a start far from any fitting articulation travel further (each step still bounded).

    When the class is kept (``keep_class``) but no round reaches it and ``seek`` is on, the search is
    re-centred on :func:`nearest_class_keeping` and run again from there (``recentred`` in the result).
    The result's ``start``/``before`` are those of the original start, ``tuned``/``after`` of the end.
    ``options`` go to :func:`tune_articulation` (``rules`` among them: the RuleSet of the classes)."""
    if rounds < 1:
        raise IntraoralError(f"--rounds {rounds}: expected at least 1")
    start = np.asarray(start, dtype=np.float64)
    first, result, evaluations = _rounds(phone, start, reference, evaluate, layout, rounds, options)
    recentred = None
    if seek and options.get("keep_class", True) and not result.after.class_ok:
        ranges = options.get("ranges") or (-np.ones(6), np.ones(6))
        recentred = nearest_class_keeping(phone, start, evaluate, layout, ranges, rules=options.get("rules"))
        evaluations += SEEK_SAMPLES
        if recentred is not None:
            _, result, more = _rounds(phone, recentred, reference, evaluate, layout, rounds, options)
            evaluations += more
    return TuningResult(phone=phone, start=first.start, tuned=result.tuned, before=first.before,
                        after=result.after, evaluations=evaluations, reference_pattern=first.reference_pattern,
                        recentred=recentred)


# --------------------------------------------------------------------------------------------------
# Report


def report_table(results: list[TuningResult]) -> str:
    """The before/after table: missing, false, total error %, COG, LAT and contact class per phone."""
    head = (f"{'phone':<6}{'':>2}{'miss':>6}{'false':>6}{'err%':>7}{'COG':>7}{'LAT':>7}  class"
            f"   |{'miss':>6}{'false':>6}{'err%':>7}{'COG':>7}{'LAT':>7}  class")
    lines = ["EPG tuning: before (start = /aCa/ midpoint)  |  after", head, "-" * len(head)]
    totals = np.zeros(4, dtype=int)

    def cells(s: PatternScore) -> str:
        return (f"{s.missing:>6}{s.false:>6}{s.error_percent:>7.1f}{s.cog:>7.2f}{s.lat:>7.2f}  "
                f"{'ok' if s.class_ok else 'NO':<5}")

    for r in results:
        lines.append(f"{r.phone:<6}{'':>2}{cells(r.before)} |{cells(r.after)}")
        totals += [r.before.missing, r.before.false, r.after.missing, r.after.false]
    n = max(len(results), 1) * N_ELECTRODES
    lines.append("-" * len(head))
    lines.append(f"{'total':<8}{totals[0]:>6}{totals[1]:>6}{100 * (totals[0] + totals[1]) / n:>7.1f}"
                 f"{'':>21}|{totals[2]:>6}{totals[3]:>6}{100 * (totals[2] + totals[3]) / n:>7.1f}")
    lines.append("")
    lines.append("tuned activations (" + " ".join(PARAMETERS) + "):")
    for r in results:
        if r.recentred is not None:
            lines.append(f"  {r.phone:<4} class out of reach of the start: re-centred on "
                         + " ".join(f"{v:+.3f}" for v in r.recentred))
        delta = r.tuned - r.start
        lines.append(f"  {r.phone:<4} start " + " ".join(f"{v:+.3f}" for v in r.start)
                     + "  tuned " + " ".join(f"{v:+.3f}" for v in r.tuned)
                     + "  change " + " ".join(f"{v:+.3f}" for v in delta))
    return "\n".join(lines) + "\n"


def report_json(results: list[TuningResult]) -> dict:
    def score(s: PatternScore) -> dict:
        return {"missing": s.missing, "false": s.false, "error_percent": round(s.error_percent, 2),
                "cog": None if np.isnan(s.cog) else round(s.cog, 4),
                "lat": None if np.isnan(s.lat) else round(s.lat, 4),
                "class_ok": s.class_ok, "pattern": s.pattern}

    return {"parameters": list(PARAMETERS),
            "phones": [{"phone": r.phone, "start": [round(float(v), 6) for v in r.start],
                        "tuned": [round(float(v), 6) for v in r.tuned], "before": score(r.before),
                        "after": score(r.after), "reference": r.reference_pattern,
                        "evaluations": r.evaluations,
                        "recentred": None if r.recentred is None else [round(float(v), 6) for v in r.recentred]}
                       for r in results]}


# --------------------------------------------------------------------------------------------------
# The project's pipeline around the search: start points from the trajectory rules, the model as
# evaluator, and writing tuned values back into the target rules


def vcv_timeline(consonant: str, vowel: str = "a", rules=None):
    """The timeline of the word /VCV/ (stress on the first syllable) from the timing rules of
    ``rules`` (a RuleSet; ``None``: shipped)."""
    from synth.timing import build_timeline
    from synth.types import Syllable, Utterance, Word

    word = Word(text=f"{vowel}{consonant}{vowel}", accent=1,
                syllables=[Syllable([vowel], stress=1), Syllable([consonant, vowel], stress=0)])
    return build_timeline(Utterance(text=word.text, words=[word], phrases=[(0, 1)]), rules=rules)


def vcv_midpoints(consonants: list[str], vowel: str = "a", rules=None) -> np.ndarray:
    """Activations [shape=(n, 6)] at the midpoint of each consonant in /VCV/ from the trajectory
    rules of ``rules`` (a RuleSet, e.g. one varied by :meth:`~rules.ruleset.RuleSet.with_targets`;
    ``None``: shipped)."""
    from synth.trajectory import build_trajectories

    rows = []
    for consonant in consonants:
        timeline = vcv_timeline(consonant, vowel, rules)
        trajectories = build_trajectories(timeline, rules=rules)
        phone = next(p for p in timeline.phones if p.phone == consonant)
        middle = 0.5 * (phone.start + phone.end)
        rows.append([np.interp(middle, trajectories.times_s, trajectories.column(name))
                     for name in PARAMETERS])
    return np.array(rows, dtype=np.float64).reshape(len(consonants), len(PARAMETERS))


def model_evaluator(model, *, chunk: int = 4096) -> Evaluator:
    """activations -> virtual EPG contacts through deform, resolve_collisions and virtual_epg (batched)."""
    from synth.collision import resolve_collisions
    from synth.epg import virtual_epg
    from synth.model import deform

    def evaluate(activations: np.ndarray) -> np.ndarray:
        activations = np.atleast_2d(np.asarray(activations, dtype=np.float64))
        parts = []
        for first in range(0, activations.shape[0], chunk):
            shapes = resolve_collisions(model, deform(model, activations[first:first + chunk]))
            parts.append(np.asarray(virtual_epg(model, shapes).contacts, dtype=bool))
        return np.concatenate(parts, axis=0) if parts else np.zeros((0, N_ELECTRODES), dtype=bool)

    return evaluate


def targets_for_midpoints(desired: dict[str, np.ndarray], vowel: str = "a", *, iterations: int = 4,
                          tolerance: float = 2e-3, rules=None) -> tuple[dict, dict[str, np.ndarray]]:
    """Target rule values whose /VCV/ midpoints reach ``desired`` activations [shape=(6,)] per phone.

    A consonant's midpoint mixes its own target with the vowel track (coarticulation resistance) and
    the half-cosine pieces, so it is an affine function of the target: found per parameter by secant
    steps on RuleSets varied in memory (:meth:`~rules.ruleset.RuleSet.with_targets` of ``rules``;
    ``None``: shipped). Onset and offset move together (their difference, e.g.
    a fricative's lower tip at offset, is kept). Returns ``(changes, achieved)``: the
    ``rewrite_targets`` changes and the midpoints they give.
    """
    from rules.loader import TARGET_LIMIT, target_table
    from rules.ruleset import resolve

    rules = resolve(rules)
    phones = list(desired)
    active = rules.paths["targets.rules"]
    table = target_table(rules)
    missing = [p for p in phones if p not in table or any(q not in table[p] for q in PARAMETERS)]
    if missing:
        raise IntraoralError(f"{active}: no plain block 'phone X' giving all six targets for "
                             f"{', '.join(missing)} (split shared blocks such as 'phone t,d,n' first)")
    shift = {p: np.zeros(len(PARAMETERS)) for p in phones}
    want = np.array([desired[p] for p in phones])
    limits = safe_target_bounds(phones, rules)

    def changes_for(shifts) -> dict:
        out = {}
        for p in phones:
            out[p] = {}
            for g, q in enumerate(PARAMETERS):
                onset, offset = table[p][q]
                move = float(shifts[p][g])
                low, high = limits[p][q]
                clip = lambda v: float(np.clip(round(v + move, 3), low, high))  # noqa: E731
                out[p][q] = (clip(onset), None if offset is None else clip(offset))
        return out

    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # trial steps may overshoot; the final midpoints do not

        def midpoints(shifts):
            return vcv_midpoints(phones, vowel, rules.with_targets(changes_for(shifts)))

        previous_shift = {p: np.zeros(len(PARAMETERS)) for p in phones}
        previous = midpoints(previous_shift)
        probe = {p: np.where(want[i] >= previous[i], 0.1, -0.1) for i, p in enumerate(phones)}
        current = midpoints(probe)
        shift = probe
        for _ in range(iterations):
            if np.max(np.abs(current - want)) < tolerance:
                break
            new_shift = {}
            for i, p in enumerate(phones):
                ds = shift[p] - previous_shift[p]
                dm = current[i] - previous[i]
                slope = np.where(np.abs(dm) > 1e-6, dm / np.where(ds == 0, 1, ds), 0.0)
                step = np.where(slope != 0, (want[i] - current[i]) / np.where(slope == 0, 1, slope), 0.0)
                new_shift[p] = np.clip(shift[p] + step, -2 * TARGET_LIMIT, 2 * TARGET_LIMIT)
            previous_shift, previous = shift, current
            shift = new_shift
            current = midpoints(shift)
        final = changes_for(shift)
    return final, {p: current[i] for i, p in enumerate(phones)}


TARGET_RANGES = {"TA": (-1.0, 0.18)}
"""Hard limits on written targets: TA keeps the paper's range (-1.0 .. 0.18) in the rules as well."""


def safe_target_bounds(phones: list[str], rules=None) -> dict[str, dict[str, tuple[float, float]]]:
    """Per phone and parameter, the target interval whose trajectory never needs clamping.

    A consonant's knot is ``r * target + (1 - r) * track`` (coarticulation resistance r); the vowel
    track stays between the lowest and highest vowel (or pause) target of the rules, so targets within
    these bounds keep the knot inside [-1, 1] in every vowel context (no clamp warnings in ordinary
    synthesis). Also within the rules' virtual-target limit and :data:`TARGET_RANGES`. ``rules``: a
    RuleSet, TargetRules, a targets file or ``None`` (shipped).
    """
    from rules.loader import TARGET_LIMIT, _target_rules, target_table
    from synth.phoneset import PAUSE, features

    target_rules = _target_rules(rules)
    table = target_table(target_rules)
    track = {q: [] for q in PARAMETERS}
    for phone, entry in table.items():
        if phone == PAUSE or features(phone).is_vowel:
            for q, (onset, offset) in entry.items():
                if q in track:  # the tongue's six; the lips and velum do not touch the palate
                    track[q] += [onset] + ([offset] if offset is not None else [])
    resistance: dict[str, dict[str, float]] = {p: {} for p in phones}
    for block in target_rules.blocks:
        if block.header.is_plain and block.header.selector.kind == "phones":
            for p in phones:
                if p in block.header.selector.phones:
                    resistance[p].update({q: t.resistance for q, t in block.targets.items() if t.onset is not None})
    bounds = {}
    margin = 0.002
    for p in phones:
        bounds[p] = {}
        for q in PARAMETERS:
            r = resistance[p].get(q, 1.0)
            low, high = -TARGET_LIMIT, TARGET_LIMIT
            if r > 0 and track[q]:
                low = max(low, (-1.0 - (1.0 - r) * min(track[q])) / r + margin)
                high = min(high, (1.0 - (1.0 - r) * max(track[q])) / r - margin)
            if q in TARGET_RANGES:
                low, high = max(low, TARGET_RANGES[q][0]), min(high, TARGET_RANGES[q][1])
            bounds[p][q] = (low, high)
    return bounds


def reachable_midpoints(phones: list[str], vowel: str = "a", rules=None) -> tuple[np.ndarray, np.ndarray]:
    """The lowest and highest /VCV/ midpoint activations [shape=(n, 6)] each phone's rule can give.

    Each parameter's target (onset and offset together) is pushed to the limits of
    :func:`safe_target_bounds` (virtual targets allowed, e.g. a jaw aiming beyond occlusion, as long as
    no vowel context needs clamping) on RuleSets varied in memory; with low coarticulation resistance the vowel track
    keeps the midpoint well inside [-1, 1]. The tuning searches only inside these bounds, so every
    tuned articulation can be written back as targets.
    """
    import warnings

    from rules.loader import TARGET_LIMIT, target_table
    from rules.ruleset import resolve

    rules = resolve(rules)
    table = target_table(rules)
    limits = safe_target_bounds(phones, rules)
    bounds = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for direction in (-1.0, 1.0):
            changes = {}
            for p in phones:
                changes[p] = {}
                for q in PARAMETERS:
                    onset, offset = table.get(p, {}).get(q, (0.0, None))
                    values = [onset] + ([offset] if offset is not None else [])
                    low, high = limits[p][q]
                    move = (high - max(values)) if direction > 0 else (low - min(values))
                    changes[p][q] = (round(onset + move, 3), None if offset is None else round(offset + move, 3))
            bounds.append(vcv_midpoints(phones, vowel, rules.with_targets(changes)))
    low, high = np.minimum(bounds[0], bounds[1]), np.maximum(bounds[0], bounds[1])
    # targets tuned over all contexts may lie outside the safe bounds (their knots stay inside [-1, 1]
    # in the contexts of the class battery): today's midpoints are reachable all the same
    today = vcv_midpoints(phones, vowel, rules)
    low, high = np.minimum(low, today), np.maximum(high, today)
    return np.maximum(low, -TRACK_LIMIT), np.minimum(high, TRACK_LIMIT)


@dataclass
class TuningReport:
    """What ``intraoral fit epg`` found: ``text`` the before/after table and notes (as the command
    prints them), ``data`` the same as JSON data (``-o FILE.json``)."""

    text: str
    data: dict


def tune_epg(phones: Sequence[str], *, vowel: str | None = None, vowels: Sequence[str] | None = None,
             reference: str | os.PathLike | None = None, model=None, rules=None, rounds: int = 1,
             quick: bool = False, keep_classes: bool = True, seek: bool = True, write: bool = False,
             progress: Callable[[str], None] | None = None) -> TuningReport:
    """Tune the targets of the consonants ``phones`` against natural EPG patterns (``reference``,
    default :data:`DEFAULT_REFERENCE`) on ``model`` (a model or its file; default the shipped one).

    With ``vowel`` at the midpoint of the one /VCV/ unit (the paper's search; ``keep_classes`` and
    ``seek`` as described in the module docstring), else over every context of the contact-class
    battery (``vowels``: only the /VCV/ contexts of these long vowels; :mod:`synth.context_tuning`).
    ``rules`` (a RuleSet; ``None``: shipped) gives every rule the tuning uses: the timing and targets
    of the trajectories and the contact classes kept. ``write`` writes the tuned targets into
    :func:`rules.loader.target_file_to_write` of ``rules`` (a ``--rules`` folder's targets.rules, made
    from the shipped one when the folder has none; the shipped file only without a folder), once, at
    the end, atomically. ``progress(line)`` hears what is being tuned. Raises IntraoralError for bad
    input, before any search.
    """
    from rules.ruleset import resolve
    from synth.ema import parameter_ranges
    from synth.model import load_model
    from synth.phoneset import is_phone

    rules = resolve(rules)
    if rounds < 1:
        raise IntraoralError(f"--rounds {rounds}: expected at least 1")
    phones = list(phones)
    if not phones:
        raise IntraoralError("--phones: expected a comma-separated list of consonants, e.g. t,d,n,s,l,k")
    blocks = set()
    if vowel is None:      # over all contexts a context block (phone d / [vowel back] _ as NAME) can be tuned too
        blocks = {b.ref.name for b in rules.targets.blocks if b.ref.name}
    for p in phones:
        if not is_phone(p) and p not in blocks:
            raise IntraoralError(f"--phones: unknown phone {p!r}" + (" (nor a target block's name)" if blocks else ""))
    if vowel is not None and not is_phone(vowel):
        raise IntraoralError(f"--vowel: unknown phone {vowel!r}")
    if vowel is None and not (keep_classes and seek):
        raise IntraoralError("--no-classes and --no-seek belong to the one-/VCV/ search: give --vowel V")
    if write:   # what would stop the write fails before the search
        from rules.loader import target_file_to_write
        from synth.atomic import check_writable

        check_writable(target_file_to_write(rules))
    reference_path = Path(reference) if reference else DEFAULT_REFERENCE
    if model is None or isinstance(model, (str, os.PathLike)):
        model = load_model(model) if model is not None else load_model()
    layout = ElectrodeLayout.of_model(model)
    natural = read_reference(reference_path, layout)
    absent = [p for p in phones if p not in blocks and p not in natural and not has_contact_class(p, rules)]
    if absent:
        raise IntraoralError(f"{reference_path}: no reference pattern for {', '.join(absent)} "
                             f"(has {', '.join(sorted(natural))}; without one a phone needs a contact class)")
    class_only = [p for p in phones if p not in natural and p not in blocks]
    for p in class_only:    # no natural pattern: keep the class with as little contact as possible
        natural[p] = np.zeros(N_ELECTRODES)
    if vowel is None:      # issue 13: the targets over every context of the class battery
        from synth.context_tuning import tune_over_battery

        return tune_over_battery(phones, {p: v for p, v in natural.items() if p not in class_only}, model,
                                 vowels=vowels, rules=rules, rounds=rounds, quick=quick, write=write,
                                 progress=progress)
    evaluate = model_evaluator(model)
    ranges = parameter_ranges(model)
    starts = vcv_midpoints(phones, vowel, rules)
    reach_low, reach_high = reachable_midpoints(phones, vowel, rules)
    levels = ((3, 0.4), (3, 0.2), (3, 0.1), (3, 0.05)) if quick else SEARCH_LEVELS
    results = []
    for i, (phone, start) in enumerate(zip(phones, starts)):
        if progress is not None:
            progress(f"tuning /{phone}/ in /{vowel}{phone}{vowel}/ ...")
        bounds = (np.maximum(ranges[0], reach_low[i]), np.minimum(ranges[1], reach_high[i]))
        results.append(tune_in_rounds(phone, start, natural[phone] >= CONTACT_THRESHOLD, evaluate, layout,
                                      rounds=rounds, ranges=bounds, levels=levels,
                                      keep_class=keep_classes, seek=seek, rules=rules))
    note = ""
    if write:
        from rules.loader import write_tuned_targets

        if class_only:
            note += (f"\nnot written (no natural pattern, tuned by contact class alone): "
                     f"{', '.join(class_only)}\n")
        results_written = [r for r in results if r.phone not in class_only]
        if results_written:
            changes, _ = targets_for_midpoints({r.phone: r.tuned for r in results_written}, vowel, rules=rules)
            target_path = write_tuned_targets(changes, rules)
            written = [r.phone for r in results_written]
            achieved = dict(zip(written, vcv_midpoints(written, vowel, rules.read_again())))
            gaps = ""
            for r in results_written:  # report what the rewritten file gives, not the search's own optimum
                gap = float(np.max(np.abs(achieved[r.phone] - r.tuned)))
                r.tuned = achieved[r.phone]
                r.after = score_contacts(r.phone, evaluate(r.tuned[None])[0],
                                         natural[r.phone] >= CONTACT_THRESHOLD, layout, rules)
                gaps += f"  {r.phone}: max |midpoint - searched optimum| = {gap:.4f}\n"
            note = (f"\nwrote the tuned targets of {', '.join(r.phone for r in results_written)} to "
                    f"{target_path}; 'after' and 'tuned' are the /{vowel}C{vowel}/ "
                    f"midpoints of the rewritten rules\n" + gaps + note)
    return TuningReport(report_table(results) + note, report_json(results))
