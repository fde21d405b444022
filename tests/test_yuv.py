"""The encoder's RGB -> yuv420p conversion (render.video.YuvFrames): swscale's colours, and the
same planes whether a frame is converted whole or only where it changed."""

from __future__ import annotations

import av
import numpy as np
import pytest

from render.video import YuvFrames


def swscale(rgb):
    return av.VideoFrame.from_ndarray(rgb, format="rgb24").reformat(format="yuv420p").to_ndarray()


@pytest.mark.parametrize("size", [(64, 48), (66, 50)])  # rows of 8-byte words, and not
def test_colours_are_swscales_and_changed_boxes_give_the_whole_conversion(size):
    width, height = size
    rng = np.random.default_rng(3)
    palette = rng.integers(0, 256, size=(6, 3), dtype=np.uint8)
    # flat patches (as a diagram's fills) moving over a flat background, frame after frame
    frames = []
    for k in range(12):
        rgb = np.empty((height, width, 3), np.uint8)
        rgb[:] = palette[0]
        for j in range(1, 6):
            r, c = (3 * k + 7 * j) % (height - 10), (5 * k + 11 * j) % (width - 12)
            rgb[r:r + 9, c:c + 11] = palette[j]
        frames.append(rgb)
    frames.append(frames[-1].copy())  # nothing changed: the planes are kept as they are
    incremental = YuvFrames(width, height)
    for k, rgb in enumerate(frames):
        planes = incremental.frame(rgb, av).to_ndarray()
        assert np.array_equal(planes, YuvFrames(width, height).frame(rgb, av).to_ndarray()), k
        reference = swscale(rgb).astype(int)
        luma = np.abs(planes[:height].astype(int) - reference[:height])
        assert luma.max() <= 1, k
        # chroma: the same on the background away from the patches' edges (swscale filters
        # chroma across neighbouring lines, this converter averages each 2x2 block alone)
        from scipy.ndimage import binary_erosion

        background = binary_erosion(np.all(rgb == palette[0], axis=2), iterations=3)[0::2, 0::2]
        n = (width // 2) * (height // 2)
        u = planes[height:].reshape(-1)[:n].reshape(height // 2, width // 2).astype(int)
        u_ref = reference[height:].reshape(-1)[:n].reshape(height // 2, width // 2)
        assert background.sum() > 50 and np.abs(u - u_ref)[background].max() <= 1

def test_changed_box_is_the_even_box_round_the_changes():
    yuv = YuvFrames(64, 48)
    a = np.zeros((48, 64, 3), np.uint8)
    assert yuv.changed_box(a) == (0, 48, 0, 64)  # the first frame: everything
    yuv.frame(a, av)
    assert yuv.changed_box(a) is None
    b = a.copy()
    b[13, 21] = 255
    b[30, 40, 2] = 1
    r0, r1, c0, c1 = yuv.changed_box(b)
    assert (r0, r1) == (12, 32) and c0 <= 21 and c1 >= 41 and c0 % 2 == 0 and c1 % 2 == 0 and c1 - c0 <= 28


def test_the_mp4_is_the_same_bytes_from_the_encoder_thread_and_the_encoder_process(tmp_path):
    from render.video import write_video

    rng = np.random.default_rng(5)
    frames = [np.repeat(rng.integers(0, 256, (60, 80, 3), dtype=np.uint8), 4, axis=0).repeat(4, axis=1)
              for _ in range(12)]
    audio = (0.1 * np.sin(np.arange(12 * 441) / 7.0)).astype(np.float32)
    written = {}
    for encoder in ("thread", "process"):
        path = tmp_path / f"{encoder}.mp4"
        write_video(path, iter(frames), fps=25, audio=audio, sample_rate=22050, total_frames=12, encoder=encoder)
        written[encoder] = path.read_bytes()
    assert len(written["thread"]) > 1000 and written["thread"] == written["process"]
