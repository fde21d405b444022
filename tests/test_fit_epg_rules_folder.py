"""`intraoral fit epg --write --rules DIR` (synth/tuning.py, synth/context_tuning.py): the tuner reads
every rule from DIR (timing, targets, contact classes) and writes DIR/targets.rules only, once, at
the end, atomically; DIR without a targets.rules gets the shipped one with the tuned rows. The shipped
rule files stay byte for byte. Each run uses the cheapest settings (one phone, --quick): seconds."""

from __future__ import annotations

import json

import pytest

from conftest import assert_one_clear_line, rules_folder_copy, run_cli


def _shipped_rule_bytes() -> dict[str, bytes]:
    from rules.ruleset import RULE_FILES, shipped_folder

    return {name: (shipped_folder() / name).read_bytes() for name in RULE_FILES}


def _block_lines(key: str) -> set[int]:
    """The 1-based line numbers of the shipped targets.rules block of ``key``: its own plain block
    ``phone KEY`` or the context block written ``... as KEY`` (header and parameter lines)."""
    from rules.ruleset import default_rules

    blocks = default_rules().targets.blocks
    block = next((b for b in blocks if b.header.is_plain and b.header.selector.kind == "phones"
                  and b.header.selector.phones == frozenset({key})), None) or \
        next(b for b in blocks if b.ref.name == key)
    return {block.ref.line} | {t.ref.line for t in block.targets.values()}


def _changed_lines(before: str, after: str) -> set[int]:
    """1-based numbers of the lines that differ (both texts must have as many lines)."""
    old, new = before.splitlines(), after.splitlines()
    assert len(new) == len(old)
    return {i + 1 for i, (a, b) in enumerate(zip(old, new)) if a != b}


@pytest.fixture
def target_writes(monkeypatch):
    """The paths of every atomic text write of the run (the target file among them)."""
    import synth.atomic

    written = []
    real = synth.atomic.write_text_atomic

    def counting(path, text, encoding="utf-8"):
        written.append(str(path))
        return real(path, text, encoding=encoding)

    monkeypatch.setattr(synth.atomic, "write_text_atomic", counting)
    return written


@pytest.mark.parametrize("with_targets", [False, True], ids=["dir-without-targets", "dir-with-targets"])
def test_fit_epg_vcv_write_changes_only_the_tuned_phones_rows_of_dirs_targets_rules(
        tmp_path, shared_dir, target_writes, with_targets):
    import numpy as np

    from rules.ruleset import RuleSet, shipped_folder
    from synth.tuning import vcv_midpoints

    shipped = _shipped_rule_bytes()
    folder = rules_folder_copy(tmp_path / "rules", with_targets=with_targets)
    others = {p.name: p.read_bytes() for p in folder.iterdir() if p.name != "targets.rules"}
    report = tmp_path / "report.json"
    done = run_cli("fit", "epg", "--phones", "l", "--vowel", "a", "--quick", "--write", "-q", "--rules", str(folder),
                   "-o", str(report))
    assert done.returncode == 0, done.stderr
    assert _shipped_rule_bytes() == shipped
    written = folder / "targets.rules"
    assert f"wrote the tuned targets of l to {written};" in done.stdout
    assert target_writes == [str(written), str(report)]     # the targets once, and never the shipped file
    # 'tuned' is the /ala/ midpoint of the file as written (l's TD lands on a bound: written with
    # 4 decimals, 3e-5 from the value the secant steps held in memory)
    tuned = json.loads(report.read_text(encoding="utf-8"))["phones"][0]["tuned"]
    np.testing.assert_allclose(tuned, vcv_midpoints(["l"], "a", RuleSet.load(folder))[0], atol=1.5e-6)
    start = (shipped_folder() / "targets.rules").read_text(encoding="utf-8")
    changed = _changed_lines(start, written.read_text(encoding="utf-8"))
    assert changed and changed <= _block_lines("l")
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.name != "targets.rules"} == others
    check = run_cli("rules", "--rules", str(folder))
    assert check.returncode == 0, check.stderr


def test_fit_epg_over_contexts_writes_dirs_targets_once_at_the_end_and_the_second_phone_sees_the_first(
        tmp_path, shared_dir, target_writes):
    """Tuned twice in one run, the context block's second search starts where the first one ended
    (the rows are carried in memory, not through the file); the file is written once, with the
    second result, into DIR (which had no targets.rules)."""
    from rules.loader import target_table
    from rules.ruleset import RuleSet, shipped_folder

    shipped = _shipped_rule_bytes()
    folder = rules_folder_copy(tmp_path / "rules", with_targets=False)
    report = tmp_path / "report.json"
    done = run_cli("fit", "epg", "--phones", "d-after-back,d-after-back", "--vowels", "oː", "--quick", "--write",
                   "-q", "--rules", str(folder), "-o", str(report))
    assert done.returncode == 0, done.stderr
    assert _shipped_rule_bytes() == shipped
    written = folder / "targets.rules"
    assert target_writes.count(str(written)) == 1 and all(p in (str(written), str(report)) for p in target_writes)
    first, second = json.loads(report.read_text(encoding="utf-8"))["phones"]
    assert first["tuned"] != first["start"]                  # the first search moved the block
    assert second["start"] == first["tuned"]
    start = (shipped_folder() / "targets.rules").read_text(encoding="utf-8")
    changed = _changed_lines(start, written.read_text(encoding="utf-8"))
    assert changed and changed <= _block_lines("d-after-back")
    block = next(b for b in RuleSet.load(folder).targets.blocks if b.ref.name == "d-after-back")
    assert {name: [t.onset, t.offset if t.offset_given else None] for name, t in block.targets.items()
            if t.onset is not None} == second["tuned"]
    assert "d" in target_table(RuleSet.load(folder))     # the plain /d/ block is still there, as shipped
    assert run_cli("rules", "--rules", str(folder)).returncode == 0


def _broken(folder, name: str, old: str, new: str, column_of: str) -> str:
    """Replace ``old`` by ``new`` in DIR's ``name``; return ``FILE:LINE:COLUMN:`` of ``column_of`` in it."""
    path = folder / name
    text = path.read_text(encoding="utf-8")
    at = text.index(old)
    broken = text[:at] + new + text[at + len(old):]
    path.write_text(broken, encoding="utf-8")
    position = at + new.index(column_of)
    line = broken.count("\n", 0, position) + 1
    column = position - (broken.rfind("\n", 0, position) + 1) + 1
    return f"{path}:{line}:{column}:"


@pytest.mark.parametrize("what", ["missing-folder", "broken-targets", "broken-contacts", "broken-durations",
                                  "destination-is-a-folder"])
@pytest.mark.parametrize("mode", [["--vowel", "a"], ["--vowels", "oː"]], ids=["vcv", "contexts"])
def test_fit_epg_write_refuses_a_bad_rules_folder_in_one_line_and_writes_nothing(tmp_path, shared_dir, what, mode):
    shipped = _shipped_rule_bytes()
    folder = tmp_path / "rules"
    if what == "missing-folder":
        expected = f"{folder}: --rules expects a folder of rule files"
    else:
        rules_folder_copy(folder, with_targets=what != "destination-is-a-folder")
    if what == "broken-targets":
        expected = _broken(folder, "targets.rules", "phone l\n  JH   0.068", "phone l\n  JX   0.068", "JX")
    elif what == "broken-contacts":
        expected = _broken(folder, "contacts.rules", "closure rows 1-2", "closure rows 1-9", "1-9")
    elif what == "broken-durations":
        expected = _broken(folder, "durations.rules", "inherent [vowel long]", "inherant [vowel long]", "inherant")
    elif what == "destination-is-a-folder":
        (folder / "targets.rules").mkdir()
        expected = f"{folder / 'targets.rules'}: is a folder"
    before = sorted((p.name, p.read_bytes() if p.is_file() else None) for p in folder.iterdir()) \
        if folder.exists() else None
    result = run_cli("fit", "epg", "--phones", "l", *mode, "--quick", "--write", "--rules", str(folder))
    assert_one_clear_line(result, expected)
    assert _shipped_rule_bytes() == shipped
    after = sorted((p.name, p.read_bytes() if p.is_file() else None) for p in folder.iterdir()) \
        if folder.exists() else None
    assert after == before


def test_fit_epg_judges_the_contact_class_of_dirs_contacts_rules(tmp_path, shared_dir):
    """DIR gives /l/ the velar class: the /ala/ start that keeps the shipped lateral class fails it;
    and a phone without a natural pattern (/m/) may be tuned by a class DIR gives it."""
    def before_class_ok(*rules_args):
        report = tmp_path / "report.json"
        done = run_cli("fit", "epg", "--phones", "l", "--vowel", "a", "--quick", "--no-seek", "-q",
                       *rules_args, "-o", str(report))
        assert done.returncode == 0, done.stderr
        return json.loads(report.read_text(encoding="utf-8"))["phones"][0]["before"]["class_ok"]

    folder = rules_folder_copy(tmp_path / "rules")
    contacts = folder / "contacts.rules"
    text = contacts.read_text(encoding="utf-8")
    text = text.replace("phone l              class lateral                at 0.5",
                        "phone l              class velar-closure          at 0.5\n"
                        "phone m              class open                   at 0.5")
    contacts.write_text(text, encoding="utf-8")
    assert before_class_ok() is True
    assert before_class_ok("--rules", str(folder)) is False
    refused = run_cli("fit", "epg", "--phones", "m", "--vowel", "a", "--quick")
    assert refused.returncode == 2 and "no reference pattern for m" in refused.stderr
    done = run_cli("fit", "epg", "--phones", "m", "--vowel", "a", "--quick", "-q", "--rules", str(folder))
    assert done.returncode == 0, done.stderr
    assert any(line.startswith("m ") for line in done.stdout.splitlines())


def test_a_context_problem_of_a_rules_folder_starts_from_its_targets_without_being_handed_them(tmp_path):
    """``build_problem(rule_set=DIR's rules)`` alone takes /t/'s targets and base frames from DIR (it
    used to read the shipped targets.rules unless ``targets`` was given too)."""
    from rules.ruleset import RuleSet
    from synth.context_tuning import build_problem
    from synth.contacts import context_battery

    folder = rules_folder_copy(tmp_path / "rules")
    path = folder / "targets.rules"
    path.write_text(path.read_text(encoding="utf-8").replace("phone t\n  JH   0.235", "phone t\n  JH   0.135"),
                    encoding="utf-8")
    rules = RuleSet.load(folder)
    contexts = context_battery(consonants=("t",), vowels=("ɑː",), asymmetric=(), words=())
    problem = build_problem("t", contexts=contexts, rates=(1.0,), rule_set=rules)
    handed = build_problem("t", contexts=contexts, rates=(1.0,), rule_set=rules, targets=rules.targets)
    shipped = build_problem("t", contexts=contexts, rates=(1.0,))
    assert problem.targets["JH"][0] == 0.135 and shipped.targets["JH"][0] == 0.235
    assert (problem.base == handed.base).all() and not (problem.base == shipped.base).all()


def test_ctrl_c_before_the_last_phone_of_a_fit_epg_write_leaves_dir_as_it_was(tmp_path, shared_dir, monkeypatch):
    """Interrupted when the second phone's search starts, after the first one (d-after-back) was
    tuned and moved: nothing of the run reaches DIR (the file used to be rewritten after each phone)."""
    import synth.context_tuning

    shipped = _shipped_rule_bytes()
    folder = rules_folder_copy(tmp_path / "rules")
    before = sorted((p.name, p.read_bytes()) for p in folder.iterdir())
    started = []
    real_build_problem = synth.context_tuning.build_problem

    def interrupted_at_the_second_phone(phone, **options):
        started.append(phone)
        if phone == "r":
            raise KeyboardInterrupt
        return real_build_problem(phone, **options)

    monkeypatch.setattr(synth.context_tuning, "build_problem", interrupted_at_the_second_phone)
    result = run_cli("fit", "epg", "--phones", "d-after-back,r", "--vowels", "oː", "--quick", "--write", "-q",
                     "--rules", str(folder))
    assert result.returncode == 130 and "Traceback" not in result.stderr
    assert started[0] == "d-after-back" and started[-1] == "r"      # the first phone was tuned and checked
    assert sorted((p.name, p.read_bytes()) for p in folder.iterdir()) == before
    assert _shipped_rule_bytes() == shipped


def test_a_written_row_whose_value_did_not_move_keeps_its_text(tmp_path):
    """/k/'s ``JH   0.710`` stays as written when the tuner hands back 0.71 (it used to become ``0.71``,
    a line of the diff that changed nothing); a moved value is rewritten on its own line only."""
    from rules.loader import target_table, write_tuned_targets
    from rules.ruleset import RuleSet

    folder = rules_folder_copy(tmp_path / "rules")
    before = (folder / "targets.rules").read_text(encoding="utf-8")
    rules = RuleSet.load(folder)
    unmoved = target_table(rules)["k"]
    assert "  JH   0.710" in before and unmoved["JH"] == (0.71, None)
    write_tuned_targets({"k": dict(unmoved)}, rules)
    assert (folder / "targets.rules").read_text(encoding="utf-8") == before
    write_tuned_targets({"k": dict(unmoved, TB=(0.2, None))}, rules)
    after = (folder / "targets.rules").read_text(encoding="utf-8")
    changed = _changed_lines(before, after)
    assert len(changed) == 1 and "TB   0.2" in after.splitlines()[changed.pop() - 1]
