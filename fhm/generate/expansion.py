"""Branch expansion: a Groom's bundles -> every hair as an explicit polyline (PAPER.md §2.3).

What the bundle attributes mean here (both spaces read the same four):

``thickness`` (metres)
    sigma of each component of a branch's root offset: the offset is a normal variate with
    standard deviation ``thickness`` per component, truncated at ``TRUNCATION = 2`` sigma
    (|component| <= 2 thickness). In object space the two components lie along an orthonormal
    basis of the scalp's tangent plane; in screen space along the projected scalp direction
    and the image-plane direction perpendicular to it. The sample standard deviation of a
    2-sigma truncated normal is ``TRUNCATED_STD = 0.8796`` sigma.
``randomness`` (radians)
    sigma of the rotation, truncated at 2 sigma: in screen space the in-plane rotation angle
    about the projected root; in object space each of the three components of a rotation
    vector (axis x angle) applied about the root, so a branch's direction deviates from the
    guide's by ``randomness`` per perpendicular component whatever the view.
``scalp_direction``
    The unit normal at the root. Object space: defines the tangent plane of the root offset.
    Screen space: foreshortens the translation - a disk of radius ``thickness`` on the scalp
    seen at the root is an ellipse with semi-axes ``t_px`` (perpendicular to the projected
    normal) and ``t_px * |n . v|`` (along it), where ``t_px = thickness * focal_px / depth`` and
    v is the unit view ray; the two translation sigmas are those semi-axes.
``branch_count``
    Number of branches; branch k (0-based) of bundle b depends only on (groom.seed, b, k).

The guide is always hair 0 of its bundle, bit-identical to ``groom.guides[b]``.

Collision (``collide``, default on) on a mesh head pushes every branch point and segment sample out of
the level of the head's signed distance field through the guide's root, along the field's gradient,
after the expansion kernel (``_kernels.collide_mesh_branches``, in both spaces; a screen-space point
may then leave its pixel by the push). On an ellipsoid head it keeps every branch point and every branch
segment out of the *collision surface*: the level surface of the head ellipsoid through the guide's
root (``Head.ellipsoid_level``; on the paper head the roots sit 0.2 mm off the skin, so that is the
margin over the head). Object space turns points and segments in 3-D (see :func:`expand`). Screen
space keeps the paper's construction - every branch point keeps its pixel - and changes depths
only, along each point's camera ray ``eye + z ray``:

1. a point inside the surface moves along its ray to the nearer of the ray's two crossings with it
   (towards the camera on the side of the head facing it, away on the far side, so hair behind the
   head stays behind it);
2. then, root -> tip, a segment whose deepest point (the exact minimum of the quadratic level along
   it) is still inside moves its tip-side point along that point's ray to the nearest depth at
   which the segment clears the surface (the boundaries of the clearing depths are roots of
   quadratics in z: end point on the surface, deepest point at either end, line tangent).

Guaranteed (the sweep never moves a point already behind it): every branch point and segment is
outside the surface up to a slack of 1e-9 in the level (``_kernels.SCREEN_SLACK``) before float32 rounding (about 1e-7
after it), and moved points keep their pixels to rounding (~1e-5 px for the paper camera); points
are never moved otherwise, so a branch with nothing inside is bit-identical to ``collide=False``.
Not guaranteed, and then left as it is: a segment for which no depth of its tip-side point clears
(never seen on the paper head), a camera inside the surface (collision is skipped for that
bundle), and the deviations of the fractional-shape extension (``groom.shape``), added after the
collision in both spaces. A consequence of the screen-space construction: where a branch's image
crosses the head's outline (a segment from the near side to the far side always cuts through the
head), its later points follow the side of the earlier ones, which can change depths by several
centimetres (about 3% of the branches at frames 10-20 of the paper groom in the default wind).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from ..errors import ValidationError
from ..model import Groom, Strands
from ..model._validate import as_array, check_finite
from . import _kernels, _reference
from ._kernels import TRUNCATION

__all__ = ["expand", "expand_numpy", "expand_points", "hair_offsets", "Expander", "TRUNCATION", "TRUNCATED_STD"]

Space = Literal["object", "screen"]


def _truncated_std(a: float) -> float:
    import math

    pdf = math.exp(-0.5 * a * a) / math.sqrt(2.0 * math.pi)
    mass = math.erf(a / math.sqrt(2.0))
    return math.sqrt(1.0 - 2.0 * a * pdf / mass)


TRUNCATED_STD = _truncated_std(TRUNCATION)
"""Standard deviation of a standard normal truncated at +-TRUNCATION (0.8796 for 2 sigma)."""

_DEGENERATE = 1e-9


# -- per-bundle frames (O(B), shared by the numba kernels and the NumPy reference) ------------
def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An orthonormal tangent basis (t1, t2) per unit normal (Duff et al. 2017, branchless).

    Parameters
    ----------
    normals : (B, 3) float64, unit rows

    Returns
    -------
    t1, t2 : (B, 3) float64
        ``t1 x t2 = n``.
    """
    n = np.asarray(normals, np.float64)
    sign = np.where(n[:, 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    bb = n[:, 0] * n[:, 1] * a
    t1 = np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * bb, -sign * n[:, 0]], axis=1)
    t2 = np.stack([bb, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t1, t2


def _axis_rows(translate_axis, b: int) -> np.ndarray | None:
    if translate_axis is None:
        return None
    a = np.asarray(translate_axis, np.float64)
    if a.shape == (3,):
        a = np.broadcast_to(a, (b, 3))
    a = as_array("translate_axis", a, np.float64, (b, 3))
    check_finite("translate_axis", a)
    return a


def _object_frames(groom: Groom, translate_axis) -> tuple[np.ndarray, np.ndarray]:
    n = _unit_rows(groom.scalp_direction.astype(np.float64))
    t1, t2 = tangent_frames(n)
    thick = groom.thickness.astype(np.float64)[:, None]
    axis = _axis_rows(translate_axis, groom.n_bundles)
    if axis is None:
        return np.ascontiguousarray(thick * t1), np.ascontiguousarray(thick * t2)
    tan = axis - (axis * n).sum(axis=1, keepdims=True) * n
    norm = np.linalg.norm(tan, axis=1)
    bad = norm <= _DEGENERATE * np.maximum(np.linalg.norm(axis, axis=1), 1e-300)
    bad |= norm == 0.0
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValidationError("is zero or parallel to the scalp direction, so it has no tangent-plane part",
                              attribute="translate_axis", index=i)
    return np.ascontiguousarray(thick * tan / norm[:, None]), np.zeros((groom.n_bundles, 3))


def _screen_frames(groom: Groom, camera, translate_axis):
    guides = groom.guides.astype(np.float64)
    px, depth = camera.project(guides)
    if not (depth > 0.0).all():
        i = int(np.flatnonzero((depth <= 0.0).any(axis=1))[0])
        raise ValidationError("has points behind (or at) the camera; screen-space expansion needs every "
                              "guide point in front of it", attribute="guides", index=i)
    root = guides[:, 0]
    jac = camera.projection_jacobian(root)  # (B, 2, 3)
    n = _unit_rows(groom.scalp_direction.astype(np.float64))
    c = np.abs((n * camera.view_direction(root)).sum(axis=1))  # foreshortening |n . v|
    t_px = groom.thickness.astype(np.float64) * camera.focal_px / depth[:, 0]
    jn = np.einsum("bij,bj->bi", jac, n)
    jn_len = np.linalg.norm(jn, axis=1)
    w = np.where(jn_len[:, None] > _DEGENERATE, jn / np.where(jn_len > 0, jn_len, 1.0)[:, None], [0.0, 1.0])
    u = np.stack([-w[:, 1], w[:, 0]], axis=1)
    axis = _axis_rows(translate_axis, groom.n_bundles)
    if axis is None:
        trans_u = t_px[:, None] * u
        trans_w = (t_px * c)[:, None] * w
    else:
        ja = np.einsum("bij,bj->bi", jac, axis)
        ja_len = np.linalg.norm(ja, axis=1)
        bad = ja_len <= _DEGENERATE * camera.focal_px * np.maximum(np.linalg.norm(axis, axis=1), 1e-300)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValidationError("is zero or along the view ray, so it has no image-plane direction",
                                  attribute="translate_axis", index=i)
        a_s = ja / ja_len[:, None]
        cos_p = (a_s * u).sum(axis=1)
        sin_p = (a_s * w).sum(axis=1)
        # radius along a_s of the ellipse with semi-axes t_px (along u) and t_px * c (along w)
        den = np.sqrt((c * cos_p) ** 2 + sin_p ** 2)
        sigma = np.where(den > 0.0, t_px * c / np.where(den > 0.0, den, 1.0), t_px)
        trans_u = sigma[:, None] * a_s
        trans_w = np.zeros_like(trans_u)
    return (np.ascontiguousarray(px), np.ascontiguousarray(depth), np.ascontiguousarray(trans_u),
            np.ascontiguousarray(trans_w))


# -- public API ---------------------------------------------------------------------------------
def _bundles(groom: Groom, bundles) -> np.ndarray:
    if bundles is None:
        return np.arange(groom.n_bundles, dtype=np.int64)
    sel = as_array("bundles", np.atleast_1d(bundles) if np.ndim(bundles) == 0 else bundles, np.int64, (None,),
                   kind="i")
    bad = (sel < 0) | (sel >= groom.n_bundles)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValidationError(f"bundle index {int(sel[i])} is outside [0, {groom.n_bundles})",
                              attribute="bundles", index=i)
    return sel


def hair_offsets(groom: Groom, bundles=None) -> np.ndarray:
    """First output hair of each selected bundle, and the total: (K + 1,) int64.

    Bundle ``bundles[j]`` occupies hairs ``offsets[j] .. offsets[j + 1] - 1`` of the expansion
    (its guide first); ``offsets[-1]`` is the number of hairs.
    """
    sel = _bundles(groom, bundles)
    off = np.zeros(len(sel) + 1, np.int64)
    np.cumsum(groom.branch_count[sel].astype(np.int64) + 1, out=off[1:])
    return off


class Expander:
    """Branch expansion of one groom in one view, set up once for many calls on subsets of its
    bundles (the streaming renderer expands a groom chunk by chunk): the per-bundle frames of
    the expansion are computed here, and each call only runs the kernel.

    ``expander(bundles, out=None)`` returns the (N, P, 3) float32 points of those bundles' hairs,
    bit-identical to :func:`expand_points` of the same arguments.
    """

    def __init__(self, groom: Groom, space: Space = "object", camera=None, *, translate_axis=None,
                 collide: bool = True, impl=None) -> None:
        if not isinstance(groom, Groom):
            raise ValidationError(f"expand needs a fhm.Groom, got {type(groom).__name__}", attribute="groom")
        self.groom, self.space, self.impl = groom, space, impl or _kernels
        head = groom.head
        self.ell = head is not None and head.is_ellipsoid
        self.center = head.ellipsoid_center.astype(np.float64) if self.ell else np.zeros(3)
        self.radii = head.ellipsoid_radii.astype(np.float64) if self.ell else np.ones(3)
        self.collide = bool(collide and self.ell)
        self.mesh_field = None  # a mesh head: branches pushed out through its distance field after the kernel
        if collide and head is not None and not self.ell:
            from .sdf import field_of

            self.mesh_field = field_of(head)
        self.rand = groom.randomness.astype(np.float64)
        if space == "object":
            self.frames = _object_frames(groom, translate_axis)
        elif space == "screen":
            if camera is None:
                from ..camera import Camera

                camera = Camera.paper()
            self.camera = camera.untiled()  # a tile's branches are the full view's, bit for bit (fhm render --tiles)
            self.frames = _screen_frames(groom, self.camera, translate_axis)
        else:
            raise ValidationError(f"must be 'object' or 'screen', got {space!r}", attribute="space")

    def __call__(self, bundles=None, out: np.ndarray | None = None) -> np.ndarray:
        groom = self.groom
        sel = _bundles(groom, bundles)
        off = hair_offsets(groom, sel)
        shape = (int(off[-1]), groom.points_per_guide, 3)
        if out is None:
            out = np.empty(shape, np.float32)
        elif (not isinstance(out, np.ndarray) or out.shape != shape or out.dtype != np.float32
              or not out.flags.c_contiguous or not out.flags.writeable):
            raise ValidationError(f"must be a writeable C-contiguous float32 array of shape {shape}", attribute="out")
        if len(sel) == 0:
            return out
        count, seed = groom.branch_count, np.int64(groom.seed)
        if self.space == "object":
            ta, tb = self.frames
            self.impl.expand_object(groom.guides, count, self.rand, ta, tb, sel, off, seed, self.ell, self.center,
                                    self.radii, self.collide, out)
        else:
            px, depth, tu, tw = self.frames
            cam = self.camera
            self.impl.expand_screen(groom.guides, px, depth, count, self.rand, tu, tw, sel, off, seed, cam.basis,
                                    float(cam.focal_px), float(cam.cx), float(cam.cy), self.center, self.radii,
                                    self.collide, out)
        if self.mesh_field is not None:
            grid, origin, spacing = self.mesh_field.arrays
            _kernels.collide_mesh_branches(out, np.ascontiguousarray(off[:-1], np.int64),
                                           (count[sel].astype(np.int64) + 1), grid, origin, spacing)
        if groom.shape is not None:  # the fractional-shape extension: branch deviations along the length
            from .shape import deviations

            dev = deviations(groom, sel, off, out[:, 0])
            np.add(out, dev, out=out, casting="unsafe")
        return out


def _run(groom, space, camera, bundles, translate_axis, collide, out, impl):
    if not isinstance(groom, Groom):
        raise ValidationError(f"expand needs a fhm.Groom, got {type(groom).__name__}", attribute="groom")
    _bundles(groom, bundles)  # a bad selection is named before the frames are computed
    return Expander(groom, space, camera, translate_axis=translate_axis, collide=collide, impl=impl)(bundles, out)


def expand_points(groom: Groom, space: Space = "object", camera=None, bundles=None, *, translate_axis=None,
                  collide: bool = True, out: np.ndarray | None = None) -> np.ndarray:
    """The points of every hair of ``groom`` as one (N, P, 3) float32 array (see :func:`expand`).

    The array-only core of :func:`expand`, for callers that reuse a buffer across frames:
    ``out``, when given, must be a writeable C-contiguous float32 array of shape
    ``(hair_offsets(groom, bundles)[-1], P, 3)`` and is filled in place and returned.
    """
    return _run(groom, space, camera, bundles, translate_axis, collide, out, _kernels)


def _wrap(groom: Groom, points: np.ndarray, bundles) -> Strands:
    sel = _bundles(groom, bundles)
    hairs = groom.branch_count[sel].astype(np.int64) + 1
    bundle_id = np.repeat(sel.astype(np.int32), hairs)
    is_guide = np.zeros(len(points), bool)
    start = np.cumsum(hairs) - hairs
    is_guide[start] = True
    return Strands(points, bundle_id=bundle_id, is_guide=is_guide, widths=groom.hair_width, head=groom.head)


def expand(groom: Groom, space: Space = "object", camera=None, bundles=None, *, translate_axis=None,
           collide: bool = True) -> Strands:
    """Expand bundles into explicit hairs: the guide and its branch hairs (PAPER.md §2.3, Fig. 1).

    Parameters
    ----------
    groom : Groom
        B bundles of P-point guides.
    space : {"object", "screen"}
        ``"screen"`` is the paper's method: each branch is the projected guide rotated about its
        projected root by an angle ``randomness * z0`` and translated in the image plane by
        ``thickness``-scaled, scalp-foreshortened offsets (module notes); every point keeps its
        guide point's depth and is unprojected, so the result is in world coordinates but
        depends on the view. ``"object"`` is the view-independent 3-D analogue: the root is
        offset in the scalp's tangent plane by ``thickness * (z3 t1 + z4 t2)`` and, on an
        ellipsoid head, moved back onto the scalp (radially, to the guide root's level
        ``Head.ellipsoid_level``); the guide is rotated about the root by the rotation vector
        ``randomness * (z0, z1, z2)``. All z are independent standard normals truncated at
        ``TRUNCATION`` (2) sigma.
    camera : fhm.render.Camera, optional
        The view of screen-space expansion; default :meth:`Camera.paper() <fhm.render.Camera.paper>`.
        Ignored in object space.
    bundles : (K,) int array_like, optional
        Expand only these bundles, in this order (repeats allowed). Each bundle's hairs are
        bit-identical to those of the full expansion.
    translate_axis : (3,) or (B, 3) float array_like, optional
        Restrict each bundle's root translation to one line (Fig. 1(c) horizontal, 1(d)
        vertical): a world-space direction per bundle (or one for all). Object space: the offset
        is ``thickness * z3`` along the axis projected into the scalp's tangent plane. Screen
        space: it is along the axis's image-plane direction, with sigma the foreshortened
        radius (see module notes) of the thickness disk in that direction. Default None: the
        offset spreads over both directions.
    collide : bool
        On an ellipsoid head, keep branch points and segments out of the scalp's level surface
        (the guide root's). Object space: push points that would lie inside it radially back
        onto it, then, root -> tip, turn every segment that still cuts through it between its
        points about its root-side point until it only touches it (the segment's deepest point is
        the minimum of a quadratic; its direction goes onto the tangent cone, length kept).
        Screen space: the same surface, but only depths change, along each point's camera ray,
        so the image positions of the paper's construction are kept (module notes). Either way no
        point of any branch segment is inside the head. The guide itself is never changed; False
        gives the uncollided hairs bit for bit. Default True.

    Returns
    -------
    Strands
        ``N = B_selected + sum(branch_count[bundles])`` hairs of P points: per bundle (in the
        order of ``bundles``) its guide (``is_guide`` True, bit-identical to the groom's) then its
        branches 0..branch_count-1; ``bundle_id`` = bundle index; widths = ``groom.hair_width``;
        head = ``groom.head``.

    Raises
    ------
    fhm.ValidationError
        Unknown space, bundle index out of range, a translate axis with no usable direction, or
        (screen space) a guide point behind the camera.

    Examples
    --------
    >>> import fhm
    >>> s = fhm.generate.expand(fhm.generate.fig1("f"))
    >>> s.n_strands, s.points.shape
    (101, (101, 20, 3))
    """
    points = expand_points(groom, space, camera, bundles, translate_axis=translate_axis, collide=collide)
    return _wrap(groom, points, bundles)


def expand_numpy(groom: Groom, space: Space = "object", camera=None, bundles=None, *, translate_axis=None,
                 collide: bool = True) -> Strands:
    """:func:`expand` by the pure-NumPy reference implementation (slow; same hairs to float32 rounding).

    The documented slow path: the generation benchmark compares the numba kernels with it and
    tests/naive.py uses it as the oracle. Same parameters and result as :func:`expand`.
    """
    points = _run(groom, space, camera, bundles, translate_axis, collide, None, _reference)
    return _wrap(groom, points, bundles)
