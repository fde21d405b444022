"""The scene: tongue, palate with upper teeth, lower jaw with teeth, EPG electrodes; three views.

:class:`Renderer` draws one picture per call into an offscreen (multisampled) framebuffer and
reads it back as an RGB array. The camera is fixed per view from the model's bounding box (rest
shapes plus each parameter's extremes), so it never moves between frames.

Views
-----
``sagittal``
    From the speaker's left with the near half (y < 0) cut away along the midsagittal plane: the
    classic intraoral picture, lips on the left. The tongue's cut face shows as a flat section.
``three-quarter``
    From the left, a little in front and above, looking down on the tongue through the translucent
    palate.
``palate``
    From below, looking up at the palate (front at the top): the 62 EPG electrodes as small discs,
    lit on contact, with the tongue as a translucent ghost and the lower jaw left out.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synth.errors import IntraoralError

from .gl import create_context
from .meshes import MidsagittalSection, SurfaceBuffers, disc, profile_band

VIEWS: tuple[str, ...] = ("sagittal", "three-quarter", "palate")
MAX_SIZE = 4096
"""Largest width or height in pixels."""
SHADER_DIR = Path(__file__).resolve().parent / "shaders"
GL_CLIP_DISTANCE0 = 0x3000


DEFAULT_BACKGROUND = (0.11, 0.12, 0.15)
"""A dark slate: translucent tissue and lit electrodes read well against it."""

# Colours (RGB 0..1) and opacities of the tissues.
TONGUE_RGBA = (0.86, 0.42, 0.44, 1.0)
TONGUE_SECTION = (0.74, 0.27, 0.30)
"""The cut muscle of the tongue (the sagittal view's section)."""
TONGUE_MUCOSA = (0.88, 0.46, 0.47)
"""The tongue's surface layer, a thin lighter band along the dorsum of the section."""
PALATE_RGBA = (0.95, 0.66, 0.68, 0.26)
"""The hard palate's mucosa, translucent so the tongue shows through it."""
TEETH_RGBA = (0.97, 0.93, 0.82, 1.0)
"""Ivory enamel, drawn opaque (with depth) so the teeth stand apart from the pink tissue."""
JAW_RGBA = (0.90, 0.55, 0.58, 0.24)
"""The lower gums and floor of the mouth: pinker and darker than the palate."""
MANDIBLE_SECTION = (0.90, 0.84, 0.74)
"""The cut face of the mandible (bone) in the sagittal view."""
MANDIBLE_THICKNESS_MM = 5.0
"""How far the mandible's cut face (the symphysis, from the incisors down to the floor of the
mouth) reaches below the floor."""
PALATE_SECTION = (0.90, 0.72, 0.68)
TONGUE_RIM = 0.35
"""Rim light on the opaque tongue: a pale edge that lifts its outline off the background."""
TEETH_RIM = 0.25
LIPS_RGBA = (0.86, 0.50, 0.50, 1.0)
"""The lips in the three-quarter view (opaque)."""
ELECTRODE_OFF = (0.42, 0.44, 0.48)
ELECTRODE_ON = (1.00, 0.72, 0.10)


def load_shader(name: str) -> str:
    """The GLSL source ``render/shaders/<name>``."""
    return (SHADER_DIR / name).read_text(encoding="utf-8")


def load_program(ctx, name: str):
    """Compile and link ``<name>.vert`` + ``<name>.frag`` from the shader folder."""
    return ctx.program(vertex_shader=load_shader(f"{name}.vert"), fragment_shader=load_shader(f"{name}.frag"))


# --------------------------------------------------------------------------------------------------
# Camera


@dataclass(frozen=True)
class ViewSpec:
    toward_eye: tuple[float, float, float]
    """Direction from the scene's centre to the camera (world, need not be unit)."""
    up: tuple[float, float, float]
    fov_y_deg: float
    clip_plane: tuple[float, float, float, float] | None
    """Keep points with ``dot(plane, (p, 1)) >= 0``; ``None`` keeps everything."""
    show_jaw: bool = True
    show_electrodes: bool = False
    tongue_ghost: bool = False
    """Translucent tongue (the palate view shows the palate and electrodes through it)."""
    frame_jaw: bool = True
    """Keep the whole jaw (rest and open) in the picture; off, the camera frames tongue and palate."""
    frame_palate_only: bool = False
    """Fit the camera to the palate and upper teeth alone (the palate view), not the whole mouth."""
    section: bool = False
    """Fill the tongue's cut face in the midsagittal plane (the sagittal view)."""
    translucent_cull: tuple[str, ...] = ("front", "back")
    """Faces culled in each pass over a translucent mesh: ("front", "back") draws the back faces
    then the front ones; one pass draws one side only, which halves the blending work on llvmpipe
    and, seen from this view, reads more clearly."""
    tongue_cull: str | None = None
    """Faces culled on the opaque tongue (``None``: both sides drawn)."""
    opaque_cull: str | None = None
    """Faces culled on the opaque palate of the palate view (``None``: both sides drawn)."""
    ghost_cull: str | None = None
    """Faces culled on the translucent tongue of the palate view."""
    diagram: bool = False
    """Draw the midsagittal diagram (:mod:`render.diagram`: flat parts with outlines) instead of
    lit surfaces."""
    teeth_cull: str | None = "none"
    """Faces culled on the opaque teeth: their meshes are open and not wound alike, so both sides
    are drawn, lit per vertex (see :meth:`Renderer._draw_surface`); through the sagittal cut the
    front faces alone show the same picture."""


VIEW_SPECS: dict[str, ViewSpec] = {
    "sagittal": ViewSpec(toward_eye=(0.0, -1.0, 0.0), up=(0.0, 0.0, 1.0), fov_y_deg=16.0,
                         clip_plane=(0.0, 1.0, 0.0, 0.0), section=True, translucent_cull=("back",),
                         tongue_cull="front", teeth_cull="back", diagram=True),
    "three-quarter": ViewSpec(toward_eye=(-0.50, -1.00, 0.80), up=(0.0, 0.0, 1.0), fov_y_deg=24.0,
                              clip_plane=None, translucent_cull=("front",)),
    "palate": ViewSpec(toward_eye=(0.0, 0.0, -1.0), up=(-1.0, 0.0, 0.0), fov_y_deg=20.0,
                       clip_plane=None, show_jaw=False, show_electrodes=True, tongue_ghost=True,
                       frame_palate_only=True, opaque_cull="front"),
}


def _normalise(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class Camera:
    """A fixed perspective camera: eye position and unit axes (mm), projection parameters."""

    eye: np.ndarray
    right: np.ndarray
    up: np.ndarray
    forward: np.ndarray
    fov_y_deg: float
    aspect: float
    near: float
    far: float

    def view_matrix(self) -> np.ndarray:
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = self.right, self.up, -self.forward
        m[:3, 3] = -m[:3, :3] @ self.eye
        return m

    def projection_matrix(self) -> np.ndarray:
        f = 1.0 / np.tan(np.radians(self.fov_y_deg) / 2)
        n, fa = self.near, self.far
        p = np.zeros((4, 4))
        p[0, 0], p[1, 1] = f / self.aspect, f
        p[2, 2], p[2, 3] = (fa + n) / (n - fa), 2 * fa * n / (n - fa)
        p[3, 2] = -1.0
        return p

    def view_projection(self) -> np.ndarray:
        return self.projection_matrix() @ self.view_matrix()


def fit_camera(points: np.ndarray, spec: ViewSpec, aspect: float, margin: float = 0.06) -> Camera:
    """The camera of ``spec`` placed so that all ``points`` [shape=(n, 3)] mm fill the picture.

    The points' extent on the picture plane is centred, then the camera backs off until every point
    lies inside the frustum with ``margin`` (fraction of the picture) to spare.
    """
    toward_eye = _normalise(spec.toward_eye)
    forward = -toward_eye
    right = _normalise(np.cross(forward, spec.up))
    up = np.cross(right, forward)
    p = np.asarray(points, dtype=np.float64)
    a_r, a_u = p @ right, p @ up
    centre_screen = np.array([(a_r.min() + a_r.max()) / 2, (a_u.min() + a_u.max()) / 2])
    depth_mid = (p @ toward_eye).mean()
    centre = centre_screen[0] * right + centre_screen[1] * up + depth_mid * toward_eye
    tan_y = np.tan(np.radians(spec.fov_y_deg) / 2) * (1 - 2 * margin)
    tan_x = tan_y * aspect
    for _ in range(4):
        # Back off until every point is inside, then re-centre the points' extent as the
        # perspective picture shows it (near parts look bigger): a few rounds settle it.
        rel = p - centre
        r, u, d = rel @ right, rel @ up, rel @ toward_eye  # d > 0: towards the camera
        distance = float(np.max(np.maximum(d + np.abs(r) / tan_x, d + np.abs(u) / tan_y)))
        depth = distance - d
        sx, sy = r / (depth * tan_x), u / (depth * tan_y)  # -1..1 inside the fitted picture
        offset = np.array([sx.max() + sx.min(), sy.max() + sy.min()]) / 2
        if np.abs(offset).max() < 1e-3:
            break
        centre = centre + offset[0] * tan_x * distance * right + offset[1] * tan_y * distance * up
    eye = centre + distance * toward_eye
    depth = (p - eye) @ forward  # distance of each point in front of the eye
    near = max(1.0, float(depth.min()) * 0.5)
    far = float(depth.max()) * 1.5 + 10.0
    return Camera(eye=eye, right=right, up=up, forward=forward, fov_y_deg=spec.fov_y_deg,
                  aspect=aspect, near=near, far=far)


def parameter_ranges(model) -> np.ndarray:
    """Activation range per parameter [shape=(6, 2)] (min, max) from the model's parameter table;
    -1..1 where the table does not say."""
    ranges = np.tile([-1.0, 1.0], (6, 1))
    for g, row in enumerate(list(getattr(model, "parameter_table", None) or [])[:6]):
        try:
            ranges[g] = float(row["min"]), float(row["max"])
        except (KeyError, TypeError, ValueError):
            continue
    return ranges


def framing_points(model, *, jaw: bool = True) -> np.ndarray:
    """Points the fixed camera must keep in view [shape=(n, 3)] mm: the palate, the lower teeth
    (the whole jaw when the model has no separate teeth) at rest and at the ends of JH's range, and
    the tongue at rest and at each parameter's extremes (one at a time, ranges from the model's
    parameter table). The jaw's outer tissue (floor of the mouth, far sides) may run off the edge:
    framing it would shrink the mouth to a small picture in the middle."""
    ranges = parameter_ranges(model)
    rest = np.asarray(model.rest_vertices, dtype=np.float64)
    jaw_rest, jaw_in_view = np.asarray(model.jaw_vertices, dtype=np.float64), jaw
    lower_teeth = teeth_mask(model, "jaw")
    if lower_teeth.any():
        jaw_rest = jaw_rest[lower_teeth]
    parts = [rest, np.asarray(model.palate_vertices, dtype=np.float64)]
    if jaw_in_view:
        rotations, translations = model.jaw_transform(ranges[0].copy())
        parts += [jaw_rest] + [jaw_rest @ np.asarray(R).T + np.asarray(t) for R, t in zip(rotations, translations)]
    weights = getattr(model, "weights", None)
    directions = getattr(model, "directions", None)
    if weights is not None and directions is not None:
        offsets = np.asarray(weights)[:, :, None] * np.asarray(directions)  # (6, 420, 3)
        parts += [rest + offsets[g] * ranges[g, k] for g in range(min(6, offsets.shape[0])) for k in (0, 1)]
    return np.vstack(parts)


# --------------------------------------------------------------------------------------------------
# Which vertices are teeth


def _components(n_vertices: int, faces: np.ndarray) -> np.ndarray:
    """Connected-component label per vertex of a triangle mesh."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64)
    rows = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    cols = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, n_vertices))
    return connected_components(graph, directed=False)[1]


def teeth_mask(model, part: str) -> np.ndarray:
    """Boolean per vertex of ``model.<part>_vertices`` (part ``palate`` or ``jaw``): True on teeth.

    Uses ``model.<part>_labels`` / ``<part>_teeth`` when the model provides them; otherwise every
    connected component but the largest counts as teeth (separate tooth meshes); a single
    component is treated as tissue only.
    """
    vertices = np.asarray(getattr(model, f"{part}_vertices"))
    for name in (f"{part}_teeth", f"{part}_is_tooth", f"{part}_teeth_mask"):
        mask = getattr(model, name, None)
        if mask is not None:
            mask = np.asarray(mask)
            if mask.dtype == bool and mask.shape == (len(vertices),):
                return mask
    labels = _components(len(vertices), getattr(model, f"{part}_faces"))
    counts = np.bincount(labels)
    if len(counts) < 2:
        return np.zeros(len(vertices), dtype=bool)
    return labels != int(np.argmax(counts))


def _part_colours(mask: np.ndarray, tissue_rgba, teeth_rgba) -> np.ndarray:
    return np.where(mask[:, None], np.asarray(teeth_rgba, np.float32), np.asarray(tissue_rgba, np.float32))


def _split_part(ctx, programs, vertices, faces, teeth: np.ndarray, tissue_rgba, crown_widths_mm):
    """(tissue mesh, teeth mesh or ``None``) of one part, cut along a smooth gum line, with smooth
    borders and the teeth apart as crowns (see :func:`render.teeth.split_teeth_and_gums`)."""
    from .teeth import split_teeth_and_gums

    gums, crowns = split_teeth_and_gums(vertices, faces, teeth, crown_widths_mm)
    tissue = SurfaceBuffers(ctx, programs, gums[0].astype(np.float32), gums[1], tissue_rgba)
    if crowns is None or len(crowns[1]) == 0:
        return tissue, None
    vertices, faces, shade = crowns
    colours = np.asarray(TEETH_RGBA, np.float32)[None] * np.r_[1.0, 1.0, 1.0, 0.0][None]
    colours = colours * shade[:, None].astype(np.float32) + np.r_[0.0, 0.0, 0.0, TEETH_RGBA[3]][None]
    return tissue, SurfaceBuffers(ctx, programs, vertices.astype(np.float32), faces, colours.astype(np.float32))


# --------------------------------------------------------------------------------------------------
# The renderer


def parse_size(size) -> tuple[int, int]:
    """``(width, height)`` pixels from ``"WxH"`` or a pair; :class:`IntraoralError` unless both are
    whole numbers in 1..:data:`MAX_SIZE`."""
    if isinstance(size, str):
        parts = size.lower().replace("×", "x").split("x")
        if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
            raise IntraoralError(f"size: expected WIDTHxHEIGHT in pixels (e.g. 640x480), got {size!r}")
        size = tuple(int(p) for p in parts)
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise IntraoralError(f"size: expected (width, height) in pixels, got {size!r}") from None
    if not (1 <= width <= MAX_SIZE and 1 <= height <= MAX_SIZE):
        raise IntraoralError(f"size: {width}x{height} pixels is out of range (1..{MAX_SIZE} each)")
    return width, height


def parse_background(colour) -> tuple[float, float, float]:
    """RGB in 0..1 from a colour name or ``#rrggbb`` (matplotlib's names), ``"r,g,b"`` (0..255, or
    0..1 when all are at most 1), a triple, or ``None`` for :data:`DEFAULT_BACKGROUND`."""
    if colour is None:
        return DEFAULT_BACKGROUND
    if isinstance(colour, str):
        text = colour.strip()
        if "," in text:
            try:
                values = tuple(float(v) for v in text.split(","))
            except ValueError:
                raise IntraoralError(f"background: expected a colour name, #rrggbb or r,g,b, got {colour!r}") from None
            if len(values) != 3 or not all(0 <= v <= 255 for v in values):
                raise IntraoralError(f"background: r,g,b needs three numbers in 0..255, got {colour!r}")
            return values if max(values) <= 1 else tuple(v / 255 for v in values)
        from matplotlib.colors import to_rgb

        try:
            return tuple(float(c) for c in to_rgb(text))
        except ValueError:
            raise IntraoralError(f"background: unknown colour {colour!r}; expected a name (white, black, "
                                 f"lightgrey...), #rrggbb or r,g,b") from None
    values = tuple(float(c) for c in colour)
    if len(values) != 3 or not all(0.0 <= c <= 1.0 for c in values):
        raise IntraoralError(f"background: expected three numbers in 0..1, got {colour!r}")
    return values


def default_background(view: str) -> tuple[float, float, float]:
    """The background of ``view`` when none is asked for: the sagittal diagram's paper white,
    else :data:`DEFAULT_BACKGROUND` (a dark slate, against which translucent tissue and lit
    electrodes read well)."""
    if VIEW_SPECS[check_view(view)].diagram:
        from .diagram import PAPER

        return PAPER
    return DEFAULT_BACKGROUND


def check_view(view: str) -> str:
    """``view`` if it is one of :data:`VIEWS`, else :class:`IntraoralError`."""
    if view not in VIEW_SPECS:
        raise IntraoralError(f"view: unknown view {view!r}; expected one of {', '.join(VIEWS)}")
    return view


def _union_box(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """The smallest (x, y, width, height) box holding two such boxes (an empty one adds nothing)."""
    boxes = [box for box in (a, b) if box[2] > 0 and box[3] > 0]
    if not boxes:
        return (0, 0, 0, 0)
    x0, y0 = min(box[0] for box in boxes), min(box[1] for box in boxes)
    x1, y1 = max(box[0] + box[2] for box in boxes), max(box[1] + box[3] for box in boxes)
    return (x0, y0, x1 - x0, y1 - y0)


def _matrix_bytes(m: np.ndarray) -> bytes:
    return np.ascontiguousarray(np.asarray(m, dtype=np.float32).T).tobytes()  # GLSL is column-major


class Renderer:
    """Offscreen renderer of one model in one view at one size.

    ``size`` (width, height) pixels or ``"WxH"``; ``view`` one of :data:`VIEWS`; ``background`` RGB
    in 0..1 or a colour string (see :func:`parse_background`; ``None``: :func:`default_background`);
    ``layout`` one of :data:`render.overlays.LAYOUTS`;
    ``msaa`` samples per pixel for antialiasing (0 or 1: none; capped at what the driver offers).
    ``diagram_antialias`` how the sagittal diagram antialiases when ``msaa`` asks for it:
    ``coverage`` (default) draws its fixed layer once with ``msaa`` samples and each frame's moving
    parts single-sampled, outlines and uncovered fill borders blended with their coverage of each
    pixel (see :meth:`render.diagram.SagittalDiagram.draw_parts`); ``msaa`` multisamples every frame.
    Use as a context manager or call :meth:`close` to free the OpenGL context.
    """

    def __init__(self, model, *, size=(640, 480), view: str = "sagittal", background=None,
                 msaa: int = 4, layout: str = "plain", diagram_antialias: str = "coverage"):
        import moderngl

        from .overlays import CaptionPainter, EpgInset, check_layout

        self.width, self.height = parse_size(size)
        self.view = check_view(view)
        self.layout = check_layout(layout, self.view)
        self._inset = (EpgInset(model.electrode_rows, model.electrode_columns, self.width, self.height)
                       if self.layout == "sagittal+epg" else None)
        self._caption = CaptionPainter(self.width, self.height)
        self.spec = VIEW_SPECS[view]
        self.background = (parse_background(background) if background is not None
                           else default_background(self.view))
        self.model = model
        self.n_vertices = int(np.asarray(model.rest_vertices).shape[0])
        self.ctx = ctx = create_context()
        self._moderngl = moderngl
        self.samples = 0 if msaa is None or int(msaa) <= 1 else min(int(msaa), int(ctx.max_samples))

        size = (self.width, self.height)
        # RGBA resolve target: resolving into RGB and reading that back is ~2 ms slower on llvmpipe
        self._resolve = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, components=4)])
        if self.samples:
            self._target = ctx.framebuffer(
                color_attachments=[ctx.renderbuffer(size, components=4, samples=self.samples)],
                depth_attachment=ctx.depth_renderbuffer(size, samples=self.samples))
        else:
            self._target = ctx.framebuffer(
                color_attachments=[ctx.renderbuffer(size, components=4)],
                depth_attachment=ctx.depth_renderbuffer(size))

        points = (np.asarray(model.palate_vertices) if self.spec.frame_palate_only
                  else framing_points(model, jaw=self.spec.frame_jaw))
        lips_rest = self._rest_lips(model) if view == "three-quarter" else None
        if lips_rest is not None:
            points = np.vstack([points, *lips_rest.values()])
        if self.spec.clip_plane is not None:  # what is cut away need not fit in the picture
            plane = np.asarray(self.spec.clip_plane, dtype=np.float64)
            kept = points @ plane[:3] + plane[3] >= 0.0
            points = points[kept] if kept.any() else points
        self.camera = fit_camera(points, self.spec, self.width / self.height)
        self._diagram = None
        if self.spec.diagram:  # the sagittal view: flat parts with outlines, no lit surfaces
            from .diagram import SagittalDiagram

            self._diagram = SagittalDiagram(ctx, model, self.width, self.height)
            self._kept_picture, self._kept_box = None, (0, 0, 0, 0)
            if diagram_antialias not in ("coverage", "msaa"):
                raise ValueError(f"diagram_antialias: expected 'coverage' or 'msaa', got {diagram_antialias!r}")
            # Antialiased by coverage, the moving parts are drawn single-sampled: on llvmpipe
            # multisampling costs most of a frame (each fill written per sample, and the resolve)
            self._coverage = bool(self.samples) and diagram_antialias == "coverage"
            if self._coverage:
                self._target.release()
                self._target = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, components=4)])
            # The fixed parts drawn before anything moves (the head's skin, the airway, the
            # pharyngeal wall, the nasal cavity: most of the picture's area) are drawn once, here
            # (multisampled when antialiased); each frame starts from a copy of them instead of a
            # cleared picture.
            self._background = None
            if self._diagram.static_prefix:
                layer = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, components=4,
                                                                            samples=self.samples)])
                layer.use()
                ctx.viewport = (0, 0, self.width, self.height)
                ctx.clear(*self.background, 1.0)
                self._diagram.draw_static_prefix()
                self._background = layer
                if self._coverage:  # resolved once: the frames are single-sampled
                    self._background = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, components=4)])
                    ctx.copy_framebuffer(self._background, layer)
                    layer.release()
            return
        self._surface = load_program(ctx, "surface")
        self._vertexlit = load_program(ctx, "vertexlit")
        programs = (self._surface, self._vertexlit)
        ctx.enable_direct(GL_CLIP_DISTANCE0)
        self._tongue = SurfaceBuffers(ctx, programs, model.rest_vertices, model.faces, TONGUE_RGBA,
                                      dynamic=True)
        palate_teeth, jaw_teeth = teeth_mask(model, "palate"), teeth_mask(model, "jaw")
        self._upper_teeth = self._lower_teeth = None
        if self.spec.tongue_ghost:  # the palate view draws the palate whole and opaque
            self._palate = SurfaceBuffers(ctx, programs, model.palate_vertices, model.palate_faces,
                                          _part_colours(palate_teeth, PALATE_RGBA, TEETH_RGBA))
        else:  # teeth opaque (with depth), tissue translucent: two meshes per part
            from .teeth import LOWER_CROWN_WIDTHS_MM, UPPER_CROWN_WIDTHS_MM

            self._palate, self._upper_teeth = _split_part(ctx, programs, model.palate_vertices,
                                                          model.palate_faces, palate_teeth, PALATE_RGBA,
                                                          UPPER_CROWN_WIDTHS_MM)
            self._jaw, self._lower_teeth = _split_part(ctx, programs, model.jaw_vertices, model.jaw_faces,
                                                       jaw_teeth, JAW_RGBA, LOWER_CROWN_WIDTHS_MM)
        self._section = MidsagittalSection.from_model(model) if self.spec.section else None
        if self._section is not None:
            tissue = np.where(self._section.mucosa[:, None], np.asarray(TONGUE_MUCOSA)[None],
                              np.asarray(TONGUE_SECTION)[None])
            colours = np.concatenate([tissue * self._section.shade[:, None],
                                      np.ones((len(self._section.shade), 1))], axis=1)
            self._section_mesh = SurfaceBuffers(ctx, programs, self._section.points(model.rest_vertices),
                                                self._section.faces, colours, dynamic=True,
                                                fixed_normal=(0.0, -1.0, 0.0))
        self._bands = self._section_bands() if self.spec.section else []
        self._lips = None
        self._lips_rest = lips_rest
        if lips_rest is not None:
            self._lips = {name: SurfaceBuffers(ctx, programs, self._lips_rest[name],
                                               np.asarray(model.tract[f"{name}_faces"]), LIPS_RGBA, dynamic=True)
                          for name in ("upper_lip", "lower_lip")}
        # Translucent meshes far one first, decided once at rest: an order that flipped while the
        # jaw moves would make the picture flicker.
        distance = {part: float(np.linalg.norm(np.asarray(getattr(model, f"{part}_vertices")).mean(axis=0)
                                               - self.camera.eye)) for part in ("palate", "jaw")}
        self._translucent_order = sorted(distance, key=lambda part: -distance[part])
        self._setup_uniforms()
        self._electrodes = self._electrode_buffers() if self.spec.show_electrodes else None

    # -- set-up ------------------------------------------------------------------------------------

    def _setup_uniforms(self) -> None:
        for prog in (self._surface, self._vertexlit):
            self._setup_program_uniforms(prog)

    def _setup_program_uniforms(self, prog) -> None:
        cam = self.camera
        prog["u_view_projection"].write(_matrix_bytes(self._flipped_view_projection()))
        prog["u_eye"].value = tuple(cam.eye)
        key = _normalise(-cam.forward * 0.8 + cam.up * 0.9 - cam.right * 0.5)
        fill = _normalise(-cam.forward * 0.7 - cam.up * 0.3 + cam.right * 0.8)
        prog["u_key_direction"].value = tuple(key)
        prog["u_fill_direction"].value = tuple(fill)
        plane = self.spec.clip_plane or (0.0, 0.0, 0.0, 1.0)
        prog["u_clip_plane"].value = tuple(float(c) for c in plane)
        prog["u_section_colour"].value = TONGUE_SECTION
        luminance = float(np.dot(self.background, (0.2126, 0.7152, 0.0722)))
        prog["u_rim_colour"].value = (1.0, 1.0, 1.0) if luminance < 0.5 else (-0.9, -0.9, -0.9)

    def _section_bands(self) -> list:
        """The hard palate's cut face for the sagittal view: a band of bone and mucosa above the
        midline of the model's palate height field, behind the incisors (when the model has
        ``palate_grid_x/y/z``). Returns (mesh, follows_jaw) pairs."""
        model = self.model
        try:
            gx, gy, gz = (np.asarray(getattr(model, f"palate_grid_{axis}"), dtype=np.float64) for axis in "xyz")
        except AttributeError:
            return []
        if gz.shape != (len(gx), len(gy)):
            return []
        profile = gz[:, int(np.argmin(np.abs(gy)))]
        above = np.nonzero(profile > 1.5)[0]  # where the palate has risen above the incisor edge
        if len(above) == 0:
            return []
        band = profile_band(gx, gy, gz, upward=True, thickness_mm=4.0,
                            x_range=(float(gx[max(above[0] - 1, 0)]), float(gx.max())))
        if band is None:
            return []
        bands = [(self._band_mesh(band, PALATE_SECTION), False)]
        mandible = self._mandible_band()
        if mandible is not None:
            bands.append((self._band_mesh(mandible, MANDIBLE_SECTION), True))
        return bands

    def _band_mesh(self, band, colour) -> SurfaceBuffers:
        vertices, faces, depth = band
        shade = 1.0 - 0.18 * depth[:, None]  # the mucosa side a little lighter than the bone side
        rgba = np.concatenate([np.asarray(colour)[None] * shade, np.ones((len(depth), 1))], axis=1)
        return SurfaceBuffers(self.ctx, (self._surface, self._vertexlit), vertices, faces, rgba,
                              fixed_normal=(0.0, -1.0, 0.0))

    def _mandible_band(self):
        """The cut face of the mandible's front (the symphysis) below the lower incisors: the area
        between the midline of the jaw's height field, from its front down to the floor of the mouth,
        and a level :data:`MANDIBLE_THICKNESS_MM` below the floor (when the model has
        ``jaw_grid_x/y/z``). Returns (vertices, faces, depth) like :func:`profile_band`."""
        model = self.model
        try:
            gx, gy, gz = (np.asarray(getattr(model, f"jaw_grid_{axis}"), dtype=np.float64) for axis in "xyz")
        except AttributeError:
            return None
        if gz.shape != (len(gx), len(gy)) or len(gx) < 2:
            return None
        profile = gz[:, int(np.argmin(np.abs(gy)))]
        floor = np.nonzero(profile <= np.nanmin(profile) + 0.5)[0]
        end = int(floor[0]) if len(floor) else len(gx) - 1
        keep = np.arange(len(gx)) <= max(end, 1)
        x, z = gx[keep], profile[keep]
        base = float(np.nanmin(profile)) - MANDIBLE_THICKNESS_MM
        n = len(x)
        near = np.stack([x, np.full(n, 0.03), z], axis=1)
        far = np.stack([x, np.full(n, 0.03), np.full(n, base)], axis=1)
        faces = [(k, k + 1, n + k + 1) for k in range(n - 1)] + [(k, n + k + 1, n + k) for k in range(n - 1)]
        depth = np.concatenate([np.zeros(n), np.ones(n)])
        return np.vstack([near, far]), np.array(faces, dtype=np.int32), depth

    def _flipped_view_projection(self) -> np.ndarray:
        """The camera's view-projection with the picture upside down (rows read top first); the
        front-face winding is swapped to match (``ctx.front_face = "cw"``)."""
        return np.diag([1.0, -1.0, 1.0, 1.0]) @ self.camera.view_projection()

    def _electrode_buffers(self):
        ctx = self.ctx
        program = load_program(ctx, "electrode")
        corners, faces = disc(20)
        centres = np.asarray(self.model.electrodes, dtype=np.float32)
        self._n_electrodes = len(centres)
        cam = self.camera
        program["u_view_projection"].write(_matrix_bytes(self._flipped_view_projection()))
        program["u_right"].value = tuple(cam.right)
        program["u_up"].value = tuple(cam.up)
        program["u_toward_eye"].value = tuple(-cam.forward * 0.6)
        program["u_radius"].value = float(self._electrode_radius(centres))
        program["u_off_colour"].value = ELECTRODE_OFF
        program["u_on_colour"].value = ELECTRODE_ON
        corner_buf = ctx.buffer(corners.tobytes())
        index_buf = ctx.buffer(faces.tobytes())
        centre_buf = ctx.buffer(centres.tobytes())
        lit_buf = ctx.buffer(np.zeros(len(centres), np.float32).tobytes(), dynamic=True)
        vao = ctx.vertex_array(program, [(corner_buf, "2f", "in_corner"),
                                         (centre_buf, "3f/i", "in_centre"),
                                         (lit_buf, "1f/i", "in_lit")],
                               index_buffer=index_buf, index_element_size=4)
        return {"program": program, "vao": vao, "lit": lit_buf,
                "buffers": (corner_buf, index_buf, centre_buf, lit_buf)}

    @staticmethod
    def _electrode_radius(centres: np.ndarray) -> float:
        """A disc radius (mm) of about a third of the typical electrode spacing, at most 1.4 mm."""
        if len(centres) < 2:
            return 1.0
        d = np.linalg.norm(centres[:, None] - centres[None], axis=-1)
        d[d == 0] = np.inf
        spacing = float(np.median(d.min(axis=1)))
        return float(np.clip(spacing * 0.34, 0.5, 1.4))

    # -- drawing -----------------------------------------------------------------------------------

    def _draw_surface(self, mesh: SurfaceBuffers, model_matrix: np.ndarray, *, alpha: float, rim: float,
                      specular: float, shininess: float, section: bool, cull: str | None = None) -> None:
        """Draw ``mesh`` with the faces ``cull`` names culled (``None``: both sides drawn, lit per
        pixel; ``"none"``: both sides drawn, lit per vertex on the side facing the camera, for thin
        open meshes such as the teeth; ``"flat"``: both sides of a flat mesh whose fixed normal
        faces the camera).

        One side only is lit per vertex (``vertexlit`` shaders: on llvmpipe every pixel's shading
        is software, and per-pixel lighting made the fill cost most of a frame); both sides need
        the per-pixel shader, which tells front from back faces per fragment."""
        mgl, ctx = self._moderngl, self.ctx
        if cull is None:
            prog = self._surface
            ctx.disable(mgl.CULL_FACE)
        elif cull in ("front-per-pixel", "back-per-pixel"):  # one side, lit per pixel
            prog = self._surface
            ctx.enable(mgl.CULL_FACE)
            ctx.cull_face = cull.split("-")[0]
        else:
            prog = self._vertexlit
            if cull not in ("flat", "none"):
                ctx.enable(mgl.CULL_FACE)
                ctx.cull_face = cull
            prog["u_facing"].value = {"front": -1.0, "none": 0.0}.get(cull, 1.0)
        prog["u_model"].write(_matrix_bytes(model_matrix))
        prog["u_alpha"].value = alpha
        prog["u_rim"].value = rim
        prog["u_specular"].value = specular
        prog["u_shininess"].value = shininess
        prog["u_section"].value = section
        mesh.render(prog)
        if cull is not None:
            ctx.disable(mgl.CULL_FACE)

    def _draw_translucent(self, mesh: SurfaceBuffers, model_matrix: np.ndarray, *, rim: float = 0.6,
                          alpha: float = 1.0) -> None:
        """Back faces first, then front faces, blended without writing depth."""
        for face in self.spec.translucent_cull:  # culling front faces draws the back ones first
            self._draw_surface(mesh, model_matrix, alpha=alpha, rim=rim, specular=0.25, shininess=40.0,
                               section=False, cull=face)

    def render(self, vertices: np.ndarray, jaw_R: np.ndarray, jaw_t: np.ndarray,
               contacts: np.ndarray | None = None, caption=None, outlines: dict | None = None) -> np.ndarray:
        """One picture [shape=(height, width, 3)] uint8 RGB, top row first.

        ``vertices`` [shape=(420, 3)] mm tongue surface; ``jaw_R`` [shape=(3, 3)] and ``jaw_t``
        [shape=(3,)] mm place the lower jaw (``p' = R @ p + t``); ``contacts`` [shape=(62,)] bool
        lights electrodes in the palate view and in the ``sagittal+epg`` layout's inset (ignored
        otherwise); ``caption`` a line of text (or (text, bold) runs, see
        :class:`render.overlays.CaptionTrack`) written in the top left corner; ``outlines`` the
        moving parts of the vocal tract in this frame (the lips' and velum's midsagittal outlines
        in the sagittal view, the lips' surfaces in the three-quarter view; see
        :meth:`moving_outlines`; ``None``: at rest).
        """
        mgl, ctx = self._moderngl, self.ctx
        ctx.__enter__()  # make this renderer's context current: several may be open at once
        vertices = np.asarray(vertices, dtype=np.float32)
        if vertices.shape != (self.n_vertices, 3):
            raise ValueError(f"vertices: expected shape ({self.n_vertices}, 3), got {vertices.shape}")
        if self._diagram is not None:
            return self._render_diagram(vertices, jaw_R, jaw_t, outlines, contacts, caption)
        jaw = np.eye(4)
        jaw[:3, :3] = np.asarray(jaw_R, dtype=np.float64).reshape(3, 3)
        jaw[:3, 3] = np.asarray(jaw_t, dtype=np.float64).reshape(3)
        identity = np.eye(4)
        self._tongue.update(vertices)

        self._target.use()
        ctx.viewport = (0, 0, self.width, self.height)
        ctx.clear(*self.background, 1.0, depth=1.0)
        ctx.front_face = "cw"  # the flipped projection mirrors the winding
        ctx.enable(mgl.DEPTH_TEST)
        ctx.disable(mgl.BLEND | mgl.CULL_FACE)
        self._set_depth_write(True)
        spec = self.spec
        cut = spec.clip_plane is not None

        if spec.tongue_ghost:
            # Palate view: opaque palate and teeth, translucent tongue, electrodes on top.
            opaque = 1.0 / min(PALATE_RGBA[3], TEETH_RGBA[3])  # scales every vertex's opacity to >= 1
            self._draw_surface(self._palate, identity, alpha=opaque, rim=0.0, specular=0.15,
                               shininess=30.0, section=False, cull=spec.opaque_cull)
            ctx.enable(mgl.BLEND)
            ctx.blend_func = mgl.SRC_ALPHA, mgl.ONE_MINUS_SRC_ALPHA
            self._set_depth_write(False)
            self._draw_surface(self._tongue, identity, alpha=0.38, rim=0.5, specular=0.2, shininess=24.0,
                               section=False, cull=spec.ghost_cull)
            self._set_depth_write(True)
            ctx.disable(mgl.BLEND)
            if self._electrodes is not None:
                lit = np.zeros(self._n_electrodes, np.float32)
                if contacts is not None:
                    c = np.asarray(contacts, dtype=bool).reshape(-1)
                    lit[: min(len(c), len(lit))] = c[: len(lit)]
                self._electrodes["lit"].write(lit.tobytes())
                self._electrodes["vao"].render(instances=self._n_electrodes)
        else:
            # Nearest first: the flat cut faces in the midsagittal plane hide most of the tongue's
            # far half, whose fragments the depth test then rejects before shading.
            for band, follows_jaw in self._bands:
                self._draw_surface(band, jaw if follows_jaw else identity, alpha=1.0, rim=0.0, specular=0.0,
                                   shininess=8.0, section=False, cull="flat")
            if self._section is not None:
                self._section_mesh.update(self._section.points(vertices))
                self._draw_surface(self._section_mesh, identity, alpha=1.0, rim=0.0, specular=0.0,
                                   shininess=8.0, section=False, cull="flat")
            # the teeth before the tongue: in front of it, they spare shading the tongue behind them
            for teeth, placement in ((self._upper_teeth, identity), (self._lower_teeth, jaw)):
                if teeth is not None and (spec.show_jaw or teeth is self._upper_teeth):
                    # the closed jaw puts the lower molars' occlusal surfaces on the upper ones':
                    # the lower teeth lose every depth tie, so the two never fight (flicker)
                    ctx.polygon_offset = (1.0, 4.0) if teeth is self._lower_teeth else (0.0, 0.0)
                    self._draw_surface(teeth, placement, alpha=1.0, rim=TEETH_RIM, specular=0.45,
                                       shininess=48.0, section=False, cull=spec.teeth_cull)
            ctx.polygon_offset = (0.0, 0.0)
            if self._lips is not None:  # opaque, with depth: translucent folds of a lip would shimmer
                for name, lip in self._lips.items():
                    lip.update((outlines or self._lips_rest)[name])
                    self._draw_surface(lip, identity, alpha=1.0, rim=0.3, specular=0.3, shininess=30.0,
                                       section=False, cull=None)
            # Both sides lit per pixel are drawn as two passes, the outside first: the depth test
            # then rejects the inside behind it before shading (one pass shades both in any order).
            for tongue_cull in (("back-per-pixel", "front-per-pixel") if spec.tongue_cull is None
                                else (spec.tongue_cull,)):
                self._draw_surface(self._tongue, identity, alpha=1.0, rim=TONGUE_RIM, specular=0.28,
                                   shininess=22.0, section=cut, cull=tongue_cull)
            ctx.enable(mgl.BLEND)
            ctx.blend_func = mgl.SRC_ALPHA, mgl.ONE_MINUS_SRC_ALPHA
            self._set_depth_write(False)
            for part in self._translucent_order:
                if part == "palate":
                    self._draw_translucent(self._palate, identity)
                elif spec.show_jaw:
                    self._draw_translucent(self._jaw, jaw)
            self._set_depth_write(True)
            ctx.disable(mgl.BLEND)

        return self._read_back(contacts, caption)

    def _render_diagram(self, vertices, jaw_R, jaw_t, outlines, contacts, caption) -> np.ndarray:
        """The sagittal diagram's picture, redrawn only where it can have changed.

        Outside the box that holds the moving parts in this frame and in the one before, the
        picture is the static parts' alone, the same in both frames: the framebuffer starts as a
        copy of the static layer, the box is drawn (resolved from the multisamples when they are
        drawn each frame) and read back; the rest of the picture is kept from before (on llvmpipe
        drawing and reading cost in proportion to the pixels they touch).
        The pixels are those of a whole redraw (the scissor only leaves pixels alone)."""
        ctx = self.ctx
        diagram = self._diagram
        box = diagram.pose(vertices, jaw_R, jaw_t, outlines)
        if self._kept_picture is None:
            dirty = (0, 0, self.width, self.height)
        else:
            dirty = _union_box(box, self._kept_box)
        self._kept_box = box
        self._target.use()
        ctx.viewport = (0, 0, self.width, self.height)
        if dirty[2] and dirty[3]:
            # the whole static layer is copied (a plain copy; llvmpipe draws a scissored one as a
            # textured quad, ten times slower): only the box is drawn and read back
            if self._background is not None:
                ctx.copy_framebuffer(self._target, self._background)
            # rows of the flipped projection run top first, so the scissor's y is the picture's row
            self._target.scissor = dirty
            if self._background is None:
                ctx.clear(*self.background, 1.0, depth=1.0)
            diagram.draw_parts(slice(diagram.static_prefix if self._background is not None else 0,
                                     len(diagram.parts)), coverage=self._coverage)
            multisampled = self.samples and not self._coverage
            if multisampled:
                ctx.copy_framebuffer(self._resolve, self._target)
            self._target.scissor = None
            source = self._resolve if multisampled else self._target
            if self._kept_picture is None:
                self._kept_picture = np.empty((self.height, self.width, 3), np.uint8)
            x, y, w, h = dirty
            region = bytearray(w * h * 3)
            source.read_into(region, viewport=dirty, components=3, alignment=1)
            self._kept_picture[y:y + h, x:x + w] = np.frombuffer(region, np.uint8).reshape(h, w, 3)
        picture = self._kept_picture.copy()  # the caller keeps it; the next frame changes the kept one
        return self._overlay(picture, contacts, caption)

    @staticmethod
    def _rest_lips(model) -> dict[str, np.ndarray] | None:
        """The lips' surfaces at rest (name -> [shape=(k, 3)] mm), or ``None`` without a vocal tract."""
        from .diagram import has_tract, tract_api

        if not has_tract(model):
            return None
        from synth.model import deform

        neutral = np.array([[float(p.get("neutral", 0.0)) for p in model.parameter_table]])
        rest = tract_api().tract_shapes(model, deform(model, neutral))
        return {"upper_lip": rest.upper_lip[0], "lower_lip": rest.lower_lip[0]}

    @property
    def diagram(self):
        """The sagittal view's :class:`render.diagram.SagittalDiagram` (its parts, where it puts
        them in the picture), or ``None`` in the other views."""
        return self._diagram

    @property
    def needs_outlines(self) -> bool:
        """Whether :meth:`render` draws moving parts of the speaker's vocal tract from per-frame
        ``outlines`` (the lips and velum of the sagittal diagram, the lips' surfaces of the
        three-quarter view)."""
        if self._diagram is not None:
            return self._diagram.needs_outlines
        return self._lips is not None

    def moving_outlines(self, shapes) -> dict[str, np.ndarray] | None:
        """The per-frame ``outlines`` for every frame of ``shapes`` (:class:`synth.types.Shapes`):
        name -> [shape=(n, k, 2)] (x, z) mm midsagittal outlines in the sagittal view, name ->
        [shape=(n, k, 3)] mm lip surfaces in the three-quarter view; ``None`` when the view draws none."""
        if not self.needs_outlines:
            return None
        from .diagram import moving_outlines, tract_api

        if self._diagram is not None:
            return moving_outlines(self.model, shapes)
        tract = tract_api().tract_shapes(self.model, shapes)
        return {"upper_lip": np.asarray(tract.upper_lip), "lower_lip": np.asarray(tract.lower_lip)}

    def _read_back(self, contacts, caption) -> np.ndarray:
        """The drawn picture (resolved from the multisamples), with the inset and caption on it."""
        if self.samples:
            self.ctx.copy_framebuffer(self._resolve, self._target)
            source = self._resolve
        else:
            source = self._target
        # The projection is flipped vertically (see _setup_uniforms), so OpenGL's bottom-up rows
        # come out top row first: no copy to flip the picture.
        data = bytearray(self.width * self.height * 3)
        source.read_into(data, components=3, alignment=1)
        picture = np.frombuffer(data, dtype=np.uint8).reshape(self.height, self.width, 3)
        return self._overlay(picture, contacts, caption)

    def _overlay(self, picture: np.ndarray, contacts, caption) -> np.ndarray:
        """``picture`` with the palatogram inset (in its layout) and the caption painted on it."""
        if self._inset is not None:
            self._inset.paint(picture, contacts)
        if caption:
            self._caption.paint(picture, caption)
        return picture

    def _set_depth_write(self, on: bool) -> None:
        self._target.depth_mask = on

    # -- lifetime ----------------------------------------------------------------------------------

    def close(self) -> None:
        """Free the OpenGL context and everything on it."""
        if getattr(self, "ctx", None) is not None:
            self.ctx.__enter__()
            self.ctx.release()
            self.ctx = None

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
