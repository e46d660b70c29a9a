"""Slow reference implementations (oracles) that the numba kernels are tested against.

Branch expansion
    The whole-array NumPy twins of the expansion kernels ship with the package as the
    documented slow path (:mod:`fhm.generate._reference`, run by :func:`fhm.generate.expand_numpy`
    and timed by the generation benchmark); they are re-exported here rather than copied.
    Independently of them, :func:`object_branch` and :func:`screen_branch` rebuild single
    branch hairs from first principles with plain Python integers and floats: the splitmix64
    hash with ``& MASK`` arithmetic, the inverse normal CDF of the standard library
    (``statistics.NormalDist``), a rotation matrix from Rodrigues' formula, the camera's own
    project/unproject.
Scalp sampling
    :func:`farthest_point_sampling` is a direct O(n M) NumPy loop.
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

from fhm.generate import TRUNCATION
from fhm.generate._reference import expand_object, expand_screen  # noqa: F401  (re-exported oracles)
from fhm.generate.expansion import _object_frames, _screen_frames
from fhm.generate.expansion import expand_numpy as expand_naive  # noqa: F401

MASK = (1 << 64) - 1
GOLDEN = 0x9E3779B97F4A7C15
_ND = NormalDist()
PL = _ND.cdf(-TRUNCATION)
PU = _ND.cdf(TRUNCATION)


def mix64(z: int) -> int:
    """splitmix64 finaliser on a Python int."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def branch_state(seed: int, bundle: int, branch: int) -> int:
    h = mix64(((seed << 32) | bundle) & MASK)
    return mix64((h + GOLDEN * (branch + 1)) & MASK)


def uniform(seed: int, bundle: int, branch: int, stream: int) -> float:
    """The (0, 1) uniform of (seed, bundle, branch, stream)."""
    x = mix64((branch_state(seed, bundle, branch) + GOLDEN * (stream + 1)) & MASK)
    return ((x >> 11) + 0.5) * 2.0**-53


def truncated_normal(seed: int, bundle: int, branch: int, stream: int) -> float:
    z = _ND.inv_cdf(PL + uniform(seed, bundle, branch, stream) * (PU - PL))
    return min(max(z, -TRUNCATION), TRUNCATION)


def _rodrigues(w) -> np.ndarray:
    theta = math.sqrt(sum(c * c for c in w))
    if theta == 0.0:
        return np.eye(3)
    k = np.array(w) / theta
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(theta) * kx + (1.0 - math.cos(theta)) * kx @ kx


def object_branch(groom, b: int, k: int, *, translate_axis=None, collide: bool = True) -> np.ndarray:
    """(P, 3) float64 points of branch k of bundle b, object space, one hair at a time."""
    ta, tb = _object_frames(groom, translate_axis)
    s = groom.seed
    g = groom.guides[b].astype(np.float64)
    w = [float(groom.randomness[b]) * truncated_normal(s, b, k, i) for i in range(3)]
    za, zb = truncated_normal(s, b, k, 3), truncated_normal(s, b, k, 4)
    root = g[0] + za * ta[b] + zb * tb[b]
    head = groom.head
    if head is not None and head.is_ellipsoid:
        c, r = head.ellipsoid_center.astype(np.float64), head.ellipsoid_radii.astype(np.float64)
        level0 = float((((g[0] - c) / r) ** 2).sum())
        q = (root - c) / r
        root = c + q * math.sqrt(level0 / float((q * q).sum())) * r
    pts = root + (g - g[0]) @ _rodrigues(w).T
    pts[0] = root
    if collide and head is not None and head.is_ellipsoid:
        for i in range(1, len(pts)):
            q = (pts[i] - c) / r
            lv = float((q * q).sum())
            if lv < level0:
                pts[i] = c + q * math.sqrt(level0 / lv) * r
    return pts


def screen_branch(groom, camera, b: int, k: int, *, translate_axis=None) -> np.ndarray:
    """(P, 3) float64 points of branch k of bundle b, screen space, one hair at a time."""
    _, _, tu, tw = _screen_frames(groom, camera, translate_axis)
    s = groom.seed
    px, depth = camera.project(groom.guides[b].astype(np.float64))
    theta = float(groom.randomness[b]) * truncated_normal(s, b, k, 0)
    za, zb = truncated_normal(s, b, k, 3), truncated_normal(s, b, k, 4)
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    moved = px[0] + za * tu[b] + zb * tw[b] + (px - px[0]) @ rot.T
    return camera.unproject(moved, depth)


def farthest_point_sampling(points, n: int, start: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Greedy farthest-point sampling by full distance recomputation each step."""
    pts = np.asarray(points, np.float64)
    chosen = [start]
    for _ in range(1, n):
        d = ((pts[:, None, :] - pts[None, chosen, :]) ** 2).sum(axis=2).min(axis=1)
        chosen.append(int(np.argmax(d)))
    d = ((pts[:, None, :] - pts[None, chosen, :]) ** 2).sum(axis=2)
    return np.array(chosen), np.argmin(d, axis=1)
