"""The RuleSet: every rule file read once from a folder, checked, immutable, passed to the stages."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, run_cli
from rules import rule_file
from rules.loader import target_table
from rules.ruleset import RULE_FILES, RuleSet, default_rules
from synth.errors import IntraoralError
from synth.frontend import analyse, format_utterance
from synth.timing import build_timeline
from synth.trajectory import build_trajectories


def _copy(folder: Path, name: str, edit=lambda text: text) -> Path:
    folder.mkdir(exist_ok=True)
    path = folder / name
    path.write_text(edit(rule_file(name).read_text(encoding="utf-8")), encoding="utf-8")
    return path


def test_two_rule_sets_with_different_targets_give_different_trajectories_in_one_process():
    shipped = default_rules()
    timeline = build_timeline(analyse("ja sa", rules=shipped), rules=shipped)   # /s/ of the plain block (not after a pause)
    jaw_open = shipped.with_targets({"s": {"JH": (0.9, None)}})
    before = build_trajectories(timeline, rules=shipped)
    after = build_trajectories(timeline, rules=jaw_open)
    again = build_trajectories(timeline)  # rules=None: the shipped rules, untouched by with_targets
    assert not np.allclose(before.column("JH"), after.column("JH"))
    assert np.array_equal(before.values, again.values)
    assert target_table(jaw_open)["s"]["JH"] == (0.9, None) and target_table(shipped)["s"]["JH"] != (0.9, None)


def test_with_targets_matches_rewriting_the_file(tmp_path):
    """Varying in memory gives what rewriting targets.rules and reloading would (shared blocks too)."""
    from rules.loader import rewrite_targets

    changes = {"t": {"TT": (0.55, None), "JH": (0.12, None)}, "p": {"JH": (0.31, None)}}
    _copy(tmp_path, "targets.rules")
    rewrite_targets(tmp_path / "targets.rules", changes)
    from_file = RuleSet.load(tmp_path)
    in_memory = default_rules().with_targets(changes)
    timeline = build_timeline(analyse("apa ata"))
    assert np.array_equal(build_trajectories(timeline, rules=from_file).values,
                          build_trajectories(timeline, rules=in_memory).values)
    with pytest.raises(IntraoralError, match="out of range"):
        default_rules().with_targets({"t": {"TT": (9.0, None)}})


def test_rule_set_is_immutable_and_read_once():
    rules = default_rules()
    assert rules is default_rules()
    with pytest.raises(AttributeError):
        rules.onsets = frozenset()
    with pytest.raises(TypeError):
        rules.repairs["tokens"][("sx",)] = ("s",)
    assert set(rules.paths) == set(RULE_FILES)


def test_edited_onsets_change_the_phonemes_output(tmp_path):
    """Without 's k' and 's t' as onsets, moské and pastell are syllabified mɔs.ˈkeː, pas.ˈtɛlː."""
    text = "moské pastell"
    shipped = run_cli("phonemes", text)
    _copy(tmp_path, "onsets.txt", lambda t: re.sub(r"(?m)^s [kt]$", "", t))
    edited = run_cli("phonemes", text, "--rules", str(tmp_path))
    assert shipped.returncode == edited.returncode == 0, edited.stderr
    assert shipped.stdout == "mɔ.ˈskeː pa.ˈstɛlː\n", shipped.stdout
    assert edited.stdout == "mɔs.ˈkeː pas.ˈtɛlː\n", edited.stdout


def test_edited_repair_tokens_and_order_change_the_phonemes_output(tmp_path):
    text = "sjal surt"  # neither is in the lexicon: espeak-ng + repair.txt
    shipped = run_cli("phonemes", text).stdout
    _copy(tmp_path, "repair.txt", lambda t: t.replace("sx  -> ɧ", "sx  -> ɕ"))
    tokens = run_cli("phonemes", text, "--rules", str(tmp_path))
    assert tokens.returncode == 0 and "ɧ" in shipped and "ˈɕɑːl" in tokens.stdout, (shipped, tokens.stdout)
    _copy(tmp_path, "repair.txt", lambda t: t.replace(" restore-rt ", " "))  # switch a code-side step off
    order = run_cli("phonemes", text, "--rules", str(tmp_path))
    assert order.returncode == 0 and "ʈ" in shipped and "ʈ" not in order.stdout, (shipped, order.stdout)


@pytest.mark.parametrize("edit, where, words", [
    (lambda t: t.replace("syllabify\nrhythm", "rhythm\nsyllabify"), None, "'rhythm' works on syllables"),
    (lambda t: t.replace(" pretonic-o ", " pretonic-o pretonic-o "), None, "already listed"),
    (lambda t: t.replace(" long-e ", " long-ee "), None, "unknown repair step 'long-ee'"),
    (lambda t: t.replace("merge-doubles spelling-initial", "pretonic-o merge-doubles spelling-initial")
              .replace(" pretonic-o spelling", " spelling"), None, "'pretonic-o' needs 'stress' before it"),
], ids=["syllable-step-first", "twice", "unknown", "needs"])
def test_a_bad_repair_order_is_one_line_with_file_line_column(tmp_path, edit, where, words):
    path = _copy(tmp_path, "repair.txt", edit)
    done = run_cli("rules", "--rules", str(tmp_path))
    assert done.returncode == 2 and done.stdout == ""
    message = done.stderr.strip()
    assert re.match(rf"intraoral: error: {re.escape(str(path))}:\d+:\d+: ", message), message
    assert words in message and "\n" not in message


def test_rules_command_checks_every_rule_file_with_file_line_column(tmp_path):
    ok = run_cli("rules")
    assert ok.returncode == 0
    assert [line.split(": ok")[0] for line in ok.stdout.splitlines()] == [str(rule_file(n)) for n in RULE_FILES]
    _copy(tmp_path, "inflection.txt", lambda t: t + "\nlarna C 2 l a q\n")
    bad = run_cli("rules", "--rules", str(tmp_path))
    last = len((tmp_path / "inflection.txt").read_text(encoding="utf-8").splitlines())
    assert bad.returncode == 2
    assert bad.stderr.strip() == (f"intraoral: error: {tmp_path / 'inflection.txt'}:{last}:15: 'q' is not a phone "
                                  f"of the set"), bad.stderr


def test_phone_set_cannot_be_replaced_by_a_rules_folder(tmp_path):
    _copy(tmp_path, "phones.txt")
    done = run_cli("phonemes", "hej", "--rules", str(tmp_path))
    assert done.returncode == 2 and "cannot replace phones.txt" in done.stderr
    missing = run_cli("phonemes", "hej", "--rules", str(tmp_path / "nowhere"))
    assert missing.returncode == 2 and "nowhere: --rules expects a folder of rule files" in missing.stderr


def test_no_stage_writes_the_environment():
    """No stage is configured through the environment: nothing under synth/, rules/, lexicon/ or
    render/ sets a variable (the rules come in a RuleSet; a batch worker's Mesa thread count is set
    by the program's entry, cli.start_batch_worker)."""
    writes = []
    for folder in ("synth", "rules", "lexicon", "render"):
        for path in (REPO / folder).rglob("*.py"):
            for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
                if re.search(r"os\.environ\[[^\]]+\]\s*=[^=]|os\.environ\.(pop|setdefault|update)|putenv", line):
                    writes.append(f"{path.relative_to(REPO)}: {line.strip()}")
    assert writes == []


def test_batch_workers_get_mesa_threads_from_the_program_entry(monkeypatch):
    import os

    import cli
    from synth.batch import worker_environment

    assert worker_environment(1, cpus=4) == {}
    assert worker_environment(2, cpus=4) == {"LP_NUM_THREADS": "2"}
    assert worker_environment(8, cpus=2) == {"LP_NUM_THREADS": "1"}
    monkeypatch.delenv("LP_NUM_THREADS", raising=False)
    cli.start_batch_worker(max(2, os.cpu_count() or 1))
    assert os.environ["LP_NUM_THREADS"] == "1"
    monkeypatch.setenv("LP_NUM_THREADS", "3")  # the user's own value wins
    cli.start_batch_worker(2)
    assert os.environ["LP_NUM_THREADS"] == "3"


def test_python_api_takes_a_rule_set_for_every_stage(tmp_path):
    from synth.audio import formant_voice
    from synth.pipeline import synthesise

    _copy(tmp_path, "durations.rules", lambda t: t.replace("pause edge      100", "pause edge      400"))
    slow_edges = RuleSet.load(tmp_path)
    shipped = build_timeline(analyse("hej"))
    edited = build_timeline(analyse("hej", rules=slow_edges), rules=slow_edges)
    assert edited.duration_s > shipped.duration_s
    assert len(formant_voice(edited, rules=slow_edges)) > len(formant_voice(shipped))
    result = synthesise("hej", rules=slow_edges)
    assert result.timeline.duration_s == pytest.approx(edited.duration_s)
    print(format_utterance(result.utterance))


# Every rule file is in the RuleSet: a mistake in any of them is one file:line:column line from
# `intraoral rules --rules DIR`, and a valid edit there changes what the command that reads it does.

@pytest.mark.parametrize("name, edit, words", [
    ("contacts.rules", lambda t: t.replace("class front-closure", "class front-closure\n  closure rows 1-9", 1),
     "rows"),
    ("vowel_formants.tsv", lambda t: t.replace("255   2190", "255   2l90", 1), "F2 '2l90'"),
    ("ipa.txt", lambda t: t.replace("unrounded close      back", "unrounded closed     back", 1),
     "height 'closed'"),
    ("notation-arpabet.tsv", lambda t: t.replace("AA\tɑ", "AA\tɑ ɪ", 1), "expected 'label<TAB>IPA'"),
    ("notation-xsampa.tsv", lambda t: t.replace("M\tɯ", "M\tɯ\nM\tu", 1), "'M' is listed twice"),
    ("phonemap-mfa-swedish.tsv", lambda t: t.replace("d̪\td", "d̪\tð", 1), "'ð' is not a Swedish phone"),
], ids=lambda v: v if isinstance(v, str) and "." in v else "")
def test_a_mistake_in_any_rule_file_is_one_line_with_file_line_column(tmp_path, name, edit, words):
    path = _copy(tmp_path, name, edit)
    assert path.read_text(encoding="utf-8") != rule_file(name).read_text(encoding="utf-8")
    done = run_cli("rules", "--rules", str(tmp_path))
    assert done.returncode == 2 and done.stdout == ""
    message = done.stderr.strip()
    assert re.match(rf"intraoral: error: {re.escape(str(path))}:\d+:\d+: ", message), message
    assert words in message and "\n" not in message


def _converted_phones(tmp_path, pho: str, *options: str) -> list[str]:
    import json

    source, target = tmp_path / "in.pho", tmp_path / "out.json"
    source.write_text(pho, encoding="utf-8")
    done = run_cli("convert", str(source), "-o", str(target), *options)
    assert done.returncode == 0, done.stderr
    return [p["phone"] for p in json.loads(target.read_text(encoding="utf-8"))["phones"] if p["phone"] != "_"]


@pytest.mark.parametrize("name, edit, pho, options, shipped, edited", [
    ("notation-arpabet.tsv", lambda t: t.replace("AA\tɑ", "AA\ti", 1), "_ 100\nAA 200\n_ 100\n",
     ("--phone-map", "arpabet"), ["ɑː"], ["iː"]),
    ("notation-xsampa.tsv", lambda t: t.replace("M\tɯ", "M\ty", 1), "_ 100\nM 200\n_ 100\n",
     ("--phone-map", "xsampa"), ["uː"], ["yː"]),
    ("phonemap-mfa-swedish.tsv", lambda t: t.replace("d̪\td", "d̪\tt", 1), "_ 100\nd̪ 80\na 200\n_ 100\n", (),
     ["d", "a"], ["t", "a"]),
    ("ipa.txt", lambda t: t.replace("unrounded close      back", "unrounded close      front", 1),
     "_ 100\nɯ 200\n_ 100\n", (), ["uː"], ["iː"]),
], ids=["arpabet", "xsampa", "mfa-swedish", "ipa"])
def test_edited_phone_label_tables_change_what_a_timing_file_reads_as(tmp_path, name, edit, pho, options,
                                                                      shipped, edited):
    assert _converted_phones(tmp_path, pho, *options) == shipped
    folder = tmp_path / "rules"
    _copy(folder, name, edit)
    assert _converted_phones(tmp_path, pho, *options, "--rules", str(folder)) == edited


def test_edited_contact_classes_change_the_contacts_check(tmp_path):
    """/t/ holds its front closure in every context; ask for a closure at the back of the palate
    instead and the same trajectories fail it."""
    shipped = run_cli("contacts", "--phones", "t", "--rate", "1")
    assert shipped.returncode == 0 and " 0 of " not in shipped.stdout, shipped.stdout
    _copy(tmp_path, "contacts.rules", lambda t: t.replace("class front-closure\n  closure rows 1-2",
                                                          "class front-closure\n  closure rows 7-8", 1))
    edited = run_cli("contacts", "--phones", "t", "--rate", "1", "--rules", str(tmp_path))
    assert edited.returncode == 1, edited.stdout
    assert re.search(r"(?m)^0 of \d+ phone checks hold their class$", edited.stdout), edited.stdout
    assert RuleSet.load(tmp_path).contacts.classes["front-closure"] is not default_rules().contacts.classes[
        "front-closure"]


def test_edited_vowel_formant_table_is_the_one_fit_formants_reads(tmp_path):
    """A rules folder's vowel_formants.tsv is the table: without /iː/ there, fitting /iː/ is refused."""
    from synth.vowel_fit import read_vowel_table

    _copy(tmp_path, "vowel_formants.tsv", lambda t: re.sub(r"(?m)^iː .*\n", "", t).replace("345   2250",
                                                                                           "350   2250"))
    edited = RuleSet.load(tmp_path)
    assert "iː" in read_vowel_table() and "iː" not in read_vowel_table(edited)
    assert read_vowel_table(edited)["eː"].formants_hz[0] == 350.0 != read_vowel_table()["eː"].formants_hz[0]
    done = run_cli("fit", "formants", "--vowels", "iː", "--quick", "--rules", str(tmp_path))
    assert done.returncode == 2 and done.stderr.startswith(
        f"intraoral: error: --vowels: iː not in {tmp_path / 'vowel_formants.tsv'}")   # the folder's table, named
