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
Mesh heads
    :func:`mesh_distance` (every point against every triangle: the plane distance where the
    projection falls inside, else the nearest of the three edge segments) and :func:`winding_number`
    (the sum of the triangles' solid angles, van Oosterom & Strackee 1983, over 4 pi: 1 inside a
    closed outward mesh, 0 outside), the oracles of the signed distance field.
Renderer
    :func:`shade` (the normal as the half vector projected off the tangent), :func:`coverage`
    (centre-line length clipped to each pixel square), :func:`composite` (per-pixel depth-sorted
    "over") and :func:`supersampled` (16 x 16 point samples per pixel, box filtered).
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
        sr = r * math.sqrt(level0)
        for i in range(len(pts) - 1):
            pts[i + 1] = segment_out(pts[i], pts[i + 1], c, sr)
    return pts


def segment_min_level(a, b, center, radii) -> tuple[float, float]:
    """(t, level) of the deepest point of segment a -> b: the minimum over t in [0, 1] of the
    quadratic ``|((a - center) + t (b - a)) / radii|^2``."""
    A = (np.asarray(a, np.float64) - center) / radii
    D = (np.asarray(b, np.float64) - a) / radii
    dd = float(D @ D)
    t = 0.0 if dd == 0.0 else min(1.0, max(0.0, -float(A @ D) / dd))
    m = A + t * D
    return t, float(m @ m)


def segment_out(a, b, center, radii) -> np.ndarray:
    """b after turning segment a -> b about a until it no longer dips into the ellipsoid, one segment
    at a time: when the deepest point is strictly inside the segment and inside the ellipsoid, the
    new direction (in the ellipsoid's unit-sphere coordinates) is the ray from a tangent to the
    sphere, in the plane of the old direction and the radius through a (Rodrigues rotation by the
    angle between the direction and the tangent cone)."""
    t, lv = segment_min_level(a, b, center, radii)
    if not (0.0 < t < 1.0 and lv < 1.0):
        return b
    A = (np.asarray(a, np.float64) - center) / radii
    D = (np.asarray(b, np.float64) - a) / radii
    rho = math.sqrt(float(A @ A))
    u = D / math.sqrt(float(D @ D))
    axis = np.cross(-A / rho, u)  # rotate u away from the cone axis -A, about this axis
    if np.linalg.norm(axis) <= 1e-12:
        k = int(np.argmin(np.abs(A)))
        e = np.eye(3)[k]
        axis = np.cross(-A / rho, e - (e @ A / rho) * A / rho)
    axis /= np.linalg.norm(axis)
    half_angle = math.asin(min(1.0, 1.0 / rho))  # of the cone of rays from a that hit the sphere
    angle = half_angle - math.acos(max(-1.0, min(1.0, float(u @ (-A / rho)))))
    new = (math.cos(angle) * u + math.sin(angle) * np.cross(axis, u) + (1 - math.cos(angle)) * (axis @ u) * axis)
    w = new * radii
    return a + w * (np.linalg.norm(np.asarray(b, np.float64) - a) / np.linalg.norm(w))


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


# -- renderer ----------------------------------------------------------------------------------
# Oracles of fhm.render._kernels, written from the definitions (PAPER.md §3) rather than from the
# kernels: the normal as the half vector projected off the tangent, coverage as the length of the
# centre line clipped to each pixel square, and per-pixel depth-sorted "over" compositing.


def shade(points_a, points_b, eye, light, *, ambient, specular, gloss, hair_rgb, highlight_rgb):
    """(S, 3) colour of segments a -> b: ambient * hair + specular * cos^n(alpha) * highlight.

    n is the half vector h projected onto the plane perpendicular to the tangent t; alpha the angle
    between n and h.
    """
    a = np.asarray(points_a, np.float64)
    b = np.asarray(points_b, np.float64)
    t = b - a
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    v = np.asarray(eye, np.float64) - 0.5 * (a + b)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    to_light = np.asarray(light, np.float64) / np.linalg.norm(light)
    h = v + to_light
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    n = h - np.sum(h * t, axis=1, keepdims=True) * t
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    cos_alpha = np.clip(np.sum(n * h, axis=1), 0.0, 1.0)
    d = cos_alpha ** gloss
    return ambient * np.asarray(hair_rgb) + specular * d[:, None] * np.asarray(highlight_rgb)


def _clipped_length(x0, y0, x1, y1, xmin, ymin, xmax, ymax) -> float:
    """Length of segment p0 -> p1 inside the box (Liang-Barsky, plain floats)."""
    dx, dy = x1 - x0, y1 - y0
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, x0 - xmin), (dx, xmax - x0), (-dy, y0 - ymin), (dy, ymax - y0)):
        if p == 0:
            if q < 0:
                return 0.0
            continue
        r = q / p
        if p < 0:
            t0 = max(t0, r)
        else:
            t1 = min(t1, r)
    return max(t1 - t0, 0.0) * math.hypot(dx, dy)


def coverage(x0, y0, x1, y1, w, width, height) -> np.ndarray:
    """(H, W) coverage of one segment of pixel width w <= 1: w x its length inside each pixel, at most 1."""
    out = np.zeros((height, width))
    for i in range(max(int(min(y0, y1)) - 1, 0), min(int(max(y0, y1)) + 2, height)):
        for j in range(max(int(min(x0, x1)) - 1, 0), min(int(max(x0, x1)) + 2, width)):
            out[i, j] = min(w * _clipped_length(x0, y0, x1, y1, j, i, j + 1, i + 1), 1.0)
    return out


def composite(segments, colors, width, height, background=None) -> np.ndarray:
    """(H, W, 4) premultiplied RGBA of segments (x0, y0, x1, y1, z0, z1, w) over ``background``.

    Per pixel, the fragments are sorted far to near by the segment's mean depth and composited
    with the "over" operator, coverage clamped to 1.
    """
    out = np.zeros((height, width, 4)) if background is None else np.array(background, np.float64)
    frags = []
    for s, (x0, y0, x1, y1, z0, z1, w) in enumerate(segments):
        frags.append((0.5 * (z0 + z1), coverage(x0, y0, x1, y1, w, width, height), np.asarray(colors[s])))
    for _depth, cov, rgb in sorted(frags, key=lambda f: -f[0]):
        c = np.minimum(cov, 1.0)[..., None]
        out[..., :3] = out[..., :3] * (1 - c) + rgb * c
        out[..., 3:] = out[..., 3:] * (1 - c) + c
    return out


def zbuffered(segments, colors, width, height, background=None, samples: int = 4000):
    """Aliased 1-pixel lines (x0, y0, x1, y1, z0, z1, w), z-buffered: ``(image (H, W, 4), decided (H, W))``.

    A pixel that centre lines cross (found by ``samples`` points along each) shows the nearest one's
    colour, opaque; the others keep ``background``. Where depth varies along a segment the nearest is
    only certain when its farthest depth about the pixel is nearer than every other one's nearest
    there: ``decided`` marks those pixels and the empty ones (a renderer may take the depth anywhere
    in the pixel's column or row of its walk, so each segment's depths in a pixel are widened by its
    depth change over one pixel along its major axis)."""
    out = np.zeros((height, width, 4)) if background is None else np.array(background, np.float64)
    spans: dict = {}
    t = np.linspace(0.0, 1.0, samples)
    for s, (x0, y0, x1, y1, z0, z1, _w) in enumerate(segments):
        x, y = np.floor(x0 + t * (x1 - x0)).astype(int), np.floor(y0 + t * (y1 - y0)).astype(int)
        z = z0 + t * (z1 - z0)
        g = abs(z1 - z0) / max(abs(x1 - x0), abs(y1 - y0), 1e-9)  # depth change per pixel along the major axis
        keep = (x >= 0) & (x < width) & (y >= 0) & (y < height)
        for i, j, d in zip(y[keep].tolist(), x[keep].tolist(), z[keep].tolist()):
            lo, hi = spans.setdefault((i, j), {}).get(s, (np.inf, -np.inf))
            spans[(i, j)][s] = (min(lo, d - g), max(hi, d + g))
    decided = np.ones((height, width), bool)
    for (i, j), by in spans.items():
        s = min(by, key=lambda k: by[k][1])
        decided[i, j] = all(by[s][1] < lo for k, (lo, _) in by.items() if k != s)
        out[i, j, :3], out[i, j, 3] = colors[s], 1.0
    return out, decided


def supersampled(segments, colors, width, height, samples=16, background=None) -> np.ndarray:
    """(H, W, 4) box-filtered reference: ``samples`` x ``samples`` point samples per pixel.

    A sample is covered by a segment when it lies within w / 2 of the segment (a flat-ended thin
    rectangle); the nearest covering segment (mean depth) gives its colour, opaque.
    """
    hs, ws = height * samples, width * samples
    depth = np.full((hs, ws), np.inf)
    rgb = np.zeros((hs, ws, 3))
    for s, (x0, y0, x1, y1, z0, z1, w) in enumerate(segments):
        if not np.isfinite([x0, y0, x1, y1]).all():
            continue
        r = 0.5 * w
        jx0 = max(int((min(x0, x1) - r) * samples), 0)
        jx1 = min(int((max(x0, x1) + r) * samples) + 1, ws)
        iy0 = max(int((min(y0, y1) - r) * samples), 0)
        iy1 = min(int((max(y0, y1) + r) * samples) + 1, hs)
        if jx0 >= jx1 or iy0 >= iy1:
            continue
        sx = (np.arange(jx0, jx1) + 0.5) / samples
        sy = (np.arange(iy0, iy1) + 0.5) / samples
        px, py = np.meshgrid(sx, sy)
        dx, dy = x1 - x0, y1 - y0
        ll = dx * dx + dy * dy
        if ll == 0:
            continue
        t = ((px - x0) * dx + (py - y0) * dy) / ll
        dist2 = (px - x0 - t * dx) ** 2 + (py - y0 - t * dy) ** 2
        z = 0.5 * (z0 + z1)
        hit = (t >= 0) & (t <= 1) & (dist2 <= r * r) & (z < depth[iy0:iy1, jx0:jx1])
        depth[iy0:iy1, jx0:jx1][hit] = z
        rgb[iy0:iy1, jx0:jx1][hit] = colors[s]
    covered = np.isfinite(depth)
    base = np.zeros((hs, ws, 4)) if background is None else np.repeat(np.repeat(background, samples, 0), samples, 1)
    full = base.copy()
    full[covered, :3] = rgb[covered]
    full[covered, 3] = 1.0
    return full.reshape(height, samples, width, samples, 4).mean(axis=(1, 3))


def guide_segment_source(strands) -> np.ndarray:
    """(S,) for every segment the segment whose shading it takes: its bundle guide's of the same index."""
    src = []
    guide_of = {int(b): i for i, b in enumerate(strands.bundle_id) if strands.is_guide[i] and b >= 0}
    first = strands.offsets[:-1] - np.arange(strands.n_strands)
    for i in range(strands.n_strands):
        g = guide_of.get(int(strands.bundle_id[i]), -1)
        base = first[g] if g >= 0 and strands.counts[g] == strands.counts[i] else first[i]
        src.extend(int(base) + k for k in range(int(strands.counts[i]) - 1))
    return np.array(src, np.int64)


# -- bundle fitting (fhm.fit) -------------------------------------------------------------------
# resample_strand: np.interp on the cumulative arc length of one polyline; kmeans_assign: the full
# (N, K) squared-distance matrix; nearest_strand_brute: the full (Nq, Nt) matrix of mean
# point-to-point distances; ssim_loops: one window at a time with np.mean / np.var.
def resample_strand(points, n_out: int) -> np.ndarray:
    """One (c, 3) polyline resampled to ``n_out`` points equally spaced in arc length (float64)."""
    p = np.asarray(points, np.float64)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    if cum[-1] <= 0:
        return np.repeat(p[:1], n_out, axis=0)
    t = np.linspace(0.0, cum[-1], n_out)
    return np.stack([np.interp(t, cum, p[:, d]) for d in range(3)], axis=1)


def kmeans_assign(x, centers) -> tuple[np.ndarray, np.ndarray]:
    """Nearest centre (lowest index on ties) and squared distance of every row."""
    d2 = ((np.asarray(x, np.float64)[:, None, :] - np.asarray(centers, np.float64)[None]) ** 2).sum(-1)
    return d2.argmin(1), d2.min(1)


def nearest_strand_brute(queries, targets) -> tuple[np.ndarray, np.ndarray]:
    """Nearest target of every query under the mean point-to-point distance, by the full matrix."""
    q = np.asarray(queries, np.float64)
    t = np.asarray(targets, np.float64)
    d = np.linalg.norm(q[:, None] - t[None], axis=-1).mean(-1)
    return d.min(1), d.argmin(1)


def ssim_loops(a, b, window: int = 8, data_range: float = 1.0) -> float:
    """Mean SSIM over every window x window window, one window at a time."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2
    vals = []
    for i in range(a.shape[0] - window + 1):
        for j in range(a.shape[1] - window + 1):
            x = a[i:i + window, j:j + window]
            y = b[i:i + window, j:j + window]
            mx, my = x.mean(), y.mean()
            cov = ((x - mx) * (y - my)).mean()
            vals.append(((2 * mx * my + c1) * (2 * cov + c2)) / ((mx * mx + my * my + c1) * (x.var() + y.var() + c2)))
    return float(np.mean(vals))


# -- mesh heads ---------------------------------------------------------------------------------
def _segment_distance(p, a, b):
    """(P, F) distance from points p (P, 1, 3) to segments a-b (1, F, 3)."""
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def mesh_distance(points, vertices, faces, chunk: int = 256) -> np.ndarray:
    """(P,) unsigned distance from each point to the nearest triangle, brute force."""
    pts = np.asarray(points, np.float64)
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    a, b, c = v[f[:, 0]][None], v[f[:, 1]][None], v[f[:, 2]][None]
    n = np.cross(b - a, c - a)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    out = np.empty(len(pts))
    for s in range(0, len(pts), chunk):
        p = pts[s:s + chunk, None, :]
        h = ((p - a) * n).sum(-1)
        q = p - h[..., None] * n
        # inside test: q on the inner side of all three edges
        e0 = (np.cross(b - a, q - a) * n).sum(-1) >= 0
        e1 = (np.cross(c - b, q - b) * n).sum(-1) >= 0
        e2 = (np.cross(a - c, q - c) * n).sum(-1) >= 0
        edge = np.minimum(np.minimum(_segment_distance(p, a, b), _segment_distance(p, b, c)), _segment_distance(p, c, a))
        d = np.where(e0 & e1 & e2, np.abs(h), edge)
        out[s:s + chunk] = d.min(axis=1)
    return out


def winding_number(points, vertices, faces, chunk: int = 256) -> np.ndarray:
    """(P,) generalized winding number of each point: about 1 inside, 0 outside."""
    pts = np.asarray(points, np.float64)
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    out = np.empty(len(pts))
    for s in range(0, len(pts), chunk):
        p = pts[s:s + chunk, None, :]
        a, b, c = v[f[:, 0]][None] - p, v[f[:, 1]][None] - p, v[f[:, 2]][None] - p
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = (a * np.cross(b, c)).sum(-1)
        den = la * lb * lc + (a * b).sum(-1) * lc + (a * c).sum(-1) * lb + (b * c).sum(-1) * la
        out[s:s + chunk] = 2.0 * np.arctan2(det, den).sum(axis=1) / (4.0 * np.pi)
    return out


def signed_mesh_distance(points, vertices, faces) -> np.ndarray:
    """(P,) brute-force signed distance: negative where the winding number is above 1/2."""
    d = mesh_distance(points, vertices, faces)
    return np.where(winding_number(points, vertices, faces) > 0.5, -d, d)


def inside_mesh(points, vertices, faces, cell: float = 0.005) -> np.ndarray:
    """(P,) bool: inside a closed mesh, by the parity of the triangles a ray from each point along +x crosses.

    Exact for a closed mesh (up to a ray grazing an edge, of probability 0 for float data); the same
    answer as ``winding_number > 0.5`` at a fraction of the cost: only the triangles whose (y, z) box
    holds the point are tested (buckets of ``cell`` metres in y and z).
    """
    p = np.asarray(points, np.float64).reshape(-1, 3)
    v = np.asarray(vertices, np.float64)
    tri = v[np.asarray(faces, np.int64)]  # (F, 3, 3)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    base = lo[:, 1:].min(axis=0)
    c_lo = np.floor((lo[:, 1:] - base) / cell).astype(np.int64)
    c_hi = np.floor((hi[:, 1:] - base) / cell).astype(np.int64)
    ny = int(c_hi[:, 0].max()) + 1
    nz = int(c_hi[:, 1].max()) + 1
    cells, owners = [], []
    for t in range(len(tri)):  # every (y, z) bucket a triangle's box covers
        yy, zz = np.meshgrid(np.arange(c_lo[t, 0], c_hi[t, 0] + 1), np.arange(c_lo[t, 1], c_hi[t, 1] + 1))
        cells.append((yy * nz + zz).ravel())
        owners.append(np.full(yy.size, t))
    cells, owners = np.concatenate(cells), np.concatenate(owners)
    order = np.argsort(cells, kind="stable")
    cells, owners = cells[order], owners[order]
    start = np.searchsorted(cells, np.arange(ny * nz + 1))
    q = np.floor((p[:, 1:] - base) / cell).astype(np.int64)
    ok = (q >= 0).all(axis=1) & (q[:, 0] < ny) & (q[:, 1] < nz)
    key = np.where(ok, q[:, 0] * nz + q[:, 1], 0)
    count = np.where(ok, start[key + 1] - start[key], 0)
    pt = np.repeat(np.arange(len(p)), count)
    first = np.repeat(np.where(ok, start[key], 0), count)
    rank = np.arange(len(pt)) - np.repeat(np.cumsum(count) - count, count)
    t = owners[first + rank]
    a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
    y, z = p[pt, 1], p[pt, 2]

    def edge(u, w):  # 2D cross product of (w - u) and (point - u) in the (y, z) plane
        return (w[:, 1] - u[:, 1]) * (z - u[:, 2]) - (w[:, 2] - u[:, 2]) * (y - u[:, 1])

    e0, e1, e2 = edge(a, b), edge(b, c), edge(c, a)
    hit = ((e0 > 0) & (e1 > 0) & (e2 > 0)) | ((e0 < 0) & (e1 < 0) & (e2 < 0))
    area = e0 + e1 + e2  # twice the signed area of the projected triangle
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (e1 * a[:, 0] + e2 * b[:, 0] + e0 * c[:, 0]) / area  # the crossing's x (barycentric)
    hit &= x > p[pt, 0]
    crossings = np.bincount(pt[hit], minlength=len(p))
    return (crossings % 2 == 1).reshape(np.shape(points)[:-1])
