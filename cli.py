"""The ``intraoral`` command line: argument parsing and error reporting only, no logic.

Every subcommand calls one function of the Python API. Bad input raises ``IntraoralError``, printed
as one line on stderr with exit status 2; any other exception is an internal fault (exit status 1).
``--debug`` shows the traceback.
"""

from __future__ import annotations

import os

# Before NumPy is imported: one OpenBLAS thread. The products here are small (frames x 6 @ 6 x 1260)
# and the CPUs are busy with llvmpipe and the encoder; OpenBLAS's own threads only spin against
# them (a 500-frame deformation: 12.9 ms of CPU with its threads, 0.3 ms with one, 2 busy cores).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import traceback  # noqa: E402
from pathlib import Path  # noqa: E402

from synth.errors import EnvironmentFailure, IntraoralError, UsageError  # noqa: E402
from synth.limits import MAX_TEXT_BYTES, check_text_size, plain_float, read_text_stream  # noqa: E402
from synth.process import write_stdout  # noqa: E402

DEMO_TEXT = "Sju sjösjuka sjömän på ett skepp"


# --------------------------------------------------------------------------------------------------
# Shared argument helpers


def add_text_arguments(parser: argparse.ArgumentParser, required: bool = True) -> None:
    """TEXT positional (``-`` reads stdin) or ``--text-file FILE``."""
    parser.add_argument("text", nargs="?", help="Swedish text; '-' reads standard input")
    parser.add_argument("--text-file", metavar="FILE", help="read the text from FILE (UTF-8)")
    parser.add_argument("--lexicon", metavar="FILE", action="append", default=[],
                        help="user lexicon file (see README); may be given more than once")
    parser.set_defaults(_text_required=required)


def read_text_argument(args: argparse.Namespace) -> str | None:
    """The text given by TEXT, ``-`` or ``--text-file``; ``None`` when neither was given."""
    if args.text is not None and args.text_file is not None:
        raise IntraoralError("give either TEXT or --text-file, not both")
    if args.text_file is not None:
        from synth.textfile import decode_text

        path = Path(args.text_file)
        try:
            with open(path, "rb") as handle:
                data = read_text_stream(handle, str(path))  # stops at the limit (/dev/zero too)
        except OSError as exc:
            raise IntraoralError(f"{path}: cannot read text file: {exc.strerror}") from None
        return decode_text(data, path)  # UTF-8 (BOM optional) or UTF-16 with BOM (Windows "Unicode")
    if args.text == "-":
        from synth.textfile import decode_text

        binary = getattr(sys.stdin, "buffer", None)
        if binary is None:  # a text stream put in place by a caller (tests)
            return check_text_size(sys.stdin.read(MAX_TEXT_BYTES + 1), "standard input")
        try:
            return decode_text(read_text_stream(binary, "standard input"), "standard input")
        except OSError as exc:
            raise EnvironmentFailure(f"standard input: cannot read: {exc.strerror or exc}") from None
    if args.text is None and getattr(args, "_text_required", True):
        raise IntraoralError("no text given: pass TEXT, '-' for standard input, or --text-file FILE")
    return None if args.text is None else check_text_size(args.text)


def finite_number(text: str) -> float:
    """An option's number: ASCII digits, finite (``float`` alone takes 'inf', 'nan', '1_0', '١')."""
    try:
        return plain_float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}") from None


def ascii_integer(text: str) -> int:
    """An option's whole number in ASCII digits."""
    if not re.fullmatch(r"[+-]?[0-9]+", text.strip()) or len(text) > 18:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(text)


def common_options() -> argparse.ArgumentParser:
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks for errors")
    parent.add_argument("--quiet", "-q", action="store_true", default=argparse.SUPPRESS,
                        help="print nothing but errors (no progress bar)")
    return parent


def info(args: argparse.Namespace, message: str) -> None:
    """Print a progress/info message on stderr unless ``--quiet`` (queued warnings first)."""
    _flush_warnings()
    if not getattr(args, "quiet", False):
        print(message, file=sys.stderr)


# --------------------------------------------------------------------------------------------------
# Front end: phonemes, demo


def register_frontend(sub, parent) -> None:
    p = sub.add_parser("phonemes", parents=[parent], help="Swedish text -> syllabified phones with stress and accent")
    add_text_arguments(p)
    p.add_argument("--format", choices=("text", "json"), default="text")
    p.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of standard output")
    add_rules_argument(p)
    p.set_defaults(run=run_phonemes)


def run_phonemes(args) -> int:
    """Text with no words (empty, blank, only punctuation) is bad input: one line, exit status 2."""
    from synth.frontend import analyse, format_utterance

    utterance = analyse(read_text_argument(args), user_lexicons=args.lexicon, rules=rule_set(args))
    text = utterance_json_lines(utterance) if args.format == "json" else format_utterance(utterance)
    emit(args, text)
    return 0


def utterance_json_lines(utterance) -> str:
    """``Utterance.to_dict()`` as JSON with one word per line: readable, and fast for long texts
    (the indenting encoder of the json module is pure Python and slow on a 1 MB text)."""
    import json

    data = utterance.to_dict()

    def dump(value) -> str:
        return json.dumps(value, ensure_ascii=False)

    words = ",\n".join("  " + dump(w) for w in data["words"])
    return (f'{{"text": {dump(data["text"])},\n "words": [\n{words}\n ],\n'
            f' "phrases": {dump(data["phrases"])}}}\n')


def emit(args, text: str) -> None:
    """Write ``text`` to ``--output`` atomically, or to standard output (also for ``-o -``)."""
    if getattr(args, "output", None) and args.output != "-":
        from synth.atomic import write_text_atomic

        write_text_atomic(args.output, text)
    else:
        write_stdout(text)


# --------------------------------------------------------------------------------------------------
# Timing and trajectories: timeline, trajectories, plot


def add_rules_argument(parser: argparse.ArgumentParser) -> None:
    """``--rules DIR``: a folder whose rule files replace the shipped ones (see rules/README.md)."""
    parser.add_argument("--rules", metavar="DIR", help="folder of rule files; each one found there (front end, "
                        "durations, targets, lags, formants, articulators, contact classes, vowel formants, "
                        "phone-label tables) replaces the shipped one")


def rule_set(args):
    """The :class:`rules.ruleset.RuleSet` of ``--rules DIR`` (the shipped rules without it), read
    once per command."""
    found = getattr(args, "rule_set", None)
    if found is None:
        from rules.ruleset import RuleSet, default_rules

        folder = getattr(args, "rules", None)
        found = RuleSet.load(folder) if folder else default_rules()
        args.rule_set = found
    return found


def add_phone_label_arguments(p) -> None:
    """``--phone-map`` and ``--strict-phones`` for every command that reads a timing file."""
    p.add_argument("--phone-map", metavar="FILE", default=None,
                   help="labels of another phone set -> Swedish phones: a TSV file (label, tab, phone(s)), or "
                        "arpabet, xsampa, mfa-swedish (default: Swedish IPA/SAMPA, MFA Swedish and ARPABET "
                        "are recognised; other IPA goes to the nearest Swedish phone with one warning)")
    p.add_argument("--strict-phones", action="store_true",
                   help="refuse phone labels outside the Swedish set instead of mapping them to the nearest")


def read_timing(args, path):
    """The Timeline of a timing file with the command's ``--phone-map`` and ``--strict-phones``."""
    from synth.formats import read_timeline

    return read_timeline(path, phone_map=getattr(args, "phone_map", None),
                         strict_phones=getattr(args, "strict_phones", False), rules=rule_set(args))


def register_timing(sub, parent) -> None:
    def rate_and_rules(p):
        p.add_argument("--rate", type=finite_number, default=1.0, help="speaking rate factor (2 = twice as fast)")
        add_rules_argument(p)

    p = sub.add_parser("timeline", parents=[parent], help="Swedish text -> timed phones, syllables and words")
    add_text_arguments(p)
    p.add_argument("--format", choices=("json", "textgrid", "textgrid-short", "pho"), default="json")
    p.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of standard output")
    p.add_argument("--explain", action="store_true",
                   help="print each phone's duration with the rules that made it instead of the timeline")
    rate_and_rules(p)
    p.set_defaults(run=run_timeline)

    p = sub.add_parser("trajectories", parents=[parent],
                       help="text or a timing file -> articulatory trajectories JH TB TD TT TA TW at 100 Hz")
    add_text_arguments(p, required=False)
    p.add_argument("--timing", metavar="FILE", help="phone timing (.json, .TextGrid, .pho) instead of text")
    add_phone_label_arguments(p)
    p.add_argument("-o", "--output", metavar="FILE", help="FILE.csv, .json or .npz (default: CSV on standard output)")
    p.add_argument("--explain", action="store_true",
                   help="print every target knot (phone, parameter, time, value, rule) instead of the frames")
    rate_and_rules(p)
    p.set_defaults(run=run_trajectories)

    p = sub.add_parser("plot", parents=[parent], help="plot trajectories, one panel per parameter (PNG)")
    add_text_arguments(p, required=False)
    p.add_argument("--trajectories", metavar="FILE", help="trajectories (.csv, .json, .npz) instead of text")
    p.add_argument("--timing", metavar="FILE",
                   help="phone timing to label the time axis (a .csv trajectory file carries none)")
    add_phone_label_arguments(p)
    p.add_argument("-o", "--output", metavar="FILE.png", required=True)
    p.add_argument("--formants", action="store_true",
                   help="add a panel: the articulatory voice's spectrogram with the formants computed from the tract")
    rate_and_rules(p)
    p.set_defaults(run=run_plot)

    p = sub.add_parser("rules", parents=[parent], help="check every rule file (front end, timing, trajectories, "
                                                     "formants, contacts, vowel formants, phone labels)")
    p.add_argument("--rules", metavar="DIR", help="folder with alternative rule files to check")
    p.set_defaults(run=run_rules)


def text_given(args) -> bool:
    """Whether TEXT, ``-`` or ``--text-file`` was given (before any text is read)."""
    return args.text is not None or getattr(args, "text_file", None) is not None


def timeline_from_args(args):
    """The Timeline of the command's TEXT / --text-file / --timing / --rate
    (:func:`synth.pipeline.timeline_from_input`)."""
    from synth.pipeline import check_inputs, timeline_from_input

    timing = getattr(args, "timing", None)
    check_inputs(text=text_given(args), timing=timing, rate=args.rate,  # before reading any text file
                 accepts=("text", "timing") if hasattr(args, "timing") else ("text",))
    text = None if timing is not None else read_text_argument(args)
    return timeline_from_input(text, timing=timing, rate=args.rate, user_lexicons=args.lexicon, rules=rule_set(args),
                               phone_map=getattr(args, "phone_map", None),
                               strict_phones=getattr(args, "strict_phones", False))


def trajectories_with_warnings(timeline, args):
    """Build trajectories; each clamping warning is printed as one line on stderr (unless ``--quiet``)
    by the warning hook of :func:`main`."""
    from synth.trajectory import build_trajectories

    return build_trajectories(timeline, rules=rule_set(args))


def run_timeline(args) -> int:
    from synth.formats import timeline_to_text

    if args.explain:
        from synth.frontend import analyse
        from synth.timing import check_rate, explain_durations

        check_rate(args.rate)
        rules = rule_set(args)
        items = explain_durations(analyse(read_text_argument(args), user_lexicons=args.lexicon, rules=rules),
                                  rate=args.rate, rules=rules)
        rows = ["phone  ms      inherent minimum  rule / factors"]
        for d in items:
            factors = "; ".join(f"x{f:g} {r}" for r, f in d.factors)
            rows.append(f"{d.phone:<6} {d.duration_ms:7.1f} {d.inherent_ms:6.0f} {d.minimum_ms:7.0f}   {d.rule}"
                        + (f"; {factors}" if factors else ""))
        emit(args, "\n".join(rows) + "\n")
        return 0
    timeline = timeline_from_args(args)
    emit(args, timeline_to_text(timeline, args.format))
    return 0


def run_trajectories(args) -> int:
    from synth.formats import trajectories_to_csv, write_trajectories

    if args.output == "-":  # standard output: the CSV, as without -o
        args.output = None
    if args.output:
        from synth.atomic import check_writable

        check_writable(args.output)
    traj = trajectories_with_warnings(timeline_from_args(args), args)
    if args.explain:
        rows = ["phone symbol parameter kind    time_s   value  target  resist  rule"]
        for k in traj.provenance:
            target = "-" if k["target"] is None else f"{k['target']:.3f}"
            rows.append(f"{k['phone']:>5} {k['symbol']:<6} {k['parameter']:<9} {k['kind']:<7} {k['time_s']:7.3f} "
                        f"{k['value']:7.3f} {target:>7} {k['resistance']:6.2f}  {k['rule']}")
        emit(args, "\n".join(rows) + "\n")
        return 0
    if args.output:
        write_trajectories(traj, args.output)
        info(args, f"wrote {traj.n_frames} frames ({traj.times_s[-1]:.2f} s) to {args.output}")
    else:
        write_stdout(trajectories_to_csv(traj))
    return 0


def run_plot(args) -> int:
    from render.plot import plot_trajectories
    from synth.atomic import check_writable

    check_writable(args.output)
    timeline = None
    from synth.pipeline import check_inputs

    # with --trajectories, --timing only labels the time axis
    check_inputs(text=text_given(args), timing=None if args.trajectories else args.timing,
                 trajectories=args.trajectories, rate=args.rate)
    if args.trajectories is not None:
        from synth.formats import read_timeline, read_trajectories

        traj = read_trajectories(args.trajectories)
        if args.timing is not None:
            timeline = read_timing(args, args.timing)
            from synth.types import FRAME_RATE_HZ

            traj_s = traj.n_frames / FRAME_RATE_HZ
            if abs(timeline.duration_s - traj_s) > 0.05 * max(traj_s, timeline.duration_s):
                warn(None, f"{args.timing} lasts {timeline.duration_s:.3f} s but "
                           f"{args.trajectories} {traj_s:.3f} s: the phone labels may belong to another utterance")
        title = Path(args.trajectories).name
        if timeline is None and traj.timeline is None:
            title += " (no phone labels: a CSV carries no timing; add --timing FILE, or save .json/.npz)"
            info(args, f"note: {args.trajectories} has no phone timing, so the plot has no phone labels; "
                       "pass --timing FILE (or write the trajectories as .json/.npz, which keep it)")
    else:
        timeline = timeline_from_args(args)
        traj = trajectories_with_warnings(timeline, args)
        title = read_text_argument(args) if args.timing is None else Path(args.timing).name
    spectrogram = formant_panel(traj, timeline if timeline is not None else traj.timeline, args) if args.formants else None
    plot_trajectories(traj, args.output, timeline=timeline, title=title, spectrogram=spectrogram)
    info(args, f"wrote {args.output}")
    return 0


def formant_panel(traj, timeline, args) -> dict:
    """The ``plot --formants`` panel's data: the articulatory voice's audio and the computed F1..F4."""
    from synth.articulatory import analyse_tract, articulatory_voice
    from synth.audio import DEFAULT_SAMPLE_RATE
    from synth.tract_files import formant_table

    if timeline is None or not timeline.phones:
        raise IntraoralError("--formants needs the phone timing (the voice's sources come from it): "
                             "give TEXT, or a .json/.npz trajectory file, or --timing FILE")
    analysis = analyse_tract(traj, timeline)
    times, freqs, _ = formant_table(analysis)
    samples = articulatory_voice(timeline, sample_rate=DEFAULT_SAMPLE_RATE, trajectories=traj, rules=rule_set(args))
    return {"samples": samples, "sample_rate": DEFAULT_SAMPLE_RATE, "formant_times_s": times, "formants_hz": freqs}


def run_rules(args) -> int:
    """Read and check every rule file (``--rules DIR``'s where it has one); one ``ok`` line each."""
    for path, summary in rule_set(args).describe():
        write_stdout(f"{path}: ok ({summary})\n")
    return 0


# --------------------------------------------------------------------------------------------------
# Tongue model: model build/info, epg


def register_formats(sub, parent) -> None:
    p = sub.add_parser("convert", parents=[parent],
                       help="convert a timeline (.json/.TextGrid/.pho) or trajectories (.csv/.json/.npz) file")
    p.add_argument("input", metavar="INPUT", help="timeline or trajectory file (type from the extension)")
    p.add_argument("-o", "--output", metavar="OUTPUT", required=True, help="output file (type from the extension)")
    p.add_argument("--format", choices=("json", "textgrid", "textgrid-short", "pho"), default=None,
                   help="timeline output format (default: from OUTPUT's extension)")
    add_phone_label_arguments(p)
    add_rules_argument(p)
    p.set_defaults(run=run_convert)


def run_convert(args) -> int:
    from synth.formats import convert_file

    kind = convert_file(args.input, args.output, fmt=args.format, phone_map=args.phone_map,
                        strict_phones=args.strict_phones, rules=rule_set(args))
    info(args, f"wrote {kind} to {args.output}")
    return 0


def register_model(sub, parent) -> None:
    model = sub.add_parser("model", parents=[parent], help="build or inspect the tongue model file")
    model_sub = model.add_subparsers(dest="model_command", metavar="WHAT")
    p = model_sub.add_parser("build", parents=[parent], help="build the default speaker (deterministic)")
    p.add_argument("-o", "--output", metavar="FILE.npz", default=None,
                   help="model file to write (default: the shipped synth/models/default_speaker.npz)")
    p.set_defaults(run=run_model_build)
    p = model_sub.add_parser("info", parents=[parent], help="summarise a model file: sizes, ranges, checks")
    p.add_argument("file", metavar="FILE", nargs="?", default=None, help="model file (default: the shipped speaker)")
    p.add_argument("--model", metavar="FILE", default=None, help="same as FILE")
    p.set_defaults(run=run_model_info)
    model.set_defaults(run=_missing_subcommand(model, "model command"))

    p = sub.add_parser("epg", parents=[parent],
                       help="virtual EPG (62 electrodes, COG, LAT) for TEXT or a trajectory file")
    add_text_arguments(p, required=False)
    p.add_argument("--trajectories", metavar="FILE", help="trajectory file (.csv/.json/.npz) instead of TEXT")
    p.add_argument("-o", "--output", metavar="FILE", required=True,
                   help="FILE.json (frames + phones), FILE.csv (one line per frame) or FILE.png (palatograms)")
    p.add_argument("--model", metavar="FILE", help="tongue model file (default: the shipped speaker)")
    p.add_argument("--collisions", choices=("grid", "exact"), default="grid",
                   help="collision correction before the contacts are read (default: grid)")
    p.add_argument("--strip", action="store_true",
                   help="PNG: palatograms evenly spaced over time instead of one per phone midpoint")
    p.add_argument("--rate", type=finite_number, default=1.0, help="speaking rate for TEXT (2 = twice as fast)")
    add_rules_argument(p)
    p.set_defaults(run=run_epg)

    p = sub.add_parser("contacts", parents=[parent],
                       help="check every consonant's contact class in all contexts (rules/contacts.rules)")
    p.add_argument("--phones", default=None, help="only the contexts with these phones (comma-separated)")
    p.add_argument("--rate", type=float, action="append", default=None,
                   help="speaking rate (may be given more than once; default 1 and 1.5)")
    p.add_argument("--failures", action="store_true", help="list only the checks that fail")
    p.add_argument("--errors", action="store_true",
                   help="also the electrode error per phone against the natural pattern (/aCa/ and mean /VCV/)")
    p.add_argument("--reference", metavar="FILE", default=None,
                   help="natural EPG patterns for --errors (default ../shared/reference/epg_mocha_msak0.tsv)")
    p.add_argument("--model", metavar="FILE", help="tongue model file (default: the shipped speaker)")
    p.add_argument("--rules", metavar="DIR", help="folder with alternative rule files (contacts.rules, "
                   "targets.rules, ...; each file found there replaces the shipped one)")
    p.set_defaults(run=run_contacts)


def run_contacts(args) -> int:
    from synth.contacts import run_contacts_command

    return run_contacts_command(args, rule_set(args))


def run_model_build(args) -> int:
    from synth.model import DEFAULT_MODEL_PATH, save_model
    from synth.model_builder import build_model_with_candidates

    path = args.output or str(DEFAULT_MODEL_PATH)
    save_model(build_model_with_candidates(), path)
    info(args, f"wrote model to {path}")
    return 0


def run_model_info(args) -> int:
    from synth.model import load_model, model_summary

    if args.file and args.model:
        raise IntraoralError("give the model file either as FILE or with --model, not both")
    write_stdout(model_summary(load_model(args.file or args.model)))
    return 0


def run_epg(args) -> int:
    from pathlib import Path as _Path

    from synth.atomic import check_writable, write_text_atomic
    from synth.model import load_model
    from synth.pipeline import result_from_timeline, result_from_trajectories

    check_writable(args.output)  # -o - and a missing folder before the type
    out = _Path(args.output)
    kind = out.suffix.lower()
    if kind not in (".json", ".csv", ".png"):
        raise IntraoralError(f"{out}: unknown output type {out.suffix or '(none)'!r}: expected .json, .csv or .png")
    check_writable(out)
    rules = rule_set(args)
    from synth.pipeline import check_inputs

    check_inputs(text=text_given(args), trajectories=args.trajectories, rate=args.rate,
                 accepts=("text", "trajectories"))
    text = read_text_argument(args)
    model = load_model(args.model)
    if args.trajectories is not None:
        from synth.formats import read_trajectories

        result = result_from_trajectories(read_trajectories(args.trajectories), model=model,
                                          collisions=args.collisions)
    else:
        from synth.pipeline import timeline_from_input

        timeline = timeline_from_input(text, rate=args.rate, user_lexicons=args.lexicon, rules=rules)
        result = result_from_timeline(timeline, model=model, collisions=args.collisions, rules=rules)
    if kind == ".json":  # chunk by chunk: what the file gives of each frame, nothing more
        from synth.epg_json import write_epg_json
        from synth.stream import epg_json_chunks

        frames = write_epg_json(out, epg_json_chunks(model, result.trajectories, collisions=args.collisions), model,
                                result.timeline)
        info(args, f"wrote {frames} EPG frames to {out}")
        return 0
    epg, timeline = result.epg, result.timeline
    if kind == ".png":
        from render.palatogram import write_palatograms

        write_palatograms(out, epg, model, timeline=timeline, mode="strip" if args.strip else None)
    else:
        from synth.epg import epg_frames_to_csv

        write_text_atomic(out, epg_frames_to_csv(epg, model))
    info(args, f"wrote {len(epg.times_s)} EPG frames to {out}")
    return 0


# --------------------------------------------------------------------------------------------------
# Fitting and kinematic control: fit epg, fit lca, ema


def register_fit(sub, parent) -> None:
    fit = sub.add_parser("fit", parents=[parent], help="fit the model: EPG tuning of targets, LCA weight extraction")
    fit_sub = fit.add_subparsers(dest="fit_command", metavar="WHAT")

    p = fit_sub.add_parser("lca", parents=[parent],
                           help="extract weights from a corpus of shapes and activations (ordered LCA, Eq. 2)")
    p.add_argument("corpus", metavar="CORPUS.npz",
                   help="arrays shapes (n,420,3) mm, activations (n,6); optional reference, directions")
    p.add_argument("-o", "--output", metavar="FILE.npz", required=True, help="weights file to write")
    p.add_argument("--model", metavar="FILE", help="model file for reference shape and directions "
                   "(default: the shipped speaker)")
    p.set_defaults(run=run_fit_lca)

    p = fit_sub.add_parser("epg", parents=[parent],
                           help="tune consonant targets against a natural EPG pattern (paper section 6)")
    p.add_argument("--phones", default="t,d,n,s,l,k",
                   help="comma-separated consonants (default t,d,n,s,l,k); over all contexts also the names of "
                        "context blocks of targets.rules ('phone d / [vowel back] _ as d-after-back')")
    p.add_argument("--reference", metavar="FILE", default=None,
                   help="natural EPG patterns (default ../shared/reference/epg_mocha_msak0.tsv beside the repo)")
    p.add_argument("--model", metavar="FILE", help="model file (default: the shipped speaker)")
    p.add_argument("--vowel", default=None,
                   help="tune at the midpoint of the one /VCV/ unit with this vowel (the paper's search) "
                        "instead of over every context of the contact-class battery (the default)")
    p.add_argument("--vowels", metavar="V,V", default=None,
                   help="over all contexts: only the /VCV/ contexts with these long vowels and /aCa/ (a quicker look)")
    p.add_argument("--no-classes", action="store_true",
                   help="minimise the electrode error alone, without keeping each phone's contact class")
    p.add_argument("--no-seek", action="store_true",
                   help="never re-centre on the nearest class-keeping articulation when the class is out of reach")
    p.add_argument("--rounds", type=ascii_integer, default=1,
                   help="repeat the +-0.4 search around the previous result up to N times (default 1, the paper's)")
    p.add_argument("--quick", action="store_true",
                   help="a lighter search for quick looks (the /VCV/ search: steps 0.4 down to 0.05; over all "
                        "contexts: the first two steps and a tenth of the seeded candidates)")
    add_tuner_write_arguments(p, "the tuned targets", "the tuning starts from its targets.rules, times the "
                              "contexts with its durations.rules and lags.rules, keeps its contacts.rules classes")
    p.add_argument("-o", "--output", metavar="FILE.json", help="also write the report as JSON")
    p.set_defaults(run=run_fit_epg)

    p = fit_sub.add_parser("formants", parents=[parent],
                           help="tune vowel targets so the formants computed from the tract match a Swedish table")
    p.add_argument("--vowels", default=None, help="comma-separated vowels (default: every vowel of the table)")
    p.add_argument("--model", metavar="FILE", help="model file (default: the shipped speaker)")
    p.add_argument("--quick", action="store_true", help="a lighter search for quick looks: a third of the "
                   "seeded random draws and the grid steps 0.2 and 0.05 only (under half the candidates)")
    add_tuner_write_arguments(p, "the tuned vowel rows", "the fit aims at its vowel_formants.tsv, starts from "
                              "its targets.rules, keeps its contacts.rules classes")
    p.set_defaults(run=run_fit_formants)

    fit.set_defaults(run=_missing_subcommand(fit, "fit command"))

    p = sub.add_parser("ema", parents=[parent], help="EMA coil tracks (CSV) -> parameter trajectories (section 7)")
    p.add_argument("ema_file", metavar="FILE.csv", help="EMA CSV: '# rate_hz=R' line, then header with "
                   "J_x,J_y,T1_x,T1_y,T2_x,T2_y,T3_x,T3_y (cm, relative to rest)")
    p.add_argument("-o", "--output", metavar="FILE", required=True,
                   help="trajectory file to write (.csv, .json or .npz)")
    p.add_argument("--model", metavar="FILE", help="model file (default: the shipped speaker)")
    p.add_argument("--mapping", choices=("lsq", "paper"), default="lsq",
                   help="lsq: joint least squares over all tongue coils (default); paper: one coil per parameter")
    p.add_argument("--tw0", type=finite_number, default=None, help="TW = TW0 + k*TD: TW0 (default from ema module)")
    p.add_argument("--tw-k", type=finite_number, default=None, help="TW = TW0 + k*TD: k < 0 (default from ema module)")
    p.set_defaults(run=run_ema)


def add_tuner_write_arguments(parser: argparse.ArgumentParser, written: str, taken_from_dir: str) -> None:
    """``--write`` and ``--rules DIR`` of a tuner (``fit epg``, ``fit formants``; both write through
    :func:`rules.loader.write_tuned_targets`): ``written`` names what is written, ``taken_from_dir``
    what the tuner takes from DIR."""
    parser.add_argument("--write", action="store_true", help=f"write {written} into --rules DIR's targets.rules "
                        "(made there from the shipped one when DIR has none; the shipped file is never touched "
                        "then), else into the shipped rules/targets.rules; once, at the end, atomically")
    parser.add_argument("--rules", metavar="DIR", help="folder of rule files; each one found there replaces the "
                        f"shipped one: {taken_from_dir}")


def _load_model_option(args):
    from synth.model import load_model

    return load_model(args.model) if getattr(args, "model", None) else load_model()


def run_fit_lca(args) -> int:
    from synth.lca import lca_from_corpus, write_weights
    from synth.types import TONGUE_PARAMETERS as PARAMETERS

    model = _load_model_option(args) if args.model else None
    result = lca_from_corpus(args.corpus, model=model)
    write_weights(args.output, result)
    lines = ["parameter  explained  mean_weight  max_weight"]
    for g, name in enumerate(PARAMETERS):
        w = result.weights[g]
        lines.append(f"{name:<9}  {100 * result.explained[g]:8.2f}%  {w.mean():11.4f}  {w.max():10.4f}")
    lines.append(f"residual RMS {result.residual_rms_mm:.6f} mm; weights written to {args.output}")
    write_stdout("\n".join(lines) + "\n")
    return 0


def run_fit_epg(args) -> int:
    import json

    from synth.atomic import check_writable, write_text_atomic
    from synth.tuning import tune_epg

    if args.output:
        check_writable(args.output)
    quiet = getattr(args, "quiet", False)
    report = tune_epg([p.strip() for p in args.phones.split(",") if p.strip()], vowel=args.vowel,
                      vowels=[v.strip() for v in args.vowels.split(",") if v.strip()] if args.vowels else None,
                      reference=args.reference, model=args.model, rules=rule_set(args), rounds=args.rounds,
                      quick=args.quick, keep_classes=not args.no_classes, seek=not args.no_seek, write=args.write,
                      progress=None if quiet else (lambda line: print(line, file=sys.stderr)))
    sys.stdout.write(report.text)
    if args.output:
        write_text_atomic(args.output, json.dumps(report.data, ensure_ascii=False, indent=1) + "\n")
    return 0


def run_fit_formants(args) -> int:
    from synth.vowel_fit import run_fit_formants as run

    return run(args, rule_set(args))


def run_ema(args) -> int:
    from synth.atomic import check_writable
    from synth.ema import ema_file_to_trajectories
    from synth.formats import write_trajectories

    check_writable(args.output)
    report = ema_file_to_trajectories(args.ema_file, model=args.model, mapping=args.mapping, tw0=args.tw0,
                                      tw_k=args.tw_k)
    for message in report.warnings:
        warn(args, message)
    write_trajectories(report.trajectories, args.output)
    info(args, report.summary(args.ema_file, args.output))
    return 0


# --------------------------------------------------------------------------------------------------
# Audio: audio

VOICE_CHOICES = ("articulatory", "formant", "espeak")
DEFAULT_VOICE = "articulatory"
"""synth.pipeline.DEFAULT_VOICE, repeated so that parsing the command line imports no NumPy (a test
checks they agree)."""
VOICE_HELP = ("articulatory (default): the sound computed from the vocal tract's shape; formant: the Klatt-style "
              "voice of per-phone formant rules; espeak: espeak-ng's own voice")


def register_audio(sub, parent) -> None:
    p = sub.add_parser("audio", parents=[parent],
                       help="Swedish text (or a timing file) -> speech audio (.wav or .flac)")
    add_text_arguments(p, required=False)
    p.add_argument("--timing", metavar="FILE",
                   help="speak this timeline (.json, .TextGrid or .pho) with a built-in voice instead of text")
    add_phone_label_arguments(p)
    p.add_argument("-o", "--output", metavar="OUT", required=True, help="output audio file: .wav or .flac")
    p.add_argument("--voice", choices=VOICE_CHOICES, default=DEFAULT_VOICE, help=VOICE_HELP)
    p.add_argument("--rate", type=finite_number, default=1.0, help="speaking rate factor (2 = twice as fast; default 1)")
    add_rules_argument(p)
    p.add_argument("--sample-rate", type=ascii_integer, default=None, metavar="HZ",
                   help="output sample rate in Hz (default 22050 for the built-in voices, espeak's own for espeak)")
    p.set_defaults(run=run_audio)


def audio_for_arguments(args):
    """(samples, rate, timeline) for the ``audio`` command's arguments.

    The built-in voices speak exactly the Timeline that ``intraoral timeline`` gives for the same
    text and options (both go through :func:`timeline_from_args`); espeak makes its own.
    """
    import math

    from synth.audio import DEFAULT_SAMPLE_RATE, voice_function
    from synth.pipeline import check_inputs

    check_inputs(text=text_given(args), timing=args.timing, rate=args.rate, voice=args.voice,
                 accepts=("text", "timing"))
    if args.sample_rate is not None and not 8000 <= args.sample_rate <= 96000:
        raise IntraoralError(f"--sample-rate {args.sample_rate}: expected a rate between 8000 and 96000 Hz")
    if args.voice == "espeak":
        text = read_text_argument(args)
        from synth.espeak_voice import espeak_voice, espeak_words_per_minute
        from synth.frontend import analyse

        espeak_words_per_minute(args.rate)  # a rate espeak-ng cannot speak fails before any work
        analyse(text, user_lexicons=args.lexicon, rules=rule_set(args))  # the same text checks as every command
        samples, rate, timeline = espeak_voice(text, rate=args.rate)
        if args.sample_rate is not None and args.sample_rate != rate:
            from scipy.signal import resample_poly

            divisor = math.gcd(args.sample_rate, rate)
            samples = resample_poly(samples, args.sample_rate // divisor, rate // divisor).astype("float32")
            rate = args.sample_rate
        return samples, rate, timeline
    timeline = timeline_from_args(args)
    rate = args.sample_rate or DEFAULT_SAMPLE_RATE
    return voice_function(args.voice)(timeline, sample_rate=rate, rules=rule_set(args)), rate, timeline


def run_audio(args) -> int:
    from synth.atomic import check_writable
    from synth.audio import AUDIO_SUFFIXES, write_audio

    check_writable(args.output)
    if Path(args.output).suffix.lower() not in AUDIO_SUFFIXES:
        raise IntraoralError(f"{args.output}: audio output must end in .wav or .flac")
    samples, rate, _ = audio_for_arguments(args)
    write_audio(args.output, samples, rate)
    info(args, f"wrote {args.output} ({len(samples) / rate:.2f} s at {rate} Hz, {args.voice} voice)")
    return 0


# --------------------------------------------------------------------------------------------------
# The vocal tract's acoustics: tract, formants


def register_tract(sub, parent) -> None:
    def inputs(p):
        add_text_arguments(p, required=False)
        p.add_argument("--timing", metavar="FILE", help="phone timing (.json, .TextGrid, .pho) instead of text")
        p.add_argument("--trajectories", metavar="FILE", help="trajectories (.csv, .json, .npz) instead of text")
        p.add_argument("--rate", type=finite_number, default=1.0, help="speaking rate factor (2 = twice as fast)")
        p.add_argument("--rules", metavar="DIR", help="folder with alternative rule files")
        p.add_argument("--model", metavar="FILE", help="tongue model file (default: the shipped speaker)")

    p = sub.add_parser("tract", parents=[parent],
                       help="text, timing or trajectories -> area functions glottis to lips per frame (.npz/.csv)")
    inputs(p)
    p.add_argument("-o", "--output", metavar="FILE", required=True, help="areas.npz or areas.csv")
    p.set_defaults(run=run_tract)
    p = sub.add_parser("formants", parents=[parent],
                       help="text, timing or trajectories -> formants computed from the vocal tract (.csv)")
    inputs(p)
    p.add_argument("-o", "--output", metavar="FILE.csv", required=True, help="time,F1..F4,B1..B4")
    p.set_defaults(run=run_formants)


def tract_analysis_from_args(args):
    """The :class:`synth.articulatory.TractAnalysis` (every trajectory frame) of TEXT, --timing or
    --trajectories."""
    from synth.articulatory import analyse_tract

    from synth.pipeline import check_inputs

    rule_set(args)  # a bad --rules DIR fails before any work
    kind = check_inputs(text=text_given(args), timing=args.timing, trajectories=args.trajectories, rate=args.rate)
    if kind == "trajectories":
        from synth.formats import read_trajectories

        traj = read_trajectories(args.trajectories)
        timeline = traj.timeline
    else:
        timeline = timeline_from_args(args)
        traj = trajectories_with_warnings(timeline, args)
    return analyse_tract(traj, timeline, model=args.model)


def run_tract(args) -> int:
    from synth.atomic import check_writable
    from synth.tract_files import TRACT_SUFFIXES, write_area_function

    if Path(args.output).suffix.lower() not in TRACT_SUFFIXES:
        raise IntraoralError(f"{args.output}: area functions are written as .npz or .csv")
    check_writable(args.output)
    area = tract_analysis_from_args(args).area
    write_area_function(area, args.output)
    import numpy as np

    info(args, f"wrote {area.n_frames} area functions of {area.areas_cm2.shape[1]} sections "
               f"({float(np.median(area.tract_length_cm)):.1f} cm glottis to lips) to {args.output}")
    return 0


def run_formants(args) -> int:
    from synth.atomic import check_writable
    from synth.tract_files import write_formants_csv

    if Path(args.output).suffix.lower() != ".csv":
        raise IntraoralError(f"{args.output}: formants are written as .csv (time,F1..F4,B1..B4)")
    check_writable(args.output)
    analysis = tract_analysis_from_args(args)
    write_formants_csv(analysis, args.output)
    info(args, f"wrote {analysis.formants.times_s.size} frames of F1..F4 and B1..B4 to {args.output}")
    return 0


# --------------------------------------------------------------------------------------------------
# Rendering: render, still


def register_render(sub, parent) -> None:
    p = sub.add_parser("render", parents=[parent],
                       help="articulatory trajectories (CSV/JSON/NPZ) -> MP4 of the tongue inside the mouth")
    p.add_argument("trajectories", metavar="TRAJECTORIES", help="trajectory file (.csv, .json, .npz)")
    p.add_argument("--audio", metavar="WAV", help="audio to put under the picture (WAV/FLAC); default silence")
    p.add_argument("-o", "--output", metavar="FILE.mp4", required=True)
    add_video_arguments(p)
    p.set_defaults(run=run_render)

    p = sub.add_parser("still", parents=[parent], help="one picture (PNG) of the mouth at a moment of an utterance")
    add_text_arguments(p, required=False)
    p.add_argument("--trajectories", metavar="FILE", help="trajectory file instead of text")
    p.add_argument("--at", metavar="SECONDS", type=finite_number, required=True, help="moment to show, in seconds")
    p.add_argument("-o", "--output", metavar="FILE.png", required=True)
    p.add_argument("--view", default="sagittal", help="sagittal (default), three-quarter or palate")
    p.add_argument("--size", default="640x480", metavar="WxH", help="picture size in pixels (default 640x480)")
    p.add_argument("--background", default=None, metavar="COLOR", help="background colour, e.g. white or #202830")
    p.add_argument("--no-msaa", action="store_true", help="turn antialiasing off")
    add_layout_arguments(p)
    p.add_argument("--model", metavar="FILE", help="tongue model file (default: the shipped speaker)")
    p.add_argument("--rate", type=finite_number, default=1.0, help="speaking rate factor (2 = twice as fast)")
    add_rules_argument(p)
    p.set_defaults(run=run_still)


def run_render(args) -> int:
    from synth import pipeline
    from synth.audio import read_audio
    from synth.formats import read_trajectories

    check_video_arguments(args)  # options, output path and EGL, before any work
    trajectories = read_trajectories(args.trajectories)
    audio = sample_rate = None
    if args.audio is not None:
        audio, sample_rate = read_audio(args.audio)
        pipeline.check_audio_matches_timing(len(audio) / float(sample_rate),
                                            trajectories.n_frames / pipeline.FRAME_RATE_HZ)
    result = pipeline.result_from_trajectories(trajectories, audio, sample_rate, model=args.model)
    result.write_video(args.output, **video_options(args))
    info(args, f"wrote {args.output} ({result.duration_s:.2f} s)")
    return 0


def run_still(args) -> int:
    import numpy as np

    from render.frames import outlines_at, resample
    from render.gl import create_context
    from render.overlays import CaptionTrack, check_layout
    from render.scene import Renderer, check_view, parse_background, parse_size
    from render.video import caption_timeline, write_png
    from synth import pipeline
    from synth.atomic import check_writable

    check_writable(args.output)
    if Path(args.output).suffix.lower() != ".png":
        raise IntraoralError(f"{args.output}: a still is written as PNG; name the output FILE.png")
    view, size = check_view(args.view), parse_size(args.size)
    background = None if args.background is None else parse_background(args.background)
    layout = check_layout(args.layout, view)
    create_context().release()  # a missing EGL is reported before any synthesis work
    kind = pipeline.check_inputs(text=text_given(args), trajectories=args.trajectories, rate=args.rate,
                                 accepts=("text", "trajectories"))
    text = read_text_argument(args)
    if kind == "trajectories":
        from synth.formats import read_trajectories

        from synth.limits import check_shape_frames

        trajectories = read_trajectories(args.trajectories)
        check_shape_frames(trajectories.n_frames / pipeline.FRAME_RATE_HZ, args.trajectories)  # a still holds them all
        result = pipeline.result_from_trajectories(trajectories, model=args.model)
    else:  # the same timeline as `synth` makes for this text; no audio is needed for a picture
        rules = rule_set(args)
        timeline = pipeline.timeline_from_input(text, rate=args.rate, user_lexicons=args.lexicon, rules=rules)
        result = pipeline.result_from_timeline(timeline, model=args.model, rules=rules)
    duration = result.duration_s
    if not 0.0 <= args.at <= duration:
        raise IntraoralError(f"--at {args.at:g}: outside the utterance, which lasts {duration:.3f} s")
    sample = resample(result.shapes, result.epg, np.array([args.at]))
    contacts = None if sample.contacts is None else sample.contacts[0]
    caption = CaptionTrack(caption_timeline(result)).runs_at([args.at])[0] if args.caption else ()
    with Renderer(result.model, size=size, view=view, background=background, layout=layout,
                  msaa=0 if args.no_msaa else 4) as renderer:
        outlines = outlines_at(renderer, result.shapes, sample.times_s, sample)
        picture = renderer.render(sample.vertices[0], sample.jaw_rotation[0], sample.jaw_translation[0], contacts,
                                  caption=caption, outlines=outlines[0] if outlines else None)
    write_png(args.output, picture)
    info(args, f"wrote {args.output} ({view} view at {args.at:g} s)")
    return 0


# --------------------------------------------------------------------------------------------------
# The whole job: synth, demo


def add_layout_arguments(parser: argparse.ArgumentParser) -> None:
    """--layout and --caption, shared by the video commands and `still`."""
    parser.add_argument("--layout", default="plain", help="plain (default: the view alone) or sagittal+epg "
                        "(the sagittal view with the live palatogram as an inset)")
    parser.add_argument("--caption", action="store_true", help="write the current word and the IPA of the "
                        "current phone in the picture")


def add_video_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by every command that writes a video."""
    parser.add_argument("--view", default="sagittal", help="sagittal (default), three-quarter or palate")
    parser.add_argument("--size", default="640x480", metavar="WxH", help="frame size in pixels (default 640x480)")
    parser.add_argument("--fps", type=finite_number, default=50.0, help="video frames per second (default 50)")
    parser.add_argument("--background", default=None, metavar="COLOR", help="background colour, e.g. white or #202830")
    parser.add_argument("--no-msaa", action="store_true", help="turn antialiasing off (faster)")
    parser.add_argument("--frames", metavar="DIR", help="also write every frame as a PNG into DIR")
    add_layout_arguments(parser)
    parser.add_argument("--model", metavar="FILE", help="tongue model file (default: the shipped speaker)")


def video_options(args) -> dict:
    """The keyword options of :meth:`synth.pipeline.Result.write_video` from parsed arguments."""
    return {"view": args.view, "size": args.size, "fps": args.fps, "background": args.background,
            "msaa": 0 if args.no_msaa else 4, "frames_dir": args.frames, "layout": args.layout,
            "caption": args.caption,
            "progress": not getattr(args, "quiet", False)}


def register_synth(sub, parent) -> None:
    p = sub.add_parser("synth", parents=[parent],
                       help="Swedish text (or timing + audio) -> MP4 of the tongue inside the mouth with audio")
    add_text_arguments(p, required=False)
    p.add_argument("--timing", metavar="FILE", help="phone timing (.TextGrid, .pho, .json) instead of text")
    p.add_argument("--audio", metavar="FILE", help="audio (WAV/FLAC) to go with --timing")
    add_phone_label_arguments(p)
    p.add_argument("--voice", choices=VOICE_CHOICES, default=DEFAULT_VOICE, help=VOICE_HELP)
    p.add_argument("--rate", type=finite_number, default=1.0, help="speaking rate factor (2 = twice as fast)")
    add_rules_argument(p)
    p.add_argument("-o", "--output", metavar="FILE.mp4", required=True)
    add_video_arguments(p)
    p.set_defaults(run=run_synth)

    p = sub.add_parser("demo", parents=[parent], help=f"synthesise the built-in sentence {DEMO_TEXT!r} to an MP4")
    p.add_argument("-o", "--output", metavar="FILE.mp4", default="demo.mp4", help="default demo.mp4")
    p.set_defaults(run=run_demo)


def check_video_arguments(args) -> None:
    """Refuse bad video options and a missing EGL before any synthesis work is done."""
    check_video_output(args.output, view=args.view, size=args.size, fps=args.fps, background=args.background,
                       frames_dir=args.frames, layout=args.layout)


VIDEO_SUFFIXES = (".mp4", ".m4v")


def check_video_output(path, **options) -> None:
    """Refuse an unwritable ``path`` or one not named .mp4, bad video ``options`` and a missing EGL
    before any work."""
    from render.gl import create_context
    from render.video import check_video_options

    if Path(path).suffix.lower() not in VIDEO_SUFFIXES:  # the file is MP4 whatever its name says
        raise IntraoralError(f"{path}: the video is written as MP4 (H.264 + AAC): name it .mp4")
    check_video_options(path, **options)
    create_context().release()


def run_synth(args) -> int:
    from synth import pipeline

    rules = rule_set(args)
    check_video_arguments(args)
    kind = pipeline.check_inputs(text=text_given(args), timing=args.timing, audio=args.audio, rate=args.rate,
                                 voice=args.voice, file_voices=(pipeline.DEFAULT_VOICE,), accepts=("text", "timing"))
    text = read_text_argument(args)
    if kind == "timing":
        result = pipeline.result_from_files(args.timing, args.audio, model=args.model, phone_map=args.phone_map,
                                            strict_phones=args.strict_phones, audio_in_file=True, rules=rules)
    else:
        result = pipeline.synthesise(text, user_lexicons=args.lexicon, rate=args.rate, voice=args.voice,
                                     model=args.model, audio_in_file=True, rules=rules)
    result.write_video(args.output, **video_options(args))
    info(args, f"wrote {args.output} ({result.duration_s:.2f} s)")
    return 0


def run_demo(args) -> int:
    from synth import pipeline
    from synth.frontend import format_utterance

    options = {"view": "sagittal", "size": "640x480", "fps": 50.0}
    check_video_output(args.output, **options)  # before the analysis is printed or any work is done
    result = pipeline.synthesise(DEMO_TEXT)
    write_stdout(format_utterance(result.utterance))
    result.write_video(args.output, **options, progress=not getattr(args, "quiet", False))
    info(args, f"wrote {args.output} ({result.duration_s:.2f} s of {DEMO_TEXT!r})")
    return 0


# --------------------------------------------------------------------------------------------------
# Many utterances: batch


def register_batch(sub, parent) -> None:
    from synth.batch import DEFAULT_FORMATS, ENGINES, FORMATS

    p = sub.add_parser("batch", parents=[parent],
                       help="a manifest (CSV or JSON Lines) of utterances -> OUTDIR/ID.mp4 (and more) for each row")
    p.add_argument("manifest", metavar="MANIFEST", help="FILE.csv (header row) or FILE.jsonl: id, text or "
                   "timing (+ audio), optional view, rate, voice")
    p.add_argument("-o", "--output", metavar="OUTDIR", required=True, help="folder for the outputs (made if absent)")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes, this one included (default 1)")
    p.add_argument("--formats", default=",".join(DEFAULT_FORMATS),
                   help=f"outputs per row, comma-separated: {','.join(FORMATS)} (default {','.join(DEFAULT_FORMATS)})")
    p.add_argument("--engine", choices=ENGINES, default="local",
                   help="local (default: processes on this machine) or dask (a Dask distributed cluster)")
    p.add_argument("--address", metavar="ADDR", help="Dask scheduler, e.g. tcp://127.0.0.1:8786 (default with "
                   "--engine dask: start a cluster of --workers processes here)")
    p.add_argument("--size", default="640x480", metavar="WxH", help="frame size in pixels (default 640x480)")
    p.add_argument("--fps", type=float, default=50.0, help="video frames per second (default 50)")
    p.add_argument("--background", default=None, metavar="COLOR", help="background colour, e.g. white or #202830")
    p.add_argument("--no-msaa", action="store_true", help="turn antialiasing off (faster)")
    p.add_argument("--model", metavar="FILE", help="tongue model file (default: the shipped speaker)")
    p.set_defaults(run=run_batch)


def start_batch_worker(workers_on_this_machine: int) -> None:
    """The start of a batch worker process: its environment (Mesa's thread count,
    :func:`synth.batch.worker_environment`), set here at the process's entry, not by a stage; a
    value the user set already is kept."""
    from synth.batch import worker_environment

    for name, value in worker_environment(workers_on_this_machine).items():
        os.environ.setdefault(name, value)


def run_batch(args) -> int:
    from synth.batch import SUMMARY, Options, parse_formats, run_batch as batch

    options = Options(formats=parse_formats(args.formats), size=args.size, fps=args.fps,
                      msaa=0 if args.no_msaa else 4, background=args.background,
                      model=None if args.model is None else str(Path(args.model).resolve()))
    if args.workers > 1 and args.engine == "local":  # this process is one of the workers (its GL context too)
        start_batch_worker(args.workers)
    if "mp4" in options.formats:  # bad video options and a missing EGL are reported before any row
        from render.scene import parse_background, parse_size
        from render.video import check_fps

        parse_size(options.size), check_fps(options.fps), parse_background(options.background)
        from render.gl import create_context

        create_context().release()
    summary = batch(args.manifest, args.output, options, workers=args.workers, engine=args.engine,
                    address=args.address, progress=not getattr(args, "quiet", False), worker_setup=start_batch_worker)
    log = Path(args.output) / SUMMARY
    info(args, f"{summary.done} rows made, {summary.skipped} complete already, {summary.failed} failed "
               f"(see {log})")
    if summary.failed:
        print(f"intraoral: error: {summary.failed} of {summary.total} rows failed; their errors are in {log}",
              file=sys.stderr)
        return 2
    return 0


# --------------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parent = common_options()
    parser = UsageParser(
        prog="intraoral",
        description="Rule-based Swedish text-to-intraoral-speech synthesiser.",
        parents=[parent],
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for register in (register_frontend, register_timing, register_formats, register_model, register_fit,
                     register_audio, register_tract, register_render, register_synth, register_batch):
        register(sub, parent)
    return parser


def _show_warnings_as_one_line(*, quiet: bool, debug: bool) -> None:
    """Python warnings (trajectory clamping, espeak phonemes...) as ``intraoral: warning: ...`` lines,
    like every other message, instead of Python's two-line form with a source path; none with
    ``--quiet``; Python's own form with ``--debug``. They wait in :func:`warn`'s queue: an error
    that follows is then the only line."""
    import warnings

    if debug:
        return

    def show(message, category, filename, lineno, file=None, line=None):
        if not quiet:
            warn(None, str(message))

    warnings.showwarning = show
    from synth.trajectory import TrajectoryClampWarning

    warnings.simplefilter("always", TrajectoryClampWarning)  # every clamp is its own line (its own rule)
    from synth.model import RangeClampWarning

    warnings.simplefilter("always", RangeClampWarning)  # one line per stage call that clamped
    from synth.phonemap import PhoneMapWarning

    warnings.simplefilter("always", PhoneMapWarning)  # one line per timing file read, every run


_pending_warnings: list[str] = []
"""Warning lines not yet printed: shown before the next info line and at success, dropped on an
error (which is then the one line on stderr)."""


def warn(args, message: str) -> None:
    """Queue ``intraoral: warning: MESSAGE`` (none with ``--quiet``; at once with ``--debug``)."""
    if args is not None and getattr(args, "quiet", False):
        return
    line = f"intraoral: warning: {message}"
    if args is not None and getattr(args, "debug", False):
        print(line, file=sys.stderr)
    else:
        _pending_warnings.append(line)


def _flush_warnings() -> None:
    for line in _pending_warnings:
        print(line, file=sys.stderr)
    _pending_warnings.clear()


def _quiet_third_party_chatter(debug: bool) -> None:
    """Mesa's ``libEGL warning: ...`` lines (written by the C library straight to stderr) and
    matplotlib's notice about an unwritable cache folder are not ours to show; ``--debug`` shows them."""
    import logging
    import os

    if debug:
        return
    os.environ.setdefault("EGL_LOG_LEVEL", "fatal")  # read by Mesa when libEGL initialises
    logging.getLogger("matplotlib").setLevel(logging.ERROR)


class UsageParser(argparse.ArgumentParser):
    """argparse's parser with one-line errors: :class:`UsageError` instead of usage text + exit."""

    def error(self, message: str):
        raise UsageError(message)


def _command_prog(parser: argparse.ArgumentParser, argv: list[str]) -> str:
    """``intraoral COMMAND [WHAT]`` for the deepest subcommand named in ``argv``."""
    current = parser
    for token in argv:
        if token.startswith("-"):
            continue
        choices = next((a.choices for a in current._actions if isinstance(a, argparse._SubParsersAction)), None)
        if not choices or token not in choices:
            break
        current = choices[token]
    return current.prog


def _missing_subcommand(parser: argparse.ArgumentParser, what: str):
    """The ``run`` of a command group given without its subcommand (``intraoral model``)."""
    def run(args) -> int:
        choices = next(a.choices for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        raise UsageError(f"no {what} given (one of {', '.join(choices)})")
    return run


def main(argv: list[str] | None = None) -> int:
    """Run one ``intraoral`` command; return its exit status (see :mod:`synth.process` and README
    "Exit status"). Safe to call many times in one process (the tests do): warning filters and hooks
    are restored when it returns, and so are the environment and logger levels."""
    import warnings

    with warnings.catch_warnings(), _process_state_restored():
        return _main(argv)


@contextlib.contextmanager
def _process_state_restored():
    """Put back environment variables and the matplotlib logger level a run changed (a settings
    line for Mesa, a quieter logger), so the next in-process run starts from the same state."""
    import logging
    import os

    environment = dict(os.environ)
    logger = logging.getLogger("matplotlib")
    level = logger.level
    try:
        yield
    finally:
        logger.setLevel(level)
        for key in set(os.environ) - set(environment):
            del os.environ[key]
        for key, value in environment.items():
            if os.environ.get(key) != value:
                os.environ[key] = value


def _say(line: str) -> None:
    """Print ``line`` on stderr; a stderr that is gone (a closed terminal after SIGHUP) is no reason
    for a traceback."""
    try:
        print(line, file=sys.stderr)
        sys.stderr.flush()
    except (OSError, ValueError):
        pass


def _main(argv: list[str] | None) -> int:
    from synth import process

    argv = process.arguments_from_locale(sys.argv[1:] if argv is None else list(argv))
    debug = "--debug" in argv
    _pending_warnings.clear()
    _quiet_third_party_chatter(debug)
    parser = build_parser()
    with process.standard_streams_checked(), process.termination_signals_raise():
        try:
            status = _run(parser, argv)
            process.flush_stdout()
            _flush_warnings()
            return status
        except BrokenPipeError:  # `intraoral ... | head`: the reader has all it wanted
            process.silence_broken_stdout()
            return process.EXIT_OK
        except (IntraoralError, EnvironmentFailure) as exc:
            if debug:
                traceback.print_exc()
            _pending_warnings.clear()
            message = str(exc)
            if isinstance(exc, UsageError):
                message += f"; see {_command_prog(parser, argv)} --help"
            _say(f"intraoral: error: {message}")
            return process.EXIT_BAD_INPUT if isinstance(exc, IntraoralError) else process.EXIT_ENVIRONMENT
        except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM/SIGHUP raised as process.Terminated
            _pending_warnings.clear()
            if debug:
                traceback.print_exc()
            signum = getattr(exc, "signum", 2)
            _say(f"intraoral: {process.Terminated(signum).message}")
            return 128 + signum
        except Exception as exc:  # an internal fault, not the user's input, unless the system said no
            failure = process.environment_failure_of(exc)
            if debug:
                traceback.print_exc()
            _pending_warnings.clear()
            if failure is not None:
                _say(f"intraoral: error: {failure}")
                return process.EXIT_ENVIRONMENT
            _say(f"intraoral: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)")
            return process.EXIT_INTERNAL


def _run(parser: argparse.ArgumentParser, argv: list[str]) -> int:
    if not argv or all(a in ("--debug", "--quiet", "-q") for a in argv):
        raise UsageError("no command given")
    args = parser.parse_args(argv)
    _show_warnings_as_one_line(quiet=getattr(args, "quiet", False), debug=getattr(args, "debug", False))
    if not hasattr(args, "run"):
        raise UsageError("no command given")
    return int(args.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
