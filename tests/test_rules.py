"""The rule-file loader: shipped files, contexts and conditions, file:line errors, the tuning API."""

from __future__ import annotations

import difflib
import re
from pathlib import Path

import pytest

from rules import rule_file
from rules.loader import (PHRASE_BOUNDARY, WORD_BOUNDARY, Slot, load_duration_rules, load_lag_rules,
                          load_target_rules, parse_duration_rules, parse_lag_rules, parse_target_rules,
                          phone_features, rewrite_targets, target_table)
from synth.errors import IntraoralError
from synth.phoneset import phone_table
from synth.types import PARAMETERS

BAD = Path(__file__).parent / "data" / "bad_rules"
BAD_FILES = sorted(BAD.glob("*.rules"))
PARSERS = {"targets": parse_target_rules, "durations": parse_duration_rules, "lags": parse_lag_rules}


def expectation(path: Path) -> tuple[str, str]:
    """(line:column, message fragment) from the file's first line ``# expect: L:C: fragment``."""
    match = re.match(r"# expect: (\d+:\d+): (.*)", path.read_text(encoding="utf-8").splitlines()[0])
    assert match, f"{path.name} lacks its '# expect:' line"
    return match.group(1), match.group(2)


def test_there_are_at_least_ten_malformed_rule_files():
    assert len(BAD_FILES) >= 10
    assert {p.name.split("-")[0] for p in BAD_FILES} == set(PARSERS)


@pytest.mark.parametrize("path", BAD_FILES, ids=[p.stem for p in BAD_FILES])
def test_malformed_rule_file_gives_file_line_column_and_what_was_expected(path):
    where, fragment = expectation(path)
    parse = PARSERS[path.name.split("-")[0]]
    with pytest.raises(IntraoralError) as info:
        parse(path, path.read_text(encoding="utf-8"))
    message = str(info.value)
    assert message.startswith(f"{path}:{where}: "), message
    assert fragment in message and "\n" not in message


def test_shipped_rule_files_parse_and_cover_the_phone_set():
    targets, lags, durations = load_target_rules(), load_lag_rules(), load_duration_rules()
    covered = set()
    for block in targets.blocks:
        covered |= set(block.header.selector.phones)
    assert set(phone_table()) <= covered
    assert lags.lags and lags.reaches
    assert set(durations.pauses_ms) == {"phrase", "sentence", "edge"}


def slot(symbol, **kw):
    return Slot(symbol, phone_features(symbol), **kw)


def stream_of(*items):
    """Build a matching stream: strings are phones (stressed), '|' and '||' boundaries."""
    out = [PHRASE_BOUNDARY]
    for item in items:
        out.append(item if item in (WORD_BOUNDARY, PHRASE_BOUNDARY) else slot(item, stress=1))
    return out + [PHRASE_BOUNDARY]


RULES_TEXT = """\
inherent *            100 50
inherent [vowel]      150 60
inherent ɑː           200 90
rule after-short      [consonant short] / [vowel short stressed] _     factor 2
rule before-back      s / _ [back rounded]                             factor 3
rule word-initial     [consonant] / | _                                factor 4
rule phrase-end       * / _ ||                                         factor 4.5
rule unstressed       [vowel] stress=0                                 factor 0.5
pause phrase 100
pause sentence 200
pause edge 0
"""


def test_contexts_features_boundaries_and_conditions_match_as_documented(tmp_path):
    path = tmp_path / "durations.rules"
    rules = parse_duration_rules(path, RULES_TEXT)

    def names(stream, position):
        return {r.ref.name for r in rules.factors_for(stream, position)}

    s = stream_of("a", "k", "|", "s", "ʊ")
    assert names(s, 2) == {"after-short"}                  # k after stressed short a
    assert names(s, 4) == {"before-back", "word-initial"}  # s before ʊ, first in its word
    assert names(s, 5) == {"phrase-end"}                   # ʊ before the phrase end
    assert names(stream_of("ɑː", "k"), 2) == {"phrase-end"}  # ɑː is long: no after-short
    # a phone element does not reach across a word boundary; '|' in the context does
    assert "after-short" not in names(stream_of("a", "|", "k"), 3)
    assert "before-back" not in names(stream_of("s", "|", "ʊ"), 1)
    across = parse_duration_rules(path, RULES_TEXT + "rule across s / _ | [back rounded] factor 2\n")
    assert "across" in {r.ref.name for r in across.factors_for(stream_of("s", "|", "ʊ"), 1)}
    assert "across" not in {r.ref.name for r in across.factors_for(stream_of("s", "ʊ"), 1)}
    unstressed = [PHRASE_BOUNDARY, slot("a", stress=0), PHRASE_BOUNDARY, slot("a", stress=1)]
    assert names(unstressed, 1) == {"unstressed", "phrase-end"}
    # last matching inherent rule wins: general first, then refinements
    assert rules.inherent_for(stream_of("ɑː"), 1).inherent_ms == 200
    assert rules.inherent_for(stream_of("a"), 1).inherent_ms == 150
    assert rules.inherent_for(stream_of("k"), 1).inherent_ms == 100


def test_long_consonant_matches_its_base_symbol_but_not_the_reverse(tmp_path):
    text = RULES_TEXT + "rule long-k kː factor 3\n"
    rules = parse_duration_rules(tmp_path / "d.rules", text)
    long_names = {r.ref.name for r in rules.factors_for(stream_of("a", "kː"), 2)}
    short_names = {r.ref.name for r in rules.factors_for(stream_of("a", "k"), 2)}
    assert "long-k" in long_names and "long-k" not in short_names


def test_target_table_reports_onset_and_offset_values():
    table = target_table()
    assert table["s"]["TT"][0] > table["s"]["TT"][1]
    jaw, offset = table["a"]["JH"]  # a vowel: one target, no offset (its value is the vowel fit's)
    assert offset is None and 0.0 <= jaw <= 1.0
    assert "TB" not in table["p"]


def test_rewrite_targets_changes_only_the_values_and_keeps_comments(tmp_path):
    original = rule_file("targets.rules").read_text(encoding="utf-8")
    path = tmp_path / "targets.rules"
    path.write_text(original, encoding="utf-8")
    rewrite_targets(path, {"s": {"TT": (0.7, 0.5), "TB": (0.25, None)}, "p": {"TB": (0.1, None)}})
    new = path.read_text(encoding="utf-8")
    table = target_table(path)
    assert table["s"]["TT"] == (0.7, 0.5) and table["s"]["TB"] == (0.25, None) and table["p"]["TB"] == (0.1, None)
    old_lines, new_lines = original.splitlines(), new.splitlines()
    diff = [d for d in difflib.ndiff(old_lines, new_lines) if d[:1] in "+-"]
    removed = [d[2:] for d in diff if d[0] == "-"]
    added = [d[2:] for d in diff if d[0] == "+"]
    # two value lines of [s] changed in place (same parameter, resistance column kept), and [p], which
    # shares 'phone p,b,m', got its own two-line block
    assert len(removed) == 2 and len(added) == 4
    for a in removed:
        b = next(x for x in added if x.split()[0] == a.split()[0] and "resist" in x)
        assert a.index("resist") == b.index("resist")
    assert "phone p " in "\n".join(added) + " "
    assert target_table(path)["b"].get("TB") is None
    # comments survive
    assert [ln for ln in old_lines if ln.lstrip().startswith("#")] == \
           [ln for ln in new_lines if ln.lstrip().startswith("#")]
    # resistances are kept
    assert load_target_rules(path).blocks[0] is not None
    s_block = next(b for b in load_target_rules(path).blocks if b.header.text == "s")
    assert s_block.targets["TT"].resistance == 0.95


def test_rewrite_targets_rejects_bad_values_and_leaves_the_file_untouched(tmp_path):
    path = tmp_path / "targets.rules"
    path.write_text(rule_file("targets.rules").read_text(encoding="utf-8"), encoding="utf-8")
    before = path.read_bytes()
    with pytest.raises(IntraoralError, match="out of range"):
        rewrite_targets(path, {"s": {"TT": (3.0, None)}})
    with pytest.raises(IntraoralError, match="unknown parameter"):
        rewrite_targets(path, {"s": {"XX": (0.1, None)}})
    with pytest.raises(IntraoralError, match="no block 'phone q'"):
        rewrite_targets(path, {"q": {"TT": (0.1, None)}})
    assert path.read_bytes() == before


def test_edited_rule_file_is_reloaded(tmp_path):
    path = tmp_path / "targets.rules"
    path.write_text(rule_file("targets.rules").read_text(encoding="utf-8"), encoding="utf-8")
    jaw = target_table(path)["a"]["JH"][0]
    changed = round(jaw - 0.05 if jaw >= 0.05 else jaw + 0.05, 3)
    rewrite_targets(path, {"a": {"JH": (changed, None)}})
    assert target_table(path)["a"]["JH"] == (changed, None)


def test_every_parameter_name_is_known_to_the_parser(tmp_path):
    lines = ["phone *"] + [f"  {p} 0.1" for p in PARAMETERS]
    rules = parse_target_rules(tmp_path / "t.rules", "\n".join(lines))
    assert set(rules.blocks[0].targets) == set(PARAMETERS)


def test_rapid_rewrites_of_equal_size_are_all_seen(tmp_path):
    path = tmp_path / "targets.rules"
    path.write_text(rule_file("targets.rules").read_text(encoding="utf-8"), encoding="utf-8")
    for value in (0.81, 0.82, 0.83, 0.84):  # same text length each time, written within microseconds
        rewrite_targets(path, {"s": {"TT": (value, 0.6)}})
        assert load_target_rules(path).blocks[0] is not None
        assert target_table(path)["s"]["TT"] == (value, 0.6)
