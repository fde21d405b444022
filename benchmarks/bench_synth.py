"""End-to-end benchmark: a ~10 s Swedish text -> MP4 at 640x480, 50 fps, 4x MSAA.

Prints the time of every stage and the real-time factor (seconds of speech per second of work).
Target (issue 5): the whole video at least 2x faster than real time on a 2-core machine.

    python benchmarks/bench_synth.py [--size 640x480] [--fps 50] [--no-msaa]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TEXT = ("Sju sjösjuka sjömän på ett skepp. Tjugo kjolar hänger i kyrkan, och barnen leker i parken. "
        "Flickan har en vit hatt och en stor hund.")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--fps", type=float, default=50.0)
    parser.add_argument("--no-msaa", action="store_true")
    args = parser.parse_args()

    start = time.perf_counter()
    import synth.formant  # noqa: F401  (imports scipy.signal: a one-off start-up cost, not a stage)
    import render.video  # noqa: F401
    import_s = time.perf_counter() - start
    from synth.audio import formant_voice
    from synth.collision import resolve_collisions
    from synth.epg import virtual_epg
    from synth.frontend import analyse
    from synth.model import deform, load_model
    from synth.pipeline import Result
    from synth.timing import build_timeline
    from synth.trajectory import build_trajectories

    stages: list[tuple[str, float]] = []

    def timed(name, fn, *a, **k):
        start = time.perf_counter()
        value = fn(*a, **k)
        stages.append((name, time.perf_counter() - start))
        return value

    model = timed("load model", load_model)
    utterance = timed("front end", analyse, TEXT)
    timeline = timed("timing", build_timeline, utterance)
    trajectories = timed("trajectories", build_trajectories, timeline)
    planned = timed("deformation", deform, model, trajectories.values)
    shapes = timed("collision", resolve_collisions, model, planned)
    epg = timed("virtual EPG", virtual_epg, model, shapes)
    audio = timed("formant voice", formant_voice, timeline, sample_rate=22050)
    result = Result(trajectories=trajectories, shapes=shapes, epg=epg, model=model, timeline=timeline,
                    utterance=utterance, audio=audio, sample_rate=22050)
    with tempfile.TemporaryDirectory() as folder:
        timed("render + encode", result.write_video, Path(folder) / "bench.mp4", size=args.size, fps=args.fps,
              msaa=0 if args.no_msaa else 4)

    speech_s = result.duration_s
    total = sum(t for _, t in stages)
    print(f"text: {len(TEXT)} characters, {speech_s:.2f} s of speech, {trajectories.n_frames} model frames, "
          f"{int(round(speech_s * args.fps))} video frames at {args.size}, {args.fps:g} fps, "
          f"msaa {'off' if args.no_msaa else '4x'}")
    for name, seconds in stages:
        print(f"  {name:<16} {seconds * 1000:9.1f} ms   {speech_s / seconds if seconds else float('inf'):8.1f}x real time")
    print(f"  (start-up imports {import_s * 1000:.0f} ms, once per process, not counted)")
    print(f"  {'total':<16} {total * 1000:9.1f} ms   {speech_s / total:8.2f}x real time (target >= 2x)")


if __name__ == "__main__":
    main()
