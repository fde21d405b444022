"""Lips, velum and the fixed anatomy of the speaker (synth/tract_builder.py, synth/anatomy.py): the
geometry per frame driven from text, the collisions, and the sizes against ../shared/anatomy."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import run_cli
from synth import anatomy
from synth.frontend import analyse
from synth.model import deform, load_model
from synth.timing import build_timeline
from synth.trajectory import build_trajectories
from synth.types import PARAMETERS


@pytest.fixture(scope="module")
def model():
    return load_model()


def from_text(model, text):
    """Timeline, trajectories and tract geometry of ``text`` (the pipeline's own stages)."""
    timeline = build_timeline(analyse(text))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trajectories = build_trajectories(timeline)
    shapes = deform(model, trajectories)
    return timeline, trajectories, anatomy.tract_shapes(model, shapes)


def frames_of(timeline, trajectories, index, central=1.0):
    """Frame indices inside phone ``index`` (its central fraction ``central``)."""
    p = timeline.phones[index]
    half = 0.5 * central * (p.end - p.start)
    mid = 0.5 * (p.start + p.end)
    t = trajectories.times_s
    return np.flatnonzero((t >= mid - half) & (t < mid + half))


def middle(timeline, trajectories, index):
    p = timeline.phones[index]
    return int(np.argmin(np.abs(trajectories.times_s - 0.5 * (p.start + p.end))))


def phones_named(timeline, symbols):
    return [i for i, p in enumerate(timeline.phones) if p.phone in symbols]


def test_the_table_has_lips_and_velum_and_the_model_their_geometry(model):
    assert {"LA", "LW", "LP", "VO"} <= set(PARAMETERS)
    assert model.parameter_names == PARAMETERS
    assert anatomy.has_tract(model)
    lips = model.metadata["lips"]
    assert lips["parameters"] == ["LA", "LW", "LP"]
    assert model.tract["upper_lip_vertices"].shape == (lips["columns"] * lips["rows"], 3)


@pytest.mark.parametrize("text", ["apa", "ipi", "upu", "aba", "ama"])
def test_lips_touch_through_every_bilabial_closure(model, text):
    """The closure of /p b m/ runs from the phone's start to its release (synth.timing.release_times:
    a stop's VOT before its end, where the burst sounds; a nasal's end): the lips touch over it and
    part during the VOT."""
    from synth.timing import release_times

    timeline, trajectories, tract = from_text(model, text)
    closures = phones_named(timeline, {"p", "b", "m", "pː", "bː", "mː"})
    assert closures
    releases = release_times(timeline)
    t = trajectories.times_s
    for i in closures:
        frames = np.flatnonzero((t >= timeline.phones[i].start) & (t < releases[i]))
        assert frames.size >= 3
        touching = tract.lip_gap_mm[frames] <= 0.5
        assert touching.mean() >= 0.8, (text, i, tract.lip_gap_mm[frames].round(2))
        # released at its release: open again in the middle of the next vowel
        assert tract.lip_gap_mm[middle(timeline, trajectories, i + 1)] > 2.0


def test_lips_open_at_least_8_mm_in_open_vowels(model):
    for text in ("tak", "apa", "dag"):
        timeline, trajectories, tract = from_text(model, text)
        for i in phones_named(timeline, {"ɑː"}):
            frames = frames_of(timeline, trajectories, i, central=0.5)
            assert tract.lip_gap_mm[frames].min() >= 8.0, (text, tract.lip_gap_mm[frames].round(1))


def vowel_measure(model, text, vowel, measure):
    timeline, trajectories, tract = from_text(model, text)
    (i,) = phones_named(timeline, {vowel})
    return float(getattr(tract, measure)[middle(timeline, trajectories, i)])


def test_swedish_rounding_types(model):
    """sil /iː/ spread, syl /yː/ and sol /uː/ protruded, sul /ʉː/ compressed."""
    protrusion = {v: vowel_measure(model, w, v, "lip_protrusion_mm")
                  for w, v in (("sil", "iː"), ("syl", "yː"), ("sol", "uː"), ("sul", "ʉː"))}
    assert protrusion["uː"] - protrusion["iː"] >= 4.0, protrusion
    assert protrusion["yː"] - protrusion["iː"] >= 4.0, protrusion
    # compressed, not protruded: less than the out-rounded ones
    assert protrusion["ʉː"] < protrusion["yː"] - 2.0, protrusion
    opening = {v: vowel_measure(model, w, v, "opening_width_mm") for w, v in (("sil", "iː"), ("sul", "ʉː"))}
    assert opening["ʉː"] < opening["iː"] - 10.0, opening
    width = {v: vowel_measure(model, w, v, "mouth_width_mm") for w, v in (("sil", "iː"), ("syl", "yː"))}
    assert width["iː"] > width["yː"] + 10.0, width


def test_anticipatory_rounding_across_consonants(model):
    """/stuː/: the lips protrude during /s t/ already (the vowel's gesture starts with its onset)."""
    timeline, trajectories, tract = from_text(model, "stol")
    _, _, spread = from_text(model, "stil")
    s = phones_named(timeline, {"s"})[0]
    mid_s = middle(timeline, trajectories, s)
    assert tract.lip_protrusion_mm[mid_s] > spread.lip_protrusion_mm[mid_s] + 2.0


def test_velum_open_in_nasals_closed_in_obstruents_and_oral_vowels(model):
    timeline, trajectories, tract = from_text(model, "ama, ana, ånga")
    nasals = phones_named(timeline, {"m", "n", "ŋ", "mː", "nː", "ŋː"})
    assert {timeline.phones[i].phone.rstrip("ː") for i in nasals} == {"m", "n", "ŋ"}
    for i in nasals:
        assert tract.port_area_cm2[middle(timeline, trajectories, i)] > 0.2
    timeline, trajectories, tract = from_text(model, "apa, ata, aka, asa")
    for i in phones_named(timeline, {"p", "t", "k", "s"}):
        assert tract.port_area_cm2[middle(timeline, trajectories, i)] == 0.0, timeline.phones[i].phone
    timeline, trajectories, tract = from_text(model, "tak")
    (a,) = phones_named(timeline, {"ɑː"})
    assert tract.port_area_cm2[frames_of(timeline, trajectories, a, central=0.8)].max() == 0.0


def _velar_passage_cm2(text):
    """{phone: narrowest area (cm²) of the airway from the section where the port opens up to the
    hard palate, in the middle of each nasal of ``text``} (the analysis of the voice, collisions
    resolved)."""
    from synth.articulatory import analyse_tract

    timeline = build_timeline(analyse(text))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        area = analyse_tract(build_trajectories(timeline), timeline).area
    last_velar = max(k for k, region in enumerate(area.regions) if region == "velar")
    passage = {}
    for p in timeline.phones:
        if p.phone.rstrip("ː") in ("m", "n", "ŋ"):
            frame = int(np.argmin(np.abs(area.times_s - 0.5 * (p.start + p.end))))
            assert area.port_area_cm2[frame] > 0.2
            passage[f"{p.phone} of word {p.word}"] = float(area.areas_cm2[frame, area.velum_section:last_velar + 1].min())
    return passage


def test_the_lowered_velum_hangs_clear_of_the_dorsum_of_m_and_n_and_the_dorsum_of_ng_closes_on_it():
    """X-ray and MRI of nasals: the lowered velum hangs down into the pharynx, and the oral passage
    between it and the tongue stays open in /m/ and /n/ (their oral cavity, a side branch of the
    nasal path, gives their antiformant); in /ŋ/ the dorsum closes it against the velum. A velum
    turned onto the dorsum sealed /m/ (0.0-0.1 cm² here)."""
    open_ = _velar_passage_cm2("ama, ana, hemma, mina, inne")
    assert len(open_) == 6 and all(area > 0.5 for area in open_.values()), open_
    closed = _velar_passage_cm2("ånga, sjunga")
    assert len(closed) == 2 and all(area < 0.02 for area in closed.values()), closed


def test_lower_lip_meets_the_upper_incisors_in_labiodentals(model):
    timeline, trajectories, tract = from_text(model, "afa, ava")
    for i in phones_named(timeline, {"f", "v"}):
        assert tract.labiodental_gap_mm[middle(timeline, trajectories, i)] <= 1.0
    # and not in a bilabial or a vowel
    timeline, trajectories, tract = from_text(model, "apa")
    assert tract.labiodental_gap_mm[middle(timeline, trajectories, 1)] > 5.0


def random_shapes(model, n=400, seed=7):
    rng = np.random.default_rng(seed)
    ranges = model.parameter_ranges
    a = rng.uniform(ranges[:, 0], ranges[:, 1], size=(n, len(ranges)))
    return deform(model, a)


def test_collisions_lips_and_velum(model):
    shapes = random_shapes(model)
    tract = anatomy.tract_shapes(model, shapes)
    lips = model.metadata["lips"]
    c, r = lips["columns"], lips["rows"]
    upper = tract.upper_lip.reshape(-1, c, r, 3)
    lower = tract.lower_lip.reshape(-1, c, r, 3)
    # the lips never pass through each other: per column the upper lip stays above the lower
    assert np.all(upper[..., 2].min(axis=2) >= lower[..., 2].max(axis=2) - 1e-9)
    assert np.all(tract.lip_gap_profile_mm >= 0.0)
    # nor through the upper incisors' labial face
    face = model.tract["upper_labial_face"]
    low, high = model.metadata["teeth"]["upper_crown_z"]
    for lip in (tract.upper_lip, tract.lower_lip):
        band = (lip[..., 2] >= low) & (lip[..., 2] <= high) & (np.abs(lip[..., 1]) <= face[-1, 0])
        limit = np.interp(lip[..., 1], face[:, 0], face[:, 1])
        assert np.all(lip[..., 0][band] <= limit[band] - anatomy.TEETH_CLEARANCE_MM + 1e-9)
    # the velum never passes the posterior pharyngeal wall
    wall = model.tract["outline_pharynx_wall"]
    wall_x = np.interp(tract.velum[..., 2], wall[::-1, 1], wall[::-1, 0])
    assert np.all(tract.velum[..., 0] <= wall_x + 1e-9)
    assert np.all(tract.port_area_cm2 >= 0.0)
    # opening the velum opens the port, monotonically
    names = model.parameter_names
    sweep = np.zeros((11, len(names)))
    sweep[:, names.index("VO")] = np.linspace(-1, 1, 11)
    port = anatomy.tract_shapes(model, deform(model, sweep)).port_area_cm2
    assert np.all(port[:6] == 0.0) and np.all(np.diff(port[5:]) > 0) and port[-1] > 0.8


def test_the_jaw_carries_the_lower_lip(model):
    names = model.parameter_names
    a = np.zeros((2, len(names)))
    a[1, names.index("JH")] = 1.0
    shapes = deform(model, a)
    tract = anatomy.tract_shapes(model, shapes)
    lips = model.metadata["lips"]
    mid = (lips["columns"] // 2) * lips["rows"] + lips["edge_row"]
    rest = model.tract["lower_lip_vertices"][mid]
    carried = shapes.jaw_rotation[1] @ rest + shapes.jaw_translation[1]    # the jaw's own motion there
    np.testing.assert_allclose(tract.lower_lip[1, mid], carried, atol=1e-9)
    j = np.asarray(model.ema_coils["J"])
    incisor_drop = j[2] - (shapes.jaw_rotation[1] @ j + shapes.jaw_translation[1])[2]
    assert tract.lower_lip[0, mid, 2] - tract.lower_lip[1, mid, 2] > incisor_drop   # a longer lever
    assert tract.upper_lip[1, mid, 2] == pytest.approx(tract.upper_lip[0, mid, 2], abs=1e-9)
    assert tract.lip_gap_mm[1] > tract.lip_gap_mm[0] + 10.0


def test_geometry_api_shapes_and_airway(model):
    timeline, trajectories, tract = from_text(model, "asa")
    shapes = deform(model, trajectories)
    n = trajectories.n_frames
    fixed = anatomy.outlines(model, shapes)
    assert set(fixed) == {"pharynx_wall", "nasal_cavity", "epiglottis", "larynx", "face_upper", "face_chin", "neck"}
    assert fixed["pharynx_wall"].ndim == 2 and fixed["face_chin"].shape[0] == n
    parts = anatomy.midsagittal(model, shapes, tract)
    for name in ("upper_lip", "lower_lip", "velum", "tongue", "palate", "upper_incisor", "lower_incisor"):
        assert parts[name].shape[0] == n and parts[name].shape[-1] == 2, name
    posterior, anterior = anatomy.airway_boundaries(model, shapes, tract)
    assert posterior.shape[0] == anterior.shape[0] == n
    # both walls start at the lips (in front of the teeth) and end near the glottis
    assert np.all(posterior[:, 0, 0] < -5) and np.all(anterior[:, 0, 0] < -5)
    glottis_z = fixed["larynx"][:, 1].min()
    assert abs(posterior[0, -1, 1] - glottis_z) < 6 and abs(anterior[0, -1, 1] - glottis_z) < 6
    # the posterior wall lies behind (x) or above (z) the anterior one along the oral tract
    assert np.all(np.isfinite(posterior)) and np.all(np.isfinite(anterior))


def test_a_model_without_lips_is_refused_by_the_tract_stage(model):
    from dataclasses import replace

    bare = replace(model, tract={})
    assert not anatomy.has_tract(bare)
    with pytest.raises(Exception, match="no lips and velum"):
        anatomy.tract_shapes(bare, deform(bare, np.zeros((1, len(model.parameter_names)))))


def test_old_six_column_files_give_neutral_lips_and_velum(tmp_path):
    from synth.formats import read_trajectories

    path = tmp_path / "old.csv"
    path.write_text("time,JH,TB,TD,TT,TA,TW\n0.00,0.3,0,0,0,0,0\n0.01,0.3,0,0,0,0,0\n")
    traj = read_trajectories(path)
    assert traj.parameters == PARAMETERS
    for name in ("LA", "LW", "LP", "VO"):
        np.testing.assert_array_equal(traj.column(name), 0.0)
    result = run_cli("epg", "--trajectories", str(path), "-o", str(tmp_path / "e.json"))
    assert result.returncode == 0, result.stderr


def test_cli_files_info_and_plot_include_the_new_parameters(tmp_path):
    out = tmp_path / "t.csv"
    result = run_cli("trajectories", "ama", "-o", str(out))
    assert result.returncode == 0, result.stderr
    header = out.read_text().splitlines()[0].split(",")
    assert header[-4:] == ["LA", "LW", "LP", "VO"]
    info = run_cli("model", "info")
    assert info.returncode == 0, info.stderr
    for name in ("LA    lips", "LW    lips", "LP    lips", "VO    velum"):
        assert name in info.stdout
    assert "lips" in info.stdout and "port" in info.stdout


# --------------------------------------------------------------------------------------------------
# Sizes against the real meshes (../shared/anatomy); skipped without them


def _obj_cut(path, scale=1000.0, y0=0.013):
    """Midsagittal cut (x, z) mm of an OBJ mesh."""
    vertices, faces = [], []
    for line in open(path):
        if line.startswith("v "):
            vertices.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            idx = [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
            faces += [[idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1)]
    v, f = np.array(vertices) * scale, np.array(faces)
    pts = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        p, q = v[f[:, a]], v[f[:, b]]
        s = (p[:, 1] - y0) * (q[:, 1] - y0) < 0
        t = (y0 - p[s, 1]) / (q[s, 1] - p[s, 1])
        pts.append(p[s] + t[:, None] * (q[s] - p[s]))
    return np.concatenate(pts)[:, [0, 2]]


@pytest.fixture(scope="module")
def reference(request):
    from conftest import SHARED

    folder = SHARED / "anatomy"
    if not folder.is_dir():
        pytest.skip("../shared/anatomy (reference meshes) is absent")
    palate = _obj_cut(folder / "badinpalate.obj")
    front = palate[palate[:, 0] < 60]
    origin = front[np.argmin(front[:, 1])]           # the upper incisor edge, as in the model
    cut = {"palate": palate - origin}
    for name, file, scale in (("velum", "softpalate_init.obj", 1.0),
                              ("upper_lip", "badin-frame/badinface_upperlip_filled.obj", 1000.0),
                              ("wall", "badin-frame/pharyngealWall_thick_smooth.obj", 1000.0),
                              ("pharynx", "badin-frame/badinpharyx_morphed.obj", 1000.0)):
        cut[name] = _obj_cut(folder / file, scale) - origin
    return cut


def test_lips_sit_12_to_14_mm_in_front_of_the_incisors(model, reference):
    rest = anatomy.tract_shapes(model, deform(model, model.neutral[None]))
    assert 12.0 <= rest.lip_protrusion_mm[0] <= 14.5
    reference_front = -reference["upper_lip"][:, 0].min()
    assert abs(rest.lip_protrusion_mm[0] - reference_front) <= 1.5
    assert rest.lip_gap_mm[0] <= 1.5                         # lips together at rest, jaw closed


def test_velum_and_pharynx_wall_match_the_reference(model, reference):
    rest = anatomy.tract_shapes(model, deform(model, model.neutral[None]))
    assert rest.velum_gap_mm[0] == 0.0                         # the velum on the wall: port closed
    wall = model.tract["outline_pharynx_wall"]
    for name, z_range in (("wall", (-30.0, 25.0)), ("pharynx", (-65.0, -40.0))):
        ref = reference[name]
        for z in np.arange(*z_range, 5.0):
            near = ref[np.abs(ref[:, 1] - z) < 2.5]
            if len(near):
                ours = np.interp(z, wall[::-1, 1], wall[::-1, 0])
                assert abs(ours - near[:, 0].min()) <= 6.0, (name, z, ours, near[:, 0].min())
    velum = rest.velum[0]
    ref = reference["velum"]
    assert abs(velum[:, 0].max() - ref[:, 0].max()) <= 6.0
    assert abs(velum[:, 2].max() - ref[:, 1].max()) <= 6.0


def test_tract_proportions_against_41_speakers(model):
    from conftest import SHARED

    path = SHARED / "anatomy" / "midsagittal" / "AverageArticulations.mat"
    if not path.is_file():
        pytest.skip("../shared/anatomy/midsagittal is absent")
    import scipy.io

    contours = scipy.io.loadmat(str(path))["averageArticulations"] * 10.0    # cm -> mm
    upper_lip, glottis, palate = contours[:, 1054:1160], contours[:, 1630:1650], contours[:, :326]
    lip_front = np.nanmin(upper_lip[..., 0], axis=1)
    glottis_c = np.nanmean(glottis, axis=1)
    lip_z = np.nanmean(upper_lip[..., 1], axis=1)
    length = np.hypot(glottis_c[:, 0] - lip_front, glottis_c[:, 1] - lip_z)
    height = np.nanmax(palate[..., 1], axis=1) - glottis_c[:, 1]
    fixed = anatomy.outlines(model)
    rest = anatomy.tract_shapes(model, deform(model, model.neutral[None]))
    glottis_ours = fixed["larynx"][np.argmin(fixed["larynx"][:, 1])]
    ours_length = np.hypot(glottis_ours[0] + rest.lip_protrusion_mm[0], glottis_ours[1])
    ours_height = float(np.max(model.palate_grid_z[:, model.palate_grid_z.shape[1] // 2])) - glottis_ours[1]
    for ours, theirs in ((ours_length, length), (ours_height, height)):
        assert abs(ours - theirs.mean()) <= 2.5 * theirs.std(), (ours, theirs.mean(), theirs.std())


def _vertices(path, scale=1.0):
    return np.array([[float(x) for x in line.split()[1:4]] for line in open(path) if line.startswith("v ")]) * scale


def test_glottis_is_at_the_top_of_the_vocal_folds(model, reference):
    """The area function starts at the glottis (area.glottis_z_mm: the larynx outline's lowest
    point). It lies at the upper edge of the vocal folds of the reference larynx (ArtiSynth's quantal
    larynx placed in the Badin frame, ../shared/anatomy/README.md), and within one standard deviation
    of the glottis height of the 41 MRI speakers, both measured below the upper incisor edge."""
    import scipy.io

    from conftest import SHARED
    from synth.area import glottis_z_mm

    folds = _vertices(SHARED / "anatomy" / "larynx-ql2" / "larynx_collisionSubsurface_4_rightVocalFold.obj")
    badin_z = (folds[:, 1] + 0.0248916) * 1000.0                      # the README's frame change, mm
    palate = _obj_cut(SHARED / "anatomy" / "badinpalate.obj")
    front = palate[palate[:, 0] < 60]
    incisor_z = front[np.argmin(front[:, 1]), 1]
    top_of_folds = badin_z.max() - incisor_z
    ours = glottis_z_mm(model)
    assert abs(ours - top_of_folds) <= 2.0, (ours, top_of_folds)
    contours = scipy.io.loadmat(str(SHARED / "anatomy" / "midsagittal" / "AverageArticulations.mat"))
    contours = contours["averageArticulations"] * 10.0                                  # cm -> mm
    palate41 = contours[:, :326]
    incisor41 = np.array([p[np.nanargmin(np.where(p[:, 0] < np.nanmin(p[:, 0]) + 15, p[:, 1], np.inf)), 1]
                          for p in palate41])                    # the lowest point of the palate's front
    below = np.nanmean(contours[:, 1630:1650, 1], axis=1) - incisor41
    assert abs(ours - below.mean()) <= below.std(), (ours, below.mean(), below.std())


def test_epg_json_gives_every_articulator_and_the_lip_and_port_measures(tmp_path):
    import json

    out = tmp_path / "e.json"
    result = run_cli("epg", "ama", "-o", str(out))
    assert result.returncode == 0, result.stderr
    frames = json.loads(out.read_text())["frames"]
    assert list(frames[0]["parameters"]) == list(PARAMETERS)
    ports = [f["port_area_cm2"] for f in frames]
    gaps = [f["lip_gap_mm"] for f in frames]
    assert max(ports) > 0.2 and min(gaps) == 0.0 and max(gaps) > 8.0


def test_ema_lip_and_velum_coils_map_to_the_new_parameters(model, tmp_path):
    from synth.ema import coil_tracks_from_shapes, ema_csv_text

    names = model.parameter_names
    times = np.arange(300) / 150.0                    # 2 s at 150 Hz
    truth = np.zeros((len(times), len(names)))
    truth[:, names.index("JH")] = 0.45 + 0.25 * np.sin(2 * np.pi * 0.9 * times)
    truth[:, names.index("LA")] = 0.15 + 0.35 * np.sin(2 * np.pi * 1.3 * times)
    truth[:, names.index("LP")] = 0.45 * np.sin(2 * np.pi * 0.7 * times + 1.0)
    truth[:, names.index("LW")] = -0.8 * truth[:, names.index("LP")]
    truth[:, names.index("VO")] = 0.5 + 0.35 * np.sin(2 * np.pi * 1.1 * times)
    shapes = deform(model, truth)
    path = tmp_path / "coils.csv"
    path.write_text(ema_csv_text(coil_tracks_from_shapes(model, shapes, lips=True), 150.0))
    assert "UL_x,UL_y,LL_x,LL_y,V_x,V_y" in path.read_text().splitlines()[2]
    out = tmp_path / "traj.csv"
    result = run_cli("ema", str(path), "-o", str(out))
    assert result.returncode == 0, result.stderr
    from synth.formats import read_trajectories

    got = read_trajectories(out)
    inner = slice(10, -10)
    for name in ("LA", "LP", "LW", "VO"):
        expected = np.interp(got.times_s, times, truth[:, names.index(name)])
        corr = np.corrcoef(got.column(name)[inner], expected[inner])[0, 1]
        assert corr >= 0.95, (name, corr)
        assert np.max(np.abs(got.column(name)[inner] - expected[inner])) < 0.1, name
    # a recording without them keeps lips and velum neutral
    plain = tmp_path / "plain.csv"
    tracks = coil_tracks_from_shapes(model, shapes)
    plain.write_text(ema_csv_text(tracks, 150.0))
    assert run_cli("ema", str(plain), "-o", str(out)).returncode == 0
    np.testing.assert_array_equal(read_trajectories(out).column("VO"), 0.0)
