"""Hair, head and bundle envelopes as PyVista meshes, built from NumPy without per-hair loops.

Every hair is one cell of a single merged polyline set (one ``PolyData``, one actor), so the
paper's head (76,619 hairs x 20 points) is a 1.5 M-point mesh built in milliseconds and notebook
users can filter it by its cell arrays::

    >>> import fhm
    >>> hair = fhm.inspect.to_polydata(fhm.generate.fig1("f"))      # doctest: +SKIP
    >>> hair.n_cells, sorted(hair.cell_data.keys())                  # doctest: +SKIP
    (101, ['branch_count', 'bundle_id', 'is_guide', 'randomness', 'thickness'])
    >>> guides = hair.extract_cells(hair.cell_data["is_guide"])       # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FhmError, ValidationError
from ..model import Groom, Head
from ..model._validate import as_array
from . import _frames
from ._vtk import pyvista

__all__ = ["HAIR_ARRAYS", "to_polydata", "head_polydata", "envelopes_polydata", "hair_arrays", "HairArrays"]

HAIR_ARRAYS = ("bundle_id", "is_guide", "branch_count", "thickness", "randomness")
"""Cell arrays of :func:`to_polydata`, one value per hair."""


@dataclass(frozen=True, eq=False)
class HairArrays:
    """Every hair of an object as flat arrays: the NumPy side of :func:`to_polydata`.

    Attributes
    ----------
    points : (M, 3) float32
        All hair points, hair after hair, root first.
    offsets : (N + 1,) int64
        Hair ``i`` is ``points[offsets[i]:offsets[i + 1]]``.
    cells : dict of str -> (N,) array
        ``bundle_id`` int32, ``is_guide`` bool, ``branch_count`` int32, ``thickness`` float32,
        ``randomness`` float32 (see :func:`to_polydata` for the fill values).
    head : Head or None
    """

    points: np.ndarray
    offsets: np.ndarray
    cells: dict
    head: Head | None

    @property
    def n_hairs(self) -> int:
        return int(len(self.offsets) - 1)

    def select(self, mask: np.ndarray) -> HairArrays:
        """The hairs where ``mask`` (N,) bool is True, gathered without a loop per hair."""
        idx = np.flatnonzero(mask)
        counts = np.diff(self.offsets)[idx]
        offsets = np.zeros(len(idx) + 1, np.int64)
        np.cumsum(counts, out=offsets[1:])
        # point j of the selection belongs to selected hair k = repeat(...); its source index is
        # source start of k + (j - destination start of k)
        shift = np.repeat(self.offsets[idx] - offsets[:-1], counts)
        points = self.points[np.arange(offsets[-1], dtype=np.int64) + shift]
        return HairArrays(points, offsets, {k: v[idx] for k, v in self.cells.items()}, self.head)


def _bundle_selection(bundles, n: int | None) -> np.ndarray | None:
    if bundles is None:
        return None
    sel = as_array("bundles", np.atleast_1d(bundles), np.int64, (None,), kind="i")
    if n is not None:
        bad = (sel < 0) | (sel >= n)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValidationError(f"bundle index {int(sel[i])} is outside [0, {n})", attribute="bundles", index=i)
    return sel


def hair_arrays(obj, *, bundles=None, groom: Groom | None = None, frame: int | None = None) -> HairArrays:
    """Every hair of ``obj`` with its bundle attributes, as flat arrays (see :func:`to_polydata`)."""
    obj = _frames.at_frame(obj, frame)
    if isinstance(obj, Groom):
        from ..generate import expand

        sel = _bundle_selection(bundles, obj.n_bundles)
        strands = expand(obj, space="object", bundles=sel)
        bid = strands.bundle_id
        cells = {
            "bundle_id": bid,
            "is_guide": strands.is_guide,
            "branch_count": obj.branch_count[bid],
            "thickness": obj.thickness[bid],
            "randomness": obj.randomness[bid],
        }
        return HairArrays(strands.flat_points, strands.offsets, cells, obj.head)
    strands = obj
    bid = strands.bundle_id
    has = bid >= 0
    if groom is not None:
        if not isinstance(groom, Groom):
            raise ValidationError(f"must be a fhm.Groom, got {type(groom).__name__}", attribute="groom")
        if has.any() and int(bid.max()) >= groom.n_bundles:
            i = int(np.flatnonzero(bid >= groom.n_bundles)[0])
            raise ValidationError(f"bundle_id {int(bid[i])} is not a bundle of the groom ({groom.n_bundles} bundles)",
                                  attribute="bundle_id", index=i)
        safe = np.where(has, bid, 0)
        count = np.where(has, groom.branch_count[safe], -1).astype(np.int32)
        thick = np.where(has, groom.thickness[safe], np.nan).astype(np.float32)
        rand = np.where(has, groom.randomness[safe], np.nan).astype(np.float32)
    else:
        # the hairs sharing a bundle id in this file are that bundle: guide + branches
        hairs = np.bincount(bid[has]) if has.any() else np.zeros(0, np.int64)
        count = np.where(has, hairs[np.where(has, bid, 0)] - 1 if len(hairs) else -1, -1).astype(np.int32)
        thick = np.full(len(bid), np.nan, np.float32)
        rand = np.full(len(bid), np.nan, np.float32)
    cells = {"bundle_id": bid, "is_guide": strands.is_guide, "branch_count": count, "thickness": thick,
             "randomness": rand}
    arrays = HairArrays(strands.flat_points, strands.offsets, cells, strands.head)
    sel = _bundle_selection(bundles, None)
    if sel is not None:
        arrays = arrays.select(np.isin(bid, sel))
        if arrays.n_hairs == 0:
            raise FhmError(f"no hair belongs to bundles {sel.tolist()[:8]}")
    return arrays


def _lines(arrays: HairArrays):
    pv = pyvista()
    mesh = pv.PolyData()
    # copies: VTK may keep pointers to the arrays, and the model's arrays are read-only
    mesh.points = np.array(arrays.points, np.float32)
    connectivity = np.arange(arrays.offsets[-1], dtype=np.int64)
    mesh.lines = pv.CellArray.from_arrays(np.array(arrays.offsets, np.int64), connectivity, deep=True)
    for name, values in arrays.cells.items():
        mesh.cell_data[name] = np.array(values)
    return mesh


def to_polydata(obj, *, bundles=None, groom: Groom | None = None, frame: int | None = None):
    """Every hair of ``obj`` as one merged polyline set (one cell per hair).

    Parameters
    ----------
    obj : Groom, Strands or animation
        A Groom is expanded in object space (:func:`fhm.generate.expand`): per bundle its guide,
        then its branches. Strands (a per-strand baseline file, or imported hair) are taken as
        they are. An animation (see :mod:`fhm.inspect._frames`) shows ``frame``.
    bundles : (K,) int array_like, optional
        Only these bundles (Groom: expanded in this order; Strands: the hairs whose bundle_id is
        listed).
    groom : Groom, optional
        For Strands: look ``branch_count``, ``thickness`` and ``randomness`` up in this groom by
        ``bundle_id`` (e.g. a baseline file and the groom it was expanded from).
    frame : int, optional
        Frame index of an animation.

    Returns
    -------
    pyvista.PolyData
        ``n_points = M`` (all hair points, float32), ``n_cells = N`` polylines, with cell arrays

        - ``bundle_id`` (N,) int32: the hair's bundle, -1 for hair that belongs to none;
        - ``is_guide`` (N,) bool: the bundle's guide (reference hair, PAPER.md §2.2);
        - ``branch_count`` (N,) int32: the bundle's branch count. For Strands without ``groom``,
          counted from the file: hairs sharing the bundle_id, minus one (exact for fhm's
          per-strand baseline; 0 for a TressFX file, whose strands are each their own bundle);
          -1 where bundle_id is -1;
        - ``thickness``, ``randomness`` (N,) float32: the bundle's attributes (metres, radians);
          NaN for Strands without ``groom`` (explicit hair does not store them).

    The head is not part of it: see :func:`head_polydata`.
    """
    return _lines(hair_arrays(obj, bundles=bundles, groom=groom, frame=frame))


def head_polydata(obj):
    """The head of ``obj`` (a Head, Groom, Strands or animation) as a triangle mesh, or None when it has none.

    Returns
    -------
    pyvista.PolyData or None
        ``Head.vertices`` (V, 3) as points and ``Head.faces`` (F, 3) as triangles, with point
        normals for smooth shading.
    """
    head = obj if isinstance(obj, Head) or obj is None else _frames.at_frame(obj).head
    if head is None:
        return None
    pv = pyvista()
    mesh = pv.PolyData.from_regular_faces(np.array(head.vertices, np.float32), np.array(head.faces, np.int64))
    return mesh.compute_normals(cell_normals=False, auto_orient_normals=False, split_vertices=False)


def _rotation_minimizing_frames(tangent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normals and binormals (K, P, 3) along polylines with unit tangents (K, P, 3).

    Start with any normal perpendicular to the root tangent and carry it along by projection
    (a loop over the P points, vectorised over the K polylines).
    """
    t0 = tangent[:, 0]
    ref = np.where(np.abs(t0[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    normal = np.empty_like(tangent)
    n = ref - (ref * t0).sum(axis=1, keepdims=True) * t0
    normal[:, 0] = n / np.linalg.norm(n, axis=1, keepdims=True)
    for i in range(1, tangent.shape[1]):
        t = tangent[:, i]
        prev = normal[:, i - 1]
        n = prev - (prev * t).sum(axis=1, keepdims=True) * t
        length = np.linalg.norm(n, axis=1, keepdims=True)
        normal[:, i] = np.where(length > 1e-9, n / np.where(length > 0, length, 1.0), prev)
    return normal, np.cross(tangent, normal)


def envelopes_polydata(groom: Groom, *, bundles=None, sides: int = 12, sigma: float = 1.0):
    """One envelope per bundle: a cone bent along the guide, where the bundle's branches lie.

    At arc length ``s`` along the guide the envelope's radius is
    ``sigma * thickness + s * tan(sigma * randomness)``: ``sigma * thickness`` at the root (the
    root offset's sigma per tangent direction) widening with half-angle ``sigma * randomness``
    (the rotation's sigma per direction), see :mod:`fhm.generate.expansion`. With ``sigma = 1``
    (default) it is the 1-sigma envelope; branches are truncated at 2 sigma.

    Parameters
    ----------
    groom : Groom
    bundles : (K,) int array_like, optional
        Only these bundles.
    sides : int
        Polygon sides around the guide (>= 3).
    sigma : float
        Multiple of the attributes' sigma the envelope shows (> 0).

    Returns
    -------
    pyvista.PolyData
        ``K * P * sides`` points and ``K * (P - 1) * sides`` quads, cell arrays ``bundle_id``,
        ``branch_count``, ``thickness``, ``randomness`` of the quad's bundle.
    """
    if not isinstance(groom, Groom):
        raise FhmError(f"bundle envelopes need a groom (bundle attributes), got {type(groom).__name__}")
    if sides < 3:
        raise ValidationError(f"must be >= 3, got {sides}", attribute="sides")
    if not np.isfinite(sigma) or sigma <= 0:
        raise ValidationError(f"must be a positive number, got {sigma!r}", attribute="sigma")
    sel = _bundle_selection(bundles, groom.n_bundles)
    sel = np.arange(groom.n_bundles) if sel is None else sel
    g = groom.guides[sel].astype(np.float64)  # (K, P, 3)
    k, p = g.shape[:2]
    seg = np.linalg.norm(np.diff(g, axis=1), axis=2)
    arc = np.concatenate([np.zeros((k, 1)), np.cumsum(seg, axis=1)], axis=1)
    half_angle = np.minimum(sigma * groom.randomness[sel].astype(np.float64), np.radians(80.0))
    radius = sigma * groom.thickness[sel][:, None] + arc * np.tan(half_angle)[:, None]  # (K, P)
    tangent = np.gradient(g, axis=1)
    length = np.linalg.norm(tangent, axis=2, keepdims=True)
    tangent = np.where(length > 1e-12, tangent / np.where(length > 0, length, 1.0), [0.0, 1.0, 0.0])
    normal, binormal = _rotation_minimizing_frames(tangent)
    theta = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    ring = (np.cos(theta)[None, None, :, None] * normal[:, :, None, :]
            + np.sin(theta)[None, None, :, None] * binormal[:, :, None, :])
    points = g[:, :, None, :] + radius[:, :, None, None] * ring  # (K, P, S, 3)
    # quad (bundle b, ring i, side j): (i, j) (i, j+1) (i+1, j+1) (i+1, j)
    base = (np.arange(k)[:, None, None] * p + np.arange(p - 1)[None, :, None]) * sides
    j = np.arange(sides)[None, None, :]
    j1 = (j + 1) % sides
    quads = np.stack([base + j, base + j1, base + sides + j1, base + sides + j], axis=-1).reshape(-1, 4)
    pv = pyvista()
    mesh = pv.PolyData.from_regular_faces(points.reshape(-1, 3).astype(np.float32), quads)
    per_quad = (p - 1) * sides
    mesh.cell_data["bundle_id"] = np.repeat(sel.astype(np.int32), per_quad)
    mesh.cell_data["branch_count"] = np.repeat(groom.branch_count[sel], per_quad)
    mesh.cell_data["thickness"] = np.repeat(groom.thickness[sel], per_quad)
    mesh.cell_data["randomness"] = np.repeat(groom.randomness[sel], per_quad)
    return mesh
