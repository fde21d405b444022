"""The sagittal view as a textbook diagram: flat parts in the midsagittal plane with dark outlines.

Each part is a polygon in the (x, z) plane (mm, x backwards, z up): its fill is drawn in one calm
colour and its outline as a band of constant pixel width (``shaders/outline.geom``), back to
front in a fixed order, like a drawing. What moves is cheap per frame: the tongue's section is a
fixed linear combination of the tongue's vertices (:class:`render.meshes.MidsagittalSection`, or
the rest mesh's cut for a model without one); the parts of the lower jaw are static polygons drawn
with the jaw's rigid transform (a 2D affine map, since the jaw turns about the lateral axis).
Everything else is built once, when the diagram is made.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .meshes import MidsagittalSection

# Calm palette of a textbook figure (RGB 0..1).
PAPER = (0.985, 0.982, 0.972)
"""The background (air) of the diagram."""
OUTLINE = (0.17, 0.13, 0.13)
TONGUE = (0.89, 0.60, 0.63)
BONE = (0.95, 0.91, 0.80)
TOOTH = (1.0, 0.99, 0.95)
SOFT_TISSUE = (0.93, 0.70, 0.70)
"""Velum, gums and the floor of the mouth: a muted pink, lighter than the tongue's."""
SKIN = (0.96, 0.87, 0.77)
"""The head's soft tissue (face, neck, the tissue behind the pharynx) in the cut."""
LIP = (0.88, 0.56, 0.55)
"""The lips: rosier than the skin, so their shape reads at a glance."""
PHARYNX = (0.86, 0.66, 0.62)
"""The posterior pharyngeal wall's mucosa and constrictor muscle, a band behind the airway."""
CARTILAGE = (0.78, 0.86, 0.92)
"""Epiglottis (and the larynx's cartilages), a pale blue as in anatomy atlases."""
AIR = PAPER
"""Air spaces inside the head (nasal cavity, mouth, pharynx) are left paper white."""
PHARYNX_WALL_MM = 6.0
"""Thickness of the pharyngeal wall's band behind its surface."""
OUTLINE_WIDTH_FRACTION = 1.0 / 220.0
"""Outline width in pixels as a fraction of the picture's height (2.2 px at 480)."""
MIN_OUTLINE_PX = 1.25
FRAME_MARGIN = 0.05
"""Fraction of the picture left free round the diagram's parts."""
HARD_PALATE_END_X = 50.0
"""x (mm) where the bony palate ends and the velum begins, unless the model says otherwise."""


# --------------------------------------------------------------------------------------------------
# Plane geometry (set-up time only)


def mesh_cut_segments(vertices: np.ndarray, faces: np.ndarray, y_mm: float = 0.0) -> np.ndarray:
    """Where a triangle mesh crosses the plane ``y = y_mm``: segments [shape=(k, 2, 2)] of (x, z)
    points mm, one per crossing triangle."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return np.zeros((0, 2, 2))
    side = v[:, 1] < y_mm
    a, b = f, np.roll(f, -1, axis=1)                           # the three edges of each face
    crossing = side[a] != side[b]                              # (faces, 3)
    keep = crossing.sum(axis=1) == 2
    a, b, crossing = a[keep], b[keep], crossing[keep]
    ya, yb = v[a, 1], v[b, 1]
    w = np.where(crossing, (y_mm - ya) / np.where(crossing, yb - ya, 1.0), 0.0)
    points = v[a] + w[..., None] * (v[b] - v[a])               # (k, 3 edges, 3)
    order = np.argsort(~crossing, axis=1, kind="stable")[:, :2]  # the two crossing edges
    ends = np.take_along_axis(points, order[..., None], axis=1)
    return ends[..., [0, 2]]


def mesh_cut_points(vertices: np.ndarray, faces: np.ndarray, y_mm: float = 0.0) -> np.ndarray:
    """The points [shape=(k, 2)] (x, z) mm where a mesh's edges cross ``y = y_mm``."""
    return mesh_cut_segments(vertices, faces, y_mm).reshape(-1, 2)


def chain_segments(segments: np.ndarray) -> list[tuple[np.ndarray, bool]]:
    """Join segments [shape=(k, 2, 2)] that share end points into polylines: a list of
    (points [shape=(m, 2)], closed) pairs, longest first."""
    seg = np.asarray(segments, dtype=np.float64)
    if len(seg) == 0:
        return []
    keys, inverse = np.unique(np.round(seg.reshape(-1, 2), 5), axis=0, return_inverse=True)
    ends = inverse.reshape(-1, 2)
    neighbours: dict[int, list[int]] = {}
    for a, b in ends.tolist():
        if a != b:
            neighbours.setdefault(a, []).append(b)
            neighbours.setdefault(b, []).append(a)
    seen: set[tuple[int, int]] = set()
    lines = []
    starts = [k for k, n in neighbours.items() if len(n) == 1] + list(neighbours)
    for start in starts:
        for first in neighbours[start]:
            if (start, first) in seen:
                continue
            path, previous, current = [start], start, first
            seen.update({(start, first), (first, start)})
            while True:
                path.append(current)
                options = [n for n in neighbours[current] if (current, n) not in seen]
                if not options:
                    break
                previous, current = current, options[0]
                seen.update({(previous, current), (current, previous)})
            closed = len(path) > 3 and path[0] == path[-1]
            points = keys[path[:-1] if closed else path]
            if len(points) >= 2:
                lines.append((points, closed))
    lines.sort(key=lambda item: -len(item[0]))
    return lines


def convex_polygon(points: np.ndarray) -> np.ndarray | None:
    """The convex hull of (x, z) ``points`` as a counter-clockwise polygon [shape=(m, 2)], or
    ``None`` for fewer than three points in general position."""
    from scipy.spatial import ConvexHull, QhullError

    p = np.unique(np.round(np.asarray(points, dtype=np.float64), 6), axis=0)
    if len(p) < 3:
        return None
    try:
        hull = ConvexHull(p)
    except QhullError:
        return None
    return p[hull.vertices]


def signed_area(polygon: np.ndarray) -> float:
    x, z = np.asarray(polygon, dtype=np.float64).T
    return 0.5 * float(np.dot(x, np.roll(z, -1)) - np.dot(np.roll(x, -1), z))


def triangulate(polygon: np.ndarray) -> np.ndarray:
    """Triangles [shape=(m - 2, 3)] filling a simple polygon [shape=(m, 2)] (ear clipping; any
    winding). Indices refer to ``polygon``'s points."""
    p = np.asarray(polygon, dtype=np.float64)
    order = list(range(len(p)))
    if signed_area(p) < 0:
        order.reverse()
    triangles = []

    def convex(i, j, k) -> bool:
        (ax, az), (bx, bz), (cx, cz) = p[i], p[j], p[k]
        return (bx - ax) * (cz - az) - (bz - az) * (cx - ax) > 1e-12

    def inside(q, i, j, k) -> bool:
        a, b, c = p[i], p[j], p[k]
        d1 = (b[0] - a[0]) * (q[:, 1] - a[1]) - (b[1] - a[1]) * (q[:, 0] - a[0])
        d2 = (c[0] - b[0]) * (q[:, 1] - b[1]) - (c[1] - b[1]) * (q[:, 0] - b[0])
        d3 = (a[0] - c[0]) * (q[:, 1] - c[1]) - (a[1] - c[1]) * (q[:, 0] - c[0])
        # points on the triangle's edges count as inside: an ear through a reflex corner is no ear
        return bool(np.any((d1 >= -1e-12) & (d2 >= -1e-12) & (d3 >= -1e-12)))

    guard = 0
    while len(order) > 3 and guard < 10 * len(p) ** 2:
        guard += 1
        n = len(order)
        for m in range(n):
            i, j, k = order[m - 1], order[m], order[(m + 1) % n]
            if not convex(i, j, k):
                continue
            others = [order[q] for q in range(n) if order[q] not in (i, j, k)]
            if others and inside(p[others], i, j, k):
                continue
            triangles.append((i, j, k))
            del order[m]
            break
        else:  # no ear (a degenerate polygon): clip the flattest corner and go on
            triangles.append((order[-1], order[0], order[1]))
            del order[0]
    if len(order) == 3:
        triangles.append(tuple(order))
    return np.array(triangles, dtype=np.int32).reshape(-1, 3)


def band_polygon(x: np.ndarray, z_lower: np.ndarray, z_upper: np.ndarray) -> np.ndarray:
    """The closed polygon [shape=(2n, 2)] between two profiles over the same ``x`` [shape=(n,)]."""
    lower = np.stack([x, z_lower], axis=1)
    upper = np.stack([x, z_upper], axis=1)[::-1]
    return np.vstack([lower, upper])


def midline_profile(model, part: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(x, z) [shape=(n,)] mm of the model's ``palate`` or ``jaw`` boundary grid at ``y = 0``."""
    try:
        gx, gy, gz = (np.asarray(getattr(model, f"{part}_grid_{axis}"), dtype=np.float64) for axis in "xyz")
    except AttributeError:
        return None
    if gz.shape != (len(gx), len(gy)) or len(gx) < 2:
        return None
    z = gz[:, int(np.argmin(np.abs(gy)))]
    keep = np.isfinite(z)
    return gx[keep], z[keep]


# --------------------------------------------------------------------------------------------------
# Parts


@dataclass
class Pose:
    """What the diagram shows in one frame: the tongue's vertices [shape=(n_vertices, 3)] mm and
    the jaw's transform in the midsagittal plane [shape=(3, 3)] (see :func:`jaw_matrix_2d`)."""

    vertices: np.ndarray
    jaw: np.ndarray
    outlines: dict | None = None
    """The speaker's moving midsagittal outlines in this frame, name -> [shape=(k, 2)] (x, z) mm
    (``upper_lip``, ``lower_lip``, ``velum``: see :func:`synth.anatomy.midsagittal`), or ``None``."""


@dataclass
class Part:
    """One part of the diagram: a closed polygon (or an open line when ``fill`` is ``None``)."""

    name: str
    points: np.ndarray
    """[shape=(n, 2)] (x, z) mm at rest."""
    fill: tuple[float, float, float] | None
    triangles: np.ndarray | None = None
    """Fill triangles [shape=(m, 3)] into ``points`` (default: ear clipping of the polygon)."""
    outline: np.ndarray | None = None
    """Indices of the outlined points, in order (default: all, as a closed loop when ``closed``)."""
    closed: bool = True
    follows: str = "static"
    """``static``, ``jaw`` (drawn with the jaw's transform) or ``moving`` (``move`` gives its
    points in every frame)."""
    frames: bool = True
    """Whether the camera keeps this part in the picture (the head's skin runs off the edges)."""
    move: object = None
    """For ``moving`` parts: a function of (:class:`Pose`, the frame's tongue section points
    [shape=(k, 2)]) returning the part's points [shape=(n, 2)] mm (NumPy over the points)."""


def tongue_section_part(model) -> tuple[Part, np.ndarray, Part | None] | None:
    """The tongue's cut face, the matrix [shape=(n_points, n_vertices)] that gives its points from
    the tongue's vertices (``points = matrix @ vertices``), and the tongue's base (see
    :func:`tongue_base_part`) or ``None``."""
    section = MidsagittalSection.from_model(model)
    rest = np.asarray(model.rest_vertices, dtype=np.float64)
    if section is None:
        cut = _cut_section(rest, np.asarray(model.faces))
        return None if cut is None else (*cut, None)
    n = section.row_length
    rows = len(section.combination) // n
    combination = section.combination.astype(np.float64)
    points = (combination @ rest)[:, [0, 2]]
    bottom = (rows - 1) * n + np.arange(n)          # the floor line, root to tip
    base = tongue_base_part(model, points[bottom], bottom)
    # outlined: the dorsum from root to tip and, with no base below it, the floor line back
    outline = np.arange(n) if base is not None else np.concatenate([np.arange(n), bottom[::-1]])
    tongue = Part("tongue", points, TONGUE, triangles=section.faces, outline=outline,
                  closed=base is None, follows="moving", move=lambda pose, section_points: section_points)
    return tongue, combination, base


TONGUE_BASE_FADE_MM = 12.0
"""Behind the floor of the mouth the tongue's base follows the tongue's root over this distance."""


def tongue_base_part(model, floor_line: np.ndarray, floor_index: np.ndarray) -> Part | None:
    """The tongue's base below its section's floor line, down to the floor of the mouth: the
    genioglossus fills the space between the tongue body and the mandible, as a textbook draws
    it, so no air shows under the tongue. A strip between the floor line (``floor_line``
    [shape=(n, 2)] mm at rest, root to tip; ``floor_index`` its rows in the section) and the jaw's
    midline profile under it (moving with the jaw; behind the profile's end it follows the root).
    Outlined along its lower edge only."""
    jaw = midline_profile(model, "jaw")
    if jaw is None:
        return None
    jx, jz = jaw
    x, z = floor_line[:, 0], floor_line[:, 1]
    end = float(jx.max())
    below = np.interp(np.minimum(x, end), jx, jz)
    # behind the jaw profile's end the base slopes down to the root's lowest point
    root_x, root_z = float(x[0]), float(z[0])
    z_end = float(np.interp(end, jx, jz))
    slope = (root_z - z_end) / (root_x - end) if root_x > end + 1e-6 else 0.0
    below = np.where(x > end, z_end + slope * (x - end), below)
    below = np.minimum(below, z)
    on_jaw = np.clip(1.0 - (x - end) / TONGUE_BASE_FADE_MM, 0.0, 1.0)[:, None]  # 1: follows the jaw
    bottom_rest = np.stack([x, below], axis=1)
    offset = bottom_rest - floor_line
    n = len(x)

    def move(pose: Pose, section_points: np.ndarray) -> np.ndarray:
        top = section_points[floor_index]
        on_jaw_points = bottom_rest @ pose.jaw[:2, :2].T + pose.jaw[:2, 2]
        bottom = on_jaw * on_jaw_points + (1.0 - on_jaw) * (top + offset)
        bottom[:, 1] = np.minimum(bottom[:, 1], top[:, 1])
        return np.vstack([top, bottom])

    k = np.arange(n - 1)
    triangles = np.concatenate([np.stack([k, k + 1, n + k + 1], axis=1), np.stack([k, n + k + 1, n + k], axis=1)])
    return Part("tongue base", np.vstack([floor_line, bottom_rest]), TONGUE, triangles=triangles,
                outline=n + np.arange(n), closed=False, follows="moving", move=move)


def _cut_section(rest: np.ndarray, faces: np.ndarray) -> tuple[Part, np.ndarray] | None:
    """A tongue section for a model without gridplanes: the rest mesh's crossing edges of
    ``y = 0``, chained into one loop, each point a fixed blend of its edge's two vertices."""
    f = np.asarray(faces, dtype=np.int64)
    side = rest[:, 1] < 0
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    face_of_edge = np.repeat(np.arange(len(f))[None], 3, axis=0).reshape(-1)
    crossing = side[edges[:, 0]] != side[edges[:, 1]]
    edges, face_of_edge = edges[crossing], face_of_edge[crossing]
    if len(edges) < 3:
        return None
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    by_face: dict[int, list[int]] = {}
    for e, face in zip(inverse.reshape(-1).tolist(), face_of_edge.tolist()):
        by_face.setdefault(face, []).append(e)
    neighbours: dict[int, list[int]] = {}
    for pair in by_face.values():
        if len(pair) == 2:
            a, b = pair
            neighbours.setdefault(a, []).append(b)
            neighbours.setdefault(b, []).append(a)
    start = min(neighbours, key=lambda e: len(neighbours[e])) if neighbours else 0
    loop, previous = [start], None
    while True:
        options = [e for e in neighbours.get(loop[-1], []) if e != previous and e not in loop[1:]]
        if not options or options[0] == start:
            break
        previous = loop[-1]
        loop.append(options[0])
    if len(loop) < 3:
        return None
    combination = np.zeros((len(loop), len(rest)))
    for row, e in enumerate(loop):
        a, b = unique[e]
        w = (0.0 - rest[a, 1]) / (rest[b, 1] - rest[a, 1])
        combination[row, a], combination[row, b] = 1.0 - w, w
    points = (combination @ rest)[:, [0, 2]]
    return Part("tongue", points, TONGUE, triangles=triangulate(points), follows="moving",
                move=lambda pose, section_points: section_points), combination


def _split_cut(model, part: str):
    """The cut at ``y = 0`` of a part's teeth (points [shape=(k, 2)]) and of its tissue (segments
    [shape=(m, 2, 2)])."""
    from .scene import teeth_mask

    vertices = np.asarray(getattr(model, f"{part}_vertices"), dtype=np.float64)
    faces = np.asarray(getattr(model, f"{part}_faces"), dtype=np.int64)
    teeth = teeth_mask(model, part)
    on_teeth = teeth[faces].all(axis=1)
    return mesh_cut_points(vertices, faces[on_teeth]), mesh_cut_segments(vertices, faces[~on_teeth])


def _cut_outlines(segments: np.ndarray, fill, name: str, follows: str) -> list[Part]:
    """Parts drawn from a mesh's cut alone (a model without boundary grids): closed loops filled,
    open lines outlined."""
    parts = []
    for k, (points, closed) in enumerate(chain_segments(segments)[:4]):
        if closed and len(points) >= 3:
            parts.append(Part(f"{name} {k + 1}", points, fill, follows=follows))
        else:
            parts.append(Part(f"{name} {k + 1}", points, None, closed=False, follows=follows))
    return parts


def tract_api():
    """The speaker model's vocal-tract module (:mod:`synth.anatomy`), or ``None`` where the
    project has none."""
    try:
        from synth import anatomy
    except ImportError:
        return None
    return anatomy


def has_tract(model) -> bool:
    """Whether ``model`` has lips, a velum and the fixed anatomy around them."""
    api = tract_api()
    return api is not None and bool(api.has_tract(model))


def moving_outline(name: str, closed_by: str | None = None):
    """A ``move`` function for a part whose points are the pose's outline ``name``."""
    def move(pose: Pose, section_points: np.ndarray) -> np.ndarray:
        return np.asarray(pose.outlines[name], dtype=np.float64)
    return move


def _polyline_band(line: np.ndarray, thickness_mm: float, side: float) -> np.ndarray:
    """A closed band [shape=(2n, 2)] along an open polyline, ``thickness_mm`` to its left
    (``side`` +1, walking along the line) or right (-1)."""
    p = np.asarray(line, dtype=np.float64)
    d = np.gradient(p, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    normal = np.stack([-d[:, 1], d[:, 0]], axis=1) * side
    return np.vstack([p, (p + thickness_mm * normal)[::-1]])


def tract_parts(model, palate_profile) -> list[Part]:
    """The head around the mouth, from the speaker model's outlines (:func:`synth.anatomy.outlines`)
    and its moving lips and velum, back to front: skin of the head and neck, the airway (air),
    the pharyngeal wall, the nasal cavity, the epiglottis and the larynx; the chin and the lips
    (moving parts); the velum. Empty for a model without them."""
    if not has_tract(model):
        return []
    fixed = {name: np.asarray(a, dtype=np.float64) for name, a in tract_api().outlines(model).items()}
    face, chin, neck = fixed["face_upper"], fixed["face_chin"], fixed["neck"]
    wall, larynx = fixed["pharynx_wall"], fixed["larynx"]
    parts: list[Part] = []
    # The head's skin: from the top of the face down behind the lips, the chin (drawn apart, moving
    # with the jaw, covers the front of this) and the neck, closed far behind the pharynx.
    back = float(wall[:, 0].max()) + 250.0  # far off the picture's right edge
    top, bottom = float(face[:, 1].max()), float(neck[:, 1].min())
    # behind the upper lip down the upper incisor's labial face, then inside the mouth (the
    # airway is drawn over it) down to the neck
    behind_lips = np.array([[-4.3, 14.0], [-3.6, 8.0], [0.0, 0.0], [14.0, -30.0]])
    head = np.vstack([face[::-1], behind_lips, neck, [[back, bottom], [back, top]]])
    parts.append(Part("head", head, SKIN, outline=np.arange(len(face)), closed=False, frames=False))
    parts.append(Part("neck", neck, None, closed=False, frames=False))
    # The airway, one region of air from the lips to the larynx: below the palate and the nasal
    # cavity's floor, in front of the pharyngeal wall, above the floor of the mouth (what covers
    # it, the tongue, the jaw and the chin, is drawn later).
    if palate_profile is not None:
        px, pz = palate_profile
        oral_roof = np.stack([px, pz], axis=1)[(px >= 0.0) & (px <= HARD_PALATE_END_X)]
    else:
        oral_roof = np.array([[0.0, 1.0], [HARD_PALATE_END_X, 18.0]])
    # behind the hard palate, up the nasal cavity's back to the nasopharynx (the velum, drawn
    # later, hangs in this air whether raised or lowered)
    nasal = fixed["nasal_cavity"]
    choanae = nasal[(nasal[:, 0] > oral_roof[-1, 0]) & (nasal[:, 1] < wall[0, 1])]
    choanae = choanae[np.argsort(choanae[:, 1])]
    glottis_z = float(larynx[:, 1].min())
    wall_down = wall[wall[:, 1] >= glottis_z - 2.0]
    # (the floor runs just above what the tongue's base and the jaw's parts cover in every pose,
    # down to the vallecula in front of the epiglottis)
    # in front it reaches down to where the lower teeth are with the jaw wide open (the mandible,
    # drawn over it, covers that with the jaw closed)
    floor = np.array([[70.0, -45.0], [66.0, -30.0], [46.0, -17.0], [16.0, -18.0], [14.0, -26.0], [8.0, -29.0],
                      [-2.0, -25.0], [-7.0, -12.0], [-7.0, 0.0]])
    air = np.vstack([[[-6.0, 3.0]], oral_roof, choanae, wall_down, larynx[::-1], floor])
    parts.append(Part("airway", air, AIR, outline=np.zeros(0, np.int64)))
    wall = wall[wall[:, 1] >= glottis_z - 8.0]  # no need to draw it far below the glottis
    parts.append(Part("pharyngeal wall", _polyline_band(wall, PHARYNX_WALL_MM, +1.0), PHARYNX,
                      outline=np.arange(len(wall)), closed=False))
    parts.append(Part("nasal cavity", fixed["nasal_cavity"][:-1] if np.allclose(fixed["nasal_cavity"][0],
                      fixed["nasal_cavity"][-1]) else fixed["nasal_cavity"], AIR))
    parts.append(Part("larynx", larynx, None, closed=False))
    epiglottis = fixed["epiglottis"]
    if np.allclose(epiglottis[0], epiglottis[-1]):
        epiglottis = epiglottis[:-1]
    parts.append(Part("epiglottis", epiglottis, CARTILAGE))
    # The chin's skin moves with the jaw: its profile, closed through the inside of the jaw.
    # (back under the floor of the mouth, just below it, to the lower lip's inner attachment)
    chin_body = np.vstack([chin, [[46.0, -19.5], [14.0, -19.5], [4.0, -15.0], [-2.0, -13.0], [-5.4, -13.0]]])
    parts.append(Part("chin", chin_body, SKIN, outline=np.arange(len(chin)), closed=False, follows="jaw"))
    return parts


MOVING_OUTLINES = ("upper_lip", "lower_lip", "velum")
"""The speaker's moving outlines the diagram draws (see :func:`moving_outlines`)."""


def moving_outlines(model, shapes) -> dict[str, np.ndarray] | None:
    """The lips' and the velum's midsagittal outlines for every frame of ``shapes``, name ->
    [shape=(n, k, 2)] (x, z) mm (collisions resolved; :func:`synth.anatomy.midsagittal`), or
    ``None`` for a model without them."""
    if not has_tract(model):
        return None
    every = tract_api().midsagittal(model, shapes)
    return {name: np.asarray(every[name], dtype=np.float64) for name in MOVING_OUTLINES}


def lip_and_velum_parts(model, rest: dict[str, np.ndarray] | None) -> list[Part]:
    """The lips and the velum, moving with the pose's outlines; ``rest`` their outlines at rest
    (name -> [shape=(k, 2)]), which fix each fill's triangles. Each lip's polygon closes through
    the face's skin where the lip's skin starts at rest (the subnasale above the upper lip, the
    chin's top below the lower one, this one carried by the jaw): a protruded or lowered lip
    stretches the skin from there instead of leaving a gap."""
    if rest is None:
        return []
    fixed = tract_api().outlines(model)
    skin_roots = {"upper_lip": (np.asarray(fixed["face_upper"][0], float), "static"),
                  "lower_lip": (np.asarray(fixed["face_chin"][0], float), "jaw")}
    parts = []
    for name, colour in (("upper_lip", LIP), ("lower_lip", LIP), ("velum", SOFT_TISSUE)):
        points = np.asarray(rest[name], dtype=np.float64)
        if name == "velum":
            parts.append(Part("velum", points, colour, follows="moving", move=moving_outline(name)))
            continue
        root, carried = skin_roots[name]
        # the fill's triangles from the rest polygon, its skin root nudged off the profile's end
        # (they coincide at rest)
        towards_face = root + (np.array([0.0, 0.6]) if name == "upper_lip" else np.array([0.0, -0.6]))
        triangles = triangulate(np.vstack([points, towards_face]))
        parts.append(Part(name.replace("_", " "), np.vstack([points, root]), colour, triangles=triangles,
                          outline=np.arange(len(points) + 1), closed=False, follows="moving",
                          move=_lip_with_skin_root(name, root, carried)))
    return parts


def _lip_with_skin_root(name: str, root: np.ndarray, carried: str):
    """A lip's ``move``: its profile in this frame, then its skin root (fixed, or carried by the jaw)."""
    def move(pose: Pose, section_points: np.ndarray) -> np.ndarray:
        here = root if carried == "static" else pose.jaw[:2, :2] @ root + pose.jaw[:2, 2]
        return np.vstack([np.asarray(pose.outlines[name], dtype=np.float64), here])
    return move


def static_parts(model) -> list[Part]:
    """The parts of the model's fixed anatomy and of its lower jaw, back to front."""
    parts: list[Part] = []
    upper_teeth, palate_tissue = _split_cut(model, "palate")
    lower_teeth, jaw_segments = _split_cut(model, "jaw")
    jaw_tissue = jaw_segments.reshape(-1, 2)
    palate = midline_profile(model, "palate")
    jaw = midline_profile(model, "jaw")
    if jaw is None:
        parts += _cut_outlines(jaw_segments, BONE, "mandible", "jaw")

    if jaw is not None:
        x, z = jaw
        floor = float(np.min(z))
        flat = np.nonzero(z <= floor + 0.5)[0]
        symphysis_end = float(x[flat[0]]) if len(flat) else float(x[-1])
        # the mandible's cut at the midline (the symphysis): the jaw tissue's cut in front of the floor
        front = jaw_tissue[jaw_tissue[:, 0] <= symphysis_end + 1.0] if len(jaw_tissue) else jaw_tissue
        below = np.stack([x[x <= symphysis_end], z[x <= symphysis_end]], axis=1)
        hull = convex_polygon(np.vstack([front, below, [[symphysis_end, floor - 6.0]]]))
        if hull is not None:
            parts.append(Part("mandible", hull, BONE, follows="jaw"))
    hull = convex_polygon(lower_teeth) if len(lower_teeth) else None
    if hull is not None:
        parts.append(Part("lower incisor", hull, TOOTH, follows="jaw"))

    if palate is None:
        parts += _cut_outlines(palate_tissue, BONE, "palate", "static")
    else:
        x, z = palate
        risen = np.nonzero(z > 1.5)[0]
        if len(risen):
            start = max(risen[0] - 1, 0)
            hard = (np.arange(len(x)) >= start) & (x <= HARD_PALATE_END_X)
            soft = x >= HARD_PALATE_END_X
            if hard.sum() >= 2:
                xs, zs = x[hard], z[hard]
                # bone above the oral surface: thick at the alveolar process, 5 mm behind it
                thickness = 5.0 + 7.0 * np.clip(1.0 - (xs - xs[0]) / 14.0, 0.0, 1.0)
                parts.append(Part("hard palate", band_polygon(xs, zs, zs + thickness), BONE))
            if soft.sum() >= 2 and not has_tract(model):  # else the model's own velum moves
                xs, zs = x[soft], z[soft]
                top = zs + np.linspace(5.0, 9.0, len(xs))
                parts.append(Part("velum", band_polygon(xs, zs, top), SOFT_TISSUE))
    hull = convex_polygon(upper_teeth) if len(upper_teeth) else None
    if hull is not None:
        parts.append(Part("upper incisor", hull, TOOTH))
    return parts


# --------------------------------------------------------------------------------------------------
# Drawing


COVERAGE_FRINGE_PX = 1.0
"""Width (pixels) of the antialiasing ramp outside an outline's band or a fill's uncovered border
when the diagram antialiases by coverage (see :meth:`SagittalDiagram.draw_parts`)."""


def jaw_matrix_2d(jaw_R: np.ndarray, jaw_t: np.ndarray) -> np.ndarray:
    """The jaw's rigid transform restricted to the midsagittal plane [shape=(3, 3)] (x, z, 1)."""
    R = np.asarray(jaw_R, dtype=np.float64).reshape(3, 3)
    t = np.asarray(jaw_t, dtype=np.float64).reshape(3)
    m = np.eye(3)
    m[:2, :2] = R[np.ix_([0, 2], [0, 2])]
    m[:2, 2] = t[[0, 2]]
    return m


def sparse_rows(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A matrix [shape=(k, n)] with few non-zeros per row as (column index, weight) pairs, each
    [shape=(k, m)] (m: the most non-zeros of a row; padded with weight 0 on column 0)."""
    a = np.asarray(matrix, dtype=np.float64)
    width = max(1, int((a != 0).sum(axis=1).max()))
    index = np.argsort(a == 0, axis=1, kind="stable")[:, :width]  # each row's non-zero columns first
    weight = np.take_along_axis(a, index, axis=1)
    index = np.where(weight != 0, index, 0)
    return index.astype(np.intp), weight.astype(np.float32)


def _mat3_bytes(m: np.ndarray) -> bytes:
    return np.ascontiguousarray(np.asarray(m, dtype=np.float32).T).tobytes()  # column-major


def _adjacency(indices: np.ndarray, closed: bool) -> np.ndarray:
    """Index quadruples (previous, start, end, next) for each segment of a polyline."""
    idx = np.asarray(indices, dtype=np.int32)
    n = len(idx)
    if n < 2:
        return np.zeros((0, 4), np.int32)
    k = np.arange(n if closed else n - 1)
    if closed:
        return np.stack([idx[(k - 1) % n], idx[k], idx[(k + 1) % n], idx[(k + 2) % n]], axis=1)
    return np.stack([idx[np.maximum(k - 1, 0)], idx[k], idx[k + 1], idx[np.minimum(k + 2, n - 1)]], axis=1)


def unoutlined_edges(triangles: np.ndarray, outline: np.ndarray, closed: bool,
                     points: np.ndarray | None = None) -> np.ndarray:
    """The edges of a fill's border that its outline does not cover, each as (opposite corner,
    start, end, opposite corner) [shape=(k, 4)] indices (the layout of :file:`fringe.geom`): an edge
    of exactly one triangle, whose third corner tells the inside from the outside. With the
    fill's ``points`` [shape=(n, 2)], an edge with other triangles of the fill just beyond it is
    left out."""
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if len(t) == 0:
        return np.zeros((0, 4), np.int32)
    edges = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    corners = np.concatenate([t[:, 2], t[:, 0], t[:, 1]])
    keys = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    border = counts[inverse.reshape(-1)] == 1
    idx = np.asarray(outline, dtype=np.int64)
    outlined = set()
    if len(idx) >= 2:
        pairs = np.stack([idx[:-1], idx[1:]], axis=1)
        if closed:
            pairs = np.vstack([pairs, [[idx[-1], idx[0]]]])
        outlined = {(int(min(a, b)), int(max(a, b))) for a, b in pairs}
    keep = [k for k in np.nonzero(border)[0] if (int(keys[k, 0]), int(keys[k, 1])) not in outlined]
    if not keep:
        return np.zeros((0, 4), np.int32)
    keep = np.asarray(keep)
    c, e = corners[keep], edges[keep]
    if points is not None:  # an edge with the fill on its far side too (a seam in the mesh) needs no rim
        p = np.asarray(points, dtype=np.float64)
        a, b, inner = p[e[:, 0]], p[e[:, 1]], p[c]
        d = b - a
        normal = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        normal *= -np.sign(np.einsum("ij,ij->i", normal, inner - a))[:, None]
        probe = 0.5 * (a + b) + 0.05 * normal       # just outside the edge
        c, e = c[~_inside_any(probe, p[t])], e[~_inside_any(probe, p[t])]
    return np.stack([c, e[:, 0], e[:, 1], c], axis=1).astype(np.int32)


def _inside_any(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Whether each point [shape=(k, 2)] lies inside any of the triangles [shape=(m, 3, 2)]."""
    a, b, c = (triangles[None, :, i] for i in range(3))
    q = points[:, None]

    def side(u, v):
        return (v[..., 0] - u[..., 0]) * (q[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (q[..., 0] - u[..., 0])

    s1, s2, s3 = side(a, b), side(b, c), side(c, a)
    return (((s1 > 0) & (s2 > 0) & (s3 > 0)) | ((s1 < 0) & (s2 < 0) & (s3 < 0))).any(axis=1)


class _PartBuffers:
    def __init__(self, ctx, programs, part: Part):
        fill_program, outline_program, fringe_program = programs
        self.part = part
        self.vbo = ctx.buffer(np.ascontiguousarray(part.points, dtype=np.float32).tobytes(),
                              dynamic=part.follows == "moving")
        self.fill = None
        if part.fill is not None:
            triangles = part.triangles if part.triangles is not None else triangulate(part.points)
            self.fill_ibo = ctx.buffer(np.ascontiguousarray(triangles, dtype=np.int32).tobytes())
            self.fill = ctx.vertex_array(fill_program, [(self.vbo, "2f", "in_position")],
                                         index_buffer=self.fill_ibo, index_element_size=4)
        outline = part.outline if part.outline is not None else np.arange(len(part.points))
        self.fringe = None
        if part.fill is not None:
            rims = unoutlined_edges(triangles, outline, part.closed, part.points)
            if len(rims):
                self.fringe_ibo = ctx.buffer(np.ascontiguousarray(rims).tobytes())
                self.fringe = ctx.vertex_array(fringe_program, [(self.vbo, "2f", "in_position")],
                                               index_buffer=self.fringe_ibo, index_element_size=4)
        quads = _adjacency(outline, part.closed)
        self.outline = None
        if len(quads):
            self.outline_ibo = ctx.buffer(np.ascontiguousarray(quads, dtype=np.int32).tobytes())
            self.outline = ctx.vertex_array(outline_program, [(self.vbo, "2f", "in_position")],
                                            index_buffer=self.outline_ibo, index_element_size=4)

    def update(self, points: np.ndarray) -> None:
        self.vbo.write(np.ascontiguousarray(points, dtype=np.float32).tobytes())


DRAWING_ORDER = ("head", "neck", "airway", "pharyngeal wall", "nasal cavity", "larynx", "chin", "mandible",
                 "tongue base", "tongue", "epiglottis", "lower incisor", "hard palate", "palate",
                 "upper incisor", "velum", "lower lip", "upper lip")
"""The parts back to front (by name prefix; others last): skin first, then air, then what lies in
the air (the tongue over the floor of the mouth, the velum over the tongue, the lips over the teeth)."""


class SagittalDiagram:
    """The midsagittal diagram of one model, drawn into the current framebuffer.

    ``width``, ``height`` pixels of the picture. :meth:`draw` takes the tongue's vertices
    [shape=(n_vertices, 3)] mm and the jaw's rotation and translation.
    """

    def __init__(self, ctx, model, width: int, height: int):
        import moderngl

        from .scene import load_shader

        self.ctx = ctx
        self._moderngl = moderngl
        self.width, self.height = int(width), int(height)
        self.fill_program = ctx.program(vertex_shader=load_shader("flat.vert"), fragment_shader=load_shader("flat.frag"))
        self.outline_program = ctx.program(vertex_shader=load_shader("outline.vert"),
                                           geometry_shader=load_shader("outline.geom"),
                                           fragment_shader=load_shader("outline.frag"))
        self.fringe_program = ctx.program(vertex_shader=load_shader("outline.vert"),
                                          geometry_shader=load_shader("fringe.geom"),
                                          fragment_shader=load_shader("fringe.frag"))
        self.model = model
        rest = self._rest = self._rest_outlines(model)
        palate = midline_profile(model, "palate")
        parts = tract_parts(model, palate) + static_parts(model) + lip_and_velum_parts(model, rest)
        tongue = tongue_section_part(model)
        self._tongue_matrix = None
        if tongue is not None:
            section, matrix, base = tongue
            self._tongue_matrix = matrix.astype(np.float32)
            self._section_terms = sparse_rows(matrix)
            parts += [section] + ([base] if base is not None else [])
        self.parts = self._in_drawing_order(parts)
        self.needs_outlines = rest is not None
        programs = (self.fill_program, self.outline_program, self.fringe_program)
        self._buffers = [_PartBuffers(ctx, programs, p) for p in self.parts]
        self.projection = self._fit(model)
        self.outline_px = max(MIN_OUTLINE_PX, self.height * OUTLINE_WIDTH_FRACTION)
        for prog in programs:
            prog["u_projection"].write(_mat3_bytes(self.projection))
        for prog in (self.outline_program, self.fringe_program):
            prog["u_viewport"].value = (float(self.width), float(self.height))
        self.outline_program["u_width"].value = float(self.outline_px)
        self.outline_program["u_colour"].value = OUTLINE
        self.outline_program["u_fringe"].value = 0.0
        self.fringe_program["u_fringe"].value = COVERAGE_FRINGE_PX

    @staticmethod
    def _rest_outlines(model) -> dict[str, np.ndarray] | None:
        """The moving outlines at rest (every parameter neutral), name -> [shape=(k, 2)]."""
        if not has_tract(model):
            return None
        from synth.model import deform

        neutral = np.array([[float(p.get("neutral", 0.0)) for p in model.parameter_table]])
        outlines = moving_outlines(model, deform(model, neutral))
        return {name: a[0] for name, a in outlines.items()}

    @staticmethod
    def _in_drawing_order(parts: list[Part]) -> list[Part]:
        def rank(part: Part) -> int:
            for k, name in enumerate(DRAWING_ORDER):
                if part.name.startswith(name):
                    return k
            return len(DRAWING_ORDER)

        return sorted(parts, key=rank)  # stable: parts of one rank keep their order

    def part_points(self, pose: Pose) -> list[np.ndarray]:
        """Every part's points [shape=(n, 2)] mm as drawn in ``pose`` (in :attr:`parts` order)."""
        section = self.section_points(pose.vertices)
        out = []
        for p in self.parts:
            if p.follows == "moving":
                out.append(np.asarray(p.move(pose, section), dtype=np.float64))
            elif p.follows == "jaw":
                out.append(p.points @ pose.jaw[:2, :2].T + pose.jaw[:2, 2])
            else:
                out.append(p.points)
        return out

    def section_points(self, vertices: np.ndarray) -> np.ndarray | None:
        """The tongue's cut face [shape=(k, 2)] (x, z) mm for its vertices [shape=(n_vertices, 3)]
        mm (``None`` for a model without one). Each point blends a few vertices: a gather and a
        weighted sum, not a dense product (BLAS threads woken every frame fight llvmpipe's)."""
        if self._tongue_matrix is None:
            return None
        index, weight = self._section_terms
        v = np.asarray(vertices, dtype=np.float32)[:, [0, 2]]
        return np.einsum("ij,ijk->ik", weight, v[index])

    def framing_points(self, model) -> np.ndarray:
        """(x, z) points [shape=(n, 2)] mm the picture must hold: every part at rest, at both ends
        of JH's range and with the tongue at each parameter's extremes (one at a time)."""
        from .scene import parameter_ranges

        ranges = parameter_ranges(model)
        rest = np.asarray(model.rest_vertices, dtype=np.float64)
        tongues = [rest]
        weights, directions = getattr(model, "weights", None), getattr(model, "directions", None)
        if weights is not None and directions is not None:
            offsets = np.asarray(weights)[:, :, None] * np.asarray(directions)
            tongues += [rest + offsets[g] * ranges[g, k] for g in range(min(len(ranges), len(offsets)))
                        for k in (0, 1)]
        R, t = model.jaw_transform(np.array([max(ranges[0, 0], 0.0), ranges[0, 1]]))
        jaws = [jaw_matrix_2d(r, tt) for r, tt in zip(R, t)]
        outlines = self._extreme_outlines(model)
        poses = [Pose(v, jaws[0], outlines[0]) for v in tongues] + [Pose(rest, j, outlines[0]) for j in jaws[1:]]
        poses += [Pose(rest, jaws[0], o) for o in outlines[1:]]
        framed = [k for k, p in enumerate(self.parts) if p.frames]
        every = [self.part_points(p) for p in poses]
        points = [np.vstack([per_part[k] for k in framed]) for per_part in every]
        points = np.vstack(points)
        # the face's profile where it lies beside the framed parts (the nose, not the forehead)
        for part in self.parts:
            if part.name == "head" and part.outline is not None:
                face = part.points[part.outline]
                points = np.vstack([points, face[(face[:, 1] <= points[:, 1].max()) & (face[:, 1] >= points[:, 1].min())]])
        return points

    def _extreme_outlines(self, model) -> list[dict | None]:
        """The moving outlines at rest, then with each parameter at each end of its range."""
        if not self.needs_outlines:
            return [None]
        from synth.model import deform

        table = list(model.parameter_table)
        neutral = np.array([float(p.get("neutral", 0.0)) for p in table])
        rows = [neutral]
        for g, p in enumerate(table):
            for end in ("min", "max"):
                a = neutral.copy()
                a[g] = float(p[end])
                rows.append(a)
        outlines = moving_outlines(model, deform(model, np.array(rows)))
        return [{name: a[k] for name, a in outlines.items()} for k in range(len(rows))]

    def _fit(self, model) -> np.ndarray:
        """mm -> normalised device coordinates, the parts centred with :data:`FRAME_MARGIN` to
        spare, lips on the left (x grows to the right), the rows flipped so that the picture is
        read back top row first."""
        p = self.framing_points(model)
        lo, hi = p.min(axis=0), p.max(axis=0)
        centre = (lo + hi) / 2
        span = np.maximum(hi - lo, 1e-6)
        usable = 2.0 * (1.0 - 2.0 * FRAME_MARGIN)
        aspect = self.width / self.height
        scale = min(usable * aspect / span[0], usable / span[1])  # NDC units per mm, vertically
        m = np.eye(3)
        m[0, 0], m[1, 1] = scale / aspect, -scale
        m[0, 2], m[1, 2] = -centre[0] * scale / aspect, centre[1] * scale
        self.mm_per_pixel = 2.0 / (scale * self.height)
        return m

    def to_pixels(self, xz_mm: np.ndarray) -> np.ndarray:
        """Picture coordinates (column, row) [shape=(n, 2)] of (x, z) points mm, row 0 at the top."""
        p = np.asarray(xz_mm, dtype=np.float64)
        ndc = p @ self.projection[:2, :2].T + self.projection[:2, 2]
        return np.stack([(ndc[:, 0] + 1) / 2 * self.width, (ndc[:, 1] + 1) / 2 * self.height], axis=1)

    @property
    def static_prefix(self) -> int:
        """How many parts, first in the drawing order, never move (they can be drawn once)."""
        count = 0
        for part in self.parts:
            if part.follows != "static":
                break
            count += 1
        return count

    def draw_static_prefix(self) -> None:
        """Draw the first :attr:`static_prefix` parts into the bound framebuffer."""
        rest = np.asarray(self.model.rest_vertices, dtype=np.float32)
        self.draw(rest, np.eye(3), np.zeros(3), self._rest, parts=slice(0, self.static_prefix))

    def pose(self, vertices: np.ndarray, jaw_R, jaw_t, outlines: dict | None = None) -> tuple[int, int, int, int]:
        """Put the moving parts in this frame's pose (their vertex buffers written, the jaw's
        transform kept for :meth:`draw_parts`) and return the pixel box (column, row, width,
        height; row 0 at the top) that holds every moving part's fill and outline. ``outlines`` the
        moving outlines of this frame (see :class:`Pose`); ``None`` puts the lips and velum at rest."""
        if outlines is None and self.needs_outlines:
            outlines = self._rest
        pose = Pose(vertices, jaw_matrix_2d(jaw_R, jaw_t), outlines)
        self._jaw_placement = pose.jaw
        section = self.section_points(vertices)
        lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
        for b in self._buffers:
            part = b.part
            if part.follows == "static":
                continue
            if part.follows == "moving":
                points = np.asarray(part.move(pose, section), dtype=np.float64)
                b.update(points)
            else:  # the jaw's parts: their rest polygon, moved (for the box only)
                points = part.points @ pose.jaw[:2, :2].T + pose.jaw[:2, 2]
            lo, hi = np.minimum(lo, points.min(axis=0)), np.maximum(hi, points.max(axis=0))
        if not np.all(np.isfinite(lo)):
            return (0, 0, 0, 0)
        corners = self.to_pixels(np.array([lo, hi]))
        # an outline's mitred joints reach up to 1.43 widths off the line, multisamples one pixel
        pad = 1.5 * self.outline_px + 2.0
        c0, r0 = np.floor(corners.min(axis=0) - pad).astype(int)
        c1, r1 = np.ceil(corners.max(axis=0) + pad).astype(int)
        c0, r0 = max(c0, 0), max(r0, 0)
        c1, r1 = min(c1, self.width), min(r1, self.height)
        return (int(c0), int(r0), int(max(c1 - c0, 0)), int(max(r1 - r0, 0)))

    def draw_parts(self, parts: slice, *, coverage: bool = False) -> None:
        """Draw the parts ``parts`` (a slice of :attr:`parts`), back to front, into the bound
        framebuffer (depth test off), the moving ones as :meth:`pose` left them.

        ``coverage`` antialiases in a single-sampled framebuffer: each outline is blended with its
        coverage of every pixel (a one-pixel ramp at both sides of the band), and each fill's
        border that no outline covers gets a rim of its colour just outside, blended with the
        fill's coverage of those pixels. Off, the edges are the framebuffer's own (multisampled,
        or aliased)."""
        mgl, ctx = self._moderngl, self.ctx
        ctx.disable(mgl.DEPTH_TEST | mgl.CULL_FACE | mgl.BLEND)
        ctx.blend_func = mgl.SRC_ALPHA, mgl.ONE_MINUS_SRC_ALPHA
        self.outline_program["u_fringe"].value = COVERAGE_FRINGE_PX if coverage else 0.0
        placements = {"static": np.eye(3), "moving": np.eye(3), "jaw": self._jaw_placement}
        current = None
        for b in self._buffers[parts]:
            part = b.part
            if part.follows != current:
                model_bytes = _mat3_bytes(placements[part.follows])
                for prog in (self.fill_program, self.outline_program, self.fringe_program):
                    prog["u_model"].write(model_bytes)
                current = part.follows
            if b.fill is not None:
                self.fill_program["u_colour"].value = part.fill
                b.fill.render(mgl.TRIANGLES)
            if coverage:
                ctx.enable(mgl.BLEND)
                if b.fringe is not None:
                    self.fringe_program["u_colour"].value = part.fill
                    b.fringe.render(mgl.LINES_ADJACENCY)
            if b.outline is not None:
                b.outline.render(mgl.LINES_ADJACENCY)
            if coverage:
                ctx.disable(mgl.BLEND)

    def draw(self, vertices: np.ndarray, jaw_R, jaw_t, outlines: dict | None = None, *,
             skip_static_prefix: bool = False, parts: slice | None = None) -> None:
        """Draw every part, back to front, into the bound framebuffer (depth test off).
        ``outlines`` the moving outlines of this frame (see :class:`Pose`); ``None`` draws the
        lips and velum at rest. ``skip_static_prefix`` leaves out the parts that
        :meth:`draw_static_prefix` drew (the framebuffer starts as a copy of them); ``parts`` draws
        only those."""
        if parts is None:
            parts = slice(self.static_prefix if skip_static_prefix else 0, len(self._buffers))
        self.pose(vertices, jaw_R, jaw_t, outlines)
        self.draw_parts(parts)
