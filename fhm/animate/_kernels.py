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

CHUNK_GUIDES = 16
"""Guides per parallel work item (each chunk is stepped by a plain serial function)."""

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
def _step_range(lo, hi, x, v, rest, seglen, bendlen, restore, amp, phase, wind, table, dt, bend_stiffness,
                ftl_damping, decay, center, radii, inv_radii, collide, collide_iterations, out, shift):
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


@njit(**PARALLEL)
def step_frame(x, v, rest, seglen, bendlen, restore, amp, phase, wind, table, dt, bend_stiffness, ftl_damping, decay,
               center, radii, collide, collide_iterations, out, shift):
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
    """
    inv_radii = 1.0 / radii
    n = x.shape[0]
    chunks = (n + CHUNK_GUIDES - 1) // CHUNK_GUIDES
    for c in prange(chunks):
        lo = c * CHUNK_GUIDES
        hi = min(lo + CHUNK_GUIDES, n)
        _step_range(lo, hi, x, v, rest, seglen, bendlen, restore, amp, phase, wind, table, dt, bend_stiffness, ftl_damping,
                    decay, center, radii, inv_radii, collide, collide_iterations, out, shift)
