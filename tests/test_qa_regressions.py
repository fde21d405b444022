"""Regression tests for bugs found by walking through the README as a user would.

Each test names the command that showed the bug; each fails on the code before its fix.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import run_cli


# --------------------------------------------------------------------------------------------------
# Output files


def test_output_files_get_the_usual_permissions_not_private_ones(tmp_path):
    """`intraoral timeline hej -o x.json` left x.json at mode 0600 (mkstemp's), unreadable by others."""
    out = tmp_path / "x.json"
    umask = os.umask(0o022)
    try:
        result = run_cli("timeline", "hej", "-o", str(out))
    finally:
        os.umask(umask)
    assert result.returncode == 0, result.stderr
    assert stat.S_IMODE(out.stat().st_mode) == 0o644


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc")
def test_output_folder_where_no_file_can_be_created_is_bad_input_not_an_internal_fault():
    """`intraoral epg hej -o /proc/x.png` gave 'internal error: FileNotFoundError' (exit 1)."""
    result = run_cli("timeline", "hej", "-o", "/proc/qa-cannot-write.json")
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "/proc/qa-cannot-write.json: cannot write output" in lines[0]
    assert "Traceback" not in result.stderr


# --------------------------------------------------------------------------------------------------
# Trajectory files at another frame rate


def _write_csv(path: Path, times: np.ndarray, values: np.ndarray) -> None:
    rows = ["time,JH,TB,TD,TT,TA,TW"] + [",".join(f"{x:.6f}" for x in (t, *v)) for t, v in zip(times, values)]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")


def _tracks_200_hz(duration_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    times = np.arange(int(round(duration_s * 200)) + 1) / 200.0
    values = np.zeros((times.size, 6))
    values[:, 0] = 0.5 * np.sin(np.pi * times / duration_s)  # JH opens and closes once
    values[:, 3] = 0.9 * np.sin(2 * np.pi * times / duration_s)
    return times, values


def test_a_200_hz_trajectory_file_is_resampled_to_100_hz(tmp_path):
    """`intraoral render t200.csv --audio x.wav` refused a matching WAV ('the timing 3.890 s') and,
    without audio, made a video twice as long: every row was taken for 1/100 s."""
    from synth.formats import read_trajectories

    times, values = _tracks_200_hz(1.0)
    source = tmp_path / "t200.csv"
    _write_csv(source, times, values)
    traj = read_trajectories(source)
    assert traj.n_frames == 101
    np.testing.assert_allclose(traj.times_s, np.arange(101) / 100.0, atol=1e-9)
    np.testing.assert_allclose(traj.values[50], values[100], atol=1e-6)  # t = 0.5 s in both
    kept = read_trajectories(source, frame_rate_hz=None)
    assert kept.n_frames == times.size


def test_epg_of_a_200_hz_trajectory_file_lasts_as_long_as_the_file(tmp_path):
    import json

    times, values = _tracks_200_hz(1.0)
    source, out = tmp_path / "t200.csv", tmp_path / "e.json"
    _write_csv(source, times, values)
    result = run_cli("epg", "--trajectories", str(source), "-o", str(out), "--quiet")
    assert result.returncode == 0, result.stderr
    frames = json.loads(out.read_text(encoding="utf-8"))["frames"]
    assert len(frames) == 101 and frames[-1]["time"] == pytest.approx(1.0)


def test_convert_keeps_the_rate_of_a_trajectory_file(tmp_path):
    times, values = _tracks_200_hz(0.5)
    source, out = tmp_path / "t200.csv", tmp_path / "t.csv"
    _write_csv(source, times, values)
    result = run_cli("convert", str(source), "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert len(out.read_text(encoding="utf-8").splitlines()) == 1 + times.size


def test_render_a_200_hz_trajectory_file_with_its_audio(tmp_path):
    av = pytest.importorskip("av")
    from synth.audio import write_audio

    times, values = _tracks_200_hz(1.0)
    source, wav, out = tmp_path / "t200.csv", tmp_path / "a.wav", tmp_path / "y.mp4"
    _write_csv(source, times, values)
    write_audio(wav, np.zeros(22050, dtype=np.float32), 22050)
    result = run_cli("render", str(source), "--audio", str(wav), "-o", str(out), "--size", "64x48",
                     "--fps", "25", "--no-msaa", "--quiet")
    assert result.returncode == 0, result.stderr
    with av.open(str(out)) as container:
        video = container.streams.video[0]
        assert float(video.duration * video.time_base) == pytest.approx(1.0, abs=0.05)


# --------------------------------------------------------------------------------------------------
# External audio


def test_audio_with_nan_samples_is_refused_naming_the_file(tmp_path):
    """`intraoral synth --timing x.TextGrid --audio nan.wav` said 'audio: samples contain NaN or
    infinity', naming no file, and only after deformation, collisions and EPG had run."""
    import soundfile

    wav, timing, out = tmp_path / "nan.wav", tmp_path / "x.json", tmp_path / "x.mp4"
    samples = np.zeros(11025, dtype=np.float32)
    samples[2205] = np.nan
    soundfile.write(str(wav), samples, 22050, subtype="FLOAT")
    timing.write_text('{"phones": [{"phone": "a", "start": 0, "end": 0.5}]}', encoding="utf-8")
    result = run_cli("synth", "--timing", str(timing), "--audio", str(wav), "-o", str(out), "--quiet")
    assert result.returncode == 2, result.stderr
    line = result.stderr.strip()
    assert "\n" not in line and f"{wav}: sample 2205 (0.100 s) is nan" in line
    assert not out.exists()


# --------------------------------------------------------------------------------------------------
# demo


def test_demo_without_egl_fails_before_any_work(tmp_path, monkeypatch):
    """`INTRAORAL_EGL_LIBRARY=/nonexistent intraoral demo` printed the analysis and synthesised
    the sentence before it found that no picture could be drawn."""
    monkeypatch.setenv("INTRAORAL_EGL_LIBRARY", str(tmp_path / "missing-libEGL.so"))
    result = run_cli("demo", "-o", str(tmp_path / "demo.mp4"))
    assert result.returncode == 2
    assert result.stdout == ""  # no analysis printed
    assert len(result.stderr.strip().splitlines()) == 1 and "libegl1" in result.stderr
    assert not (tmp_path / "demo.mp4").exists()


def test_demo_into_a_missing_folder_fails_before_any_work(tmp_path):
    result = run_cli("demo", "-o", str(tmp_path / "no" / "demo.mp4"))
    assert result.returncode == 2 and result.stdout == ""
    assert "does not exist" in result.stderr
