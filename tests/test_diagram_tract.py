"""The sagittal diagram's whole vocal tract on pixels at 320x240, from text (issue 14): the lips, the
velum and the pharynx are drawn where the model puts them and move between the closure of /apa/
and its /ɑː/; /m/ opens the velopharyngeal port; `still` draws the same from the CLI, with the
palatogram inset only in the `sagittal+epg` layout and the caption naming the phone at that time."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pytest

from conftest import run_cli
from render.diagram import AIR, LIP, PHARYNX, SOFT_TISSUE, Pose, has_tract, jaw_matrix_2d
from render.frames import outlines_at, resample
from render.overlays import INSET_PANEL_RGB, CaptionPainter, CaptionTrack, EpgInset
from render.scene import Renderer

SIZE = (320, 240)
PART_OF_COLOUR = {"lips": (LIP, ("upper lip", "lower lip")), "velum": (SOFT_TISSUE, ("velum",)),
                  "pharyngeal wall": (PHARYNX, ("pharyngeal wall",))}


def result_of(text):
    """What `intraoral still TEXT` draws from (the same timeline, no audio)."""
    from synth import pipeline

    return pipeline.result_from_timeline(pipeline.timeline_from_input(text))


@pytest.fixture(scope="module")
def words():
    return {word: result_of(word) for word in ("apa", "ama", "ipi")}


def phone_mid(result, symbol):
    p = next(p for p in result.timeline.phones if p.phone == symbol)
    return 0.5 * (p.start + p.end)


def mask(image, rgb, tolerance=12):
    """Pixels of one fill colour (outlines and antialiased edges excluded)."""
    return np.abs(image.astype(int) - np.round(np.asarray(rgb) * 255)).sum(axis=2) <= tolerance


class Frame:
    """One rendered picture and where the diagram put each part in it (pixel boxes)."""

    def __init__(self, renderer, result, t):
        s = resample(result.shapes, result.epg, np.array([t]))
        outlines = outlines_at(renderer, result.shapes, s.times_s)[0]
        self.image = renderer.render(s.vertices[0], s.jaw_rotation[0], s.jaw_translation[0], s.contacts[0],
                                     outlines=outlines)
        diagram = renderer.diagram
        pose = Pose(s.vertices[0], jaw_matrix_2d(s.jaw_rotation[0], s.jaw_translation[0]), outlines)
        self.pixels = {part.name: diagram.to_pixels(points)
                       for part, points in zip(diagram.parts, diagram.part_points(pose))}
        self.mm_per_pixel = diagram.mm_per_pixel

    def box(self, names, pad=2.0):
        p = np.vstack([self.pixels[n] for n in names])
        return p.min(axis=0) - pad, p.max(axis=0) + pad

    def inside(self, colour_mask, names) -> float:
        """The fraction of the mask's pixels inside the pixel box of the named parts."""
        (c0, r0), (c1, r1) = self.box(names)
        rows, cols = np.nonzero(colour_mask)
        return float(((cols + 0.5 >= c0) & (cols + 0.5 <= c1) & (rows + 0.5 >= r0) & (rows + 0.5 <= r1)).mean())


@pytest.fixture(scope="module")
def frames(words):
    apa, ama = words["apa"], words["ama"]
    assert has_tract(apa.model)
    with Renderer(apa.model, size=SIZE, view="sagittal") as r:
        yield {"p": Frame(r, apa, phone_mid(apa, "p")), "ɑː": Frame(r, apa, phone_mid(apa, "ɑː")),
               "m": Frame(r, ama, phone_mid(ama, "m")), "iː": Frame(r, words["ipi"], phone_mid(words["ipi"], "iː"))}


@pytest.mark.parametrize("phone", ["p", "ɑː", "m", "iː"])
def test_lips_velum_and_pharynx_are_drawn_where_the_model_puts_them(frames, phone):
    frame = frames[phone]
    for what, (colour, names) in PART_OF_COLOUR.items():
        pixels = mask(frame.image, colour)
        assert pixels.sum() >= 40, (phone, what, int(pixels.sum()))
        assert frame.inside(pixels, names) >= 0.95, (phone, what)


def lip_gap_px(image) -> float:
    """The shortest distance (pixels) between the upper and the lower lip's fills: the two largest
    regions of lip colour, which the lips' outlines keep apart even when they touch."""
    from scipy import ndimage

    labels, n = ndimage.label(mask(image, LIP))
    if n < 2:
        return 0.0
    largest = np.argsort(np.bincount(labels.ravel())[1:])[::-1][:2] + 1
    a, b = (np.argwhere(labels == k) for k in largest)
    return float(np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2).min()))


def test_lips_close_for_p_and_open_for_a(frames):
    closed, opened = lip_gap_px(frames["p"].image), lip_gap_px(frames["ɑː"].image)
    assert closed <= 3                                    # touching: only their outlines between them
    assert opened * frames["ɑː"].mm_per_pixel >= 8.0      # the lips 8 mm apart or more for /ɑː/
    moved = mask(frames["p"].image, LIP) ^ mask(frames["ɑː"].image, LIP)
    assert moved.sum() > 30


def velum_to_wall_air_px(frame) -> int:
    """Air pixels between the velum's back and the pharyngeal wall, over the rows the velum spans."""
    image = frame.image
    velum, wall, air = mask(image, SOFT_TISSUE), mask(image, PHARYNX), mask(image, AIR)
    count = 0
    for row in np.nonzero(velum.any(axis=1))[0]:
        v = np.nonzero(velum[row])[0].max()
        w = np.nonzero(wall[row])[0]
        w = w[w > v]
        if len(w):
            count += int(air[row, v:w.min()].sum())
    return count


def test_velum_moves_and_opens_the_port_for_m_only(frames):
    port = {phone: velum_to_wall_air_px(frames[phone]) for phone in frames}
    assert port["m"] > max(port["p"], port["ɑː"], port["iː"]) + 20, port
    velum = {phone: mask(frames[phone].image, SOFT_TISSUE) for phone in ("p", "ɑː", "m")}
    assert (velum["m"] ^ velum["p"]).sum() > 20
    assert (velum["ɑː"] ^ velum["p"]).sum() > 20          # pressed up for the stop, at rest for the vowel


def oropharynx_air(frame, height_mm=25.0):
    """Air pixels between the tongue's root and the pharyngeal wall over the ``height_mm`` above
    the epiglottis' tip (the oropharynx)."""
    (c0, _), (c1, _) = frame.box(["pharyngeal wall"], pad=0)
    tip = frame.pixels["epiglottis"][:, 1].min()
    rows = slice(int(tip - height_mm / frame.mm_per_pixel), int(tip))
    return mask(frame.image, AIR)[rows, int(c0) - 60:int(c1)]


def test_pharynx_wall_is_drawn_and_the_airway_in_front_of_it_follows_the_tongue_root(frames):
    # the wall is fixed anatomy; what moves in the pharynx is the tongue's root in front of it:
    # it differs between the closure of /apa/ (the tongue near /a/ already) and /ɑː/, and /ɑː/
    # (pharyngeal) leaves far less air there than /iː/ (the root drawn forwards)
    air = {phone: oropharynx_air(frames[phone]) for phone in frames}
    assert (air["p"] ^ air["ɑː"]).sum() > 15
    assert air["iː"].sum() > 1.5 * air["ɑː"].sum(), {k: int(v.sum()) for k, v in air.items()}
    for phone in frames:
        assert mask(frames[phone].image, PHARYNX).sum() > 60


def read_png(path):
    return np.round(mpimg.imread(str(path))[..., :3] * 255).astype(int)


def inset_panel_fraction(image, inset):
    region = image[inset.y0:inset.y0 + inset.h, inset.x0:inset.x0 + inset.w]
    return float((np.abs(region - np.round(np.asarray(INSET_PANEL_RGB) * 255)).sum(axis=2) <= 6).mean())


def test_still_from_the_cli_shows_the_lips_inset_and_caption_of_that_moment(tmp_path, words, frames):
    apa = words["apa"]
    t_p, t_a = phone_mid(apa, "p"), phone_mid(apa, "ɑː")
    out = {name: tmp_path / f"{name}.png" for name in ("p", "p-teaching", "a-teaching")}
    common = ("still", "apa", "--size", "320x240", "-q")
    for name, t, extra in (("p", t_p, ()), ("p-teaching", t_p, ("--layout", "sagittal+epg", "--caption")),
                           ("a-teaching", t_a, ("--layout", "sagittal+epg", "--caption"))):
        result = run_cli(*common, "--at", repr(t), "-o", str(out[name]), *extra)
        assert result.returncode == 0, result.stderr
    plain, p_teaching, a_teaching = (read_png(out[name]) for name in ("p", "p-teaching", "a-teaching"))
    # the plain still is the picture the render API draws at that moment
    assert np.abs(plain - frames["p"].image).max() <= 1
    assert lip_gap_px(plain) <= 3 and lip_gap_px(a_teaching) * frames["ɑː"].mm_per_pixel >= 8.0
    inset = EpgInset(apa.model.electrode_rows, apa.model.electrode_columns, *SIZE)
    assert inset_panel_fraction(plain, inset) < 0.2 < 0.4 < inset_panel_fraction(p_teaching, inset)
    # the caption is the word and the phone at that moment, written over the picture
    track, painter = CaptionTrack(apa.timeline), CaptionPainter(*SIZE)
    assert track.runs_at([t_p])[0][-1] == ("/p/", False) and track.runs_at([t_a])[0][-1] == ("/ɑː/", False)
    for image, t in ((p_teaching, t_p), (a_teaching, t_a)):
        expected = image.astype(np.uint8).copy()
        expected[:inset.y0] = (plain if t == t_p else frames["ɑː"].image)[:inset.y0]
        painter.paint(expected, track.runs_at([t])[0])
        assert np.abs(image[:inset.y0].astype(int) - expected[:inset.y0]).max() <= 1, t
    assert np.abs(p_teaching[:40] - a_teaching[:40]).sum() > 0


def test_redrawing_only_the_moving_box_gives_the_pictures_of_a_whole_redraw(words):
    # each frame redraws the box round the moving parts (this frame's and the last one's) and
    # keeps the rest: over a stretch of /ama/ with the jaw, lips, velum and tongue moving, every
    # picture equals the one drawn from scratch
    from render.frames import video_frames

    ama = words["ama"]
    with Renderer(ama.model, size=SIZE, view="sagittal") as r:
        kept = [frame.copy() for frame in video_frames(ama.model, ama.shapes, ama.epg, fps=50, renderer=r)]
        boxes = []
        for k in range(len(kept)):
            r._kept_picture = None  # forget the last picture: draw the whole of this one
            assert np.array_equal(r.render(*_pose_of(ama, k / 50, r)), kept[k]), k
            boxes.append(r._kept_box)
    assert len(kept) > 20
    assert len({box for box in boxes}) > 5 and all(0 < w * h < 0.6 * SIZE[0] * SIZE[1] for _, _, w, h in boxes)


def _pose_of(result, t, renderer):
    s = resample(result.shapes, result.epg, np.array([t]))
    outlines = outlines_at(renderer, result.shapes, s.times_s, s)[0]
    return s.vertices[0], s.jaw_rotation[0], s.jaw_translation[0], None, (), outlines


def test_readme_shows_every_phone_still_the_tool_makes():
    # tools/make_stills.py finds each phone in its carrier word, and the README shows every still
    import importlib.util

    from conftest import REPO

    spec = importlib.util.spec_from_file_location("make_stills", REPO / "tools" / "make_stills.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    runs = tool.commands(REPO / "docs")
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert len(runs) == len(tool.VIEW_STILLS) + len(tool.PHONES) >= 15
    for run in runs:
        name = "docs/" + run[run.index("-o") + 1].rsplit("/", 1)[-1]
        assert f"]({name})" in readme, name
        assert (REPO / name).is_file(), name


def intermediate(image) -> np.ndarray:
    """Pixels of none of the diagram's colours: the antialiased edges' blends."""
    from render import diagram as d

    palette = np.round(np.array([d.PAPER, d.OUTLINE, d.TONGUE, d.BONE, d.TOOTH, d.SOFT_TISSUE, d.SKIN, d.LIP,
                                 d.PHARYNX, d.CARTILAGE]) * 255).astype(int)
    distance = np.abs(image.astype(int)[..., None, :] - palette).sum(axis=-1).min(axis=-1)
    return distance > 6


@pytest.mark.parametrize("size", [(320, 240), (640, 480)])
def test_antialiasing_by_coverage_is_as_smooth_as_4x_msaa(words, size):
    # the single-sampled frames (outlines and bare fill borders blended with their coverage) against
    # the same frames multisampled 4x: as many blended edge pixels, the same picture within a
    # fraction of a level on average and within a few levels nearly everywhere; aliased, no blends
    apa = words["apa"]
    pictures = {}
    for name, options in (("coverage", {}), ("msaa", {"diagram_antialias": "msaa"}), ("aliased", {"msaa": 0})):
        with Renderer(apa.model, size=size, view="sagittal", **options) as r:
            pictures[name] = [r.render(*_pose_of(apa, t, r)) for t in (phone_mid(apa, "p"), phone_mid(apa, "ɑː"))]
    for coverage, msaa, aliased in zip(pictures["coverage"], pictures["msaa"], pictures["aliased"]):
        blends, msaa_blends = intermediate(coverage).sum(), intermediate(msaa).sum()
        assert intermediate(aliased).sum() == 0 and msaa_blends > 0.01 * size[0] * size[1]
        assert blends >= 0.9 * msaa_blends, (int(blends), int(msaa_blends))
        difference = np.abs(coverage.astype(int) - msaa).max(axis=2)
        assert difference.mean() < 0.6 and np.abs(aliased.astype(int) - msaa).max(axis=2).mean() > difference.mean() * 2
        assert np.percentile(difference, 99) <= 25, np.percentile(difference, 99)
