"""Real-time factor of the built-in voices on a Swedish utterance of more than 10 s.

    python benchmarks/bench_audio.py [--repeat N] [--sample-rate HZ]

Prints the utterance's duration, the time to synthesise it (best of N runs, after a warm-up), split
into control tracks and signal synthesis, and the real-time factor (audio seconds per second of
computing), for the formant voice and the articulatory voice (whose time includes the trajectories,
shapes with collisions, area functions and acoustics), the two alternating in one run.
Target (issues 5 and 9): at least 20x faster than real time on a 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TEXT = ("Sju sjösjuka sjömän på ett skepp. Det var en gång en liten flicka som bodde i ett hus vid "
        "havet. Varje morgon gick hon ner till stranden och tittade på båtarna som seglade förbi. "
        "Hon drömde om att en dag få följa med ut på det stora blå havet, långt bort till andra länder.")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--sample-rate", type=int, default=22050)
    args = parser.parse_args()

    from synth.audio import formant_voice
    from synth.formant import control_tracks, load_formant_rules, synthesise
    from synth.frontend import analyse
    from synth.timing import build_timeline

    timeline = build_timeline(analyse(TEXT))
    duration = timeline.duration_s
    rules = load_formant_rules()
    formant_voice(timeline, sample_rate=args.sample_rate)  # warm-up
    from synth.articulatory import articulatory_tracks, articulatory_voice

    articulatory_voice(timeline, sample_rate=args.sample_rate)  # warm-up
    best_total = best_tracks = best_synth = float("inf")
    best_art = best_art_tracks = best_art_synth = float("inf")
    cpu_art = cpu_formant = float("inf")
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        tracks, _ = articulatory_tracks(timeline, args.sample_rate, rules=rules)
        t1 = time.perf_counter()
        synthesise(tracks, rules)
        t2 = time.perf_counter()
        c0 = time.process_time()
        articulatory_voice(timeline, sample_rate=args.sample_rate)
        t3 = time.perf_counter()
        cpu_art = min(cpu_art, time.process_time() - c0)
        best_art_tracks, best_art_synth = min(best_art_tracks, t1 - t0), min(best_art_synth, t2 - t1)
        best_art = min(best_art, t3 - t2)
        t0 = time.perf_counter()
        tracks = control_tracks(timeline, args.sample_rate, rules)
        t1 = time.perf_counter()
        synthesise(tracks, rules)
        t2 = time.perf_counter()
        c0 = time.process_time()
        formant_voice(timeline, sample_rate=args.sample_rate)
        t3 = time.perf_counter()
        cpu_formant = min(cpu_formant, time.process_time() - c0)
        best_tracks, best_synth = min(best_tracks, t1 - t0), min(best_synth, t2 - t1)
        best_total = min(best_total, t3 - t2)
    print(f"utterance: {len(timeline.phones)} phones, {duration:.2f} s of audio at {args.sample_rate} Hz")
    print(f"control tracks: {best_tracks * 1000:8.1f} ms")
    print(f"synthesis:      {best_synth * 1000:8.1f} ms")
    print(f"formant_voice:  {best_total * 1000:8.1f} ms (best of {args.repeat})")
    print(f"real-time factor: {duration / best_total:.1f}x faster than real time (target >= 20x)")
    print(f"articulatory tracks (trajectories, shapes, areas, acoustics): {best_art_tracks * 1000:8.1f} ms")
    print(f"articulatory synthesis: {best_art_synth * 1000:8.1f} ms")
    print(f"articulatory_voice: {best_art * 1000:8.1f} ms (best of {args.repeat})")
    print(f"articulatory real-time factor: {duration / best_art:.1f}x faster than real time (target >= 20x)")
    print(f"CPU time (this process; less sensitive to other load than the wall clock): formant "
          f"{cpu_formant * 1000:.0f} ms = {duration / cpu_formant:.1f}x, articulatory {cpu_art * 1000:.0f} ms = "
          f"{duration / cpu_art:.1f}x real time")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"peak memory of this process (front end, timing, voice): {peak_mb:.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
