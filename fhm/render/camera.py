"""A perspective look-at camera: world points <-> pixel coordinates plus depth.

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

from ..errors import ValidationError

__all__ = ["Camera"]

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
        """A preset view by name: paper, fig1, front (= paper), side, back, three-quarter, top."""
        views = {"paper": lambda: cls.paper(width, height), "front": lambda: cls.paper(width, height),
                 "fig1": lambda: cls.fig1(width, height), "side": lambda: cls.orbit(90.0, 0.0, width, height),
                 "back": lambda: cls.orbit(180.0, 12.0, width, height),
                 "three-quarter": lambda: cls.orbit(40.0, 12.0, width, height),
                 "top": lambda: cls(eye=(0.0, 0.9, 0.35), target=(0.0, 0.0, 0.0), fov_y=30.0, width=width,
                                    height=height)}
        if name not in views:
            raise ValidationError(f"unknown view {name!r}: use one of {', '.join(views)}", attribute="camera")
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

    def with_size(self, width: int, height: int) -> Camera:
        """The same view at another image size (same vertical field of view); ``self`` at its own size."""
        if (int(width), int(height)) == (self.width, self.height):
            return self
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

    def __repr__(self) -> str:
        e, t = np.round(self.eye, 4).tolist(), np.round(self.target, 4).tolist()
        return f"Camera(eye={e}, target={t}, fov_y={self.fov_y:g}, size={self.width}x{self.height})"
