"""The inspector's scene: head, guides, branches and bundle envelopes in one PyVista plotter.

Three hair actors at most, whatever the hair count (guides, branches, envelopes) plus the head:
hair is drawn as merged polyline sets (:func:`fhm.inspect.to_polydata`), never one actor per
hair. The same scene is shown interactively (:func:`show`) or rendered offscreen
(:func:`screenshot`).

Interactive keys: ``g`` guides, ``b`` branches, ``h`` head, ``n`` envelopes, ``m`` next colour
mode; right-click a hair to pick its bundle (its attributes appear in the top-left corner and
its hairs are highlighted); a frame slider appears for animations.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._files import atomic_path
from ..errors import FhmError, ValidationError
from ..model import Groom
from . import _frames
from ._vtk import has_display, pyvista
from .polydata import HairArrays, _lines, envelopes_polydata, hair_arrays, head_polydata

__all__ = ["Inspector", "screenshot", "show", "COLOR_BY", "CAMERAS"]

COLOR_BY = {
    "bundle": None,
    "branch_count": "branch count",
    "thickness": "thickness (m)",
    "randomness": "randomness (rad)",
}
"""Colour modes: ``bundle`` (a distinct colour per bundle) or a bundle attribute with a scalar bar
(title given here). The USD spellings ``branchCount`` etc. are accepted too."""

_ALIASES = {"branchCount": "branch_count", "bundle_id": "bundle", "bundleId": "bundle"}

CAMERAS = ("auto", "paper", "front", "side", "top")
"""Views: ``paper`` is exactly :meth:`fhm.camera.Camera.paper` (eye, target, up, vertical field of
view); ``front`` (from +Z, the face's side), ``side`` (from +X) and ``top`` (from +Y, face
towards the bottom of the image) are fitted to the scene (:func:`fhm.camera.fitted`); ``auto`` is
:func:`fhm.camera.auto`'s rule on what is shown: ``paper`` when the scene fits in the paper view
and fills at least half its height (the paper head), else Fig. 1's view on the same terms, else
``front``."""

BACKGROUND = (0.16, 0.17, 0.19)
"""Background colour (linear-ish RGB in [0, 1]): dark, so that bundle colours and the head stand out."""

TINT = {"guides": (0.45, 1.0), "branches": (0.0, 0.7), "envelopes": (0.5, 1.0)}
"""Colour-by-bundle, when guides and branches are both present: (mix with white, then scale) of
the bundle's colour per layer - guides light (and drawn as shaded 3-pixel tubes), branches
darker, envelopes light - so the guides stand out from their branches."""

HEAD_COLOR = (0.87, 0.72, 0.62)
NAN_COLOR = (0.6, 0.6, 0.6)
HIGHLIGHT_COLOR = (1.0, 1.0, 1.0)

_HELP = "g guides  b branches  h head  n envelopes  m colour  right-click: pick bundle"


def color_mode(color_by: str) -> str:
    """The canonical colour mode of ``color_by`` (see :data:`COLOR_BY`), or ValidationError."""
    mode = _ALIASES.get(color_by, color_by)
    if mode not in COLOR_BY:
        raise ValidationError(f"must be one of bundle, branchCount, thickness, randomness; got {color_by!r}",
                              attribute="color_by")
    return mode


def bundle_colors(bundle_id: np.ndarray) -> np.ndarray:
    """A distinct, reproducible RGB colour per bundle: (N,) int -> (N, 3) uint8.

    Hues step by the golden ratio, so bundles with nearby indices (neighbours on the scalp) get
    far-apart hues; saturation and value alternate over three levels. Bundle -1 is grey.
    """
    b = np.asarray(bundle_id, np.int64)
    h = (b * 0.6180339887498949) % 1.0
    s = np.array([0.75, 0.55, 0.9])[b % 3]
    v = np.array([0.95, 0.8, 0.88])[(b // 3) % 3]
    i = np.floor(h * 6.0).astype(np.int64) % 6
    f = h * 6.0 - np.floor(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    table = np.stack([np.stack(c, axis=-1) for c in
                      ((v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q))])  # (6, N, 3)
    rgb = table[i, np.arange(len(b))]
    rgb[b < 0] = NAN_COLOR
    return np.round(rgb * 255).astype(np.uint8)


def parse_size(size) -> tuple[int, int]:
    """``(W, H)``, ``"W,H"``, ``"WxH"`` or one int (square) -> (W, H) ints in [16, 8192]."""
    if isinstance(size, str):
        parts = size.lower().replace("x", ",").split(",")
        try:
            size = tuple(int(p) for p in parts)
        except ValueError:
            raise ValidationError(f"must be W,H in pixels (e.g. 1024,768), got {size!r}", attribute="size") from None
    elif isinstance(size, (int, np.integer)):
        size = (int(size), int(size))
    if len(size) == 1:
        size = (size[0], size[0])
    if (len(size) != 2 or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in size)
            or not all(16 <= v <= 8192 for v in size)):
        raise ValidationError(f"must be two integers W,H in [16, 8192], got {size!r}", attribute="size")
    return int(size[0]), int(size[1])


class Inspector:
    """The inspector's scene for a Groom, Strands or animation.

    Parameters
    ----------
    obj : Groom, Strands or animation
        An animation is anything :mod:`fhm.inspect._frames` recognises; it gets a frame slider.
    color_by : {"bundle", "branchCount", "thickness", "randomness"}
        ``bundle``: one distinct colour per bundle (:func:`bundle_colors`); otherwise the attribute
        through a colour map with a scalar bar (NaN - attributes explicit hair lacks - in grey).
    guides, branches, head, envelopes : bool
        Initial visibility of each layer. Envelopes (:func:`fhm.inspect.envelopes_polydata`) need
        a Groom; for Strands the flag is refused.
    bundles : (K,) int array_like, optional
        Show only these bundles.
    groom : Groom, optional
        For Strands: the groom to look bundle attributes up in (:func:`fhm.inspect.to_polydata`).
    frame : int, optional
        Frame of an animation to show first.
    size : (W, H) or "W,H"
        Window size in pixels.
    camera : str or fhm.render.Camera
        One of :data:`CAMERAS`, or a Camera (used exactly).
    off_screen : bool
        Render without a window (screenshots). Default: True when there is no display.

    Attributes
    ----------
    plotter : pyvista.Plotter
    hair : dict of str -> pyvista.PolyData
        ``"guides"`` and ``"branches"`` (either may be missing when the object has none).
    """

    def __init__(self, obj, *, color_by: str = "bundle", guides: bool = True, branches: bool = True,
                 head: bool = True, envelopes: bool = False, bundles=None, groom: Groom | None = None,
                 frame: int | None = None, size=(1024, 768), camera="auto", off_screen: bool | None = None):
        pv = pyvista()
        self.obj = obj
        self.n_frames = _frames.frame_count(obj)
        self.frame = frame
        self.bundles = bundles
        self.groom = groom
        self.mode = color_mode(color_by)
        self.size = parse_size(size)
        self.visible = {"guides": bool(guides), "branches": bool(branches), "head": bool(head),
                        "envelopes": bool(envelopes)}
        self.off_screen = (not has_display()) if off_screen is None else bool(off_screen)
        current = _frames.at_frame(obj, frame)
        if envelopes and not isinstance(current, Groom):
            raise FhmError("bundle envelopes need a groom (bundle attributes); this is explicit hair (strands)")
        self.plotter = pv.Plotter(off_screen=self.off_screen, window_size=self.size)
        # no MSAA: on software OpenGL (llvmpipe, headless) it makes a million line segments 3-4x
        # slower, and FXAA is not available with EGL
        self.plotter.ren_win.SetMultiSamples(0)
        self.plotter.set_background(BACKGROUND)
        self.actors: dict = {}
        self.hair: dict = {}
        self.picked: dict | None = None
        self._load(current)
        self._check_mode(self.mode)
        self._draw_head(current)
        self._draw_hair()
        self.set_camera(camera)

    # -- data -------------------------------------------------------------------------------
    def _load(self, current) -> None:
        arrays = hair_arrays(current, bundles=self.bundles, groom=self.groom)
        self.arrays = arrays
        self.current = current
        guide = arrays.cells["is_guide"]
        if not guide.any():  # imported hair without guides: every hair is drawn as a branch
            parts = {"branches": arrays}
        elif guide.all():  # a groom without branches, or TressFX guides
            parts = {"guides": arrays}
        else:
            parts = {"guides": arrays.select(guide), "branches": arrays.select(~guide)}
        both = len(parts) == 2
        self.hair = {name: self._mesh(a, TINT[name] if both else (0.0, 1.0)) for name, a in parts.items()}
        self.envelopes = None
        if isinstance(current, Groom) and (self.visible["envelopes"] or "envelopes" in self.actors):
            self.envelopes = self._mesh(None, TINT["envelopes"], envelopes_polydata(current, bundles=self.bundles))

    @property
    def shown_hairs(self) -> int:
        """Hairs drawn now: those of the visible layers (guides, branches)."""
        return sum(int(mesh.n_cells) for name, mesh in self.hair.items() if self.visible.get(name))

    @staticmethod
    def _mesh(arrays: HairArrays, tint: tuple[float, float] = (0.0, 1.0), kind=None):
        mesh = _lines(arrays) if kind is None else kind
        rgb = bundle_colors(mesh.cell_data["bundle_id"])
        white, scale = tint
        mesh.cell_data["bundle_color"] = np.round(255 * white + rgb * (scale * (1 - white))).astype(np.uint8)
        return mesh

    def _check_mode(self, mode: str) -> None:
        if mode == "bundle":
            return
        values = self.arrays.cells[mode]
        if np.issubdtype(values.dtype, np.floating) and np.isnan(values).all():
            raise FhmError(f"cannot colour by {mode}: explicit hair (strands) does not store the bundles' {mode}; "
                           "use --color-by bundle or branchCount, or give the groom it came from (--groom)")

    def constant(self, mode: str) -> float | None:
        """The one value of attribute ``mode`` when every drawn bundle has the same (so its colour map
        shows one colour), else None."""
        mode = color_mode(mode)
        if mode == "bundle":
            return None
        v = self.arrays.cells[mode].astype(np.float64)
        v = v[np.isfinite(v) & (v >= 0)] if mode == "branch_count" else v[np.isfinite(v)]
        return float(v[0]) if len(v) and v.min() == v.max() else None

    def _clim(self, mode: str) -> tuple[float, float]:
        v = self.arrays.cells[mode].astype(np.float64)
        v = v[np.isfinite(v) & (v >= 0)] if mode == "branch_count" else v[np.isfinite(v)]
        if not len(v):
            return 0.0, 1.0
        lo, hi = float(v.min()), float(v.max())
        if hi <= lo:  # a constant attribute: centre it in the colour map
            pad = abs(lo) * 0.5 or 0.5
            lo, hi = lo - pad, hi + pad
        return lo, hi

    # -- actors -----------------------------------------------------------------------------
    def _style(self, mode: str) -> dict:
        if mode == "bundle":
            return dict(scalars="bundle_color", rgb=True, preference="cell")
        one = self.constant(mode)
        title = COLOR_BY[mode] if one is None else f"{COLOR_BY[mode]}: {one:.3g} in every bundle"
        return dict(scalars=mode, cmap="viridis", clim=self._clim(mode), nan_color=NAN_COLOR, preference="cell",
                    scalar_bar_args=dict(title=title, color="white", vertical=False, position_x=0.25,
                                         position_y=0.02, width=0.5, height=0.14, fmt="%.3g", n_labels=3,
                                         title_font_size=max(10, self.size[1] // 40),
                                         label_font_size=max(9, self.size[1] // 48)))

    def _draw_head(self, current) -> None:
        mesh = head_polydata(current)
        if mesh is None:
            return
        self.actors["head"] = self.plotter.add_mesh(mesh, color=HEAD_COLOR, smooth_shading=True, specular=0.2,
                                                    name="head", pickable=False)
        self.actors["head"].SetVisibility(self.visible["head"])

    def _draw_hair(self) -> None:
        style = self._style(self.mode)
        for title in list(self.plotter.scalar_bars.keys()):
            self.plotter.remove_scalar_bar(title)
        shown_bar = False
        for name, width in (("branches", 1.0), ("guides", 3.0)):
            self.plotter.remove_actor(name)
            self.actors.pop(name, None)
            if name not in self.hair:
                continue
            kw = dict(style)
            kw["show_scalar_bar"] = self.mode != "bundle" and not shown_bar
            shown_bar |= kw["show_scalar_bar"]
            if name == "guides":
                kw.update(render_lines_as_tubes=True)
            actor = self.plotter.add_mesh(self.hair[name], line_width=width, lighting=name == "guides", name=name,
                                          copy_mesh=False, **kw)
            actor.SetVisibility(self.visible[name])
            self.actors[name] = actor
        self.plotter.remove_actor("envelopes")
        self.actors.pop("envelopes", None)
        if self.envelopes is not None:
            kw = dict(style)
            kw["show_scalar_bar"] = self.mode != "bundle" and not shown_bar
            actor = self.plotter.add_mesh(self.envelopes, opacity=0.3, name="envelopes", smooth_shading=True,
                                          pickable=False, copy_mesh=False, **kw)
            actor.SetVisibility(self.visible["envelopes"])
            self.actors["envelopes"] = actor

    # -- public controls --------------------------------------------------------------------
    def toggle(self, layer: str, visible: bool | None = None) -> bool:
        """Show/hide a layer ("guides", "branches", "head", "envelopes"); returns its new visibility."""
        if layer not in self.visible:
            raise ValidationError(f"must be one of {', '.join(self.visible)}, got {layer!r}", attribute="layer")
        on = (not self.visible[layer]) if visible is None else bool(visible)
        self.visible[layer] = on
        if layer == "envelopes" and on and self.envelopes is None:
            if not isinstance(self.current, Groom):
                self.visible[layer] = False
                return False
            self.envelopes = self._mesh(None, TINT["envelopes"], envelopes_polydata(self.current, bundles=self.bundles))
            self._draw_hair()
        if layer in self.actors:
            self.actors[layer].SetVisibility(on)
        self.plotter.render()
        return on

    def set_color_by(self, color_by: str) -> None:
        """Recolour the hair (see :data:`COLOR_BY`)."""
        mode = color_mode(color_by)
        self._check_mode(mode)
        self.mode = mode
        self._draw_hair()
        self.plotter.render()

    def _next_color(self) -> None:
        modes = [m for m in COLOR_BY if m == "bundle" or not (
            np.issubdtype(self.arrays.cells[m].dtype, np.floating) and np.isnan(self.arrays.cells[m]).all())]
        self.set_color_by(modes[(modes.index(self.mode) + 1) % len(modes)])

    def set_frame(self, frame: int) -> None:
        """Show another frame of an animation (hair rebuilt; camera and colours kept)."""
        if self.n_frames is None:
            raise FhmError("not an animation: there are no frames")
        self.frame = int(round(frame))
        self._load(_frames.at_frame(self.obj, self.frame))
        self._draw_hair()
        self.plotter.render()

    def set_camera(self, camera="auto") -> str:
        """Place the camera (see :data:`CAMERAS`, or a fhm.camera.Camera); returns the view used."""
        from .. import camera as C

        if isinstance(camera, C.Camera):
            name, view = "camera", camera
        elif camera == "auto":  # the one automatic rule of fhm.camera.auto, on what is shown
            name, view = C.choose(self._box(), *self.size)
        elif camera == "paper":
            name, view = "paper", C.Camera.paper(*self.size)
        elif camera in CAMERAS:
            name, view = camera, C.fitted(self._box(), camera, *self.size)
        else:
            raise ValidationError(f"must be one of {', '.join(CAMERAS[1:])} (or a fhm.camera.Camera), got "
                                  f"{camera!r}", attribute="camera")
        cam = self.plotter.camera
        cam.position = tuple(view.eye)
        cam.focal_point = tuple(view.target)
        cam.up = tuple(view.true_up)
        cam.view_angle = view.fov_y
        self.plotter.renderer.ResetCameraClippingRange()
        return name

    def _box(self) -> np.ndarray:
        b = self._bounds()
        return np.array([[b[0], b[2], b[4]], [b[1], b[3], b[5]]])

    def _bounds(self) -> tuple:
        pts = self.arrays.points
        lo, hi = pts.min(axis=0).astype(np.float64), pts.max(axis=0).astype(np.float64)
        head = self.current.head
        if head is not None and self.visible["head"]:
            lo = np.minimum(lo, head.vertices.min(axis=0))
            hi = np.maximum(hi, head.vertices.max(axis=0))
        return (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])

    # -- picking ----------------------------------------------------------------------------
    def pick(self, x: float, y: float) -> dict | None:
        """The bundle of the hair under display pixel (x, y) (VTK convention: origin bottom-left).

        Shows its attributes in the top-left corner and highlights its hairs; returns them as a
        dict (bundle_id, hairs, is_guide of the picked hair, branch_count, thickness,
        randomness), or None when no hair is under the pixel.
        """
        import vtk

        picker = vtk.vtkCellPicker()
        picker.SetTolerance(0.004)
        for name, actor in self.actors.items():
            actor.SetPickable(name in ("guides", "branches"))
        picker.Pick(float(x), float(y), 0.0, self.plotter.renderer)
        cell = picker.GetCellId()
        actor = picker.GetActor()
        mesh = next((self.hair[k] for k, a in self.actors.items() if a is actor and k in self.hair), None)
        self.plotter.remove_actor("picked")
        if cell < 0 or mesh is None:
            self.picked = None
            self.plotter.add_text("", position="upper_left", name="pick", font_size=10)
            return None
        bid = int(mesh.cell_data["bundle_id"][cell])
        ids = self.arrays.cells["bundle_id"]
        member = ids == bid
        first = int(np.flatnonzero(member)[0])
        info = {
            "bundle_id": bid,
            "hairs": int(member.sum()),
            "is_guide": bool(mesh.cell_data["is_guide"][cell]),
            "branch_count": int(self.arrays.cells["branch_count"][first]),
            "thickness": float(self.arrays.cells["thickness"][first]),
            "randomness": float(self.arrays.cells["randomness"][first]),
        }
        self.picked = info
        lines = [f"bundle {bid}" if bid >= 0 else "no bundle (imported hair)",
                 f"hairs shown: {info['hairs']}", f"branch count: {info['branch_count']}",
                 f"thickness: {info['thickness']:.4g} m", f"randomness: {info['randomness']:.4g} rad"]
        if isinstance(self.current, Groom) and bid >= 0:
            d = self.current.scalp_direction[bid]
            lines.append(f"scalp direction: ({d[0]:.3f}, {d[1]:.3f}, {d[2]:.3f})")
        self.plotter.add_text("\n".join(lines), position="upper_left", name="pick", font_size=10, color="white")
        if bid >= 0:
            self.plotter.add_mesh(_lines(self.arrays.select(member)), color=HIGHLIGHT_COLOR, line_width=3,
                                  name="picked", pickable=False, lighting=False)
        self.plotter.render()
        return info

    # -- output -----------------------------------------------------------------------------
    def screenshot(self, path) -> Path:
        """Render the scene to the PNG ``path``, atomically (temp file beside it, then rename)."""
        path = Path(path)
        if path.suffix.lower() != ".png":
            raise FhmError(f"screenshots are PNG: give a .png path, got '{path.suffix or path.name}'", file=str(path))
        with atomic_path(path, error=FhmError) as tmp:
            self.plotter.screenshot(str(tmp))
        return path

    def image(self) -> np.ndarray:
        """The rendered scene as an (H, W, 3) uint8 array."""
        return self.plotter.screenshot(None, return_img=True)

    def _install_controls(self) -> None:
        p = self.plotter
        for key, layer in (("g", "guides"), ("b", "branches"), ("h", "head"), ("n", "envelopes")):
            p.add_key_event(key, lambda layer=layer: self.toggle(layer))
        p.add_key_event("m", self._next_color)
        # pyvista passes the clicked world point; the pick needs the display pixel of the click
        p.track_click_position(callback=lambda _world: self.pick(*p.iren.interactor.GetEventPosition()), side="right")
        p.add_text(_HELP, position="lower_left", font_size=8, color="white", name="help")
        if self.n_frames is not None and self.n_frames > 1:
            p.add_slider_widget(lambda value: self.set_frame(int(round(value))), rng=(0, self.n_frames - 1),
                                value=self.frame or 0, title="frame", fmt="%.0f", pointa=(0.35, 0.92),
                                pointb=(0.8, 0.92), color="white")

    def show(self) -> None:
        """Open the interactive window (blocks until it is closed)."""
        if self.off_screen:
            raise FhmError("this inspector renders off screen: use screenshot(path)")
        self._install_controls()
        self.plotter.show(title="fhm inspect")

    def close(self) -> None:
        self.plotter.close()


def screenshot(obj, path, *, size=(1024, 768), camera="auto", color_by: str = "bundle", **options) -> Path:
    """Render ``obj`` offscreen (headless) to the PNG ``path`` and return the path.

    Parameters
    ----------
    obj : Groom, Strands or animation
    path : str or Path
        Output .png, written atomically.
    size : (W, H)
    camera : str or fhm.render.Camera
        See :data:`CAMERAS`; ``"paper"`` is exactly :meth:`fhm.render.Camera.paper`.
    color_by : str
        See :data:`COLOR_BY`.
    **options
        ``guides``, ``branches``, ``head``, ``envelopes``, ``bundles``, ``groom``, ``frame``: as
        for :class:`Inspector`.
    """
    ins = Inspector(obj, size=size, camera=camera, color_by=color_by, off_screen=True, **options)
    try:
        return ins.screenshot(path)
    finally:
        ins.close()


def show(obj, **options) -> None:
    """Open the interactive inspector window for ``obj`` (options as for :class:`Inspector`).

    Raises
    ------
    fhm.FhmError
        When there is no display (no DISPLAY or WAYLAND_DISPLAY): use :func:`screenshot`.
    """
    if not has_display():
        raise FhmError("no display: use --screenshot OUT.png (or fhm.inspect.screenshot) to render off screen")
    ins = Inspector(obj, off_screen=False, **options)
    try:
        ins.show()
    finally:
        ins.close()
