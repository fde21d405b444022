"""A small stand-in tongue model for renderer tests: the field names of synth.model.TongueModel, simple
geometry (a tube tongue of 420 vertices, a dome palate with a ridge of upper teeth, a U-shaped jaw
with lower teeth), so render/ can be tested without the real model file."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

N_RINGS, N_AROUND = 20, 21  # 20 x 21 = 420 vertices, like the real mesh


def _grid_faces(n_rows: int, n_cols: int, *, wrap: bool) -> np.ndarray:
    """Quads between consecutive rows of a vertex grid, split into triangles (outward = CCW)."""
    faces = []
    cols = n_cols if wrap else n_cols - 1
    for r in range(n_rows - 1):
        for c in range(cols):
            a, b = r * n_cols + c, r * n_cols + (c + 1) % n_cols
            d, e = a + n_cols, b + n_cols
            faces += [(a, b, e), (a, e, d)]
    return np.array(faces, dtype=np.int32)


def _orient_outwards(vertices: np.ndarray, faces: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Flip faces whose normal points towards ``inside`` points (one per face)."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    flip = np.einsum("ij,ij->i", normal, (a + b + c) / 3 - inside) < 0
    faces = faces.copy()
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return faces


def _tongue() -> tuple[np.ndarray, np.ndarray]:
    s = np.linspace(0.0, 1.0, N_RINGS)[::-1]  # ring 0 = root (s=1), ring 19 = tip (s=0)
    # centreline: tip behind the lower incisors, dorsum under the palate, root down in the pharynx
    cx = 6.0 + 62.0 * s
    cz = -9.0 + 18.0 * np.sin(np.pi * np.clip(s * 1.15, 0, 1)) - 30.0 * np.clip(s - 0.6, 0, 1) ** 1.5 * 3
    half_width = 6.0 + 18.0 * np.sin(np.pi * np.clip(0.15 + s * 0.9, 0, 1))
    half_height = 3.0 + 9.0 * np.sin(np.pi * np.clip(0.1 + s * 0.9, 0, 1))
    angles = np.linspace(0.0, 2.0 * np.pi, N_AROUND, endpoint=False)
    verts = np.zeros((N_RINGS, N_AROUND, 3))
    verts[:, :, 0] = cx[:, None]
    verts[:, :, 1] = half_width[:, None] * np.cos(angles)[None, :]
    verts[:, :, 2] = cz[:, None] + half_height[:, None] * np.sin(angles)[None, :]
    verts = verts.reshape(-1, 3)
    faces = _grid_faces(N_RINGS, N_AROUND, wrap=True)
    centres = np.repeat(np.stack([cx, np.zeros_like(cx), cz], axis=1), N_AROUND, axis=0)
    faces = _orient_outwards(verts, faces, centres[faces[:, 0]])
    return verts, faces


def _arch(n: int, depth_mm: float, half_width_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Points along a U-shaped dental arch (x back, y lateral), front at x=0."""
    t = np.linspace(-1.0, 1.0, n)
    return depth_mm * t ** 2, half_width_mm * np.sin(t * np.pi / 2)


def _palate() -> tuple[np.ndarray, np.ndarray]:
    """A dome: rows from the teeth (front) to the back of the hard palate, columns across."""
    n_back, n_across = 14, 17
    u = np.linspace(0.0, 1.0, n_back)  # 0 = alveolar ridge/teeth, 1 = back
    v = np.linspace(-1.0, 1.0, n_across)
    x = 2.0 + 44.0 * u[:, None] + 0.0 * v[None, :]
    half_width = 14.0 + 10.0 * np.sqrt(u)[:, None]
    y = half_width * v[None, :]
    vault = (4.0 + 14.0 * np.sqrt(u))[:, None] * (1.0 - v[None, :] ** 2)
    z = 1.5 + vault
    verts = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    faces = _grid_faces(n_back, n_across, wrap=False)
    below = verts[faces[:, 0]] - np.array([0.0, 0.0, 10.0])  # outward = facing the tongue (down)
    faces = _orient_outwards(verts, faces, below + np.array([0.0, 0.0, 20.0]))
    teeth_v, teeth_f = _teeth(z_top=2.0, z_bottom=-0.5, depth=30.0, half_width=22.0)
    return np.vstack([verts, teeth_v]), np.vstack([faces, teeth_f + len(verts)])


def _teeth(z_top: float, z_bottom: float, depth: float, half_width: float) -> tuple[np.ndarray, np.ndarray]:
    """A row of small boxes along an arch."""
    xs, ys = _arch(12, depth, half_width)
    box = np.array([[x, y, z] for x in (-2.5, 2.5) for y in (-2.5, 2.5) for z in (z_bottom, z_top)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tri = np.array([t for q in quads for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))])
    verts, faces = [], []
    for k, (x, y) in enumerate(zip(xs, ys)):
        verts.append(box + [x, y, 0.0])
        faces.append(_orient_outwards(box + [x, y, 0.0], tri, np.full((len(tri), 3), [x, y, (z_top + z_bottom) / 2]))
                     + 8 * k)
    return np.vstack(verts), np.vstack(faces).astype(np.int32)


def _jaw() -> tuple[np.ndarray, np.ndarray]:
    teeth_v, teeth_f = _teeth(z_top=-0.5, z_bottom=-9.0, depth=30.0, half_width=20.0)
    # jaw body: a U-shaped band below the teeth
    xs, ys = _arch(16, 32.0, 21.0)
    ring = []
    for z in (-9.0, -30.0):
        for scale in (1.08, 0.86):
            ring.append(np.stack([xs + 1.0, ys * scale, np.full_like(xs, z)], axis=1))
    outer_top, inner_top, outer_bot, inner_bot = ring
    band = np.vstack([outer_top, outer_bot, inner_bot, inner_top])  # a closed loop of 4 strips
    n = len(xs)
    faces = []
    for strip in range(4):
        a0, b0 = strip * n, ((strip + 1) % 4) * n
        for k in range(n - 1):
            faces += [(a0 + k, b0 + k, b0 + k + 1), (a0 + k, b0 + k + 1, a0 + k + 1)]
    faces = np.array(faces, dtype=np.int32)
    centre = np.array([[16.0, 0.0, -20.0]])
    faces = _orient_outwards(band, faces, np.repeat(centre, len(faces), axis=0))
    return np.vstack([teeth_v, band]), np.vstack([teeth_f, faces + len(teeth_v)])


def _electrodes(palate_vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows, cols, pos = [], [], []
    for row in range(1, 9):
        u = (row - 1) / 7 * 0.72 + 0.04
        columns = range(2, 8) if row == 1 else range(1, 9)
        half_width = 14.0 + 10.0 * np.sqrt(u)
        for col in columns:
            v = (col - 4.5) / 4.5 * 0.8
            x = 2.0 + 44.0 * u
            z = 1.5 + (4.0 + 14.0 * np.sqrt(u)) * (1 - v ** 2) - 0.2
            pos.append((x, half_width * v, z))
            rows.append(row)
            cols.append(col)
    return np.array(pos), np.array(rows), np.array(cols)


CONDYLE_MM = np.array([85.0, 0.0, 20.0])


@dataclass
class StandInModel:
    """Geometry with TongueModel's field names; ``jaw_transform`` rotates about a condyle point."""

    rest_vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    directions: np.ndarray
    palate_vertices: np.ndarray
    palate_faces: np.ndarray
    jaw_vertices: np.ndarray
    jaw_faces: np.ndarray
    electrodes: np.ndarray
    electrode_rows: np.ndarray
    electrode_columns: np.ndarray
    ema_coils: dict = field(default_factory=dict)
    parameter_table: list = field(default_factory=list)

    def jaw_transform(self, jh):
        """JH > 0 opens the jaw: rotation about the y axis through the condyle (12 degrees at JH=1)."""
        jh = np.atleast_1d(np.asarray(jh, dtype=float))
        angle = np.radians(12.0) * jh
        c, s = np.cos(angle), np.sin(angle)
        R = np.zeros((len(jh), 3, 3))
        # rotation that lowers the front (small x) when angle > 0
        R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, -s, 1.0, s, c
        t = CONDYLE_MM - np.einsum("nij,j->ni", R, CONDYLE_MM)
        return R, t


def stand_in_model() -> StandInModel:
    tongue_v, tongue_f = _tongue()
    palate_v, palate_f = _palate()
    jaw_v, jaw_f = _jaw()
    n = len(tongue_v)
    weights = np.zeros((6, n))
    directions = np.zeros((6, n, 3))
    ring = np.repeat(np.arange(N_RINGS), N_AROUND)
    weights[0] = 1.0  # JH: whole tongue down with the jaw
    directions[0] = (0.0, 0.0, -8.0)
    weights[1] = np.clip(ring / 19, 0, 1)  # TB: forward/back
    directions[1] = (-8.0, 0.0, 0.0)
    weights[2] = np.exp(-((ring - 10) / 4.0) ** 2)  # TD: dorsum up
    directions[2] = (0.0, 0.0, 8.0)
    weights[3] = np.clip((ring - 14) / 5, 0, 1)  # TT: tip up
    directions[3] = (0.0, 0.0, 10.0)
    weights[4] = np.clip((ring - 14) / 5, 0, 1)  # TA: tip forward
    directions[4] = (-5.0, 0.0, 0.0)
    weights[5] = np.clip((ring - 8) / 11, 0, 1)  # TW: wider
    directions[5] = np.stack([np.zeros(n), np.sign(tongue_v[:, 1]) * 4.0, np.zeros(n)], axis=1)
    electrodes, rows, cols = _electrodes(palate_v)
    return StandInModel(rest_vertices=tongue_v, faces=tongue_f, weights=weights, directions=directions,
                        palate_vertices=palate_v, palate_faces=palate_f, jaw_vertices=jaw_v, jaw_faces=jaw_f,
                        electrodes=electrodes, electrode_rows=rows, electrode_columns=cols,
                        ema_coils={"T1": 399, "T2": 300, "T3": 200, "J": np.array([2.0, 0.0, -10.0])})


def stand_in_deform(model: StandInModel, activations: np.ndarray) -> np.ndarray:
    """Eq. 1 on the stand-in: vertices [shape=(n, 420, 3)] for activations [shape=(n, 6)]."""
    a = np.atleast_2d(activations)
    return model.rest_vertices[None] + np.einsum("ng,gv,gvk->nvk", a, model.weights, model.directions)
