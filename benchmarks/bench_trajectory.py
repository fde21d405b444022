"""Trajectory generation throughput: frames per second for about 60 s of Swedish speech.

Run from the repository root:  python benchmarks/bench_trajectory.py [--seconds 60] [--repeat 5]
Prints the timeline size, the best and median time of build_trajectories, frames/s (target
>= 100,000) and, for comparison, the timing (durations) stage.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synth.timing import build_timeline  # noqa: E402
from synth.trajectory import build_trajectories  # noqa: E402
from synth.types import Syllable, Utterance, Word  # noqa: E402

SENTENCE = "Sju sjösjuka sjömän på ett skepp tvättade sina kläder, och solen sken över havet."


def long_utterance(seconds: float) -> Utterance:
    """About ``seconds`` of speech: the front end's analysis of a repeated sentence (or, when the
    front end is absent, hand-built words), one phrase per sentence."""
    try:
        from synth.frontend import analyse

        one = analyse(SENTENCE)
    except Exception:  # front end unavailable: fall back to hand-built syllables
        words = [Word("tala", [Syllable(["t", "ɑː"], 1), Syllable(["l", "a"], 0)], 2),
                 Word("sjösjuka", [Syllable(["ɧ", "øː"], 1), Syllable(["ɧ", "ʉː"], 2), Syllable(["k", "a"], 0)], 2),
                 Word("tack", [Syllable(["t", "a", "kː"], 1)], 1)]
        one = Utterance("tala sjösjuka tack", words, [(0, 3)])
    per = build_timeline(one).duration_s
    copies = max(1, math.ceil(seconds / per))
    words, phrases = [], []
    for _ in range(copies):
        base = len(words)
        words.extend(one.words)
        phrases.extend((a + base, b + base) for a, b in (one.phrases or [(0, len(one.words))]))
    return Utterance(" ".join([SENTENCE] * copies), words, phrases)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()

    utterance = long_utterance(args.seconds)
    start = time.perf_counter()
    timeline = build_timeline(utterance)
    timing_s = time.perf_counter() - start
    build_trajectories(timeline)  # warm the rule caches
    runs = []
    for _ in range(args.repeat):
        start = time.perf_counter()
        traj = build_trajectories(timeline)
        runs.append(time.perf_counter() - start)
    best, median = min(runs), statistics.median(runs)
    n = traj.n_frames
    print(f"timeline: {timeline.duration_s:.1f} s of speech, {len(timeline.phones)} phones, "
          f"{len(timeline.words)} words; build_timeline {timing_s * 1000:.1f} ms")
    print(f"build_trajectories: {n} frames at 100 Hz, best {best * 1000:.1f} ms, median {median * 1000:.1f} ms")
    print(f"frames/s: {n / best:,.0f} (best), {n / median:,.0f} (median); target >= 100,000 "
          f"-> {'met' if n / median >= 100_000 else 'NOT met'}")
    print(f"real-time factor: {timeline.duration_s / median:,.0f}x faster than real time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
