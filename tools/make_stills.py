"""Regenerate the README's stills (deterministic): ``python tools/make_stills.py [--out docs] [--list]``.

Writes, through ``intraoral still`` (run in this process):

- ``docs/still-sagittal.png``, ``docs/still-three-quarter.png``, ``docs/still-palate.png``: the three
  views of "Sju sjösjuka sjömän på ett skepp" (/k/ of *sjösjuka*, /t/ of *ett*);
- ``docs/still-phone-NAME.png``: one phone each, in the middle of the phone in a carrier word, in
  the sagittal view with the live palatogram and the caption (``--layout sagittal+epg --caption``),
  so that lips (spread, protruded, compressed, shut, on the incisors), velum (raised or lowered)
  and the tongue's contact (the inset's red electrodes) can be compared at a glance.

``--list`` prints the commands instead of running them (the README shows them).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SENTENCE = "Sju sjösjuka sjömän på ett skepp"
VIEW_STILLS = (("sagittal", 1.06), ("three-quarter", 1.06), ("palate", 2.16))
VIEW_SIZE = "480x360"

PHONE_SIZE = "360x270"
PHONES: tuple[tuple[str, str, str], ...] = (
    # (phone, carrier word, file name): vowels by lip shape, then consonants by place
    ("iː", "sil", "i"),     # spread lips
    ("yː", "syl", "y"),     # out-rounded: protruded
    ("ʉː", "ful", "u-bar"),  # in-rounded: compressed, hardly protruded
    ("uː", "sol", "u"),     # out-rounded, the strongest protrusion
    ("ɑː", "tak", "a"),     # open jaw, neutral lips
    ("p", "apa", "p"),      # lips shut
    ("f", "afa", "f"),      # lower lip on the upper incisors
    ("m", "ama", "m"),      # lips shut, velum lowered
    ("n", "ana", "n"),      # alveolar closure, velum lowered
    ("ŋː", "ånga", "ng"),   # velar closure, velum lowered (long after a short vowel)
    ("t", "ata", "t"),      # alveolar closure, velum raised
    ("s", "asa", "s"),      # alveolar groove
    ("l", "ala", "l"),      # alveolar contact, open sides
    ("k", "aka", "k"),      # velar closure, velum raised
)


def phone_midpoint(word: str, phone: str) -> float:
    """The middle (s) of the first ``phone`` in ``word``'s timeline (as `still` makes it)."""
    from synth import pipeline

    timeline = pipeline.timeline_from_input(word)
    for p in timeline.phones:
        if p.phone == phone:
            return round(0.5 * (p.start + p.end), 3)
    raise SystemExit(f"make_stills: {word!r} has no /{phone}/ (phones: {[p.phone for p in timeline.phones]})")


def commands(out: Path) -> list[list[str]]:
    """The ``intraoral`` argument lists of every still."""
    runs = [["still", SENTENCE, "--at", f"{t:g}", "--view", view, "--size", VIEW_SIZE,
             "-o", str(out / f"still-{view}.png")] for view, t in VIEW_STILLS]
    for phone, word, name in PHONES:
        runs.append(["still", word, "--at", f"{phone_midpoint(word, phone):g}", "--layout", "sagittal+epg",
                     "--caption", "--size", PHONE_SIZE, "-o", str(out / f"still-phone-{name}.png")])
    return runs


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs"), help="folder of the PNGs (default docs/)")
    parser.add_argument("--list", action="store_true", help="print the commands, run nothing")
    args = parser.parse_args(argv)
    out = Path(args.out)
    import shlex

    import cli

    for run in commands(out):
        if args.list:
            shown = [str(Path(a).relative_to(ROOT)) if a.startswith(str(ROOT)) else a for a in run]
            print("intraoral " + " ".join(shlex.quote(a) for a in shown))
            continue
        status = cli.main(run + ["-q"])
        if status:
            return status
        print(run[-1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
