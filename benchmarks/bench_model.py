"""Throughput of the tongue model for one minute of speech (6,000 frames at 100 Hz).

Prints ms/frame for deformation (Eq. 1), collision handling (grid method, section 4.1.2) and
virtual EPG, each as a ratio to the paper's 10 ms/frame for collision handling, and the frames/s of
all three together against the issue's target of 20,000 frames/s. Then the command end to end:
``intraoral epg --trajectories F -o out.json`` on the same minute through ``cli.main`` (reading the
file, the stages, writing the JSON) in a new process after its start-up (the same command on a
one-frame file first: imports, caches), ``--repeats`` times, each minus the command on one frame (its
fixed part: parser, model file, tables), medians; ``--against DIR`` times another checkout (e.g. a
worktree of main) the same way, alternating.

    python benchmarks/bench_model.py [--frames 6000] [--repeats 5] [--against DIR]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synth.collision import resolve_collisions  # noqa: E402
from synth.epg import virtual_epg  # noqa: E402
from synth.model import deform, load_model  # noqa: E402

PAPER_MS_PER_FRAME = 10.0
TARGET_FRAMES_PER_S = 20_000


def smooth_trajectories(n: int, seed: int = 7) -> np.ndarray:
    """Speech-like activations: smoothed random targets every ~120 ms, within the parameter ranges."""
    rng = np.random.default_rng(seed)
    knots = np.arange(0, n + 12, 12)
    values = rng.uniform(-1, 1, (len(knots), 6))
    values[:, 0] = np.abs(values[:, 0]) * 0.8
    values[:, 4] = np.clip(values[:, 4], -1, 0.18)
    t = np.arange(n)
    return np.column_stack([np.interp(t, knots, values[:, g]) for g in range(6)])


def best_of(repeats, fn):
    """Best wall-clock time of ``repeats`` runs (and the CPU time of that run), and the result."""
    best = (float("inf"), float("inf"))
    for _ in range(repeats):
        start, cpu = time.perf_counter(), time.process_time()
        out = fn()
        wall, used = time.perf_counter() - start, time.process_time() - cpu
        best = min(best, (wall, used))
    return best, out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--against", metavar="DIR", help="another checkout to time end to end as well")
    args = parser.parse_args(argv)
    model = load_model()
    acts = smooth_trajectories(args.frames)
    virtual_epg(model, resolve_collisions(model, deform(model, acts[:10])))  # warm caches
    t_def, planned = best_of(args.repeats, lambda: deform(model, acts))
    t_col, shapes = best_of(args.repeats, lambda: resolve_collisions(model, planned))
    t_epg, epg = best_of(args.repeats, lambda: virtual_epg(model, shapes))
    n = args.frames
    print(f"{n} frames ({n / 100:.0f} s of speech at 100 Hz), best of {args.repeats} runs "
          f"(wall clock; CPU time in brackets, which a busy machine inflates less)")
    total = cpu_total = 0.0
    for name, (t, cpu) in (("deformation (Eq. 1)", t_def), ("collision (grid)", t_col), ("virtual EPG", t_epg)):
        ms = 1000 * t / n
        total += t
        cpu_total += cpu
        print(f"  {name:<22} {ms:8.4f} ms/frame ({1000 * cpu / n:.4f})  {n / t:9.0f} frames/s  "
              f"{PAPER_MS_PER_FRAME / ms:6.0f}x faster than the paper's {PAPER_MS_PER_FRAME:g} ms/frame")
    fps = n / total
    print(f"  {'all three':<22} {1000 * total / n:8.4f} ms/frame ({1000 * cpu_total / n:.4f})  {fps:9.0f} frames/s  "
          f"(CPU {n / cpu_total:.0f} frames/s; target {TARGET_FRAMES_PER_S}: "
          f"{'met' if fps >= TARGET_FRAMES_PER_S else 'NOT met'})")
    print(f"  contacts in {np.mean(epg.contacts.any(axis=1)):.0%} of the frames, "
          f"{np.mean(np.any(shapes.vertices != planned.vertices, axis=(1, 2))):.0%} of the frames corrected")
    # EPG skips frames without any touching vertex; its worst case is contact in every frame.
    closure = np.tile([[0.0, 0.4, 0.6, 0.8, 0.1, 0.3]], (n, 1)) + 0.05 * np.sin(np.arange(n) / 7.0)[:, None]
    closure[:, 4] = np.minimum(closure[:, 4], 0.18)
    held = resolve_collisions(model, deform(model, closure))
    (t_worst, cpu_worst), worst = best_of(args.repeats, lambda: virtual_epg(model, held))
    total_worst = total - t_epg[0] + t_worst
    print(f"  worst case for EPG (contact in {np.mean(worst.contacts.any(axis=1)):.0%} of the frames): "
          f"{1000 * t_worst / n:.4f} ms/frame, all three {n / total_worst:.0f} frames/s")
    end_to_end(acts, args.repeats, args.against)
    return 0


END_TO_END_SCRIPT = """
import json, os, sys, time
sys.path.insert(0, {root!r})
os.chdir({root!r})
start = time.perf_counter()
import cli
one, minute, out, repeats = sys.argv[1:5]
def run(source):
    wall, cpu = time.perf_counter(), time.process_time()
    code = cli.main(["epg", "--trajectories", source, "-o", out, "-q"])
    assert code == 0, code
    return time.perf_counter() - wall, time.process_time() - cpu
run(one)  # start-up: imports and first-use caches (paid once per process)
startup = time.perf_counter() - start
runs, fixed = [], []
for _ in range(int(repeats)):  # a command's own fixed part (parser, model file, its tables) is start-up too
    fixed.append(run(one))
    runs.append(run(minute))
print(json.dumps({{"startup": startup, "runs": runs, "fixed": fixed}}))
"""


def end_to_end(acts: np.ndarray, repeats: int, against: str | None) -> None:
    """``intraoral epg --trajectories`` on ``acts`` as a user runs it (``cli.main``: reading the file,
    deformation, collisions, EPG, writing the JSON), start-up subtracted once: each checkout runs in
    a new process that first runs the command on a one-frame file and then times it on the minute
    ``repeats`` times (median and best, wall and CPU); the checkouts alternate."""
    import json
    import os
    import subprocess
    import tempfile

    from synth.formats import write_trajectories
    from synth.types import Trajectories

    roots = [("this checkout", Path(__file__).resolve().parents[1])]
    if against:
        roots.append((f"{against}", Path(against).resolve()))
    load_before = os.getloadavg()[0]
    runs: dict[str, list] = {name: [] for name, _ in roots}
    fixed: dict[str, list] = {name: [] for name, _ in roots}
    startups: dict[str, list] = {name: [] for name, _ in roots}
    with tempfile.TemporaryDirectory() as folder:
        minute, one = Path(folder) / "minute.csv", Path(folder) / "one.csv"
        n = len(acts)
        write_trajectories(Trajectories(times_s=np.arange(n) / 100.0, values=acts), minute)
        write_trajectories(Trajectories(times_s=np.zeros(1), values=acts[:1]), one)
        for _ in range(2):  # alternating, so that both see the same load
            for name, root in roots:
                env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
                done = subprocess.run([sys.executable, "-c", END_TO_END_SCRIPT.format(root=str(root)), str(one),
                                       str(minute), str(Path(folder) / "out.json"), str(max(1, repeats))],
                                      capture_output=True, text=True, env=env, check=True)
                report = json.loads(done.stdout.strip().splitlines()[-1])
                runs[name] += report["runs"]
                fixed[name] += report["fixed"]
                startups[name].append(report["startup"])
    print(f"intraoral epg --trajectories (a minute, {n} frames) -o out.json, end to end (cli.main) minus the same "
          f"command on one frame, in the process after its start-up, median of {len(runs[roots[0][0]])} pairs, "
          f"load {load_before:.1f} -> {os.getloadavg()[0]:.1f}:")
    for name, _ in roots:
        wall = np.median([w for w, _ in runs[name]]) - np.median([w for w, _ in fixed[name]])
        cpu = np.median([c for _, c in runs[name]]) - np.median([c for _, c in fixed[name]])
        print(f"  {name:<28} {n / wall:8.0f} frames/s wall ({wall:.3f} s), {n / cpu:8.0f} frames/s CPU ({cpu:.3f} s); "
              f"one frame {np.median([w for w, _ in fixed[name]]):.3f} s, process start-up {min(startups[name]):.2f} s; "
              f"target {TARGET_FRAMES_PER_S}: {'met' if n / wall >= TARGET_FRAMES_PER_S else 'NOT met'} (wall)")


if __name__ == "__main__":
    sys.exit(main())
