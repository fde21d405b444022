"""Contact classes (rules/contacts.rules): the rule file, the tests on hand-made palatograms, and every
consonant's class in every context of issue 13 (one batched synthesis of all of them)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import run_cli
from synth.contacts import (INITIAL_CONSONANTS, INITIAL_VOWELS, RATES, WORDS, Grid, LONG_VOWELS, battery_table,
                            battery_timeline, complete_closure, context_battery, load_contact_rules,
                            parse_contact_rules, run_battery, window_frames)
from synth.errors import IntraoralError

GRID = Grid.reading()


def pattern(rows: list[str]) -> np.ndarray:
    """8 strings of 8 characters ('1' contact; row 1's outer characters ignored) -> (62,) bool."""
    cells = np.array([[ch == "1" for ch in row] for row in rows])
    return cells[GRID.rows - 1, GRID.columns - 1]


PATTERNS = {
    "horseshoe": ["11111111", "11111111", "11000011", "11000011", "11000011", "10000001", "10000001", "11000011"],
    "whole-palate": ["11111111"] * 8,
    "postalveolar": ["00000000", "11000011", "11111111", "11111111", "11000011", "10000001", "10000001", "11000011"],
    "s-groove": ["01100110", "11100111", "11000011", "11000011", "10000001", "10000001", "11000011", "11100111"],
    "open-front": ["00000000", "10000001", "10000001", "10000001", "10000001", "10000001", "11000011", "11100111"],
    "velar": ["00000000", "00000000", "00000000", "10000001", "10000001", "11000011", "11100111", "11111111"],
    "fronted-velar": ["00000000", "10000001", "11000011", "11000011", "11111111", "11111111", "11111111", "11111111"],
    "lateral-l": ["00111100", "11111000", "11000000", "10000000", "10000000", "00000000", "00000000", "10000001"],
    "palatal-narrow": ["00000000", "11100111", "11100111", "11100111", "11100111", "11000011", "11000011", "11000011"],
    "palatal-wide": ["00000000", "10000001", "11000011", "11000011", "11000011", "11000011", "10000001", "10000001"],
    "apical-touch": ["00111100", "00000000", "00000000", "00000000", "00000000", "00000000", "00000000", "00000000"],
    "none": ["00000000"] * 8,
}


def shows(class_name: str, name: str) -> bool:
    rules = load_contact_rules()
    contacts = pattern(PATTERNS[name])[None]
    return bool(rules.classes[class_name].violations(GRID.grid(contacts), GRID.present)[0] == 0)


@pytest.mark.parametrize("class_name, yes, no", [
    ("front-closure", ["horseshoe"], ["whole-palate", "postalveolar", "s-groove", "velar", "lateral-l"]),
    ("postalveolar-closure", ["postalveolar"], ["horseshoe", "whole-palate", "velar", "s-groove"]),
    ("front-groove", ["s-groove"], ["horseshoe", "open-front", "velar", "none"]),
    ("lateral", ["lateral-l"], ["horseshoe", "palatal-wide", "none"]),
    ("velar-closure", ["velar"], ["horseshoe", "whole-palate", "palatal-wide"]),
    ("fronted-velar-closure", ["fronted-velar"], ["velar", "horseshoe", "palatal-narrow"]),
    ("palatal-groove", ["palatal-narrow"], ["palatal-wide", "horseshoe", "velar"]),
    ("palatal-approximant", ["palatal-wide"], ["palatal-narrow", "horseshoe", "none"]),
    ("approximant", ["apical-touch", "none", "palatal-wide"], ["horseshoe", "velar"]),
    ("open", ["none", "palatal-wide"], ["horseshoe", "velar", "fronted-velar"]),
    ("close-front", ["palatal-wide"], ["none", "horseshoe", "velar"]),
])
def test_classes_on_hand_made_palatograms(class_name, yes, no):
    assert [shows(class_name, n) for n in yes] == [True] * len(yes)
    assert [shows(class_name, n) for n in no] == [False] * len(no)


def test_every_contact_consonant_and_long_vowel_has_a_class():
    rules = load_contact_rules()
    for phone in ("t", "d", "n", "ʈ", "ɖ", "ɳ", "s", "ʂ", "l", "ɭ", "k", "ɡ", "ŋ", "ɕ", "j", "r") + LONG_VOWELS:
        assert rules.context_free(phone) is not None, phone
    assert rules.context_free("iː").contact_class.name == "close-front"
    assert rules.context_free("p") is None                       # labials: no tongue contact to check


def test_window_frames_cover_the_fraction_of_the_interval():
    times = np.arange(100) / 100.0
    assert window_frames(times, 0.10, 0.20, (0.2, 1.0)).tolist() == [12, 13, 14, 15, 16, 17, 18, 19]
    assert window_frames(times, 0.10, 0.20, (0.2, 0.8)).tolist() == [12, 13, 14, 15, 16, 17]
    assert window_frames(times, 0.10, 0.20, (0.5, 0.5)).tolist() == [15]
    assert window_frames(times, 0.101, 0.104, (0.2, 0.8)).tolist() == [10]       # no frame inside: nearest


@pytest.mark.parametrize("text, message", [
    ("class a\n  closure rows 0-3\n", "x.rules:2:16: rows 0-3 out of range"),
    ("class a\n  groove rows 1-3 widht 2\n", "x.rules:2:19: unexpected 'widht'; expected width A-B"),
    ("class a\n  bulge rows 1-3\n", "x.rules:2:3: unknown test 'bulge'"),
    ("phone t class a during 0.2-1.0\n", "x.rules:1:15: unknown class 'a'"),
    ("class a\n  closure rows 1-3\nphone t class a during 0.8-0.2\n", "x.rules:3:24: window 0.8-0.2"),
    ("class a\n  closure rows 1-3\nphone q class a at 0.5\n", "x.rules:3:7: unknown phone 'q'"),
    ("class a\n  closure rows 1-3\nphone t class a\n", "x.rules:3:17: expected 'during A-B' or 'at F'"),
    ("class a\nphone t class a at 0.5\n", "x.rules:1:1: class 'a' has no tests"),
    ("  closure rows 1-3\n", "x.rules:1:3: expected 'class NAME' or 'phone ...'"),
], ids=["rows", "option", "test", "class", "window", "phone", "no-window", "empty", "orphan"])
def test_bad_contact_rules_give_one_located_message(tmp_path, text, message):
    path = tmp_path / "x.rules"
    with pytest.raises(IntraoralError) as info:
        parse_contact_rules(path, text)
    assert str(info.value).startswith(str(path)) and message in str(info.value)


def test_written_words_are_what_the_front_end_says():
    """The battery's cluster and palatogram words are written out as phones (fast, no espeak); they
    must stay what the front end makes of the text: /rt/ -> ʈ, /nk/ -> ŋk, "kjol" -> ɕ."""
    from synth.frontend import analyse

    for text, accent, syllables in WORDS:
        word = analyse(text).words[0]
        assert [" ".join(s.phones) for s in word.syllables] == list(syllables), text
        assert word.accent == accent, text


# ---- every consonant x every context (issue 13's done-when) -----------------------------------


@pytest.fixture(scope="module")
def battery():
    return run_battery()


def test_battery_covers_every_consonant_vowel_pair_rate_and_cluster(battery):
    contexts = {(r.context, r.rate) for r in battery}
    assert len(context_battery()) == 16 * 13 + len(INITIAL_CONSONANTS) * len(INITIAL_VOWELS) + len(WORDS)
    for rate in (1.0, 1.5):
        assert ("iː.tɑː", rate) in contexts and ("uː.kiː", rate) in contexts and ("ɑː.ʂiː", rate) in contexts
        assert ("karta", rate) in contexts and ("bank", rate) in contexts
        assert {"ala", "alla", "illa", "ulla", "aka", "iki", "uku", "ata"} <= {c for c, r in contexts if r == rate}
        assert ("_dɑː", rate) in contexts and ("_niː", rate) in contexts and ("_suː", rate) in contexts
    initial = [r.check for r in battery if r.context == "_dɑː" and r.rate == 1.0]
    assert [c.phone for c in initial] == ["d", "ɑː"]     # the consonant after the pause, then its vowel
    phones = {r.check.phone for r in battery}
    assert {"t", "d", "n", "ʈ", "ɖ", "ɳ", "s", "ʂ", "l", "ɭ", "k", "ɡ", "ŋ", "ɕ", "j", "r"} <= phones
    assert set(LONG_VOWELS) <= phones and "ʈ" in {r.check.phone for r in battery if r.context == "karta"}


@pytest.mark.parametrize("rate", RATES)
def test_no_tongue_knot_of_the_battery_leaves_the_model_range(rate):
    """With the shipped targets no knot of any context (utterance-initial consonants and the
    front-end words included) needs the trajectory stage's clamp, which prints a warning line in
    ordinary synthesis (an utterance-initial /d/ once reached TT 1.006)."""
    from synth.trajectory import piece_table
    from synth.types import TONGUE_PARAMETERS

    timeline, _ = battery_timeline(context_battery(), rate)
    table = piece_table(timeline)
    tongue = [table.parameters.index(name) for name in TONGUE_PARAMETERS]
    values = table.values[:, tongue]
    over = [f"{TONGUE_PARAMETERS[j]} {values[k, j]:.4f} ({table.rules[k, tongue[j]]})"
            for k, j in zip(*np.nonzero(np.abs(values) > 1.0))]
    assert not over, over[:12]


def test_no_tongue_knot_of_everyday_sentences_leaves_the_model_range():
    """The 35 sentences of the intelligibility benchmark (every phone, words after words): no knot
    of the shipped targets is clamped (at the session start 74 were, /n/'s tip 54 times, each a
    warning line of `intraoral synth`)."""
    from pathlib import Path

    from synth.frontend import analyse
    from synth.timing import build_timeline
    from synth.trajectory import piece_table
    from synth.types import TONGUE_PARAMETERS

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "intelligibility_sentences.txt"
    sentences = [line for line in path.read_text(encoding="utf-8").splitlines()
                 if line.strip() and not line.startswith("#")]
    assert len(sentences) >= 30
    over = []
    for text in sentences:
        table = piece_table(build_timeline(analyse(text)))
        tongue = [table.parameters.index(name) for name in TONGUE_PARAMETERS]
        values = table.values[:, tongue]
        over += [f"{text!r}: {TONGUE_PARAMETERS[j]} {values[k, j]:.4f} ({table.rules[k, tongue[j]]})"
                 for k, j in zip(*np.nonzero(np.abs(values) > 1.0))]
    assert not over, over[:12]


def test_every_class_holds_in_every_context(battery):
    table = battery_table(battery)
    print(table)
    failing = [line for line in table.splitlines() if " NO " in line]
    assert not failing, "\n".join(failing[:40])


@pytest.mark.parametrize("word", ["ɑː.lɑː", "a.la", "iː.liː", "uː.luː"])
def test_l_has_front_contact_and_an_open_side_at_its_midpoint(word):
    from synth.contacts import Context, vcv_word

    before, after = word.split(".")[0], word.split(".")[1][1:]
    rows = run_battery([Context(word, vcv_word("l", before, after))], (1.0,))
    check = next(r.check for r in rows if r.check.phone == "l")
    assert check.held and check.rule.contact_class.name == "lateral"


def test_long_l_of_alla_illa_ulla_through_the_front_end():
    """/l/ in "ala", "alla", "illa", "ulla" (front end and timing as a user gets them)."""
    from synth.contacts import Context

    from synth.frontend import analyse

    contexts = [Context(text, analyse(text).words[0]) for text in ("ala", "alla", "illa", "ulla")]
    rows = [r for r in run_battery(contexts, (1.0,)) if r.check.phone.startswith("l")]
    assert len(rows) == 4 and all(r.check.held for r in rows), battery_table(rows)


@pytest.mark.parametrize("text, stop", [("aka", "k"), ("iki", "k"), ("uku", "k"), ("ata", "t")])
def test_stop_is_closed_from_a_fifth_of_its_interval_to_its_release(text, stop):
    """Through the front end and timing as a user gets them, at rates 1 and 1.5 (the issue: /t/ in
    "ata" closed only 40 % into its closure, /k/ in "aka" only near its release)."""
    from synth.contacts import Context
    from synth.frontend import analyse

    rows = [r for r in run_battery([Context(text, analyse(text).words[0])], (1.0, 1.5)) if r.check.phone == stop]
    assert len(rows) == 2
    for row in rows:
        check = row.check
        assert check.held, battery_table(rows)
        first_window_frame = (check.frames[0] / 100.0 - check.begin) / (check.release - check.begin)
        assert check.first_closure is not None and check.first_closure <= first_window_frame + 1e-9
        assert check.closure_frames >= len(check.frames)


def test_velar_closure_moves_forward_next_to_front_vowels(battery):
    """Liker & Gibbon (2008): furthest forward in /iki/, back in /ɑkɑ/ and /uku/."""
    from synth.contacts import closed_rows

    def front_row(context):
        row = next(r for r in battery if r.context == context and r.rate == 1.0 and r.check.phone == "k")
        closed = np.flatnonzero(closed_rows(GRID.grid(row.check.worst[None]), GRID.present)[0])
        return closed.min() + 1

    assert front_row("iː.kiː") < front_row("ɑː.kɑː")
    assert front_row("iː.kiː") < front_row("uː.kuː")


def test_cli_contacts_prints_the_table_and_exit_status(tmp_path):
    done = run_cli("contacts", "--phones", "r", "--rate", "1")
    assert done.returncode == 0, done.stderr
    assert "approximant" in done.stdout and "16 of 16 phone checks hold" in done.stdout     # 13 /VCV/, 3 initial
    # a class that cannot hold: /r/ must close the palate -> every check fails, exit status 1
    folder = tmp_path / "rules"
    folder.mkdir()
    (folder / "contacts.rules").write_text("class shut\n  closure rows 1-8\nphone r class shut during 0.2-0.8\n",
                                           encoding="utf-8")
    done = run_cli("contacts", "--phones", "r", "--rate", "1", "--rules", str(folder))
    assert done.returncode == 1 and "0 of 16 phone checks hold" in done.stdout
    bad = run_cli("contacts", "--phones", "q")
    assert bad.returncode == 2 and bad.stderr.strip() == "intraoral: error: --phones: unknown phone 'q'"


def test_electrode_errors_take_the_midpoints_of_aca_and_the_vcv_contexts_at_normal_rate():
    from synth.contacts import BatteryRow, PhoneCheck, electrode_errors, errors_table

    rule = load_contact_rules().context_free("l")
    natural = {"l": np.zeros(62, dtype=bool)}

    def row(context, rate, touched, phone="l"):
        middle = np.zeros(62, dtype=bool)
        middle[:touched] = True
        check = PhoneCheck(0, phone, 0.0, 0.1, rule, np.array([5]), np.array([], int), 0, 10, None, middle, middle)
        return BatteryRow(context, rate, check)

    rows = [row("a.la", 1.0, 3), row("iː.liː", 1.0, 5), row("iː.lɑː", 1.0, 7), row("a.la", 1.5, 60),
            row("kl", 1.0, 60), row("iː.liː", 1.0, 60, phone="iː")]
    errors = electrode_errors(rows, natural)
    assert errors == {"l": (3.0, 5.0)}
    text = errors_table(errors)
    assert text.splitlines()[-2].split() == ["l", "4.8", "8.1"] and "mean /aCa/ error 4.8 % (l)" in text


def test_cli_contacts_reports_the_electrode_error_per_phone(shared_dir):
    done = run_cli("contacts", "--phones", "l", "--rate", "1", "--errors", "--failures")
    assert "electrode error against the natural pattern" in done.stdout
    section = done.stdout.split("electrode error against the natural pattern")[1].splitlines()
    line = next(line for line in section if line.startswith("l "))
    anchor, vcv = (float(v) for v in line.split()[1:])
    assert 0 <= anchor <= 100 and 0 <= vcv <= 100 and f"mean /aCa/ error {anchor:.1f} % (l)" in done.stdout
    bad = run_cli("contacts", "--phones", "l", "--rate", "1", "--errors", "--reference", "nowhere.tsv")
    assert bad.returncode == 2 and "nowhere.tsv: no such reference EPG file" in bad.stderr


def test_mean_aca_electrode_error_stays_at_most_issue_13s_5_4_percent(battery, shared_dir):
    """The natural patterns stay the reference (issue 13): the mean /aCa/ electrode error of
    /t d n s l k/ at most 5.4 % with every class held (a vowel refit once raised it to 9.7 %)."""
    from synth.contacts import electrode_errors, errors_table
    from synth.tuning import CONTACT_THRESHOLD, read_reference

    natural = {p: v >= CONTACT_THRESHOLD
               for p, v in read_reference(shared_dir / "reference" / "epg_mocha_msak0.tsv", GRID).items()}
    errors = electrode_errors(battery, natural)
    table = errors_table(errors)
    print(table)
    assert set(errors) == {"t", "d", "n", "s", "l", "k"}
    mean = 100 * float(np.mean([anchor for anchor, _ in errors.values()])) / 62
    assert mean <= 5.4, table
