"""Cameras: a perspective look-at camera, its named views, and the one automatic view.

This module imports only numpy and :mod:`fhm.errors` (no numba, pxr or pyvista), so describing
a view never loads the renderer: generation (screen-space branches), the inspector, fitting and
the farm all take their :class:`Camera` from here; ``fhm.render.Camera`` is the same class.

- :class:`Camera` - world points <-> pixels plus depth; named views (:meth:`Camera.paper`,
  :meth:`Camera.fig1`, :meth:`Camera.orbit`, :meth:`Camera.named`), tiles of a larger image;
- :func:`fitted` - a view along a direction that frames a bounding box;
- :func:`auto` - the automatic camera of ``--camera auto`` (render, farm frames and tiles,
  inspect, fit): the paper's view when the object fills it, else Fig. 1's, else a fitted front view.

Conventions (used by screen-space branch expansion, PAPER.md §2.3, and by the renderer):

- world: metres, Y up, the paper head looks down +Z;
- camera frame: ``right``, ``up``, ``forward`` (orthonormal, right-handed: right = forward x up);
- pixels: x to the right, y *down*, origin at the top-left corner of the image; pixel (row i,
  column j) covers [j, j + 1) x [i, i + 1), so its centre is (j + 0.5, i + 0.5);
- depth: the camera-frame z, i.e. the distance of a point along ``forward`` (not along the ray).
  Points in front of the camera have depth > 0.

Projection is ``x = cx + f * X / Z``, ``y = cy - f * Y / Z`` with (X, Y, Z) the camera-frame
coordinates, ``f = height / (2 tan(fov_y / 2))`` the focal length in pixels and (cx, cy) the image
centre; :meth:`Camera.unproject` inverts it exactly (up to rounding) for a known depth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ValidationError

__all__ = ["Camera", "VIEWS", "AUTO_VIEWS", "auto", "choose", "bounds", "fitted", "fills"]

def _vec3(name: str, value) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"cannot be read as a 3-vector: {exc}", attribute=name) from None
    if v.shape != (3,) or not np.isfinite(v).all():
        raise ValidationError(f"must be a finite 3-vector, got {value!r}", attribute=name)
    return v


@dataclass(frozen=True, eq=False)
class Camera:
    """Perspective pinhole camera looking from ``eye`` at ``target``.

    Parameters
    ----------
    eye, target : (3,) float
        Camera position and the point it looks at (world units).
    up : (3,) float
        Approximate up direction; orthogonalised against the view direction. Default +Y.
    fov_y : float
        Full vertical field of view in degrees, in (0, 180).
    width, height : int
        Image size in pixels.

    Attributes
    ----------
    forward, right, true_up : (3,) float64
        Orthonormal camera frame (``true_up`` is ``up`` made perpendicular to ``forward``).
    focal_px : float
        Focal length in pixels, ``height / (2 tan(fov_y / 2))``.
    cx, cy : float
        Principal point (the image centre) in pixels.

    Examples
    --------
    >>> cam = Camera(eye=(0, 0, 1), target=(0, 0, 0), width=64, height=64)
    >>> px, depth = cam.project([[0.0, 0.0, 0.0]])
    >>> px.tolist(), depth.tolist()
    ([[32.0, 32.0]], [1.0])
    """

    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    fov_y: float = 30.0
    width: int = 512
    height: int = 512
    window: tuple | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        eye, target, up = _vec3("eye", self.eye), _vec3("target", self.target), _vec3("up", self.up)
        fwd = target - eye
        dist = float(np.linalg.norm(fwd))
        if dist <= 1e-12:
            raise ValidationError("eye and target coincide", attribute="target")
        fwd /= dist
        right = np.cross(fwd, up)
        rn = float(np.linalg.norm(right))
        if rn <= 1e-9 * max(float(np.linalg.norm(up)), 1e-300):
            raise ValidationError("up is parallel to the view direction (or zero)", attribute="up")
        right /= rn
        true_up = np.cross(right, fwd)
        fov = float(self.fov_y)
        if not 0.0 < fov < 180.0:
            raise ValidationError(f"must be in (0, 180) degrees, got {self.fov_y!r}", attribute="fov_y")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= int(v) <= 65536:
                raise ValidationError(f"must be an integer in [1, 65536], got {v!r}", attribute=name)
        for name, v in (("eye", eye), ("target", target), ("up", up), ("forward", fwd), ("right", right),
                        ("true_up", true_up)):
            v.setflags(write=False)
            set_(self, name, v)
        set_(self, "fov_y", fov)
        set_(self, "width", int(self.width))
        set_(self, "height", int(self.height))
        full_w, full_h, x0, y0 = self.width, self.height, 0, 0
        if self.window is not None:  # this camera sees one tile of a larger image
            try:
                x0, y0, full_w, full_h = (int(v) for v in self.window)
            except (TypeError, ValueError):
                raise ValidationError(f"must be (x0, y0, full_width, full_height), got {self.window!r}",
                                      attribute="window") from None
            if not (0 <= x0 and 0 <= y0 and x0 + self.width <= full_w and y0 + self.height <= full_h):
                raise ValidationError(f"tile {self.width}x{self.height} at ({x0}, {y0}) does not fit in "
                                      f"{full_w}x{full_h}", attribute="window")
            set_(self, "window", (x0, y0, full_w, full_h))
        set_(self, "focal_px", 0.5 * full_h / math.tan(math.radians(fov) / 2.0))
        set_(self, "cx", 0.5 * full_w - x0)
        set_(self, "cy", 0.5 * full_h - y0)

    # -- presets ----------------------------------------------------------------------------
    @classmethod
    def paper(cls, width: int = 512, height: int = 512) -> Camera:
        """The view of the paper's figures (Fig. 3-9): the head of :func:`fhm.generate.paper` seen frontally.

        The eye is 1 m in front of the face (+Z) and slightly above the head, looking 12 degrees
        down at a point 10 cm below the head's centre, so that the head and the long hair hanging
        from it (down to about 0.33 m below the centre) are all in frame with a margin. Vertical
        field of view 30 degrees; 512 x 512 pixels as in Fig. 5.
        """
        target = np.array([0.0, -0.1, 0.0])
        eye = target + 1.0 * np.array([0.0, np.sin(np.radians(12.0)), np.cos(np.radians(12.0))])
        return cls(eye=eye, target=target, fov_y=30.0, width=width, height=height)

    @classmethod
    def fig1(cls, width: int = 512, height: int = 512) -> Camera:
        """A frontal view of the single bundle of :func:`fhm.generate.fig1` (Fig. 1), filling the frame."""
        target = np.array([0.0, 0.02, 0.0])
        return cls(eye=target + np.array([0.0, 0.0, 0.6]), target=target, fov_y=30.0, width=width, height=height)

    @classmethod
    def orbit(cls, azimuth: float, elevation: float = 12.0, width: int = 512, height: int = 512) -> Camera:
        """The paper view turned about the head's vertical axis by ``azimuth`` degrees.

        Same target, distance and field of view as :meth:`paper`; ``azimuth`` 0 is the paper's
        frontal view, 90 looks from the head's left side (+X), 180 from behind.
        """
        target = np.array([0.0, -0.1, 0.0])
        az, el = np.radians(azimuth), np.radians(elevation)
        eye = target + np.array([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)])
        return cls(eye=eye, target=target, fov_y=30.0, width=width, height=height)

    @classmethod
    def named(cls, name: str, width: int = 512, height: int = 512) -> Camera:
        """A preset view by name (one of :data:`VIEWS`): paper, fig1, front (= paper), side, back,
        three-quarter, top. ``"auto"`` needs the object to frame: use :func:`auto`."""
        views = {"paper": lambda: cls.paper(width, height), "front": lambda: cls.paper(width, height),
                 "fig1": lambda: cls.fig1(width, height), "side": lambda: cls.orbit(90.0, 0.0, width, height),
                 "back": lambda: cls.orbit(180.0, 12.0, width, height),
                 "three-quarter": lambda: cls.orbit(40.0, 12.0, width, height),
                 "top": lambda: cls(eye=(0.0, 0.9, 0.35), target=(0.0, 0.0, 0.0), fov_y=30.0, width=width,
                                    height=height)}
        if name not in views:
            hint = " ('auto' frames an object: fhm.camera.auto)" if name == "auto" else ""
            raise ValidationError(f"unknown view {name!r}: use one of {', '.join(views)}{hint}", attribute="camera")
        return views[name]()

    def tile(self, x0: int, y0: int, width: int, height: int) -> Camera:
        """The camera of the ``width`` x ``height`` tile at pixel (x0, y0) of this camera's image.

        Rendering every tile and putting them side by side gives this camera's image: the tile
        keeps the focal length and moves the principal point (``fhm render --tiles``).
        """
        if self.window is not None:
            raise ValidationError("already a tile", attribute="window")
        return Camera(eye=self.eye, target=self.target, up=self.up, fov_y=self.fov_y, width=width, height=height,
                      window=(x0, y0, self.width, self.height))

    def untiled(self) -> Camera:
        """The full view this tile camera is a tile of (``self`` when it is no tile)."""
        if self.window is None:
            return self
        return Camera(eye=self.eye, target=self.target, up=self.up, fov_y=self.fov_y, width=self.window[2],
                      height=self.window[3])

    def with_size(self, width: int, height: int) -> Camera:
        """The same view at another image size (same vertical field of view); ``self`` at its own size.

        A tile's size is fixed by its place in the full image (:meth:`tile`): resizing one raises.
        """
        if (int(width), int(height)) == (self.width, self.height):
            return self
        if self.window is not None:
            raise ValidationError(f"a tile camera ({self.width}x{self.height} of a {self.window[2]}x"
                                  f"{self.window[3]} image) cannot be resized to {width}x{height}: make the "
                                  "tile from the full view at the size wanted", attribute="window")
        return Camera(eye=self.eye, target=self.target, up=self.up, fov_y=self.fov_y, width=width, height=height)

    # -- transforms -------------------------------------------------------------------------
    @property
    def basis(self) -> np.ndarray:
        """(4, 3) float64 rows ``eye, right, true_up, forward`` (what the numba kernels take)."""
        return np.ascontiguousarray(np.stack([self.eye, self.right, self.true_up, self.forward]))

    def world_to_camera(self, points) -> np.ndarray:
        """Camera-frame coordinates (X right, Y up, Z = depth forward) of world ``points``.

        Parameters
        ----------
        points : (..., 3) array_like

        Returns
        -------
        (..., 3) float64
        """
        d = np.asarray(points, np.float64) - self.eye
        return np.stack([d @ self.right, d @ self.true_up, d @ self.forward], axis=-1)

    def project(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates and depth of world ``points``.

        Parameters
        ----------
        points : (..., 3) array_like
            World points; those with depth <= 0 (behind the camera) give non-finite pixels.

        Returns
        -------
        pixels : (..., 2) float64
            (x, y) in pixels, y down (see the module notes).
        depth : (...,) float64
            Camera-frame z, the distance along ``forward``.
        """
        c = self.world_to_camera(points)
        z = c[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = self.focal_px / z
        px = np.stack([self.cx + c[..., 0] * inv, self.cy - c[..., 1] * inv], axis=-1)
        return px, z

    def unproject(self, pixels, depth) -> np.ndarray:
        """World points at pixel coordinates ``pixels`` and camera-frame ``depth``: the inverse of :meth:`project`.

        Parameters
        ----------
        pixels : (..., 2) array_like
        depth : (...,) array_like

        Returns
        -------
        (..., 3) float64
        """
        px = np.asarray(pixels, np.float64)
        z = np.asarray(depth, np.float64)
        x = (px[..., 0] - self.cx) * z / self.focal_px
        y = -(px[..., 1] - self.cy) * z / self.focal_px
        return (self.eye + x[..., None] * self.right + y[..., None] * self.true_up
                + z[..., None] * self.forward)

    def view_direction(self, points) -> np.ndarray:
        """(..., 3) float64 unit vectors from the eye towards ``points``."""
        d = np.asarray(points, np.float64) - self.eye
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def projection_jacobian(self, points) -> np.ndarray:
        """d(pixels)/d(world) at ``points``: (..., 2, 3) float64.

        Maps a small world displacement at a point to its displacement in pixels; used to
        project the scalp direction and translation axes into the image plane.
        """
        c = self.world_to_camera(points)
        x, y, z = c[..., 0:1], c[..., 1:2], c[..., 2:3]
        f = self.focal_px
        jx = (f / z) * (self.right - (x / z) * self.forward)
        jy = -(f / z) * (self.true_up - (y / z) * self.forward)
        return np.stack([jx, jy], axis=-2)

    def _key(self) -> tuple:
        return (*self.eye.tolist(), *self.target.tolist(), *self.up.tolist(), self.fov_y, self.width, self.height,
                self.window)

    def __eq__(self, other) -> bool:
        """Cameras are equal when they give the same view: eye, target, up, field of view, size, window."""
        return isinstance(other, Camera) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        e, t = np.round(self.eye, 4).tolist(), np.round(self.target, 4).tolist()
        return f"Camera(eye={e}, target={t}, fov_y={self.fov_y:g}, size={self.width}x{self.height})"


VIEWS = ("paper", "fig1", "front", "side", "back", "three-quarter", "top")
"""The names :meth:`Camera.named` knows (``fhm render --camera``, besides ``auto``)."""

AUTO_VIEWS = ("paper", "fig1")
"""The named views :func:`auto` tries, in this order, before fitting one."""

_FITTED = {  # direction from the scene towards the eye, up
    "front": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "side": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "top": ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0)),
}


def bounds(obj, *, head: bool = True) -> np.ndarray:
    """(2, 3) float64 lower and upper corner of the box holding ``obj``'s hair (and head).

    ``obj`` is a Groom (its guides), Strands (every point), Animation (the guides of its
    rest pose, which every frame's camera frames) or a (..., 3) array of points. With
    ``head``, the head mesh's vertices count too.
    """
    from .model import Animation, Groom, Strands

    if isinstance(obj, Animation):
        obj = obj.groom
    if isinstance(obj, Groom):
        pts, hd = obj.guides, obj.head
    elif isinstance(obj, Strands):
        pts, hd = obj.flat_points, obj.head
    else:
        pts, hd = obj, None
    pts = np.asarray(pts, np.float64).reshape(-1, 3)
    if head and hd is not None:
        pts = np.concatenate([pts, np.asarray(hd.vertices, np.float64)])
    if not len(pts):
        raise ValidationError("nothing to frame: no points", attribute="points")
    return np.stack([pts.min(axis=0), pts.max(axis=0)])


def fitted(box, view: str = "front", width: int = 512, height: int = 512, *, fov_y: float = 30.0,
           margin: float = 1.08) -> Camera:
    """A view from the ``front`` (+Z), ``side`` (+X) or ``top`` (+Y) that frames the box ``box``.

    The box's corners are expressed in the view's (right, up, back) frame; the eye backs off
    until the box's front face fits the vertical field of view ``fov_y`` (degrees) and the
    horizontal one, with ``margin``.

    Parameters
    ----------
    box : (2, 3) array_like
        Lower and upper corner (:func:`bounds`).

    Examples
    --------
    >>> cam = fitted([[-1, -1, -1], [1, 1, 1]], "front", 64, 64)
    >>> px, depth = cam.project([[1.0, 1.0, 1.0]])
    >>> bool(0 <= px[0, 0] <= 64 and 0 <= px[0, 1] <= 64)
    True
    """
    if view not in _FITTED:
        raise ValidationError(f"unknown fitted view {view!r}: use one of {', '.join(_FITTED)}", attribute="camera")
    b = np.asarray(box, np.float64).reshape(2, 3).T
    direction, up = (np.asarray(v, np.float64) for v in _FITTED[view])
    corners = np.array([[x, y, z] for x in b[0] for y in b[1] for z in b[2]])
    back = direction / np.linalg.norm(direction)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    true_up = np.cross(back, right)
    center = b.mean(axis=1)
    local = (corners - center) @ np.stack([right, true_up, back], axis=1)
    half_w = np.abs(local[:, 0]).max()
    half_h = np.abs(local[:, 1]).max()
    tan = np.tan(np.radians(fov_y) / 2.0)
    dist = max(half_h / tan, half_w / (tan * width / height), 1e-6) * margin + local[:, 2].max()
    return Camera(eye=center + dist * back, target=center, up=up, fov_y=fov_y, width=width, height=height)


def fills(camera: Camera, box) -> bool:
    """True when the box ``box`` lies in front of ``camera``, inside its image, and its image is at
    least half the image's height (the rule by which :func:`auto` accepts a named view)."""
    b = np.asarray(box, np.float64).reshape(2, 3)
    corners = np.array([[x, y, z] for x in b[:, 0] for y in b[:, 1] for z in b[:, 2]])
    px, depth = camera.project(corners)
    if not (depth > 0).all():
        return False
    inside = ((px[:, 0] >= 0) & (px[:, 0] <= camera.width) & (px[:, 1] >= 0) & (px[:, 1] <= camera.height)).all()
    return bool(inside and np.ptp(px[:, 1]) >= camera.height / 2)


def choose(obj, width: int = 512, height: int = 512, *, head: bool = True) -> tuple[str, Camera]:
    """``(name, camera)`` of the automatic view of ``obj``: see :func:`auto`; ``name`` is the named
    view taken (``"paper"``, ``"fig1"``) or ``"front"`` for the fitted front view."""
    box = bounds(obj, head=head)
    for name in AUTO_VIEWS:
        cam = Camera.named(name, width, height)
        if fills(cam, box):
            return name, cam
    return "front", fitted(box, "front", width, height)


def auto(obj, width: int = 512, height: int = 512, *, head: bool = True) -> Camera:
    """The automatic camera (``--camera auto``) for a Groom, Strands, Animation or (..., 3) points.

    The rule, in order: the first of :data:`AUTO_VIEWS` (the paper's view, then Fig. 1's) that
    :func:`fills` with the box of :func:`bounds` (the object is wholly in frame and at least half
    the image high); otherwise a :func:`fitted` front view of that box. So the paper head gets the
    figures' view, a Fig. 1 bundle Fig. 1's, and any other groom or strands (a real groom in
    centimetres, a ponytail) a view that frames it. An animation is framed by its rest pose, so
    that every frame of it gets the same camera (hair the wind blows out of that view leaves it).
    Render, farm frames and tiles, the inspector and fitting's image metric all use this rule.

    Examples
    --------
    >>> import fhm
    >>> auto(fhm.generate.paper(bundles=50)) == Camera.paper()
    True
    >>> auto(fhm.generate.fig1("f"), 64, 64) == Camera.fig1(64, 64)
    True
    """
    return choose(obj, width, height, head=head)[1]
