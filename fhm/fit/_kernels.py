"""Numba kernels of bundle fitting: arc-length resampling, k-means and the nearest-strand search.

Plain module-level functions on C-contiguous arrays and scalars; :mod:`fhm.fit.fitting` and
:mod:`fhm.fit.metrics` validate, allocate and wrap. The NumPy oracles are in tests/naive.py.
All kernels are deterministic (no atomics, no reductions across threads), so a parallel run
gives the same labels and distances as a serial one.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .._numba import JIT, PARALLEL
from ..generate._kernels import point_triangle_closest


@njit(**PARALLEL)
def resample(flat_points, offsets, n_out, keep_exact, out):
    """Resample every polyline to ``n_out`` points equally spaced in arc length.

    flat_points (M, 3) float32; offsets (N + 1,) int64; out (N, n_out, 3) float64.
    A zero-length polyline (all points equal) becomes ``n_out`` copies of its root. With
    ``keep_exact``, polylines that already have ``n_out`` points are copied unchanged.
    """
    n = len(offsets) - 1
    for i in prange(n):
        a = offsets[i]
        c = offsets[i + 1] - a
        if c == n_out and keep_exact:
            for k in range(n_out):
                for d in range(3):
                    out[i, k, d] = flat_points[a + k, d]
            continue
        cum = np.empty(c, np.float64)
        cum[0] = 0.0
        for j in range(1, c):
            dx = np.float64(flat_points[a + j, 0]) - flat_points[a + j - 1, 0]
            dy = np.float64(flat_points[a + j, 1]) - flat_points[a + j - 1, 1]
            dz = np.float64(flat_points[a + j, 2]) - flat_points[a + j - 1, 2]
            cum[j] = cum[j - 1] + np.sqrt(dx * dx + dy * dy + dz * dz)
        total = cum[c - 1]
        seg = 0
        for k in range(n_out):
            if total <= 0.0:
                for d in range(3):
                    out[i, k, d] = flat_points[a, d]
                continue
            t = total * k / (n_out - 1)
            while seg < c - 2 and cum[seg + 1] < t:
                seg += 1
            span = cum[seg + 1] - cum[seg]
            w = 0.0 if span <= 0.0 else (t - cum[seg]) / span
            w = min(max(w, 0.0), 1.0)
            for d in range(3):
                p0 = np.float64(flat_points[a + seg, d])
                p1 = np.float64(flat_points[a + seg + 1, d])
                out[i, k, d] = p0 + w * (p1 - p0)


@njit(**JIT)
def kmeanspp(x, uniforms, centers):
    """k-means++ seeding (Arthur & Vassilvitskii 2007) driven by precomputed uniforms.

    x (N, F) float64; uniforms (K,) float64 in [0, 1); centers (K, F) float64 (filled).
    Centre 0 is ``x[floor(u0 N)]``; centre k is drawn with probability proportional to the
    squared distance to the nearest centre so far (uniformly when every distance is 0).
    """
    n, f = x.shape
    k_total = centers.shape[0]
    d2 = np.empty(n, np.float64)
    first = min(int(uniforms[0] * n), n - 1)
    centers[0] = x[first]
    for i in range(n):
        s = 0.0
        for d in range(f):
            t = x[i, d] - centers[0, d]
            s += t * t
        d2[i] = s
    for k in range(1, k_total):
        total = 0.0
        for i in range(n):
            total += d2[i]
        if total <= 0.0:
            pick = min(int(uniforms[k] * n), n - 1)
        else:
            r = uniforms[k] * total
            acc = 0.0
            pick = n - 1
            for i in range(n):
                acc += d2[i]
                if acc > r and d2[i] > 0.0:
                    pick = i
                    break
        centers[k] = x[pick]
        for i in range(n):
            s = 0.0
            for d in range(f):
                t = x[i, d] - centers[k, d]
                s += t * t
            if s < d2[i]:
                d2[i] = s


@njit(**PARALLEL)
def assign(x, centers, labels, dist2):
    """Nearest centre of every row (ties: the lower index): labels (N,) int64, dist2 (N,) float64."""
    n, f = x.shape
    k_total = centers.shape[0]
    for i in prange(n):
        best = np.inf
        arg = 0
        for k in range(k_total):
            s = 0.0
            for d in range(f):
                t = x[i, d] - centers[k, d]
                s += t * t
                if s >= best:
                    break
            if s < best:
                best = s
                arg = k
        labels[i] = arg
        dist2[i] = best


@njit(**JIT)
def strand_distance(a, b):
    """Mean point-to-point distance of two (P, 3) polylines (a metric)."""
    p = a.shape[0]
    s = 0.0
    for j in range(p):
        dx = a[j, 0] - b[j, 0]
        dy = a[j, 1] - b[j, 1]
        dz = a[j, 2] - b[j, 2]
        s += np.sqrt(dx * dx + dy * dy + dz * dz)
    return s / p


@njit(**PARALLEL)
def nearest_strand(queries, targets, order, starts, centers, radius, best_d, best_i):
    """Exact nearest target of every query under :func:`strand_distance`, pruned by cluster balls.

    queries (Nq, P, 3), targets (Nt, P, 3) float64; the targets are grouped in C clusters:
    cluster c holds ``targets[order[starts[c]:starts[c + 1]]]``, all within ``radius[c]`` of
    ``centers[c]`` (C, P, 3). By the triangle inequality no target of cluster c is nearer than
    ``d(q, centers[c]) - radius[c]``; clusters are visited in increasing order of that bound and
    the search stops when the bound reaches the best distance so far.
    Outputs best_d (Nq,) float64, best_i (Nq,) int64.
    """
    nq = queries.shape[0]
    nc = centers.shape[0]
    for i in prange(nq):
        q = queries[i]
        lb = np.empty(nc, np.float64)
        for c in range(nc):
            lb[c] = strand_distance(q, centers[c]) - radius[c]
        visit = np.argsort(lb, kind="mergesort")
        best = np.inf
        arg = -1
        for v in range(nc):
            c = visit[v]
            if lb[c] >= best:
                break
            for s in range(starts[c], starts[c + 1]):
                t = order[s]
                d = strand_distance(q, targets[t])
                if d < best or (d == best and t < arg):
                    best = d
                    arg = t
        best_d[i] = best
        best_i[i] = arg


@njit(**PARALLEL)
def closest_on_mesh(vertices, faces, centre, radius, points, face_out, bary_out):
    """The closest point of a triangle mesh to each of ``points`` (N, 3): its face and barycentric weights.

    vertices (V, 3) float64, faces (F, 3) int64, centre (F, 3) / radius (F,) each face's bounding sphere
    (centroid, farthest corner), face_out (N,) int64, bary_out (N, 3) float64. Exhaustive over the faces
    with a bound: the nearest vertex's distance is an upper bound of the answer, and a face whose bounding
    sphere lies farther than the best distance found so far is skipped (exact; ties keep the lowest face).
    """
    for n in prange(points.shape[0]):
        px, py, pz = points[n, 0], points[n, 1], points[n, 2]
        bound = np.inf  # the nearest vertex's squared distance: the answer is no farther
        for v in range(vertices.shape[0]):
            dx, dy, dz = vertices[v, 0] - px, vertices[v, 1] - py, vertices[v, 2] - pz
            bound = min(bound, dx * dx + dy * dy + dz * dz)
        best = np.inf
        best_face = 0
        bx = by = bz = 0.0
        for t in range(faces.shape[0]):
            dx, dy, dz = centre[t, 0] - px, centre[t, 1] - py, centre[t, 2] - pz
            reach = np.sqrt(min(bound, best)) + radius[t]
            if dx * dx + dy * dy + dz * dz > reach * reach:
                continue
            a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
            qx, qy, qz = point_triangle_closest(px, py, pz, vertices[a, 0], vertices[a, 1], vertices[a, 2],
                                                vertices[b, 0], vertices[b, 1], vertices[b, 2],
                                                vertices[c, 0], vertices[c, 1], vertices[c, 2])
            dd = (qx - px) ** 2 + (qy - py) ** 2 + (qz - pz) ** 2
            if dd < best:
                best = dd
                best_face = t
                bx, by, bz = qx, qy, qz
        # barycentric weights of the closest point in its face (Ericson 3.4); equal for a degenerate face
        a, b, c = faces[best_face, 0], faces[best_face, 1], faces[best_face, 2]
        e0 = vertices[b] - vertices[a]
        e1 = vertices[c] - vertices[a]
        e2x, e2y, e2z = bx - vertices[a, 0], by - vertices[a, 1], bz - vertices[a, 2]
        d00 = e0[0] * e0[0] + e0[1] * e0[1] + e0[2] * e0[2]
        d01 = e0[0] * e1[0] + e0[1] * e1[1] + e0[2] * e1[2]
        d11 = e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]
        d20 = e2x * e0[0] + e2y * e0[1] + e2z * e0[2]
        d21 = e2x * e1[0] + e2y * e1[1] + e2z * e1[2]
        den = d00 * d11 - d01 * d01
        if den > 0.0:
            wb = (d11 * d20 - d01 * d21) / den
            wc = (d00 * d21 - d01 * d20) / den
            wb = min(max(wb, 0.0), 1.0)
            wc = min(max(wc, 0.0), 1.0 - wb)
        else:
            wb = wc = 1.0 / 3.0
        face_out[n] = best_face
        bary_out[n, 0] = 1.0 - wb - wc
        bary_out[n, 1] = wb
        bary_out[n, 2] = wc
