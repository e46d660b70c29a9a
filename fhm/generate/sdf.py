"""The signed distance field of a head mesh: a regular grid of distances, for collision and draping.

``sdf.grid[i, j, k]`` (float32, metres) is the signed distance from the grid point ``origin +
spacing * (i, j, k)`` to the closed head mesh: negative inside, positive outside. It is built as
Bridson's ``makelevelset3`` does (the kernels are in :mod:`fhm.generate._kernels`):

1. **band**: for every triangle, the exact point-triangle distance at every grid point within
   ``band`` cells of the triangle's bounding box (so every point closer than ``band * spacing`` to
   the surface has its exact distance), with the closest triangle;
2. **sweeping**: two passes of fast sweeping in the 8 diagonal orders give every other point the
   distance to the closest surface point of one of its 7 neighbours behind the sweep front, if
   nearer (a vector distance transform: an upper bound of the true distance, near-exact);
3. **sign**: the parity of the triangles each grid line along +x crosses before the point, with a
   consistent tie-break on shared edges and vertices (exact for a closed mesh, which
   :func:`fhm.model.load_head` guarantees).

Each parallel loop runs over z-planes and writes only its own plane (every plane has its own list of
triangles), so there are no atomics and the grid does not depend on the thread count.

Lookup (:meth:`SignedDistanceField.lookup`, and from numba code
``fhm.generate._kernels.sdf_lookup(grid, origin, spacing, p) -> (d, (gx, gy, gz))`` or the scalar
form ``sdf_lookup_xyz(grid, origin, spacing, x, y, z) -> (d, gx, gy, gz)``) interpolates the grid
trilinearly and returns the exact gradient of that interpolant. Outside the grid a point is clamped
to the grid's box and the distance to the box is added (the padding keeps those points far from the
head). Accuracy: exact at grid points in the band; between them the trilinear error, about
``spacing^2 / (8 R)`` on a surface of curvature radius R (micrometres on a skull at 2 mm spacing),
more at sharp features (nose, ears).

The dynamics kernel uses it as::

    from fhm.generate._kernels import sdf_lookup_xyz
    d, gx, gy, gz = sdf_lookup_xyz(grid, origin, spacing, x, y, z)
    if d < margin:                      # inside the collision surface: push out along the gradient
        g = sqrt(gx*gx + gy*gy + gz*gz); x += (margin - d) * gx / g; ...
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import LimitError, ValidationError
from ..model import Head
from . import _kernels

__all__ = ["SignedDistanceField", "signed_distance_field", "field_of", "DEFAULT_CELLS", "DEFAULT_PADDING",
           "MAX_SDF_CELLS", "SDF_BAND"]

DEFAULT_CELLS = 96
"""Grid points along the longest side of the head's bounding box when no ``spacing`` is given (2 mm
for the paper's 19 cm head)."""

DEFAULT_PADDING = 0.02
"""Grid margin (m) around the head's bounding box: more than any hair's clearance over the scalp."""

MAX_SDF_CELLS = 64_000_000
"""Most grid points (256 MB of float32; the build needs 4.5 times that while it runs)."""

SDF_BAND = 2
"""Cells around each triangle's bounding box where distances are computed exactly."""


@dataclass(frozen=True, eq=False)
class SignedDistanceField:
    """A signed distance field on a regular grid (see the module notes).

    Attributes
    ----------
    grid : (NI, NJ, NK) float32
        Signed distance (m) at ``origin + spacing * (i, j, k)``; < 0 inside the head.
    origin : (3,) float64
        Position of ``grid[0, 0, 0]``.
    spacing : float
        Grid step (m), the same along x, y and z.
    """

    grid: np.ndarray
    origin: np.ndarray
    spacing: float

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.grid.shape

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lowest and highest grid point, (3,) each."""
        return self.origin, self.origin + self.spacing * (np.asarray(self.grid.shape) - 1)

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, float]:
        """``(grid, origin, spacing)``, the arguments of the numba ``sdf_lookup`` functions."""
        return self.grid, self.origin, float(self.spacing)

    def lookup(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Trilinear signed distance (N,) and its gradient (N, 3), float64, at ``points`` (..., 3)."""
        p = np.ascontiguousarray(np.asarray(points, np.float64))
        shape = p.shape[:-1]
        flat = p.reshape(-1, 3)
        d = np.empty(len(flat))
        g = np.empty((len(flat), 3))
        if len(flat):
            _kernels.sdf_lookup_many(self.grid, self.origin, float(self.spacing), flat, d, g)
        return d.reshape(shape), g.reshape(shape + (3,))

    def distance(self, points) -> np.ndarray:
        """Trilinear signed distance at ``points`` (..., 3) (float64, shape ``points.shape[:-1]``)."""
        return self.lookup(points)[0]


def signed_distance_field(head: Head, spacing: float | None = None, *, padding: float = DEFAULT_PADDING,
                          band: int = SDF_BAND, sweeps: int = 2) -> SignedDistanceField:
    """The signed distance field of a closed head mesh (module notes).

    Parameters
    ----------
    head : Head
        A closed, outward-oriented mesh (any head from :func:`fhm.model.load_head`, or
        :meth:`Head.ellipsoid`).
    spacing : float, optional
        Grid step (m); default: the bounding box's longest side over ``DEFAULT_CELLS - 1``.
    padding : float
        Margin (m) of the grid around the mesh's bounding box.
    band : int
        Exact band, in cells (>= 1).
    sweeps : int
        Fast-sweeping passes (each visits the grid in 8 orders; >= 1).

    Examples
    --------
    >>> sdf = signed_distance_field(Head.ellipsoid((0.1, 0.1, 0.1)))
    >>> d = sdf.distance([[0.0, 0.0, 0.0], [0.0, 0.11, 0.0]])
    >>> bool(abs(d[0] + 0.1) < 1e-3 and abs(d[1] - 0.01) < 1e-3)
    True
    """
    if not isinstance(head, Head):
        raise ValidationError(f"needs a fhm.Head, got {type(head).__name__}", attribute="head")
    v = np.ascontiguousarray(head.vertices, np.float64)
    f = np.ascontiguousarray(head.faces, np.int64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    if not (np.isfinite(padding) and padding >= 0):
        raise ValidationError(f"must be a finite number >= 0, got {padding!r}", attribute="padding")
    if spacing is None:
        spacing = float((hi - lo).max()) / (DEFAULT_CELLS - 1)
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValidationError(f"must be a finite number > 0, got {spacing!r}", attribute="spacing")
    for name, value in (("band", band), ("sweeps", sweeps)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValidationError(f"must be an integer >= 1, got {value!r}", attribute=name)
    spacing = float(spacing)
    origin = lo - padding
    dims = np.maximum(np.ceil((hi - lo + 2 * padding) / spacing).astype(np.int64) + 1, 2)
    cells = int(np.prod(dims.astype(object)))
    if cells > MAX_SDF_CELLS:
        raise LimitError(f"a grid of {' x '.join(map(str, dims))} = {cells:,} points at spacing {spacing:g} m exceeds "
                         f"the limit of {MAX_SDF_CELLS:,} (fhm.generate.sdf.MAX_SDF_CELLS): use a larger spacing",
                         attribute="spacing")
    ni, nj, nk = (int(x) for x in dims)
    far = math.sqrt(float(((dims - 1) * spacing) @ ((dims - 1) * spacing))) + spacing
    phi = np.full((ni, nj, nk), far)
    closest = np.full((ni, nj, nk, 3), np.inf)  # closest surface point of each cell (none yet)
    start, tris = _kernels.sdf_plane_lists(v, f, origin, spacing, nk, int(band))
    _kernels.sdf_band(v, f, origin, spacing, int(band), start, tris, phi, closest)
    _kernels.sdf_sweep(origin, spacing, phi, closest, int(sweeps))
    del closest
    start, tris = _kernels.sdf_plane_lists(v, f, origin, spacing, nk, 0)
    crossings = np.zeros((ni, nj, nk), np.int32)
    _kernels.sdf_crossings(v, f, origin, spacing, start, tris, crossings)
    grid = np.empty((ni, nj, nk), np.float32)
    _kernels.sdf_sign(phi, crossings, grid)
    grid.setflags(write=False)
    origin = origin.copy()
    origin.setflags(write=False)
    return SignedDistanceField(grid, origin, spacing)


_FIELDS: dict[int, SignedDistanceField] = {}


def field_of(head: Head) -> SignedDistanceField:
    """:func:`signed_distance_field` of ``head`` at the defaults, built once per head object (kept while
    the head lives): branch expansion on a mesh head needs it at every render of the groom."""
    import weakref

    key = id(head)
    field = _FIELDS.get(key)
    if field is None:
        field = signed_distance_field(head)
        _FIELDS[key] = field
        weakref.finalize(head, _FIELDS.pop, key, None)
    return field
