"""The head the hair grows from: a triangle mesh, analytic when it is an ellipsoid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ._validate import as_array, check_finite, check_min, readonly


@dataclass(frozen=True, eq=False)
class Head:
    """A head mesh.

    Parameters
    ----------
    vertices : (V, 3) float32
        Mesh vertex positions (stage units, metres in native files).
    faces : (F, 3) int32
        Triangles as vertex indices, counter-clockwise seen from outside.
    ellipsoid_radii, ellipsoid_center : (3,) float32 or None
        The analytic ellipsoid the mesh approximates (the paper's head is an ellipsoid,
        PAPER.md §3, Fig. 3). Both or neither.
    """

    vertices: np.ndarray
    faces: np.ndarray
    ellipsoid_radii: np.ndarray | None = None
    ellipsoid_center: np.ndarray | None = None

    def __post_init__(self) -> None:
        v = as_array("vertices", self.vertices, np.float32, (None, 3))
        check_finite("vertices", v)
        f = as_array("faces", self.faces, np.int32, (None, 3), kind="i")
        if len(v) < 3 or len(f) < 1:
            raise ValidationError("a head needs at least 3 vertices and 1 face", attribute="faces")
        check_min("faces", f, 0)
        if f.max() >= len(v):
            idx = int(np.flatnonzero((f >= len(v)).any(axis=1))[0])
            raise ValidationError(f"vertex index {int(f[idx].max())} >= vertex count {len(v)}", attribute="faces", index=idx)
        if (self.ellipsoid_radii is None) != (self.ellipsoid_center is None):
            raise ValidationError("give both ellipsoid_radii and ellipsoid_center, or neither", attribute="ellipsoid_radii")
        set_ = object.__setattr__
        set_(self, "vertices", readonly(v))
        set_(self, "faces", readonly(f))
        if self.ellipsoid_radii is not None:
            r = as_array("ellipsoid_radii", self.ellipsoid_radii, np.float32, (3,))
            check_finite("ellipsoid_radii", r)
            check_min("ellipsoid_radii", r, 0.0, strict=True)
            c = as_array("ellipsoid_center", self.ellipsoid_center, np.float32, (3,))
            check_finite("ellipsoid_center", c)
            set_(self, "ellipsoid_radii", readonly(r))
            set_(self, "ellipsoid_center", readonly(c))

    @property
    def is_ellipsoid(self) -> bool:
        """True when the head carries its analytic ellipsoid."""
        return self.ellipsoid_radii is not None

    @classmethod
    def ellipsoid(cls, radii, center=(0.0, 0.0, 0.0), *, rings: int = 48, segments: int = 96) -> Head:
        """A UV-sphere mesh of the ellipsoid with semi-axes ``radii`` centred at ``center``.

        Poles lie on the +Y/-Y axis (Y is up). ``rings`` latitude bands and ``segments``
        longitude slices; the mesh has ``(rings - 1) * segments + 2`` vertices.
        """
        if rings < 2 or segments < 3:
            raise ValidationError("need rings >= 2 and segments >= 3", attribute="rings")
        radii = np.asarray(radii, np.float64)
        center = np.asarray(center, np.float64)
        theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]  # polar angle from +Y
        phi = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
        st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
        ring = np.stack([st * np.sin(phi), np.broadcast_to(ct, (len(theta), segments)), st * np.cos(phi)], axis=-1)
        unit = np.concatenate([[[0.0, 1.0, 0.0]], ring.reshape(-1, 3), [[0.0, -1.0, 0.0]]])
        vertices = unit * radii + center
        top, bottom = 0, len(unit) - 1

        def vid(r, s):
            return 1 + r * segments + (s % segments)

        faces = []
        s = np.arange(segments)
        faces.append(np.stack([np.full(segments, top), vid(0, s), vid(0, s + 1)], axis=1))
        for r in range(rings - 2):
            a, b = vid(r, s), vid(r, s + 1)
            c, d = vid(r + 1, s), vid(r + 1, s + 1)
            faces.append(np.stack([a, c, d], axis=1))
            faces.append(np.stack([a, d, b], axis=1))
        last = rings - 2
        faces.append(np.stack([vid(last, s), np.full(segments, bottom), vid(last, s + 1)], axis=1))
        return cls(vertices, np.concatenate(faces), ellipsoid_radii=radii, ellipsoid_center=center)

    def ellipsoid_level(self, points) -> np.ndarray:
        """sum(((p - center) / radii)^2) per point: < 1 inside the ellipsoid, 1 on it, > 1 outside.

        ``points`` is (..., 3); the result has shape ``points.shape[:-1]`` (float64).
        """
        if not self.is_ellipsoid:
            raise ValidationError("this head has no analytic ellipsoid", attribute="ellipsoid_radii")
        p = (np.asarray(points, np.float64) - self.ellipsoid_center) / self.ellipsoid_radii
        return np.einsum("...i,...i->...", p, p)
