"""Shape modes: the ``fractional-shape`` extension of the bundle (``Groom.shape``).

The paper's bundle makes its branches as rigid copies of the guide, moved at the root
(``thickness``) and turned about it (``randomness``). Real bundles are not rigid: their hairs
spread, cross and fan out along their length. A shape mode stores that variation per bundle, still
without any per-branch storage:

``shape[b, r, q, c]`` (metres)
    Mode r of bundle b at knot q, component c in the guide's frame at that knot. Knots sit at the
    arc-length fractions ``s_q = q / Q`` (q = 1 .. Q) of the guide; the deviation is zero at the
    root (s = 0) and piecewise linear in s between knots. The frame is the guide's
    rotation-minimising frame (:func:`frames`): c = 0 along the guide's tangent, 1 and 2 across it,
    starting at the root from the scalp's tangent basis (:func:`fhm.generate.expansion.tangent_frames`)
    and carried along the guide by projection (so the modes bend with the guide when it moves).

Branch k of bundle b adds ``sum_r z[b, k, r] * mode_r(s)`` to every point, with z standard normals
truncated at ``TRUNCATION`` (2) sigma, drawn from a counter-based hash of (groom seed, b, k, r):
each branch depends only on its own key, so expanding a subset of bundles gives the same hairs. The
guide (hair 0) never moves. The deviation is added after the paper's root offset and rotation, in
world space, in both object and screen space.

Fitting (:func:`fit_modes`): the members of a bundle, resampled by arc length like the guide, minus
the guide and minus their own root offset, expressed in the guide's frame at every point and fitted
by the knots' hat functions (least squares over all P points), give one 3Q-vector per branch. The
two coupled modes are the least-squares map from the root offset (over the thickness) to that vector;
the other R - 2 are the leading principal directions of what is left (its second moment about zero,
the guide's own deviation), scaled so that ``sum_r mode_r mode_r^T TRUNCATED_STD^2`` is that second
moment's best rank-(R - 2) approximation. The generated branches then have the measured dependence
on the root and the measured covariance of the rest, up to rank R - 2.
"""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError
from ..model import Groom

__all__ = ["KNOTS", "COUPLED", "default_knots", "frames", "root_coordinates", "knot_weights", "mode_curves", "coefficients", "deviations", "fit_modes"]

KNOTS = 4
"""Default knots per mode (arc-length fractions 1/4, 1/2, 3/4, 1)."""

def default_knots(points: int) -> int:
    """Knots per mode for guides of ``points`` points: one per three segments, 1 to :data:`KNOTS`
    (a 4-point guide gets 1: more would cost more values than the guide itself).

    >>> [default_knots(p) for p in (2, 4, 10, 16, 32)]
    [1, 1, 3, 4, 4]
    """
    return max(1, min(KNOTS, (points - 1) // 3))


COUPLED = 2
"""The first two modes are *coupled* to the root offset: their coefficients are the branch's root
offset in the scalp's tangent basis over ``thickness`` (the same two truncated normals that placed the
root), so a bundle can fan out or gather in (a ponytail's band) with where its hairs grow; the
others get independent normals. Groom.shape therefore has R >= 2."""

_MIX = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB))
_TAG = np.uint64(0x5348415045)  # "SHAPE": keeps these numbers apart from the branch kernels' streams


def frames(guides: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rotation-minimising frame of each guide at each point: tangent, normal, binormal (B, P, 3).

    The tangent at point i is the direction of segment i (the last point takes the last segment's);
    the first normal is the scalp tangent ``t1`` of the root normal made perpendicular to the first
    tangent, and each next normal is the previous one made perpendicular to the next tangent. A
    zero-length segment keeps the previous tangent.

    >>> g = np.array([[[0, 0, 0], [0, 1, 0], [0, 2, 0]]], float)
    >>> t, u, v = frames(g, np.array([[0.0, 1.0, 0.0]]))
    >>> t[0, 0].tolist(), bool(abs(u[0, 2] @ t[0, 2]) < 1e-12)
    ([0.0, 1.0, 0.0], True)
    """
    from .expansion import tangent_frames

    g = np.asarray(guides, np.float64)
    b, p = g.shape[:2]
    seg = np.diff(g, axis=1)
    length = np.linalg.norm(seg, axis=2)
    tan = np.empty((b, p, 3))
    prev = np.tile([0.0, 1.0, 0.0], (b, 1))
    for i in range(p - 1):
        ok = length[:, i] > 0
        cur = np.where(ok[:, None], seg[:, i] / np.where(ok, length[:, i], 1.0)[:, None], prev)
        tan[:, i] = cur
        prev = cur
    tan[:, p - 1] = tan[:, p - 2]
    n = np.asarray(normals, np.float64)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    t1, t2 = tangent_frames(n)
    u = np.empty((b, p, 3))
    cur = _perpendicular(t1, tan[:, 0], t2)
    for i in range(p):
        cur = _perpendicular(cur, tan[:, i], np.cross(tan[:, i], cur))
        u[:, i] = cur
    v = np.cross(tan, u)
    return tan, u, v


def _perpendicular(vec: np.ndarray, axis: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """``vec`` without its ``axis`` part, normalised (``fallback``'s part where that vanishes)."""
    out = vec - (vec * axis).sum(axis=1, keepdims=True) * axis
    norm = np.linalg.norm(out, axis=1)
    bad = norm < 1e-9
    if bad.any():
        alt = fallback - (fallback * axis).sum(axis=1, keepdims=True) * axis
        alt_norm = np.linalg.norm(alt, axis=1)
        bad2 = alt_norm < 1e-9
        # any unit vector perpendicular to the axis
        pick = np.where(np.abs(axis[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
        alt = np.where(bad2[:, None], np.cross(axis, pick), alt)
        alt_norm = np.linalg.norm(alt, axis=1)
        out = np.where(bad[:, None], alt / alt_norm[:, None], out)
        norm = np.where(bad, 1.0, norm)
    return out / norm[:, None]


def knot_weights(guides: np.ndarray, knots: int) -> np.ndarray:
    """(B, P, Q) weights of the Q knots at each guide point: hat functions over the guide's arc-length
    fraction s (knot q at q / Q; an implicit knot of value zero at the root).

    >>> g = np.array([[[0, 0, 0], [0, 1, 0], [0, 2, 0], [0, 3, 0], [0, 4, 0]]], float)
    >>> knot_weights(g, 2)[0].tolist()
    [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [0.5, 0.5], [0.0, 1.0]]
    """
    g = np.asarray(guides, np.float64)
    seg = np.linalg.norm(np.diff(g, axis=1), axis=2)
    cum = np.concatenate([np.zeros((len(g), 1)), np.cumsum(seg, axis=1)], axis=1)
    total = cum[:, -1:]
    p = g.shape[1]
    even = np.linspace(0.0, 1.0, p)[None, :]
    s = np.where(total > 0, cum / np.where(total > 0, total, 1.0), even)  # (B, P)
    x = s * knots  # knot q (1-based) at x = q
    q = np.arange(1, knots + 1, dtype=np.float64)
    w = np.clip(1.0 - np.abs(x[:, :, None] - q[None, None, :]), 0.0, 1.0)
    return w


def mode_curves(groom: Groom, bundles: np.ndarray | None = None) -> np.ndarray:
    """(K, R, P, 3) float64 world-space displacement of each shape mode at each guide point of the
    selected bundles (all by default); zeros shape (K, 0, P, 3) when the groom has no shape modes."""
    sel = np.arange(groom.n_bundles) if bundles is None else np.asarray(bundles, np.int64)
    p = groom.points_per_guide
    if groom.shape is None:
        return np.zeros((len(sel), 0, p, 3))
    guides = groom.guides[sel].astype(np.float64)
    modes = groom.shape[sel].astype(np.float64)  # (K, R, Q, 3)
    t, u, v = frames(guides, groom.scalp_direction[sel].astype(np.float64))
    w = knot_weights(guides, modes.shape[2])  # (K, P, Q)
    local = np.einsum("kpq,krqc->krpc", w, modes)  # (K, R, P, 3) in (t, u, v) components
    return (local[..., 0:1] * t[:, None] + local[..., 1:2] * u[:, None] + local[..., 2:3] * v[:, None])


def _mix(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser, elementwise on uint64."""
    x = (x ^ (x >> np.uint64(30))) * _MIX[1]
    x = (x ^ (x >> np.uint64(27))) * _MIX[2]
    return x ^ (x >> np.uint64(31))


def coefficients(seed: int, bundle: np.ndarray, branch: np.ndarray, rank: int) -> np.ndarray:
    """(H, R) standard normals truncated at TRUNCATION sigma, one row per (bundle, branch) key.

    Counter-based: row h depends only on (seed, bundle[h], branch[h]) and the column.

    >>> z = coefficients(7, np.array([0, 0, 3]), np.array([0, 1, 0]), 2)
    >>> z.shape, bool((np.abs(z) <= 2).all()), bool((z[0] != z[1]).all())
    ((3, 2), True, True)
    >>> bool(np.array_equal(z[2], coefficients(7, np.array([3]), np.array([0]), 2)[0]))
    True
    """
    from scipy.special import ndtr, ndtri

    from ._kernels import TRUNCATION

    b = np.asarray(bundle, np.uint64)[:, None]
    k = np.asarray(branch, np.uint64)[:, None]
    r = np.arange(rank, dtype=np.uint64)[None, :]
    with np.errstate(over="ignore"):
        x = _mix(np.uint64(seed) * _MIX[0] + _TAG)
        x = _mix(x ^ (b * _MIX[1] + np.uint64(1)))
        x = _mix(x ^ (k * _MIX[2] + np.uint64(2)))
        x = _mix(x ^ (r * _MIX[0] + np.uint64(3)))
    u = ((x >> np.uint64(11)).astype(np.float64) + 0.5) / 2.0 ** 53
    lo, hi = ndtr(-TRUNCATION), ndtr(TRUNCATION)
    return ndtri(lo + u * (hi - lo))


def root_coordinates(groom: Groom, bundles: np.ndarray, offsets: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """(N, 2) each hair's root offset from its guide's root in the scalp's tangent basis (t1, t2),
    over the bundle's ``thickness`` (0 where the thickness is 0): the coefficients of the coupled modes."""
    from .expansion import tangent_frames

    hairs = np.diff(offsets)
    slot = np.repeat(np.arange(len(bundles)), hairs)
    sel = np.asarray(bundles, np.int64)
    n = groom.scalp_direction[sel].astype(np.float64)
    t1, t2 = tangent_frames(n / np.linalg.norm(n, axis=1, keepdims=True))
    o = np.asarray(roots, np.float64) - groom.guides[sel, 0].astype(np.float64)[slot]
    th = groom.thickness[sel].astype(np.float64)[slot]
    inv = np.where(th > 0, 1.0 / np.where(th > 0, th, 1.0), 0.0)
    return np.stack([(o * t1[slot]).sum(1) * inv, (o * t2[slot]).sum(1) * inv], axis=1)


def deviations(groom: Groom, bundles: np.ndarray, offsets: np.ndarray, roots: np.ndarray) -> np.ndarray | None:
    """(N, P, 3) float64 shape deviation of every hair of the expansion of ``bundles`` (hair layout of
    :func:`fhm.generate.hair_offsets`: per bundle its guide, then its branches), or None without modes.
    ``roots`` (N, 3) are the hairs' roots as expanded (the coupled modes follow their offsets)."""
    if groom.shape is None or len(bundles) == 0:
        return None
    curves = mode_curves(groom, bundles)  # (K, R, P, 3)
    rank = curves.shape[1]
    hairs = np.diff(offsets)
    slot = np.repeat(np.arange(len(bundles)), hairs)  # which selected bundle each hair is of
    branch = np.arange(int(offsets[-1])) - np.repeat(offsets[:-1], hairs) - 1  # -1 for the guide
    z = np.empty((int(offsets[-1]), rank))
    z[:, :COUPLED] = root_coordinates(groom, bundles, offsets, roots)
    if rank > COUPLED:
        z[:, COUPLED:] = coefficients(groom.seed, np.asarray(bundles)[slot], np.maximum(branch, 0), rank - COUPLED)
    z[branch < 0] = 0.0  # the guide never moves
    out = np.empty((int(offsets[-1]), groom.points_per_guide, 3))
    chunk = 1 << 16
    for start in range(0, len(out), chunk):
        sl = slice(start, start + chunk)
        out[sl] = np.einsum("hr,hrpc->hpc", z[sl], curves[slot[sl]])
    return out


def fit_modes(points: np.ndarray, labels: np.ndarray, guide_index: np.ndarray, normals: np.ndarray,
              thickness: np.ndarray, rank: int, knots: int = KNOTS) -> np.ndarray:
    """(B, R, Q, 3) float32 shape modes fitted to the members of each bundle (module notes).

    Parameters
    ----------
    points : (N, P, 3) float
        Every strand, resampled by arc length to the guides' P points.
    labels : (N,) int
        Bundle of each strand, in [0, B).
    guide_index : (B,) int
        The strand that is each bundle's guide.
    normals : (B, 3) float
        Scalp direction of each bundle (the frame's start).
    rank, knots : int
        R >= 1 modes of Q knots (1 <= Q <= P - 1).
    """
    from .expansion import TRUNCATED_STD

    pts = np.asarray(points, np.float64)
    labels = np.asarray(labels, np.int64)
    gi = np.asarray(guide_index, np.int64)
    n, p = pts.shape[:2]
    b = len(gi)
    if not isinstance(rank, (int, np.integer)) or isinstance(rank, bool) or rank < COUPLED:
        raise ValidationError(f"must be an integer >= {COUPLED} (the first {COUPLED} modes follow the root offset), "
                              f"got {rank!r}", attribute="shape_rank")
    if not isinstance(knots, (int, np.integer)) or isinstance(knots, bool) or not 1 <= knots <= p - 1:
        raise ValidationError(f"must be an integer in [1, {p - 1}], got {knots!r}", attribute="shape_knots")
    guides = pts[gi]
    t, u, v = frames(guides, normals)
    lab = labels
    dev = pts - guides[lab] - (pts[:, :1] - guides[lab][:, :1])  # minus the root offset
    local = np.stack([(dev * t[lab]).sum(-1), (dev * u[lab]).sum(-1), (dev * v[lab]).sum(-1)], axis=-1)  # (N,P,3)
    # knot values: the least-squares fit of the hat basis to every point (exact for generated hair)
    pinv = np.linalg.pinv(knot_weights(guides, knots))  # (B, Q, P)
    local = np.einsum("nqp,npc->nqc", pinv[lab], local)  # (N, Q, 3)
    # the coupled modes' coefficients: root offsets in the tangent basis over the thickness
    from .expansion import tangent_frames

    nrm = np.asarray(normals, np.float64)
    t1, t2 = tangent_frames(nrm / np.linalg.norm(nrm, axis=1, keepdims=True))
    o = pts[:, 0] - guides[lab, 0]
    th = np.asarray(thickness, np.float64)[lab]
    inv = np.where(th > 0, 1.0 / np.where(th > 0, th, 1.0), 0.0)
    c = np.stack([(o * t1[lab]).sum(1) * inv, (o * t2[lab]).sum(1) * inv], axis=1)  # (N, 2)
    is_guide = np.zeros(n, bool)
    is_guide[gi] = True
    modes = np.zeros((b, rank, knots, 3))
    order = np.argsort(lab, kind="stable")
    counts = np.bincount(lab, minlength=b)
    starts = np.concatenate([[0], np.cumsum(counts)])
    flat = local.reshape(n, 3 * knots)
    for j in range(b):
        members = order[starts[j]:starts[j + 1]]
        members = members[~is_guide[members]]
        if len(members) == 0:
            continue
        x_m = flat[members]
        c_m = c[members]
        if len(members) >= 3 and np.linalg.matrix_rank(c_m) == COUPLED:
            w, *_ = np.linalg.lstsq(c_m, x_m, rcond=None)  # (2, 3Q): deviation = c @ w + residual
            modes[j, :COUPLED] = w.reshape(COUPLED, knots, 3)
            x_m = x_m - c_m @ w
        if rank > COUPLED:
            _, sv, vt = np.linalg.svd(x_m, full_matrices=False)
            r = min(rank - COUPLED, len(sv))
            scale = sv[:r] / np.sqrt(len(members)) / TRUNCATED_STD
            modes[j, COUPLED:COUPLED + r] = (scale[:, None] * vt[:r]).reshape(r, knots, 3)
    return modes.astype(np.float32)
