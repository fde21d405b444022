"""The ``intraoral`` command line: argument parsing and error reporting only, no logic.

Every subcommand calls one function of the Python API. Bad input raises ``IntraoralError``, printed
as one line on stderr with exit status 2; any other exception is an internal fault (exit status 1).
``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path

from synth.errors import IntraoralError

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
        path = Path(args.text_file)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise IntraoralError(f"{path}: cannot read text file: {exc.strerror}") from None
        try:
            return data.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise IntraoralError(f"{path}: byte {exc.start}: not UTF-8 text") from None
    if args.text == "-":
        return sys.stdin.read()
    if args.text is None and getattr(args, "_text_required", True):
        raise IntraoralError("no text given: pass TEXT, '-' for standard input, or --text-file FILE")
    return args.text


def common_options() -> argparse.ArgumentParser:
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks for errors")
    parent.add_argument("--quiet", "-q", action="store_true", default=argparse.SUPPRESS,
                        help="print nothing but errors (no progress bar)")
    return parent


def info(args: argparse.Namespace, message: str) -> None:
    """Print a progress/info message on stderr unless ``--quiet``."""
    if not getattr(args, "quiet", False):
        print(message, file=sys.stderr)


# --------------------------------------------------------------------------------------------------
# Front end: phonemes, demo


def register_frontend(sub, parent) -> None:
    p = sub.add_parser("phonemes", parents=[parent], help="Swedish text -> syllabified phones with stress and accent")
    add_text_arguments(p)
    p.add_argument("--format", choices=("text", "json"), default="text")
    p.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of standard output")
    p.set_defaults(run=run_phonemes)


def run_phonemes(args) -> int:
    """Text with no words (empty, blank, only punctuation) is bad input: one line, exit status 2."""
    from synth.frontend import analyse, format_utterance

    utterance = analyse(read_text_argument(args), user_lexicons=args.lexicon)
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
    """Write ``text`` to ``--output`` atomically, or to standard output."""
    if getattr(args, "output", None):
        from synth.atomic import write_text_atomic

        write_text_atomic(args.output, text)
    else:
        sys.stdout.write(text)


# --------------------------------------------------------------------------------------------------
# Timing and trajectories: timeline, trajectories, plot


def register_timing(sub, parent) -> None:
    return None


# --------------------------------------------------------------------------------------------------
# Tongue model: model build/info, epg


def register_model(sub, parent) -> None:
    return None


# --------------------------------------------------------------------------------------------------
# Fitting and kinematic control: fit epg, fit lca, ema


def register_fit(sub, parent) -> None:
    return None


# --------------------------------------------------------------------------------------------------
# Audio: audio


def register_audio(sub, parent) -> None:
    return None


# --------------------------------------------------------------------------------------------------
# Rendering: render, still


def register_render(sub, parent) -> None:
    return None


# --------------------------------------------------------------------------------------------------
# The whole job: synth, demo


def register_synth(sub, parent) -> None:
    p = sub.add_parser("demo", parents=[parent], help=f"run the built-in demo on {DEMO_TEXT!r}")
    p.set_defaults(run=run_demo)


def run_demo(args) -> int:
    from synth.frontend import analyse, format_utterance

    sys.stdout.write(format_utterance(analyse(DEMO_TEXT)))
    return 0


# --------------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parent = common_options()
    parser = argparse.ArgumentParser(
        prog="intraoral",
        description="Rule-based Swedish text-to-intraoral-speech synthesiser.",
        parents=[parent],
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for register in (register_frontend, register_timing, register_model, register_fit,
                     register_audio, register_render, register_synth):
        register(sub, parent)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    debug = getattr(args, "debug", False)
    if not hasattr(args, "run"):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.run(args) or 0)
    except IntraoralError as exc:
        if debug:
            traceback.print_exc()
        print(f"intraoral: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("intraoral: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except Exception as exc:  # an internal fault, not the user's input
        if debug:
            traceback.print_exc()
        print(f"intraoral: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
