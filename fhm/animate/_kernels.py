"""Numba kernel of the guide dynamics: one frame (all substeps) of every guide (PAPER.md §4).

Plain module-level functions on C-contiguous float64 arrays and scalars; the wrapper
:func:`fhm.animate.simulate` validates, precomputes the rest frames and the wind field, and
allocates. :mod:`fhm.animate._reference` is the NumPy twin of :func:`step_frame` (the same
algorithm vectorised over guides; the benchmark's peer and the tests' oracle). The algorithm is
documented step by step in :mod:`fhm.animate.dynamics`.

Guides are independent, so the ``prange`` over chunks of guides gives results that do not
depend on the thread count or the split (``fastmath`` is off: reruns are bit-identical).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .._numba import JIT, PARALLEL
from ..generate._kernels import sdf_lookup_xyz

CHUNK_GUIDES = 16
"""Guides per parallel work item (each chunk is stepped by a plain serial function)."""

SDF_PUSH_ITERATIONS = 3
"""Gradient pushes that finally lift a point still inside the mesh's collision surface after its slide
(the push wins over the segment length, as the projection does on an ellipsoid)."""

SEGMENT_ITERATIONS = 4
"""Turns of a segment about its root-side point towards clearing all its samples (mesh heads)."""

MAX_SEGMENT_SAMPLES = 15
"""Most interior samples of one segment (mesh heads)."""

SDF_LIPSCHITZ = 2.0
"""Bound on how fast the collision field changes (per metre moved) used to skip its look-ups far from the
head: a distance changes at rate 1, its trilinear interpolant at most sqrt(3) (and the conservative
correction a little more); 2 is safe."""

@njit(**JIT)
def _collides(q0, q1, q2, center, inv_radii):
    y0 = (q0 - center[0]) * inv_radii[0]
    y1 = (q1 - center[1]) * inv_radii[1]
    y2 = (q2 - center[2]) * inv_radii[2]
    return y0 * y0 + y1 * y1 + y2 * y2 < 1.0


@njit(**JIT)
def _project_out(q0, q1, q2, center, radii, inv_radii):
    """Point pushed out along its scaled radius onto the collision ellipsoid (``radii``)."""
    y0 = (q0 - center[0]) * inv_radii[0]
    y1 = (q1 - center[1]) * inv_radii[1]
    y2 = (q2 - center[2]) * inv_radii[2]
    n = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    if n <= 0.0:
        return center[0], center[1] + radii[1], center[2]
    s = 1.0 / n
    return center[0] + y0 * s * radii[0], center[1] + y1 * s * radii[1], center[2] + y2 * s * radii[2]


@njit(**JIT)
def _at_length(a0, a1, a2, q0, q1, q2, length):
    """q moved along a -> q to distance ``length`` from a, and True; (a, False) when q coincides with a."""
    r0 = q0 - a0
    r1 = q1 - a1
    r2 = q2 - a2
    n = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    if n > 0.0:
        k = length / n
        return a0 + r0 * k, a1 + r1 * k, a2 + r2 * k, True
    return q0, q1, q2, False


@njit(**JIT)
def _segment_out(a0, a1, a2, f0, f1, f2, length, center, radii, inv_radii):
    """End point f of segment a -> f rotated about a onto the collision ellipsoid's tangent cone, if needed.

    In the ellipsoid's normalised coordinates ``y = (x - center) / radii`` (the ellipsoid is the
    unit sphere) the level along the segment, ``|A + t D|^2`` for t in [0, 1], is a quadratic
    with its minimum at ``t* = -A.D / D.D``. When ``0 < t* < 1`` and the minimum is below 1 the
    segment dips into the head between its end points: its direction ``u`` lies in the cone of
    rays from ``A`` that hit the sphere (axis ``-A``, half-angle ``asin(1 / |A|)``), and it is
    rotated, in the plane of ``u`` and ``A``, onto that cone (the plane tangent at ``A`` when
    ``|A| <= 1``); the ray from ``A`` then touches the sphere at one point, and so does its image
    in world space (a linear map keeps rays and tangency). The new end point is at ``length``
    from a along it. Returns the end point and whether it moved.
    """
    A0 = (a0 - center[0]) * inv_radii[0]
    A1 = (a1 - center[1]) * inv_radii[1]
    A2 = (a2 - center[2]) * inv_radii[2]
    D0 = (f0 - a0) * inv_radii[0]
    D1 = (f1 - a1) * inv_radii[1]
    D2 = (f2 - a2) * inv_radii[2]
    ad = A0 * D0 + A1 * D1 + A2 * D2
    dd = D0 * D0 + D1 * D1 + D2 * D2
    if not (ad < 0.0 and -ad < dd):  # the deepest point is an end point (the point test covers it)
        return f0, f1, f2, False
    aa = A0 * A0 + A1 * A1 + A2 * A2
    if aa - ad * ad / dd >= 1.0:
        return f0, f1, f2, False
    rho = math.sqrt(aa)
    n0 = A0 / rho
    n1 = A1 / rho
    n2 = A2 / rho
    dn = math.sqrt(dd)
    u0 = D0 / dn
    u1 = D1 / dn
    u2 = D2 / dn
    c = -(u0 * n0 + u1 * n1 + u2 * n2)  # cosine of the angle between u and the cone axis -n, > 0
    e0 = u0 + c * n0
    e1 = u1 + c * n1
    e2 = u2 + c * n2
    en = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if en <= 1e-12:  # straight into the head: turn towards the axis least aligned with n
        k = 0
        if abs(n1) < abs(n0):
            k = 1
        if abs(n2) < min(abs(n0), abs(n1)):
            k = 2
        nk = n0 if k == 0 else (n1 if k == 1 else n2)
        e0 = (1.0 if k == 0 else 0.0) - nk * n0
        e1 = (1.0 if k == 1 else 0.0) - nk * n1
        e2 = (1.0 if k == 2 else 0.0) - nk * n2
        en = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    e0 /= en
    e1 /= en
    e2 /= en
    sin_a = min(1.0, 1.0 / rho)
    cos_a = math.sqrt(max(0.0, 1.0 - sin_a * sin_a))
    w0 = (sin_a * e0 - cos_a * n0) * radii[0]
    w1 = (sin_a * e1 - cos_a * n1) * radii[1]
    w2 = (sin_a * e2 - cos_a * n2) * radii[2]
    k = length / math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    return a0 + w0 * k, a1 + w1 * k, a2 + w2 * k, True


# -- collision against a mesh head, through its signed distance field (model steps 4b', 4c') -------------
@njit(**JIT)
def segment_samples(length, sample_spacing):
    """Interior samples of a segment of ``length`` (m): ``ceil(length / sample_spacing) - 1``, at least 1
    and at most :data:`MAX_SEGMENT_SAMPLES`; they sit at ``t = k / (n + 1)``, k = 1 .. n."""
    n = int(math.ceil(length / sample_spacing)) - 1
    return min(max(n, 1), MAX_SEGMENT_SAMPLES)


@njit(**JIT)
def _sdf_push(f0, f1, f2, d, gx, gy, gz, margin):
    """The point moved by ``margin - d`` along the normalised gradient (unchanged if the gradient is 0)."""
    g = math.sqrt(gx * gx + gy * gy + gz * gz)
    if g <= 0.0:
        return f0, f1, f2
    k = (margin - d) / g
    return f0 + k * gx, f1 + k * gy, f2 + k * gz


@njit(**JIT)
def mesh_collide(a0, a1, a2, da, f0, f1, f2, length, grid, origin, spacing, margin, iterations, sample_spacing):
    """Point i + 1 (``f``, at ``length`` from point i = ``a``) pushed out of a mesh head's collision surface
    ``sdf = margin`` and its segment turned about ``a`` until its samples clear it (model steps 4b', 4c').

    ``da`` is the field's distance at ``a``. Returns the new point and the field's distance there.
    """
    d, gx, gy, gz = sdf_lookup_xyz(grid, origin, spacing, f0, f1, f2)
    # 4b'. the point: slide along the gradient, back at the segment length, a few times; then the push wins
    if d < margin:
        for _ in range(iterations):
            f0, f1, f2 = _sdf_push(f0, f1, f2, d, gx, gy, gz, margin)
            f0, f1, f2, _ = _at_length(a0, a1, a2, f0, f1, f2, length)
            d, gx, gy, gz = sdf_lookup_xyz(grid, origin, spacing, f0, f1, f2)
            if d >= margin:
                break
        for _ in range(SDF_PUSH_ITERATIONS):
            if d >= margin:
                break
            f0, f1, f2 = _sdf_push(f0, f1, f2, d, gx, gy, gz, margin)
            d, gx, gy, gz = sdf_lookup_xyz(grid, origin, spacing, f0, f1, f2)
    # 4c'. the segment's interior samples, unless the distances at its ends rule out any contact
    #      (a distance is 1-Lipschitz: nowhere on the segment below (da + d - length) / 2)
    if da + d - length >= 2.0 * margin:
        return f0, f1, f2, d
    n = segment_samples(length, sample_spacing)
    turned = False
    for _ in range(SEGMENT_ITERATIONS):
        worst = margin
        wt = 0.0
        wx = wy = wz = 0.0
        for k in range(1, n + 1):
            t = k / (n + 1.0)
            ds, sx, sy, sz = sdf_lookup_xyz(grid, origin, spacing, a0 + t * (f0 - a0), a1 + t * (f1 - a1),
                                            a2 + t * (f2 - a2))
            if ds < worst:
                worst = ds
                wt = t
                wx, wy, wz = sx, sy, sz
        if worst >= margin:
            break
        g = math.sqrt(wx * wx + wy * wy + wz * wz)
        if g <= 0.0:
            break
        # lift the deepest sample by its shortfall: the end point moves 1 / t as far (a turn about a)
        k = (margin - worst) / (wt * g)
        f0, f1, f2, _ = _at_length(a0, a1, a2, f0 + k * wx, f1 + k * wy, f2 + k * wz, length)
        turned = True
    if turned:
        d, gx, gy, gz = sdf_lookup_xyz(grid, origin, spacing, f0, f1, f2)
        for _ in range(SDF_PUSH_ITERATIONS):
            if d >= margin:
                break
            f0, f1, f2 = _sdf_push(f0, f1, f2, d, gx, gy, gz, margin)
            d, gx, gy, gz = sdf_lookup_xyz(grid, origin, spacing, f0, f1, f2)
    return f0, f1, f2, d


@njit(**JIT)
def _step_range(lo, hi, x, v, rest, seglen, bendlen, restore, amp, phase, wind, table, dt, bend_stiffness,
                ftl_damping, decay, center, radii, inv_radii, collide, collide_iterations, out, shift, sdf_grid,
                sdf_origin, sdf_spacing, sdf_collide, margin, sample_spacing, sdf_bound):
    """All substeps of guides ``lo .. hi - 1`` (serial; each guide touches only its own rows).

    The loops over points run outside the loop over the chunk's guides, so the sequential
    root -> tip chains of different guides (square roots and divisions) overlap in the CPU;
    the arithmetic of each guide is the same as if it were stepped alone.
    """
    n_pts = x.shape[1]
    n_gust = phase.shape[2] // 2
    m_count = hi - lo
    p = np.empty((m_count, n_pts, 3))
    d = np.zeros((m_count, n_pts, 3))
    dist = np.empty(m_count)  # mesh heads: the field's distance at each guide's point i
    dt2 = dt * dt
    inv_dt = 1.0 / dt
    for s in range(table.shape[0]):
        onset = table[s, 0]
        # 1. predict under the wind, 2. pull towards the rest pose (linearised gravity: the
        #    "pendulum" restoring term); the root stays pinned at its rest position
        for j in range(m_count):
            b = lo + j
            for c in range(3):
                p[j, 0, c] = rest[b, 0, c]
            for i in range(1, n_pts):
                g = 1.0
                for k in range(n_gust):
                    g += table[s, 1 + 2 * k] * phase[b, i, 2 * k] + table[s, 2 + 2 * k] * phase[b, i, 2 * k + 1]
                m = amp[b, i] * onset * max(g, 0.0) * dt2
                r = restore[b, i]
                for c in range(3):
                    q = x[b, i, c] + dt * v[b, i, c] + m * wind[c]
                    p[j, i, c] = q + r * (rest[b, i, c] - q)
        # 3. bending: distance constraints between points i and i + 2 at their rest distance
        #    (mass-weighted, the root immovable), one Gauss-Seidel pass root -> tip
        if bend_stiffness > 0.0:
            for i in range(n_pts - 2):
                for j in range(m_count):
                    r0 = p[j, i + 2, 0] - p[j, i, 0]
                    r1 = p[j, i + 2, 1] - p[j, i, 1]
                    r2 = p[j, i + 2, 2] - p[j, i, 2]
                    n = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
                    if n > 0.0:
                        k = bend_stiffness * (n - bendlen[lo + j, i]) / n
                        if i == 0:
                            p[j, 2, 0] -= k * r0
                            p[j, 2, 1] -= k * r1
                            p[j, 2, 2] -= k * r2
                        else:
                            k *= 0.5
                            p[j, i, 0] += k * r0
                            p[j, i, 1] += k * r1
                            p[j, i, 2] += k * r2
                            p[j, i + 2, 0] -= k * r0
                            p[j, i + 2, 1] -= k * r1
                            p[j, i + 2, 2] -= k * r2
        # 4. one sweep root -> tip: inextensibility and collision of point i + 1 given the final point i
        if sdf_collide:
            for j in range(m_count):
                dist[j] = sdf_lookup_xyz(sdf_grid, sdf_origin, sdf_spacing, p[j, 0, 0], p[j, 0, 1], p[j, 0, 2])[0]
        for i in range(n_pts - 1):
            for j in range(m_count):
                b = lo + j
                L = seglen[b, i]
                q0 = p[j, i + 1, 0]
                q1 = p[j, i + 1, 1]
                q2 = p[j, i + 1, 2]
                a0 = p[j, i, 0]
                a1 = p[j, i, 1]
                a2 = p[j, i, 2]
                # 4a. follow the leader: put the point at the rest length from point i
                f0, f1, f2, ok = _at_length(a0, a1, a2, q0, q1, q2, L)
                if not ok:  # coincident points: fall back to the rest direction
                    k = L / seglen[b, i]
                    f0 = a0 + (rest[b, i + 1, 0] - rest[b, i, 0]) * k
                    f1 = a1 + (rest[b, i + 1, 1] - rest[b, i, 1]) * k
                    f2 = a2 + (rest[b, i + 1, 2] - rest[b, i, 2]) * k
                d[j, i + 1, 0] = f0 - q0
                d[j, i + 1, 1] = f1 - q1
                d[j, i + 1, 2] = f2 - q2
                # 4b. head collision: slide onto the collision ellipsoid, keeping the length where possible
                if collide and _collides(f0, f1, f2, center, inv_radii):
                    for _ in range(collide_iterations):
                        f0, f1, f2 = _project_out(f0, f1, f2, center, radii, inv_radii)
                        f0, f1, f2, _ = _at_length(a0, a1, a2, f0, f1, f2, L)
                        if not _collides(f0, f1, f2, center, inv_radii):
                            break
                    if _collides(f0, f1, f2, center, inv_radii):
                        f0, f1, f2 = _project_out(f0, f1, f2, center, radii, inv_radii)
                # 4c. the segment between the points: if it dips into the head, turn it about point i
                #     until it only touches the collision ellipsoid (exact length, no penetration)
                if collide:
                    f0, f1, f2, _ = _segment_out(a0, a1, a2, f0, f1, f2, L, center, radii, inv_radii)
                # 4b', 4c'. a mesh head: the same through its signed distance field. The field's value at the
                #     point's previous position, less SDF_LIPSCHITZ x the distance moved, bounds it from
                #     below: when that rules out any contact of the point and of the segment, no look-up
                #     (the result is the same, the bound is carried on)
                if sdf_collide:
                    r0 = f0 - x[b, i + 1, 0]
                    r1 = f1 - x[b, i + 1, 1]
                    r2 = f2 - x[b, i + 1, 2]
                    df = sdf_bound[b, i + 1] - SDF_LIPSCHITZ * math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
                    if not (df >= margin + sdf_spacing and dist[j] + df - L >= 2.0 * margin):
                        f0, f1, f2, df = mesh_collide(a0, a1, a2, dist[j], f0, f1, f2, L, sdf_grid, sdf_origin,
                                                      sdf_spacing, margin, collide_iterations, sample_spacing)
                    dist[j] = df
                    sdf_bound[b, i + 1] = df
                p[j, i + 1, 0] = f0
                p[j, i + 1, 1] = f1
                p[j, i + 1, 2] = f2
        # 5. velocities from the positions, the follow-the-leader correction (DFTL), damping
        for j in range(m_count):
            b = lo + j
            for i in range(1, n_pts):
                for c in range(3):
                    vel = (p[j, i, c] - x[b, i, c]) * inv_dt
                    if i + 1 < n_pts:
                        vel -= ftl_damping * d[j, i + 1, c] * inv_dt
                    v[b, i, c] = vel * decay
                    x[b, i, c] = p[j, i, c]
    for b in range(lo, hi):
        total = 0.0
        for i in range(n_pts):
            for c in range(3):
                out[b, i, c] = x[b, i, c]
            r0 = x[b, i, 0] - rest[b, i, 0]
            r1 = x[b, i, 1] - rest[b, i, 1]
            r2 = x[b, i, 2] - rest[b, i, 2]
            total += math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        shift[b] = total


# -- the volume term: a density / velocity grid over all guide points (couples the guides) ------
DENSITY_FLOOR = 1.0
"""Density (points per cell) below which the volume push fades out linearly: a trace of other hair (or
float rounding of an isolated point's own splat) pushes in proportion to it, not as hard as a crowd."""


@njit(**JIT)
def grid_box(x, origin, inv_h, box):
    """Cells of the lattice (``origin``, spacing 1 / inv_h) that the trilinear stencils of ``x`` touch.

    Writes ``box`` (6,) int64 = first cell (3) and cell counts (3); returns the number of cells.
    """
    lo0 = lo1 = lo2 = math.inf
    hi0 = hi1 = hi2 = -math.inf
    for b in range(x.shape[0]):
        for i in range(x.shape[1]):
            u0 = x[b, i, 0]
            u1 = x[b, i, 1]
            u2 = x[b, i, 2]
            lo0 = min(lo0, u0)
            hi0 = max(hi0, u0)
            lo1 = min(lo1, u1)
            hi1 = max(hi1, u1)
            lo2 = min(lo2, u2)
            hi2 = max(hi2, u2)
    box[0] = int(math.floor((lo0 - origin[0]) * inv_h))
    box[1] = int(math.floor((lo1 - origin[1]) * inv_h))
    box[2] = int(math.floor((lo2 - origin[2]) * inv_h))
    box[3] = int(math.floor((hi0 - origin[0]) * inv_h)) - box[0] + 2
    box[4] = int(math.floor((hi1 - origin[1]) * inv_h)) - box[1] + 2
    box[5] = int(math.floor((hi2 - origin[2]) * inv_h)) - box[2] + 2
    return box[3] * box[4] * box[5]


@njit(**JIT)
def _stencil(x0, x1, x2, origin, inv_h, box):
    """Flat index of the stencil's first cell, the fractions (3) and the strides (ny nz, nz) of ``box``."""
    u0 = (x0 - origin[0]) * inv_h
    u1 = (x1 - origin[1]) * inv_h
    u2 = (x2 - origin[2]) * inv_h
    f0 = math.floor(u0)
    f1 = math.floor(u1)
    f2 = math.floor(u2)
    sy = box[5]
    sx = box[4] * sy
    cell = (int(f0) - box[0]) * sx + (int(f1) - box[1]) * sy + (int(f2) - box[2])
    return cell, u0 - f0, u1 - f1, u2 - f2, sx, sy


@njit(**JIT)
def splat(x, v, origin, inv_h, box, grid, velocity):
    """Serial trilinear splat of every point's unit mass (and, with ``velocity``, its velocity) into ``grid``
    (cells, 4), zeroed first.

    Serial on purpose: it writes shared cells, and a fixed order keeps reruns bit-identical.
    """
    n_cells = box[3] * box[4] * box[5]
    for k in range(n_cells):
        grid[k, 0] = 0.0
        grid[k, 1] = 0.0
        grid[k, 2] = 0.0
        grid[k, 3] = 0.0
    for b in range(x.shape[0]):
        for i in range(x.shape[1]):
            k, t0, t1, t2, sx, sy = _stencil(x[b, i, 0], x[b, i, 1], x[b, i, 2], origin, inv_h, box)
            s0 = 1.0 - t0
            s1 = 1.0 - t1
            s2 = 1.0 - t2
            w00 = s0 * s1
            w01 = s0 * t1
            w10 = t0 * s1
            w11 = t0 * t1
            w000 = w00 * s2
            w001 = w00 * t2
            w010 = w01 * s2
            w011 = w01 * t2
            w100 = w10 * s2
            w101 = w10 * t2
            w110 = w11 * s2
            w111 = w11 * t2
            grid[k, 0] += w000
            grid[k + 1, 0] += w001
            grid[k + sy, 0] += w010
            grid[k + sy + 1, 0] += w011
            grid[k + sx, 0] += w100
            grid[k + sx + 1, 0] += w101
            grid[k + sx + sy, 0] += w110
            grid[k + sx + sy + 1, 0] += w111
            if velocity:
                for c in range(3):
                    vc = v[b, i, c]
                    grid[k, 1 + c] += w000 * vc
                    grid[k + 1, 1 + c] += w001 * vc
                    grid[k + sy, 1 + c] += w010 * vc
                    grid[k + sy + 1, 1 + c] += w011 * vc
                    grid[k + sx, 1 + c] += w100 * vc
                    grid[k + sx + 1, 1 + c] += w101 * vc
                    grid[k + sx + sy, 1 + c] += w110 * vc
                    grid[k + sx + sy + 1, 1 + c] += w111 * vc


@njit(**JIT)
def _sample(x0, x1, x2, origin, inv_h, box, grid):
    """Density of the *other* points at x (the point's own splat removed) and its gradient (1/m):
    (rho, g0, g1, g2); then the grid's stencil (first cell, weights s, t, strides) for the momentum."""
    k, t0, t1, t2, sx, sy = _stencil(x0, x1, x2, origin, inv_h, box)
    s0 = 1.0 - t0
    s1 = 1.0 - t1
    s2 = 1.0 - t2
    r000 = grid[k, 0]
    r001 = grid[k + 1, 0]
    r010 = grid[k + sy, 0]
    r011 = grid[k + sy + 1, 0]
    r100 = grid[k + sx, 0]
    r101 = grid[k + sx + 1, 0]
    r110 = grid[k + sx + sy, 0]
    r111 = grid[k + sx + sy + 1, 0]
    # the point's own splat: density sum_c w_c^2 = prod over axes of (s^2 + t^2), gradient from it
    q0 = s0 * s0 + t0 * t0
    q1 = s1 * s1 + t1 * t1
    q2 = s2 * s2 + t2 * t2
    # bilinear blends along z, then y, then x, and their derivatives
    a00 = s2 * r000 + t2 * r001
    a01 = s2 * r010 + t2 * r011
    a10 = s2 * r100 + t2 * r101
    a11 = s2 * r110 + t2 * r111
    z00 = r001 - r000
    z01 = r011 - r010
    z10 = r101 - r100
    z11 = r111 - r110
    b0 = s1 * a00 + t1 * a01
    b1 = s1 * a10 + t1 * a11
    rho = s0 * b0 + t0 * b1 - q0 * q1 * q2
    g0 = (b1 - b0 - (2.0 * t0 - 1.0) * q1 * q2) * inv_h
    g1 = (s0 * (a01 - a00) + t0 * (a11 - a10) - q0 * (2.0 * t1 - 1.0) * q2) * inv_h
    g2 = (s0 * (s1 * z00 + t1 * z01) + t0 * (s1 * z10 + t1 * z11) - q0 * q1 * (2.0 * t2 - 1.0)) * inv_h
    return rho, g0, g1, g2, k, s0, s1, s2, t0, t1, t2, sx, sy


@njit(**JIT)
def _volume_range(lo, hi, x, v, rest_density, origin, inv_h, box, grid, dt, volume, friction):
    """The grid's response on the points of guides ``lo .. hi - 1`` (reads the grid, writes their velocities)."""
    for b in range(lo, hi):
        for i in range(1, x.shape[1]):
            rho, g0, g1, g2, k, s0, s1, s2, t0, t1, t2, sx, sy = _sample(x[b, i, 0], x[b, i, 1], x[b, i, 2],
                                                                         origin, inv_h, box, grid)
            if friction > 0.0:  # PIC: towards the grid's velocity (mass-weighted mean of the stencil)
                w000 = s0 * s1 * s2
                w001 = s0 * s1 * t2
                w010 = s0 * t1 * s2
                w011 = s0 * t1 * t2
                w100 = t0 * s1 * s2
                w101 = t0 * s1 * t2
                w110 = t0 * t1 * s2
                w111 = t0 * t1 * t2
                mass = 0.0
                for c in range(4):
                    m = (w000 * grid[k, c] + w001 * grid[k + 1, c] + w010 * grid[k + sy, c]
                         + w011 * grid[k + sy + 1, c] + w100 * grid[k + sx, c] + w101 * grid[k + sx + 1, c]
                         + w110 * grid[k + sx + sy, c] + w111 * grid[k + sx + sy + 1, c])
                    if c == 0:
                        mass = m
                    elif mass > 0.0:
                        v[b, i, c - 1] += friction * (m / mass - v[b, i, c - 1])
            r0 = rest_density[b, i]
            if rho > r0 and rho > 0.0:  # compressed: down the density gradient, in proportion to the excess
                f = dt * volume * (1.0 - r0 / rho) / max(rho, DENSITY_FLOOR)
                v[b, i, 0] -= f * g0
                v[b, i, 1] -= f * g1
                v[b, i, 2] -= f * g2


@njit(**JIT)
def density(x, origin, inv_h, box, grid, out):
    """(B, P) density of the other points at every point of ``x`` (the rest density of the volume term)."""
    splat(x, x, origin, inv_h, box, grid, False)
    for b in range(x.shape[0]):
        for i in range(x.shape[1]):
            out[b, i] = _sample(x[b, i, 0], x[b, i, 1], x[b, i, 2], origin, inv_h, box, grid)[0]


@njit(**PARALLEL)
def step_frame(x, v, rest, seglen, bendlen, restore, amp, phase, wind, table, dt, bend_stiffness, ftl_damping, decay,
               center, radii, collide, collide_iterations, out, shift, volume, friction, rest_density, origin, inv_h,
               box, grid, sdf_grid, sdf_origin, sdf_spacing, sdf_collide, margin, sample_spacing, sdf_bound):
    """Advance every guide by one frame (``table.shape[0]`` substeps) in place; write the frame to ``out``.

    Parameters
    ----------
    x, v : (B, P, 3) float64
        Positions and velocities (m, m/s), updated in place.
    rest : (B, P, 3) float64
        Rest guides (the root, point 0, stays there).
    seglen : (B, P - 1) float64
        Rest segment lengths (m), > 0.
    bendlen : (B, P - 2) float64
        Rest distances between points i and i + 2 (m).
    restore : (B, P) float64
        Per-substep pull towards the rest position, in [0, 1] (0 at the root).
    amp : (B, P) float64
        Wind amplitude of each point (arc-length ramp x spatial variation; 0 at the root).
    phase : (B, P, 2 J) float64
        Gust terms of each point: (A_j cos theta_j, A_j sin theta_j) for J gust components.
    wind : (3,) float64
        Wind acceleration (m/s^2).
    table : (S, 1 + 2 J) float64
        Per substep: onset factor, then (sin(2 pi f_j t), cos(2 pi f_j t)) for each gust component.
    dt : float
        Substep (s).
    bend_stiffness : float
        Fraction in [0, 1] of the error of each (i, i + 2) distance removed per substep.
    ftl_damping : float
        Velocity correction of dynamic follow-the-leader, in [0, 1].
    decay : float
        Velocity factor per substep, exp(-damping dt).
    center, radii : (3,) float64
        Collision ellipsoid (head radii + margin).
    collide : bool
    collide_iterations : int
        Project / re-extend iterations that slide a colliding point onto the head at its segment length.
    out : (B, P, 3) float32
        The frame, written in place.
    shift : (B,) float64
        Sum over each guide's points of their distance from rest (m), written in place
        (:func:`fhm.animate.deformation` divides it by P x the guide length).
    volume, friction : float
        Strengths of the volume term's density push (m^2/s^2) and velocity smoothing (fraction per
        substep); both 0: no grid, every guide on its own, all substeps in one pass.
    rest_density : (B, P) float64
        Density of the other points at each rest point (:func:`density`).
    origin : (3,) float64
        Origin of the grid's lattice; ``inv_h`` is 1 / its cell size (1/m).
    box : (6,) int64
        Scratch for :func:`grid_box`.
    grid : (C, 4) float64
        Scratch cells (mass, momentum), C at least the cells of any box the guides can reach.
    sdf_grid, sdf_origin, sdf_spacing : (NI, NJ, NK) float32, (3,) float64, float
        A mesh head's signed distance field (:func:`fhm.generate.signed_distance_field`; any small
        grid when ``sdf_collide`` is False).
    sdf_collide : bool
        Collide with the mesh through the field (model steps 4b', 4c'; ``collide`` is then False).
    margin : float
        Collision margin (m): the mesh's collision surface is the field's level ``margin``.
    sample_spacing : float
        Largest spacing (m) of a segment's interior samples (:func:`segment_samples`).
    sdf_bound : (B, P) float64
        State of the mesh collision: a lower bound of the field at each point (-inf: unknown), updated
        in place; it only saves look-ups, the result does not depend on it.
    """
    inv_radii = 1.0 / radii
    n = x.shape[0]
    chunks = (n + CHUNK_GUIDES - 1) // CHUNK_GUIDES
    if volume == 0.0 and friction == 0.0:
        for c in prange(chunks):
            lo = c * CHUNK_GUIDES
            hi = min(lo + CHUNK_GUIDES, n)
            _step_range(lo, hi, x, v, rest, seglen, bendlen, restore, amp, phase, wind, table, dt, bend_stiffness,
                        ftl_damping, decay, center, radii, inv_radii, collide, collide_iterations, out, shift, sdf_grid,
                        sdf_origin, sdf_spacing, sdf_collide, margin, sample_spacing, sdf_bound)
        return
    # with the volume term the guides are coupled: first the grid pass over all of them (once per
    # frame, a velocity change over the frame's time), then each guide's own substeps
    if grid_box(x, origin, inv_h, box) <= grid.shape[0]:  # always (points stay within reach of their roots)
        splat(x, v, origin, inv_h, box, grid, friction > 0.0)
        frame_dt = dt * table.shape[0]
        for c in prange(chunks):
            lo = c * CHUNK_GUIDES
            _volume_range(lo, min(lo + CHUNK_GUIDES, n), x, v, rest_density, origin, inv_h, box, grid, frame_dt,
                          volume, friction)
    for c in prange(chunks):
        lo = c * CHUNK_GUIDES
        hi = min(lo + CHUNK_GUIDES, n)
        _step_range(lo, hi, x, v, rest, seglen, bendlen, restore, amp, phase, wind, table, dt, bend_stiffness,
                    ftl_damping, decay, center, radii, inv_radii, collide, collide_iterations, out, shift, sdf_grid,
                        sdf_origin, sdf_spacing, sdf_collide, margin, sample_spacing, sdf_bound)
