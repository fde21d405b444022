"""End-to-end benchmark: a ~10 s Swedish text -> MP4 at 640x480, 50 fps, 4x MSAA.

Prints the time of every stage and the real-time factor (seconds of speech per second of work),
then, in the same run, the two ceilings of the video: drawing alone (frames made and dropped) and
encoding alone (frames drawn beforehand), with CPU seconds per video frame. Target (issue 12): the
whole text -> MP4 at least 2.5x faster than real time on a 2-core machine when it is idle.

``--memory`` also runs ``intraoral synth`` as a new process on the 10 s text and on a text of about
10 minutes at 320x240 and prints the peak memory (RSS) of both (target: below 600 MB and within
20 % of each other).

    python benchmarks/bench_synth.py [--size 640x480] [--fps 50] [--no-msaa] [--memory]
"""

from __future__ import annotations

import argparse
import os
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
    parser.add_argument("--memory", action="store_true", help="peak RSS of synth on 10 s and 10 min of speech")
    parser.add_argument("--long-copies", type=int, default=60,
                        help="copies of the text in --memory's long text (60: about 10 minutes)")
    parser.add_argument("--voice", default=None, help="voice to time (default: the default voice of synth)")
    args = parser.parse_args()

    start = time.perf_counter()
    import synth.formant  # noqa: F401
    import synth.articulatory  # noqa: F401
    import scipy.signal  # noqa: F401  (the voices import it on first use: start-up, not a stage)
    import render.video  # noqa: F401
    import_s = time.perf_counter() - start
    from synth.audio import voice_function
    from synth.pipeline import DEFAULT_VOICE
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
    voice = args.voice or DEFAULT_VOICE
    audio = timed(f"{voice} voice", voice_function(voice), timeline, sample_rate=22050)
    result = Result(trajectories=trajectories, shapes=shapes, epg=epg, model=model, timeline=timeline,
                    utterance=utterance, audio=audio, sample_rate=22050)
    with tempfile.TemporaryDirectory() as folder:
        timed("render + encode", result.write_video, Path(folder) / "bench.mp4", size=args.size, fps=args.fps,
              msaa=0 if args.no_msaa else 4)

    speech_s = result.duration_s
    total = sum(t for _, t in stages)
    print(f"text: {len(TEXT)} characters, {speech_s:.2f} s of speech, {trajectories.n_frames} model frames, "
          f"load {os.getloadavg()[0]:.1f}, "
          f"{int(round(speech_s * args.fps))} video frames at {args.size}, {args.fps:g} fps, "
          f"msaa {'off' if args.no_msaa else '4x'}")
    for name, seconds in stages:
        print(f"  {name:<16} {seconds * 1000:9.1f} ms   {speech_s / seconds if seconds else float('inf'):8.1f}x real time")
    print(f"  (start-up imports {import_s * 1000:.0f} ms, once per process, not counted)")
    print(f"  {'total':<16} {total * 1000:9.1f} ms   {speech_s / total:8.2f}x real time (target >= 2.5x)")
    ceilings(result, args)
    if args.memory:
        memory(args.long_copies)


def ceilings(result, args) -> None:
    """Drawing alone and encoding alone, on this result's frames, in CPU and wall seconds."""
    import os

    import numpy as np

    from render.frames import video_frame_count, video_frames_from_chunks
    from render.video import write_video

    fps = args.fps
    msaa = 0 if args.no_msaa else 4
    n = video_frame_count(result.duration_s, fps)
    kept = []
    start, cpu = time.perf_counter(), _cpu()
    for k, frame in enumerate(video_frames_from_chunks(result.model, result.shape_chunks(), duration_s=result.duration_s,
                                                       fps=fps, size=args.size, msaa=msaa)):
        if k < 100:
            kept.append(frame.copy())
    render_wall, render_cpu = time.perf_counter() - start, _cpu() - cpu
    with tempfile.TemporaryDirectory() as folder:
        start, cpu = time.perf_counter(), _cpu()
        write_video(Path(folder) / "encode.mp4", (kept[k % len(kept)] for k in range(n)), fps=fps,
                    audio=np.asarray(result.audio), sample_rate=result.sample_rate, total_frames=n)
        encode_wall, encode_cpu = time.perf_counter() - start, _cpu() - cpu
    speech_s = result.duration_s
    print(f"  ceilings ({n} frames; load {os.getloadavg()[0]:.1f}):")
    print(f"    drawing only   {speech_s / render_wall:6.2f}x real time  {render_cpu / n * 1000:6.1f} ms CPU per frame")
    print(f"    encoding only  {speech_s / encode_wall:6.2f}x real time  {encode_cpu / n * 1000:6.1f} ms CPU per frame")


def _cpu() -> float:
    import os

    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


PEAK_SCRIPT = """
import sys
sys.path.insert(0, {root!r})
import cli
code = cli.main(sys.argv[1:])
# VmHWM, not ru_maxrss: Linux carries the forking parent's peak over exec into ru_maxrss
peak_kb = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM:"))
print(peak_kb // 1024, file=sys.stderr)
sys.exit(code)
"""


def memory(long_repeats: int) -> None:
    """Peak RSS (MB) of ``intraoral synth`` at 320x240 on the text and on ``long_repeats`` copies of it."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    peaks = {}
    with tempfile.TemporaryDirectory() as folder:
        for name, text in (("short", TEXT), ("long", " ".join([TEXT] * long_repeats))):
            source = Path(folder) / f"{name}.txt"
            source.write_text(text, encoding="utf-8")
            start = time.perf_counter()
            done = subprocess.run([sys.executable, "-c", PEAK_SCRIPT.format(root=str(root)), "synth", "--text-file",
                                   str(source), "--size", "320x240", "-q", "-o", str(Path(folder) / f"{name}.mp4")],
                                  capture_output=True, text=True, check=True)
            peaks[name] = (int(done.stderr.split()[-1]), time.perf_counter() - start)
    (short, t_short), (long, t_long) = peaks["short"], peaks["long"]
    print(f"  peak RSS of intraoral synth at 320x240: {short} MB for the 10 s text ({t_short:.0f} s), {long} MB for "
          f"{long_repeats} copies of it, about {long_repeats * 10 / 60:.0f} min ({t_long:.0f} s): "
          f"{(long / short - 1) * 100:+.0f} % (targets: below 600 MB, within 20 %)")


if __name__ == "__main__":
    main()
