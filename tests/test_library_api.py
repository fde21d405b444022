"""The library's plain interface: the tuner returns a report and prints nothing, one function
checks every command's input combination, one builder makes the context duration and target rules
see."""

from __future__ import annotations

import pytest

from synth.errors import IntraoralError
from synth.frontend import analyse
from synth.pipeline import check_inputs
from synth.slots import timeline_slots, utterance_slots
from synth.timing import build_timeline


def test_tune_epg_returns_its_report_and_prints_nothing(shared_dir, capsys):
    from synth.tuning import TuningReport, tune_epg

    heard = []
    report = tune_epg(["t"], vowel="a", quick=True, progress=heard.append)
    assert isinstance(report, TuningReport)
    assert capsys.readouterr() == ("", "")
    assert heard == ["tuning /t/ in /ata/ ..."]
    assert report.text.startswith("EPG tuning: before") and "\nt " in report.text
    (row,) = report.data["phones"]
    assert row["phone"] == "t" and len(row["tuned"]) == len(report.data["parameters"])
    with pytest.raises(IntraoralError, match="--no-classes and --no-seek belong to the one-/VCV/ search"):
        tune_epg(["t"], keep_classes=False)


@pytest.mark.parametrize("given, words", [
    (dict(text=True, timing="t.json"), "give either TEXT or --timing FILE, not both"),
    (dict(text=True, trajectories="t.csv"), "give either TEXT or --trajectories FILE, not both"),
    (dict(text=True, timing="t.json", trajectories="t.csv"), "not several"),
    (dict(text=False), "no input: pass TEXT, '-', --text-file FILE, --timing FILE or --trajectories FILE"),
    (dict(text=False, accepts=("text", "timing")), "no input: pass TEXT, '-', --text-file FILE or --timing FILE"),
    (dict(text=True, audio="a.wav"), "--audio needs --timing FILE"),
    (dict(text=False, timing="t.json", rate=2.0), "--rate applies to TEXT; with --timing FILE"),
    (dict(text=False, trajectories="t.csv", rate=0.5), "--rate applies to TEXT; with --trajectories FILE"),
    (dict(text=True, rate=0.0), "rate 0.0: expected a speaking rate between 0.2 and 5"),
    (dict(text=False, timing="t.json", voice="espeak"), "--voice espeak applies to TEXT"),
    (dict(text=False, timing="t.json", voice="formant", file_voices=("articulatory",)), "--voice formant"),
    (dict(text=False, trajectories="t.csv", accepts=("text", "timing")), "this command takes TEXT or --timing"),
])
def test_one_check_refuses_every_conflicting_input_combination(given, words):
    with pytest.raises(IntraoralError) as caught:
        check_inputs(**given)
    assert words in str(caught.value)


def test_the_one_check_names_the_input_it_accepted():
    assert check_inputs(text=True, rate=2.0) == "text"
    assert check_inputs(text=False, timing="t.json", audio="a.wav", voice="articulatory") == "timing"
    assert check_inputs(text=False, trajectories="t.csv") == "trajectories"


@pytest.mark.parametrize("text", ["Sju sjösjuka sjömän på ett skepp.", "Hej, hur mår du? Bra, tack!",
                                  "flicka handen, barn fors och korthet"])
def test_durations_and_targets_see_the_same_context_for_the_same_phones(text):
    """The utterance's stream (duration rules) and its timeline's (target rules, contact checks)
    hold equal slots for every phone, in the same order with the same boundaries around them."""
    utterance = analyse(text)
    timeline = build_timeline(utterance)
    from_utterance, where_u = utterance_slots(utterance)
    from_timeline, where_t = timeline_slots(timeline)
    spoken = [k for k, p in enumerate(timeline.phones) if p.phone != "_"]
    assert [from_utterance[i] for i, _, _ in where_u] == [from_timeline[where_t[k]] for k in spoken]
    assert [(w, s) for _, w, s in where_u] == [(timeline.phones[k].word, timeline.phones[k].syllable) for k in spoken]

    def shape(stream):  # the tokens between phones: word boundaries and phrase breaks
        return ["|" if t == "|" else "/" if t == "||" or t.symbol == "_" else "p" for t in stream]

    def collapse(tokens):
        out = []
        for t in tokens:
            if not (out and t == "/" and out[-1] == "/"):
                out.append(t)
        return out

    assert collapse(shape(from_utterance)) == collapse(shape(from_timeline))
