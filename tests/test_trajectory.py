"""Trajectory rules (DESIGN section 7, paper section 7.3): pieces, smoothness, onset/offset targets,
inter-parameter lags, coarticulation by resistance and the vowel-to-vowel track."""

from __future__ import annotations

import numpy as np
import pytest

from rules import rule_file
from rules.loader import PHRASE_BOUNDARY, Slot, load_lag_rules, load_target_rules, phone_features
from synth.errors import IntraoralError
from synth.trajectory import TrajectoryClampWarning, build_trajectories, piece_table
from synth.types import PARAMETERS, Timeline, TimedPhone, TimedSyllable, TimedWord

DENSE_HZ = 5000.0


def vcv(v1: str, c: str, v2: str, durations=(0.20, 0.15, 0.20)) -> Timeline:
    """A one-word V.CV timeline: syllable 0 = V1, syllable 1 = C V2 (stress on the first)."""
    symbols = (v1, c, v2)
    syllables_of = (0, 1, 1)
    phones, t = [], 0.0
    for symbol, d, s in zip(symbols, durations, syllables_of):
        phones.append(TimedPhone(symbol, t, t + d, word=0, syllable=s))
        t += d
    syllables = [TimedSyllable(phones[0].start, phones[0].end, 0, 1),
                 TimedSyllable(phones[1].start, phones[2].end, 0, 0)]
    return Timeline(phones, [TimedWord(v1 + c + v2, 0.0, t, 2)], syllables)


def knots(traj, parameter):
    """(times, values) of one parameter's knots from the provenance, in order."""
    rows = [p for p in traj.provenance if p["parameter"] == parameter]
    return np.array([p["time_s"] for p in rows]), np.array([p["value"] for p in rows]), rows


def knot(traj, phone, parameter, kind):
    return next(p for p in traj.provenance if p["phone"] == phone and p["parameter"] == parameter
                and p["kind"] == kind)


def lag_ms(symbol, parameter):
    """The onset and offset lags the shipped lag rules give ``symbol`` for ``parameter``."""
    stream = [PHRASE_BOUNDARY, Slot(symbol, phone_features(symbol)), PHRASE_BOUNDARY]
    rule = load_lag_rules().lags_for(stream, 1).get(parameter)
    return (rule.onset_ms, rule.offset_ms) if rule else (0.0, 0.0)


CONTEXTS = [("a", "s", "a"), ("ɪ", "s", "ɪ"), ("ʊ", "s", "ʊ")]
ids = ["asa", "ɪsɪ", "ʊsʊ"]


@pytest.mark.parametrize("v1, c, v2", CONTEXTS, ids=ids)
def test_every_parameter_is_six_half_cosine_pieces_without_jumps(v1, c, v2):
    timeline = vcv(v1, c, v2)
    traj = build_trajectories(timeline, frame_rate_hz=DENSE_HZ)
    for j, parameter in enumerate(PARAMETERS):
        t, v, _ = knots(traj, parameter)
        assert len(t) == 7, f"{parameter}: expected a rest knot and two knots per phone"
        assert np.all(np.diff(t) > 0)
        curve = traj.values[:, j]
        # independently recomputed half-cosine through the provenance knots
        times = traj.times_s
        expected = np.full_like(times, v[0])
        for a in range(6):
            inside = (times >= t[a]) & (times <= t[a + 1])
            u = (times[inside] - t[a]) / (t[a + 1] - t[a])
            expected[inside] = v[a] + (v[a + 1] - v[a]) * (1 - np.cos(np.pi * u)) / 2
        expected[times > t[-1]] = v[-1]
        assert np.max(np.abs(curve - expected)) < 1e-5, parameter
        # exactly six pieces: the curve is stationary at every knot, with a moving stretch between
        slope = np.gradient(curve, times)
        for tk in t[1:-1]:
            assert abs(np.interp(tk, times, slope)) < 0.05 * max(1e-9, np.max(np.abs(slope))) + 1e-6
        # no jump in value or slope between neighbouring samples
        dt = 1.0 / DENSE_HZ
        assert np.max(np.abs(np.diff(curve))) <= np.max(np.abs(slope)) * dt * 1.01 + 1e-12
        assert np.max(np.abs(np.diff(slope))) < 0.05 * np.max(np.abs(slope)) + 1e-9, parameter


def test_pieces_are_two_per_phone_in_the_piece_table():
    table = piece_table(vcv("a", "s", "a"))
    assert table.n_pieces == 6 and table.times_s.shape == (7, len(PARAMETERS))
    assert list(table.kinds) == ["rest", "onset", "offset", "onset", "offset", "onset", "offset"]


@pytest.mark.parametrize("v1, c, v2", CONTEXTS, ids=ids)
def test_tongue_tip_is_lower_at_fricative_offset_than_onset(v1, c, v2):
    traj = build_trajectories(vcv(v1, c, v2))
    onset, offset = knot(traj, 1, "TT", "onset"), knot(traj, 1, "TT", "offset")
    assert offset["value"] < onset["value"] - 0.05
    assert onset["rule"] == offset["rule"] and onset["rule"].startswith("targets.rules:")


def _half_way_time(traj, j, t0, t1, v0, v1):
    times, curve = traj.times_s, traj.values[:, j]
    inside = np.flatnonzero((times >= t0) & (times <= t1))
    progress = (curve[inside] - v0) / (v1 - v0)
    return times[inside][np.argmax(progress >= 0.5)]


@pytest.mark.parametrize("v1, c, v2", CONTEXTS, ids=ids)
def test_tongue_tip_leads_the_jaw_at_fricative_onset_and_offset_by_the_rule_lag(v1, c, v2):
    traj = build_trajectories(vcv(v1, c, v2), frame_rate_hz=DENSE_HZ)
    tt_on, tt_off = lag_ms("s", "TT")
    jh_on, jh_off = lag_ms("s", "JH")
    assert tt_on < jh_on and tt_off < jh_off, "the shipped rules must let the tip lead"
    for transition, first, second in (("onset", (0, "offset"), (1, "onset")), ("offset", (1, "offset"), (2, "onset"))):
        half = {}
        for parameter in ("TT", "JH"):
            j = PARAMETERS.index(parameter)
            a, b = knot(traj, *first[:1], parameter, first[1]), knot(traj, *second[:1], parameter, second[1])
            half[parameter] = _half_way_time(traj, j, a["time_s"], b["time_s"], a["value"], b["value"])
        expected = (tt_on - jh_on) if transition == "onset" else (tt_off - jh_off)
        lead_ms = (half["TT"] - half["JH"]) * 1000
        assert lead_ms < 0, transition
        assert lead_ms == pytest.approx(expected, abs=0.5), transition


@pytest.mark.parametrize("v1, c, v2", CONTEXTS, ids=ids)
def test_fricative_tongue_body_target_moves_towards_the_vowel(v1, c, v2):
    traj = build_trajectories(vcv(v1, c, v2))
    own = load_target_rules()
    vowel_tb = knot(traj, 0, "TB", "onset")["value"]
    s_tb = knot(traj, 1, "TB", "onset")
    assert s_tb["target"] is not None and 0 < s_tb["resistance"] < 1
    assert abs(s_tb["value"] - vowel_tb) < abs(s_tb["target"] - vowel_tb)
    assert s_tb["value"] == pytest.approx(s_tb["resistance"] * s_tb["target"]
                                          + (1 - s_tb["resistance"]) * vowel_tb, abs=1e-6)
    assert own is not None


def test_fricative_tongue_body_differs_by_vowel_context_in_vowel_order():
    tb = {v: knot(build_trajectories(vcv(v, "s", v)), 1, "TB", "onset")["value"] for v in ("a", "ɪ", "ʊ")}
    assert tb["ɪ"] > tb["a"] and tb["ɪ"] > tb["ʊ"]
    assert len({round(x, 3) for x in tb.values()}) == 3


def test_unspecified_parameters_follow_the_vowel_track_through_p():
    j = PARAMETERS.index("TB")
    results = {}
    for v in ("a", "iː"):
        timeline = vcv(v, "p", v)
        traj = build_trajectories(timeline)
        vowel_tb = knot(traj, 0, "TB", "onset")["value"]
        p = timeline.phones[1]
        inside = (traj.times_s >= p.start) & (traj.times_s <= p.end)
        assert np.allclose(traj.values[inside, j], vowel_tb, atol=1e-9)
        assert knot(traj, 1, "TB", "onset")["target"] is None
        results[v] = vowel_tb
    assert results["iː"] - results["a"] > 0.5
    # the labial itself does constrain the jaw
    assert knot(build_trajectories(vcv("a", "p", "a")), 1, "JH", "onset")["target"] is not None


def test_vowel_gesture_starts_at_the_syllable_onset():
    timeline = vcv("a", "p", "iː")
    table = piece_table(timeline)
    track_t, track_v = table.track[PARAMETERS.index("TB")]
    p = timeline.phones[1]
    # the track leaves [a] exactly where the [pi] syllable begins, not at the vowel [i]
    k = int(np.flatnonzero(np.isclose(track_t, p.start))[0])
    from rules.loader import target_table

    targets = target_table()  # the vowels' targets (written by fit formants)
    a_tb, i_tb = targets["a"]["TB"][0], targets["iː"]["TB"][0]
    assert track_v[k] == pytest.approx(a_tb) and track_v[k + 1] == pytest.approx(i_tb)
    traj = build_trajectories(timeline)
    on, off = knot(traj, 1, "TB", "onset")["value"], knot(traj, 1, "TB", "offset")["value"]
    assert a_tb < on < off < i_tb


def test_paper_extremes_velar_and_alveolopalatal_in_back_rounded_context():
    td = {}
    for v in ("a", "ɪ", "ʊ"):
        for c in ("k", "ɕ"):
            td[v + c] = knot(build_trajectories(vcv(v, c, v)), 1, "TD", "onset")
    assert max(td, key=lambda k: td[k]["value"]) == "ʊk" and td["ʊk"]["value"] == pytest.approx(1.0)
    assert "back-rounded" in td["ʊk"]["rule"] and "back-rounded" not in td["ak"]["rule"]
    # ɕ keeps one target in every context: its contact class (a narrow palatal channel between
    # braced margins, rules/contacts.rules) does not survive the paper's TD -0.87 after back vowels
    assert td["ʊɕ"]["rule"] == td["aɕ"]["rule"]


def test_jaw_is_most_open_for_ae_and_tongue_advance_stays_in_the_paper_range():
    table = load_target_rules()
    jh = {}
    ta = []
    for block in table.blocks:
        for name, target in block.targets.items():
            if target.onset is None:
                continue
            if name == "JH":
                for phone in block.header.selector.phones:
                    jh[phone] = max(target.onset, target.offset)
            if name == "TA":
                ta += [target.onset, target.offset]
    assert max(jh, key=jh.get) == "æː" and jh["æː"] == 1.0
    assert -1.0 <= min(ta) <= -0.85 and max(ta) <= 0.18 + 1e-9  # the paper's TA range; tuning moves targets within it
    retroflex_ta = [t.onset for b in table.blocks if b.header.selector.phones & {"ʈ", "ɖ", "ɳ"}
                    for name, t in b.targets.items() if name == "TA"]
    assert min(ta) in retroflex_ta                       # the retroflexes have the most retracted tip


def test_provenance_names_the_line_that_holds_the_target():
    traj = build_trajectories(vcv("a", "s", "a"))
    entry = knot(traj, 1, "TT", "onset")
    line = int(entry["rule"].split(":")[1].split()[0])
    text = rule_file("targets.rules").read_text(encoding="utf-8").splitlines()[line - 1]
    assert text.split()[0] == "TT" and float(text.split()[1]) == entry["target"]


def test_output_is_at_100_frames_per_second_over_the_whole_timeline():
    timeline = vcv("a", "s", "a")
    traj = build_trajectories(timeline)
    assert traj.values.shape == (56, len(PARAMETERS)) and np.allclose(np.diff(traj.times_s), 0.01)
    assert traj.times_s[-1] == pytest.approx(0.55) and traj.timeline is timeline
    assert np.all(np.abs(traj.values) <= 1.0)


def test_overshooting_target_is_clamped_with_a_warning_naming_the_rule(tmp_path):
    text = rule_file("targets.rules").read_text(encoding="utf-8")
    lines = text.splitlines()
    block = lines.index("phone s              # tip lower at the fricative's offset than at its onset (Engwall 2000b)")
    tt = next(i for i in range(block, len(lines)) if lines[i].strip().startswith("TT"))
    lines[tt] = "  TT   1.40 -> 1.30  resist 1.00"
    (tmp_path / "targets.rules").write_text("\n".join(lines) + "\n", encoding="utf-8")
    from rules.ruleset import RuleSet

    with pytest.warns(TrajectoryClampWarning, match=rf"TT of 's'.*targets.rules:{tt + 1}\b"):
        traj = build_trajectories(vcv("a", "s", "a"), rules=RuleSet.load(tmp_path))
    assert traj.column("TT").max() == 1.0
    assert knot(traj, 1, "TT", "onset").get("clamped") is True


def test_timeline_out_of_order_is_rejected():
    timeline = vcv("a", "s", "a")
    timeline.phones[2].start = 0.1
    with pytest.raises(IntraoralError, match="phone 2 .*before the previous phone ends"):
        build_trajectories(timeline)


def test_pause_returns_to_rest():
    timeline = vcv("a", "s", "a")
    end = timeline.phones[-1].end
    timeline.phones.append(TimedPhone("_", end, end + 0.3))
    traj = build_trajectories(timeline)
    rest = build_trajectories(Timeline(phones=[TimedPhone("_", 0.0, 0.3)])).values[0]
    assert np.allclose(traj.values[-1], rest)  # the pause's own targets (the velum lowered for breathing)
    assert np.allclose(rest[:6], 0.0)


def test_fast_speech_keeps_pieces_in_order_without_steep_artefacts():
    from synth.timing import build_timeline
    from synth.types import Syllable, Utterance, Word

    words = [Word("över", [Syllable(["øː"], 1), Syllable("v ə r".split(), 0)], 1),
             Word("havet", [Syllable("h ɑː".split(), 1), Syllable("v ə t".split(), 0)], 2)]
    utterance = Utterance("över havet", words, [(0, 2)])
    steepest = {}
    for rate in (1.0, 3.0):
        traj = build_trajectories(build_timeline(utterance, rate=rate), frame_rate_hz=2000)
        steepest[rate] = np.abs(np.diff(traj.values, axis=0)).max() * 2000
        table = piece_table(traj.timeline)
        assert np.all(np.diff(table.times_s, axis=0) > 0)
    # slopes grow with the rate, not beyond it (no knots piled up by lags)
    assert steepest[3.0] < 3.6 * steepest[1.0]


from hypothesis import given, settings, strategies as st  # noqa: E402

from synth.phoneset import phone_table  # noqa: E402

ALL_PHONES = sorted(phone_table()) + ["_", "kː", "sː"]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(ALL_PHONES), st.floats(0.001, 0.3)), min_size=1, max_size=25))  # Timeline.check: start < end
def test_any_phone_sequence_gives_ordered_knots_and_bounded_finite_tracks(items):
    phones, t = [], 0.0
    for k, (symbol, d) in enumerate(items):
        phones.append(TimedPhone(symbol, t, t + d, None if symbol == "_" else 0, None))
        t += d
    timeline = Timeline(phones, [TimedWord("x", 0.0, t)], [])
    traj = build_trajectories(timeline)
    table = piece_table(timeline)
    assert np.all(np.diff(table.times_s, axis=0) > 0)
    assert np.all(np.isfinite(traj.values)) and np.all(np.abs(traj.values) <= 1.0)
    assert traj.n_frames == int(np.floor(t * 100 + 1e-9)) + 1
    assert len(traj.provenance) == len(PARAMETERS) * (2 * len(phones) + 1)


def _long_timeline(n_phones: int) -> Timeline:
    cycle = ["a", "t", "iː", "s", "uː", "k", "_"]
    phones = [TimedPhone(cycle[k % len(cycle)], 0.08 * k, 0.08 * (k + 1), None if cycle[k % len(cycle)] == "_" else 0,
                         None) for k in range(n_phones)]
    return Timeline(phones, [TimedWord("x", 0.0, 0.08 * n_phones)], [])


def test_provenance_of_a_long_text_costs_no_memory_until_it_is_read():
    """synth never reads the knots' provenance: ~220,000 dicts (~48 MB) for 10 minutes of speech
    were kept for nothing. They are made on the first read, the same as before, in the same order."""
    import gc
    import tracemalloc

    from synth.formats import at_frame_rate
    from synth.pipeline import fit_to_duration

    timeline = _long_timeline(3000)  # 4 minutes of phones, 60,010 knots
    gc.collect()
    tracemalloc.start()
    try:
        traj = build_trajectories(timeline)
        longer = fit_to_duration(traj, traj.n_frames / 100.0 + 1.0)  # the synth path's copies keep it unmade
        resampled = at_frame_rate(longer, 50.0)
        gc.collect()
        held, _ = tracemalloc.get_traced_memory()
        entries = resampled.provenance
        gc.collect()
        read, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    arrays = traj.values.nbytes + longer.values.nbytes + resampled.values.nbytes + 3 * traj.times_s.nbytes
    assert held - arrays < 8e6, f"{(held - arrays) / 1e6:.1f} MB kept besides the frames before any read"
    assert read - held > 2 * (held - arrays), "reading the provenance should make the dicts then"
    assert len(entries) == len(PARAMETERS) * (2 * len(timeline.phones) + 1)
    assert traj.provenance is entries and longer.provenance is entries  # made once, shared by the copies
    table = piece_table(timeline)
    first_tt = next(e for e in entries if e["parameter"] == "TT" and e["kind"] == "onset")
    assert first_tt["phone"] == 0 and first_tt["symbol"] == "a"
    assert first_tt["time_s"] == round(float(table.times_s[1, PARAMETERS.index("TT")]), 6)
    assert [e["parameter"] for e in entries[:len(PARAMETERS)]] == list(PARAMETERS)


@pytest.mark.parametrize("stop", ["p", "t", "k", "b", "d", "ɡ"])
def test_a_stop_holds_its_targets_to_its_release_then_opens_during_its_vot(stop):
    """The offset targets of a stop are reached at its release (synth.timing.release_times: the
    burst's time), not at the end of its interval: the movement into the next vowel starts while the
    burst and the aspiration sound. Parameters without a lag have their offset knot `reach offset`
    of the stop's articulation (start to release) before the release, and the vowel's articulation
    runs from the release to its end (synth.timing.articulatory_intervals)."""
    from rules.ruleset import default_rules
    from synth.timing import release_times

    timeline = vcv("a", stop, "a")
    phone = timeline.phones[1]
    release = release_times(timeline)[1]
    vot = phone.end - release
    assert vot > 0.005
    stream = [PHRASE_BOUNDARY, Slot(stop, phone_features(stop)), PHRASE_BOUNDARY]
    reach = default_rules().lags.reach_for(stream, 1)
    table = piece_table(timeline)
    offset = table.times_s[4]          # knot 2i+2 of phone 1: its offset targets
    free = [j for j, name in enumerate(table.parameters) if lag_ms(stop, name) == (0.0, 0.0)]
    assert free
    expected = release - reach.offset * (release - phone.start)
    assert np.allclose(offset[free], expected, atol=1e-6), (offset[free], expected)
    assert (offset[free] < phone.end - 0.5 * vot).all()
    # the vowel's articulation starts at the release: its onset targets are reached `reach onset`
    # of the interval from the release to its end after the release, not after its voicing onset
    vowel = timeline.phones[2]
    vowel_stream = [PHRASE_BOUNDARY, Slot("a", phone_features("a")), PHRASE_BOUNDARY]
    vowel_reach = default_rules().lags.reach_for(vowel_stream, 1)
    onset = table.times_s[5]           # knot 2i+1 of phone 2: the vowel's onset targets
    free_vowel = [j for j in free if lag_ms("a", table.parameters[j]) == (0.0, 0.0)]
    assert np.allclose(onset[free_vowel], release + vowel_reach.onset * (vowel.end - release), atol=1e-6)
