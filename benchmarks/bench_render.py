"""Rendering and encoding throughput: 10 s of tongue movement at 640x480, 50 fps, 4x MSAA.

Prints frames/s of rendering alone, of encoding alone (H.264 veryfast + AAC), and of the whole
video (render and encode side by side, as ``write_video`` does), with the real-time factor
(seconds of video per second of work). Target (issue 5): the whole video >= 2x real time.
Uses the shipped tongue model when it is there, else the test suite's stand-in model. CPU time
(this process and its children) is printed too: on a busy machine wall times say little.

    python benchmarks/bench_render.py [--size 640x480] [--fps 50] [--seconds 10] [--no-msaa]
                                      [--view sagittal] [--encoder auto|thread|process] [--repeat N]

``--repeat N`` makes the whole video N times and reports the fastest run (on a shared machine the
least disturbed one).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
# as `intraoral` does (cli.py): OpenBLAS's idle threads spin after every product and take the
# CPUs llvmpipe draws with (before numpy is imported, which reads it once)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from synth.types import Shapes  # noqa: E402


def load_model_and_shapes(seconds: float):
    """The model and ``seconds`` of smooth, speech-like parameter movement at 100 Hz."""
    n = int(round(seconds * 100))
    t = np.arange(n) / 100.0
    activations = np.zeros((n, 6))
    rates_hz = (2.9, 4.1, 3.3, 5.2, 2.3, 1.7)
    for g, rate in enumerate(rates_hz):
        activations[:, g] = 0.7 * np.sin(2 * np.pi * rate * t + g)
    activations[:, 4] = np.clip(activations[:, 4], -1.0, 0.18)  # TA's range
    try:
        from synth.model import deform, load_model

        model = load_model()
        shapes = deform(model, activations)
        source = "shipped model (synth/models/default_speaker.npz)"
        shapes.times_s = t
    except (ImportError, FileNotFoundError, OSError) as exc:
        sys.path.insert(0, str(ROOT / "tests"))
        from fixtures_render import stand_in_deform, stand_in_model

        model = stand_in_model()
        R, tr = model.jaw_transform(activations[:, 0])
        shapes = Shapes(times_s=t, vertices=stand_in_deform(model, activations), jaw_rotation=R,
                        jaw_translation=tr)
        source = f"stand-in model (shipped model unavailable: {type(exc).__name__})"
    return model, shapes, source


def cpu_seconds() -> float:
    times = os.times()
    return times.user + times.system + times.children_user + times.children_system


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--fps", type=float, default=50.0)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--view", default="sagittal")
    parser.add_argument("--no-msaa", action="store_true")
    parser.add_argument("--msaa", type=int, default=4, help="samples per pixel (default 4)")
    parser.add_argument("--encoder", default="auto", choices=("auto", "thread", "process"))
    parser.add_argument("--repeat", type=int, default=1, help="make the whole video N times, report the fastest")
    args = parser.parse_args()

    from render.frames import video_frames
    from render.scene import Renderer, parse_size
    from render.video import write_video

    size = parse_size(args.size)
    msaa = 0 if args.no_msaa else args.msaa
    model, shapes, source = load_model_and_shapes(args.seconds)
    n_frames = int(round(args.seconds * args.fps))
    audio_rate = 22050
    audio = (0.1 * np.sin(2 * np.pi * 140 * np.arange(int(args.seconds * audio_rate)) / audio_rate)).astype(np.float32)
    print(f"{source}; {args.seconds:g} s at {size[0]}x{size[1]}, {args.fps:g} fps ({n_frames} frames), "
          f"{args.view} view, msaa {msaa or 'off'}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")

    # 1. rendering alone
    with Renderer(model, size=size, view=args.view, msaa=msaa) as renderer:
        frames_iter = video_frames(model, shapes, None, fps=args.fps, renderer=renderer)
        start_wall, start_cpu = time.perf_counter(), cpu_seconds()
        kept = []
        for k, frame in enumerate(frames_iter):
            if k < 100:
                kept.append(frame)
        render_wall, render_cpu = time.perf_counter() - start_wall, cpu_seconds() - start_cpu

    with tempfile.TemporaryDirectory() as folder:
        # 2. encoding alone (the first 100 rendered frames, cycled)
        start_wall, start_cpu = time.perf_counter(), cpu_seconds()
        write_video(Path(folder) / "encode.mp4", (kept[k % len(kept)] for k in range(n_frames)), fps=args.fps,
                    audio=audio, sample_rate=audio_rate, total_frames=n_frames, encoder=args.encoder)
        encode_wall, encode_cpu = time.perf_counter() - start_wall, cpu_seconds() - start_cpu

        # 3. the whole video: render and encode side by side
        runs = []
        for _ in range(max(1, args.repeat)):
            start_wall, start_cpu = time.perf_counter(), cpu_seconds()
            write_video(Path(folder) / "whole.mp4",
                        video_frames(model, shapes, None, fps=args.fps, view=args.view, size=size, msaa=msaa),
                        fps=args.fps, audio=audio, sample_rate=audio_rate, total_frames=n_frames,
                        encoder=args.encoder)
            runs.append((time.perf_counter() - start_wall, cpu_seconds() - start_cpu))
        whole_wall, whole_cpu = min(runs)
        if len(runs) > 1:
            print(f"  whole video, {len(runs)} runs: " + ", ".join(f"{w:.2f} s" for w, _ in runs))

    def line(name, wall, cpu):
        print(f"  {name:<22} {n_frames / wall:7.1f} frames/s  {wall:6.2f} s wall  {cpu:6.2f} s CPU  "
              f"{args.seconds / wall:5.2f}x real time")

    line("render", render_wall, render_cpu)
    line(f"encode ({args.encoder})", encode_wall, encode_cpu)
    line("whole video", whole_wall, whole_cpu)
    verdict = "meets" if args.seconds / whole_wall >= 2.0 else "misses"
    print(f"  real-time factor of the whole video: {args.seconds / whole_wall:.2f}x ({verdict} the 2x target)")
    cores = os.cpu_count() or 1
    bound = whole_cpu / cores
    print(f"  CPU per video frame: {whole_cpu / n_frames * 1000:.1f} ms (render {render_cpu / n_frames * 1000:.1f}, "
          f"encode {encode_cpu / n_frames * 1000:.1f}); on an idle machine the whole video needs at least "
          f"{bound:.2f} s ({args.seconds / bound:.2f}x real time at best with {cores} CPUs busy)")


if __name__ == "__main__":
    main()
