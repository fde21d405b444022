"""The Swedish front end: the issue's done-when checks through the CLI, formats, lexicon, rules."""

from __future__ import annotations

import json

import pytest

import lexicon
from synth import phoneset
from synth.frontend import analyse, format_utterance
from synth.normalise import cardinal, normalise, read_number, year
from synth.syllabify import format_word, has_quantity, parse_notation
from synth.types import Utterance
from tests.conftest import run_cli


def phonemes_json(text: str) -> dict:
    result = run_cli("phonemes", "--format", "json", text)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def phones_of(word: dict) -> list[str]:
    return [p for s in word["syllables"] for p in s["phones"]]


# --------------------------------------------------------------------------------------------------
# The done-when checks, through the CLI


def test_sj_sound_starts_all_three_words_and_sju_has_long_u():
    data = phonemes_json("Sju sjösjuka sjömän")
    assert [w["text"] for w in data["words"]] == ["sju", "sjösjuka", "sjömän"]
    for word in data["words"]:
        assert phones_of(word)[0] == "ɧ", word
    assert "ʉː" in phones_of(data["words"][0])


def test_retroflexes_in_barn_fors_korthet():
    data = phonemes_json("Barn, fors och korthet")
    phones = [p for w in data["words"] for p in phones_of(w)]
    bases = {phoneset.base_symbol(p) for p in phones}
    assert {"ɳ", "ʂ", "ʈ"} <= bases
    assert "r" not in bases
    assert data["phrases"] == [[0, 1], [1, 4]]  # the comma is a phrase break


def test_tj_sound_three_times():
    data = phonemes_json("Tjugo kjolar i kyrkan")
    phones = [p for w in data["words"] for p in phones_of(w)]
    assert phones.count("ɕ") == 3
    assert [phones_of(w)[0] for w in data["words"] if w["text"] != "i"] == ["ɕ", "ɕ", "ɕ"]


def test_accent_2_on_flicka_and_accent_1_on_handen():
    data = phonemes_json("flicka handen")
    accents = {w["text"]: w["accent"] for w in data["words"]}
    assert accents == {"flicka": 2, "handen": 1}
    flicka = data["words"][0]
    assert flicka["syllables"] == [{"stress": 1, "phones": ["f", "l", "ɪ", "kː"]},
                                   {"stress": 0, "phones": ["a"]}]


def test_text_format_one_line_per_phrase_with_marks():
    result = run_cli("phonemes", "Sju sjösjuka sjömän på ett skepp. Flicka, handen!")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines == ["ˈɧʉː ²ˈɧøː.ˌɧʉː.ka ²ˈɧøː.ˌmɛnː poː ɛt ˈɧɛpː", "²ˈflɪkː.a", "ˈhanː.dən"]


def test_text_file_stdin_and_output_file(tmp_path):
    source = tmp_path / "in.txt"
    source.write_text("tack för maten\n", encoding="utf-8")
    out = tmp_path / "out.json"
    result = run_cli("phonemes", "--text-file", str(source), "--format", "json", "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert [w["text"] for w in json.loads(out.read_text(encoding="utf-8"))["words"]] == ["tack", "för", "maten"]
    piped = run_cli("phonemes", "-", input="hej")
    assert piped.stdout == "ˈhɛjː\n"


# --------------------------------------------------------------------------------------------------
# Utterance invariants


SENTENCES = [
    "Det regnar i Stockholm, sa Olov.",
    "Computer och weekend är lånord; design också.",
    "Hjärtat slog fort när stjärnorna syntes över skogen.",
    "År 1987 kostade en kopp kaffe 3,50 kr, t.ex. på stationen.",
    "Barnslig kärlek, förstår du? Ja!",
]


@pytest.mark.parametrize("text", SENTENCES, ids=range(len(SENTENCES)))
def test_every_phone_is_in_the_set_and_quantity_holds(text):
    u = analyse(text)
    assert u.words
    assert u.phrases[0][0] == 0 and u.phrases[-1][1] == len(u.words)
    for (a, b), (c, d) in zip(u.phrases, u.phrases[1:]):
        assert b == c and a < b
    for word in u.words:
        assert word.syllables, word.text
        primaries = [s for s in word.syllables if s.stress == 1]
        assert len(primaries) <= 1
        assert (word.accent is None) == (not primaries), word
        for syllable in word.syllables:
            assert sum(phoneset.is_vowel(p) for p in syllable.phones) == 1, (word.text, syllable)
            for phone in syllable.phones:
                assert phoneset.is_phone(phone), (word.text, phone)
            if syllable.stress:
                assert has_quantity(syllable), (word.text, syllable)
        if word.accent == 2:
            assert word.syllables[-1].stress != 1


def test_utterance_json_round_trip_and_determinism():
    u = analyse(SENTENCES[3])
    again = Utterance.from_json(u.to_json())
    assert again.to_dict() == u.to_dict()
    assert analyse(SENTENCES[3]).to_json() == u.to_json()
    assert format_utterance(again) == format_utterance(u)


def test_spans_point_into_the_text():
    text = "Flickan såg 20 båtar."
    u = analyse(text)
    by_text = {w.text: w.span for w in u.words}
    assert text[slice(*by_text["flickan"])] == "Flickan"
    assert text[slice(*by_text["tjugo"])] == "20"


def test_english_switch_is_mapped_to_swedish_phones():
    u = analyse("computer")
    word = u.words[0]
    assert word.source == "espeak-en"
    assert all(phoneset.is_phone(p) for p in word.phones)
    assert word.accent in (1, 2)


def test_connected_speech_retroflexion_across_words():
    u = analyse("för sent")
    assert u.words[0].phones == ["f", "œː"]
    assert u.words[1].phones[0] == "ʂ"
    # not across a phrase break
    u = analyse("för, sent")
    assert u.words[0].phones[-1] == "r" and u.words[1].phones[0] == "s"


def test_espeak_words_get_repaired_rt_and_sx():
    # words not in the lexicon: espeak-ng gives 'k ˈɔ t' style output and sx
    for word in ("morfar", "kortaste", "sjukdom", "skjortor"):
        assert word not in lexicon.project_lexicon()
    u = analyse("kortaste skjortor sjukdom")
    assert u.words[0].phones[:3] == ["k", "ɔ", "ʈː"]
    assert u.words[1].phones[0] == "ɧ"
    assert u.words[2].phones[0] == "ɧ"
    assert all(w.source == "espeak" for w in u.words)


# --------------------------------------------------------------------------------------------------
# Normalisation


@pytest.mark.parametrize("number, words", [
    (0, ["noll"]), (7, ["sju"]), (20, ["tjugo"]), (21, ["tjugo", "ett"]), (100, ["hundra"]),
    (123, ["hundra", "tjugo", "tre"]), (2000, ["två", "tusen"]), (1000, ["tusen"]),
    (1_000_000, ["en", "miljon"]), (3_000_005, ["tre", "miljoner", "fem"]),
])
def test_cardinals(number, words):
    assert cardinal(number) == words


def test_years_decimals_and_groups():
    assert year(1987) == ["nitton", "hundra", "åttio", "sju"]
    assert read_number("1987") == ["nitton", "hundra", "åttio", "sju"]
    assert read_number("2024") == ["två", "tusen", "tjugo", "fyra"]
    assert read_number("3,14") == ["tre", "komma", "fjorton"]
    assert read_number("0,05") == ["noll", "komma", "noll", "fem"]
    assert read_number("10 000") == ["tio", "tusen"]
    assert read_number("007") == ["noll", "noll", "sju"]


def words_of(text: str) -> list[list[str]]:
    known = lexicon.project_lexicon()
    return [[t.text for t in phrase] for phrase in normalise(text, known=known.__contains__)]


def test_abbreviations_times_ordinals_and_symbols():
    assert words_of("t.ex. bl.a. kl. 14:30") == [["till", "exempel", "bland", "annat", "klockan", "fjorton", "trettio"]]
    assert words_of("den 3:e maj") == [["den", "tredje", "maj"]]
    assert words_of("kl. 21.15") == [["klockan", "tjugo", "ett", "femton"]]
    assert words_of("25% & -5") == [["tjugo", "fem", "procent", "och", "minus", "fem"]]
    assert words_of("1990-talet") == [["nitton", "hundra", "nittio", "talet"]]


def test_punctuation_and_casing():
    assert words_of("Hej! Vad heter DU? Jag - Olov (alltså).") == [
        ["hej"], ["vad", "heter", "du"], ["jag"], ["olov"], ["alltså"]]
    assert words_of("«Hej» sa hon") == [["hej", "sa", "hon"]]
    assert words_of("Rubrik\n \nHej du\noch du") == [["rubrik"], ["hej", "du", "och", "du"]]  # blank line


def test_short_capitals_are_spelt_out():
    u = analyse("SVT")
    assert [w.text for w in u.words] == ["s", "v", "t"]
    assert format_utterance(u) == "ˈɛsː ˈveː ˈteː\n"


# --------------------------------------------------------------------------------------------------
# Lexicon and notation


def test_project_lexicon_is_large_and_valid():
    entries = lexicon.project_lexicon()
    assert len(entries) >= 300
    for word in ("mat", "vit", "tak", "tack", "hej", "sju", "sjösjuka", "sjömän", "barn", "fors", "och",
                 "korthet", "tjugo", "kjolar", "i", "kyrkan", "flicka", "handen", "tatt", "sass", "kack",
                 "skepp", "på", "ett"):
        assert word in entries, word


def test_notation_round_trip_and_checks():
    syllables, accent = parse_notation("²ˈflɪkː.a")
    assert accent == 2 and [s.stress for s in syllables] == [1, 0]
    assert format_word(syllables, accent) == "²ˈflɪkː.a"
    assert parse_notation("ɔk")[1] is None
    with pytest.raises(ValueError, match="neither a long vowel nor a long consonant"):
        parse_notation("ˈtak")
    with pytest.raises(ValueError, match="needs a syllable after"):
        parse_notation("²ˈtɑːk")


def test_user_lexicon_overrides_and_is_used_by_the_cli(tmp_path):
    user = tmp_path / "mine.tsv"
    user.write_text("# my words\nflicka\tˈflɪkː.a   # accent 1 here\nzyxel  ²ˈsʏkː.səl\n", encoding="utf-8")
    result = run_cli("phonemes", "--lexicon", str(user), "--format", "json", "flicka zyxel")
    assert result.returncode == 0, result.stderr
    words = json.loads(result.stdout)["words"]
    assert [(w["accent"], w["source"]) for w in words] == [(1, "user"), (2, "user")]


def test_cli_json_equals_the_python_api():
    text = "Det regnar i Stockholm, sa Olov."
    assert phonemes_json(text) == analyse(text).to_dict()


def test_readme_front_end_example_is_what_the_cli_prints():
    from pathlib import Path
    import shlex

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Front end", 1)[1].split("\n## ", 1)[0]
    block = section.split("```sh\n", 1)[1].split("```", 1)[0].splitlines()
    command, expected = block[0], block[1:]
    assert command.startswith("$ intraoral phonemes ")
    args = shlex.split(command[len("$ intraoral "):])
    result = run_cli(*args)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == expected


def test_unknown_compounds_of_lexicon_words():
    for word in ("dagbok", "framtid", "hemland"):
        assert word not in lexicon.project_lexicon()
    u = analyse("dagbok framtid hemland bilden")
    assert format_utterance(u) == "²ˈdɑːɡ.ˌbuːk ²ˈframː.ˌtiːd ²ˈhɛmː.ˌlanːd ˈbɪlː.dən\n"
    assert [w.source for w in u.words] == ["compound", "compound", "compound", "inflected"]  # bild+en, not bil+den


def test_random_latin_letter_words_all_get_valid_pronunciations():
    """2000 random 'words' of Latin letters (with diacritics): espeak-ng's every output maps into the
    phone set, and each word comes out with valid syllables, stress, quantity and accent."""
    import random

    rng = random.Random(11)
    letters = "abcdefghijklmnopqrstuvwxyzåäöéèüñçøæßàáíóúâêîôûëïœãõ"
    words = ["".join(rng.choice(letters) for _ in range(rng.randint(1, 9))) for _ in range(2000)]
    u = analyse(" ".join(words))
    assert len(u.words) >= 2000
    for word in u.words:
        primaries = [s for s in word.syllables if s.stress == 1]
        assert word.syllables and len(primaries) <= 1
        assert (word.accent is None) == (not primaries)
        for syllable in word.syllables:
            assert sum(phoneset.is_vowel(p) for p in syllable.phones) == 1
            assert all(phoneset.is_phone(p) for p in syllable.phones)
            assert not syllable.stress or has_quantity(syllable)


@pytest.mark.parametrize("word, expected", [
    ("natur", "na.ˈtʉːr"),            # [final-stress] of rules/stress.txt: espeak-ng stresses na-
    ("sprungit", "²ˈsprɵŋː.ɪt"),      # [short-suffixes]: espeak-ng's long iː in -it is shortened
    ("hörn", "ˈhœːɳ"),                # long vowel before a fused ɳ keeps the lowered quality
    ("skjuta", "²ˈɧʉː.ta"),           # [spelling-initial] skj: espeak-ng says ɕ
    ("kortaste", "²ˈkɔʈː.a.stə"),     # r restored before t from the spelling, then fused
    ("projekt", "prʊ.ˈɧɛkːt"),        # [pretonic-o]
], ids=lambda v: v if v.isalpha() else "")
def test_repair_rules_on_words_outside_the_lexicon(word, expected):
    assert word not in lexicon.project_lexicon()
    u = analyse(word)
    assert u.words[0].source == "espeak"
    assert format_word(u.words[0].syllables, u.words[0].accent) == expected


def test_later_user_lexicon_wins(tmp_path):
    first, second = tmp_path / "a.tsv", tmp_path / "b.tsv"
    first.write_text("flicka ˈflɪkː.a\n", encoding="utf-8")
    second.write_text("flicka ²ˈfliː.ka\n", encoding="utf-8")
    assert format_utterance(analyse("flicka", user_lexicons=[first, second])) == "²ˈfliː.ka\n"
    assert format_utterance(analyse("flicka", user_lexicons=[second, first])) == "ˈflɪkː.a\n"
    assert format_utterance(analyse("flicka")) == "²ˈflɪkː.a\n"


def test_inflected_forms_of_lexicon_words():
    """rules/inflection.txt: lexicon word + ending, syllabified again, with the ending's accent."""
    for word in ("borden", "gatorna", "hundens", "kortare"):
        assert word not in lexicon.project_lexicon()
    u = analyse("borden gatorna hundens kortare")
    assert format_utterance(u) == "ˈbuː.ɖən ²ˈɡɑː.tʊ.ɳa ˈhɵnː.dəns ²ˈkɔʈː.a.rə\n"
    assert {w.source for w in u.words} == {"inflected"}


def test_compounds_with_one_part_from_espeak():
    """A known first part (skol- from skola) + a part only espeak-ng knows is still a compound;
    suffixes and impossible initial clusters do not make a split (sju+kdom, barn+slig)."""
    for word in ("skolväska", "bokhandel", "sjukdom", "barnslig"):
        assert word not in lexicon.project_lexicon()
    u = analyse("skolväska bokhandel sjukdom barnslig")
    texts = format_utterance(u).split()
    assert texts[:2] == ["²ˈskuːl.ˌvɛsː.ka", "²ˈbuːk.ˌhanː.dəl"]
    assert [w.source for w in u.words] == ["compound", "compound", "espeak", "espeak"]
    assert u.words[2].phones[:3] == ["ɧ", "ʉː", "k"]


def test_cli_json_names_inflected_and_compound_sources():
    """`intraoral phonemes --format json` reports where each pronunciation came from (README)."""
    result = run_cli("phonemes", "--format", "json", "Borden i skolväskan, studenten.")
    assert result.returncode == 0, result.stderr
    words = {w["text"]: w for w in json.loads(result.stdout)["words"]}
    assert words["borden"]["source"] == "inflected" and words["borden"]["accent"] == 1
    assert words["skolväskan"]["source"] == "compound" and words["skolväskan"]["accent"] == 2
    assert [s["stress"] for s in words["skolväskan"]["syllables"]] == [1, 2, 0]
    assert [s["stress"] for s in words["studenten"]["syllables"]] == [0, 1, 0]  # the loan keeps -ent's stress
