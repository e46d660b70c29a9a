"""Numba kernel of the Chiang et al. 2016 hair fibre model: the pixel-wide response of every segment to every light.

:func:`fiber_response_kernel` computes what :func:`fhm.render.hair.fiber_response` (the NumPy
oracle; the formulas and conventions are in :mod:`fhm.render.hair`) computes, for S segments and L
directional lights, in float64 inside: one ``prange`` iteration per chunk of segments, each
writing only its own rows of ``out`` (no shared state).

Work is split by what it depends on:

- per call: the variances v_p and the logs of Mp's normalisation, the logistic scale s and its
  trimmed normalisation, sin/cos of 2^k alpha, the offsets h_k, gamma_o = asin(h_k) and the
  exponential factors of the lobe centres that depend on gamma_o only;
- per segment (light independent): the tilted theta_o of each lobe, the Fresnel term, gamma_t
  and the attenuations A_p of each offset (h and -h share f, the chord and so A_p: only
  ceil(n_h / 2) offsets are evaluated), and each lobe centre Phi_p wrapped to [-pi, pi) with its
  factor exp(-Phi_p / s);
- per segment and light: the four Mp (they do not depend on h), one exp(phi / s), then per offset
  the three Np as products of factors (see :data:`_AZIMUTH_FACTORED`).

The environment's kernels (after the fibre's): :func:`density_splat` makes the hair's density grid
(:class:`fhm.render.shadow.HairDensity`), :func:`sweep_optical_depth` the optical depth out of it
along each sky direction, and :func:`environment_guides` the sky's light at the guide segments by
dual scattering (Zinke et al. 2008) per direction.

The series coefficients of I0 are the oracle's arrays (frozen into the compiled kernel: numba's
cache does not see a change to them in ``__init__.py``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..._numba import FAST, JIT, PARALLEL
from .._kernels import _behind_ellipsoid, _head_vis_dir, _map_coords, _segment_frame
from . import _I0_ASYMPTOTIC, _I0_SERIES, _LOG_I0_SWITCH, _SQRT_PI_OVER_8, _TINY, P_MAX

INLINE = {**JIT, "inline": "always"}
"""Small helpers inlined into the kernel."""

CHUNK_SEGMENTS = 256
"""Segments per parallel work item (each allocates its own small scratch arrays once)."""

_TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / _TWO_PI
_AZIMUTH_FACTORED = 0.02
"""Smallest logistic scale s (beta_n ~ 0.087) with the factored azimuth: the logistic of each lobe and
offset is ``e / (1 + e)^2``, ``e = exp(phi / s) exp(-Phi_p / s)`` times a wrap factor ``exp(-+2 pi / s)``,
so a light costs one exp instead of 3 n_h; every factor stays below exp(3 pi / s) < 1e205. Below it,
one exp per logistic (:func:`_logistic`)."""
_WRAPS = 5

"""Wraps q in [-2, 2] of the lobe centres Phi_p (in (-3 pi, 5 pi)) into [-pi, pi)."""


@numba.njit(**INLINE)
def _mp(sin_i, cos_i, sin_o, cos_o, inv_v, log_norm):
    """d'Eon et al.'s Mp, ``I0(a) exp(-b - log_norm)`` with ``log_norm = log(2 v sinh(1 / v))``.

    The oracle's ``exp(log I0(a) - b - log_norm)`` without the log: below the switch the power
    series of I0 (cut where its remaining terms fall below 1e-17 of the sum: 18 terms below
    a = 4, 26 below 10, 34 below 18, all 42 below 25) by Horner's rule in two interleaved chains
    (even and odd powers), times ``exp(-b - log_norm)`` (which underflows only where Mp does);
    above it the asymptotic series, ``exp(a - b - log_norm) / sqrt(2 pi a) sum_k c_k a^-k``.
    """
    a = cos_i * cos_o * inv_v
    y = -sin_i * sin_o * inv_v - log_norm
    if a < _LOG_I0_SWITCH:
        q = 0.25 * a * a
        q2 = q * q
        n2 = 9 if a < 4.0 else (13 if a < 10.0 else (17 if a < 18.0 else _I0_SERIES.shape[0] // 2))
        even = _I0_SERIES[2 * n2 - 2]
        odd = _I0_SERIES[2 * n2 - 1]
        for j in range(n2 - 2, -1, -1):
            even = even * q2 + _I0_SERIES[2 * j]
            odd = odd * q2 + _I0_SERIES[2 * j + 1]
        return (even + q * odd) * math.exp(y)
    inv = 1.0 / a
    m = _I0_ASYMPTOTIC.shape[0]
    acc = _I0_ASYMPTOTIC[m - 1]
    for k in range(m - 2, -1, -1):
        acc = acc * inv + _I0_ASYMPTOTIC[k]
    return acc * math.exp(a + y) / math.sqrt(_TWO_PI * a)


@numba.njit(**INLINE)
def _fresnel(cos_i, eta):
    """Unpolarised Fresnel reflectance entering a dielectric of relative index eta > 1."""
    cos_i = min(max(cos_i, 0.0), 1.0)
    sin_t = math.sqrt(1.0 - cos_i * cos_i) / eta
    cos_t = math.sqrt(max(0.0, 1.0 - sin_t * sin_t))
    r_par = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    return 0.5 * (r_par * r_par + r_perp * r_perp)


@numba.njit(**INLINE)
def _logistic(x, inv_s, scale):
    """Trimmed logistic at x (any real: wrapped to [-pi, pi]); ``scale = 1 / (s tanh(pi / 2s))``."""
    x = x - _TWO_PI * math.floor((x + math.pi) * _INV_TWO_PI)
    e = math.exp(-abs(x) * inv_s)
    return scale * e / ((1.0 + e) * (1.0 + e))


@numba.njit(**INLINE)
def _logistic_factored(x, e, wrap_down, wrap_up, scale):
    """Trimmed logistic at x in (-2 pi, 2 pi) given ``e = exp(x / s)``: wrapped by a factor, no exp.

    ``e / (1 + e)^2`` is even in x (e -> 1 / e), so no absolute value is needed.
    """
    if x > math.pi:
        e *= wrap_down
    elif x < -math.pi:
        e *= wrap_up
    return scale * e / ((1.0 + e) * (1.0 + e))


@numba.njit(**FAST)
def fiber_response_kernel(tangents, views, lights, sigma_a, sigma_index, beta_m, beta_n, alpha_rad, eta, n_h, out):
    """``out[s, l] = fiber_response(views[s], lights[l], tangents[s], sigma_a[sigma_index[s]], ...)``.

    Parameters
    ----------
    tangents : (S, 3) float32
        Segment directions (root to tip; normalised here, any length > 0).
    views : (S, 3) float32
        Unit directions from each segment towards the eye (wo; normalised here).
    lights : (L, 3) float64
        Unit directions towards each directional light (wi; normalised here).
    sigma_a : (K, 3) float64
        Absorption rows (per unit fibre radius).
    sigma_index : (S,) int32
        Row of ``sigma_a`` of each segment.
    beta_m, beta_n : float
        Longitudinal and azimuthal roughness in (0, 1].
    alpha_rad : float
        Cuticle tilt (radians).
    eta : float
        Index of refraction (> 1).
    n_h : int
        Offsets h_k = -1 + (2k + 1) / n_h averaged across the fibre.
    out : (S, L, 3) float32
        The mean over the offsets of the lobe sum (radiance per unit irradiance), written in place.
        A segment of zero length or view gets 0.
    """
    n_seg = tangents.shape[0]
    n_light = lights.shape[0]
    # per call: what no segment changes
    b = beta_m
    v0 = (0.726 * b + 0.812 * b * b + 3.7 * b**20) ** 2
    inv_v = np.empty(P_MAX + 1)
    log_norm = np.empty(P_MAX + 1)
    for p in range(P_MAX + 1):
        v = v0 * (1.0 if p == 0 else (0.25 if p == 1 else 4.0))
        inv_v[p] = 1.0 / v
        log_norm[p] = 1.0 / v + math.log(v) + math.log1p(-math.exp(-2.0 / v))
    bn = beta_n
    s = _SQRT_PI_OVER_8 * (0.265 * bn + 1.194 * bn * bn + 5.372 * bn**22)
    inv_s = 1.0 / s
    n_scale = 1.0 / (s * math.tanh(0.5 * math.pi / s))
    sin2k = np.empty(3)
    cos2k = np.empty(3)
    sin2k[0] = math.sin(alpha_rad)
    cos2k[0] = math.sqrt(max(0.0, 1.0 - sin2k[0] * sin2k[0]))
    for k in range(1, 3):
        sin2k[k] = 2.0 * cos2k[k - 1] * sin2k[k - 1]
        cos2k[k] = cos2k[k - 1] * cos2k[k - 1] - sin2k[k - 1] * sin2k[k - 1]
    n_half = (n_h + 1) // 2
    h_up = np.empty(n_half)  # h >= 0 of the upper half; the lower half mirrors it
    gamma_up = np.empty(n_half)
    cos_gamma_up = np.empty(n_half)
    for m in range(n_half):
        h = -1.0 + (2.0 * (n_h - 1 - m) + 1.0) / n_h
        h_up[m] = h
        gamma_up[m] = math.asin(h)
        cos_gamma_up[m] = math.sqrt(1.0 - h * h)
    inv_nh = 1.0 / n_h
    eta2 = eta * eta
    # factored azimuth (see _AZIMUTH_FACTORED): exp((2 gamma_o - p pi + 2 pi q) / s) per offset, lobe and wrap q
    factored = s >= _AZIMUTH_FACTORED
    lobe_c = np.empty((n_h, P_MAX, _WRAPS))
    for k in range(n_h):
        g2 = -2.0 * gamma_up[k] if k < n_half else 2.0 * gamma_up[n_h - 1 - k]  # 2 gamma_o of offset k
        for p in range(P_MAX):
            for q in range(_WRAPS):
                e = (g2 - p * math.pi + _TWO_PI * (q - _WRAPS // 2)) * inv_s
                lobe_c[k, p, q] = math.exp(min(max(e, -700.0), 700.0))
    wrap_down = math.exp(-_TWO_PI * inv_s) if factored else 0.0
    wrap_up = math.exp(_TWO_PI * inv_s) if factored else 0.0
    chunks = (n_seg + CHUNK_SEGMENTS - 1) // CHUNK_SEGMENTS
    for c in numba.prange(chunks):
        att = np.empty((n_half, P_MAX + 1, 3))
        phase = np.empty((n_h, P_MAX))
        lobe_g = np.empty((n_h, P_MAX))
        lo = c * CHUNK_SEGMENTS
        hi = min(lo + CHUNK_SEGMENTS, n_seg)
        for seg in range(lo, hi):
            # np.float64, not float(): numba's float() keeps a float32 a float32
            tx, ty, tz = np.float64(tangents[seg, 0]), np.float64(tangents[seg, 1]), np.float64(tangents[seg, 2])
            ox, oy, oz = np.float64(views[seg, 0]), np.float64(views[seg, 1]), np.float64(views[seg, 2])
            tl = math.sqrt(tx * tx + ty * ty + tz * tz)
            ol = math.sqrt(ox * ox + oy * oy + oz * oz)
            if tl == 0.0 or ol == 0.0:
                for li in range(n_light):
                    for ch in range(3):
                        out[seg, li, ch] = 0.0
                continue
            tx, ty, tz = tx / tl, ty / tl, tz / tl
            ox, oy, oz = ox / ol, oy / ol, oz / ol
            sin_o = min(max(ox * tx + oy * ty + oz * tz, -1.0), 1.0)
            cos_o = math.sqrt(1.0 - sin_o * sin_o)
            row = sigma_index[seg]
            # theta_o of the tilted lobes: + 2 alpha (R), - alpha (TT), - 4 alpha (TRT)
            s0 = sin_o * cos2k[1] + cos_o * sin2k[1]
            c0 = abs(cos_o * cos2k[1] - sin_o * sin2k[1])
            s1 = sin_o * cos2k[0] - cos_o * sin2k[0]
            c1 = abs(cos_o * cos2k[0] + sin_o * sin2k[0])
            s2 = sin_o * cos2k[2] - cos_o * sin2k[2]
            c2 = abs(cos_o * cos2k[2] + sin_o * sin2k[2])
            # per segment: attenuation of each offset pair +-h and the lobes' azimuthal centres
            gt_scale = cos_o / math.sqrt(eta2 - sin_o * sin_o)
            sin_t = sin_o / eta
            inv_cos_t = 1.0 / math.sqrt(1.0 - sin_t * sin_t)
            for m in range(n_half):
                f = _fresnel(cos_o * cos_gamma_up[m], eta)
                sin_gt = h_up[m] * gt_scale
                gamma_t = math.asin(sin_gt)
                chord = 2.0 * math.sqrt(max(0.0, 1.0 - sin_gt * sin_gt)) * inv_cos_t
                for ch in range(3):
                    tr = math.exp(-sigma_a[row, ch] * chord)
                    a1 = (1.0 - f) * (1.0 - f) * tr
                    a2 = a1 * tr * f
                    att[m, 0, ch] = f
                    att[m, 1, ch] = a1
                    att[m, 2, ch] = a2
                    att[m, 3, ch] = a2 * tr * f / max(1.0 - tr * f, _TINY)
                gt = math.exp(-2.0 * gamma_t * inv_s) if factored else 0.0
                for p in range(P_MAX):
                    for k, sign in ((n_h - 1 - m, 1.0), (m, -1.0)):  # +h, then its mirror -h
                        ph = sign * (2.0 * p * gamma_t - 2.0 * gamma_up[m]) + p * math.pi
                        q = math.floor((ph + math.pi) * _INV_TWO_PI)  # ph - 2 pi q in [-pi, pi)
                        phase[k, p] = ph - _TWO_PI * q
                        if factored:  # exp(-(ph - 2 pi q) / s) = gt^(sign p) exp((2 sign gamma_o - p pi + 2 pi q) / s)
                            gp = gt**p if sign > 0.0 else 1.0 / gt**p
                            lobe_g[k, p] = gp * lobe_c[k, p, min(max(int(q) + _WRAPS // 2, 0), _WRAPS - 1)]
            for li in range(n_light):
                ix, iy, iz = np.float64(lights[li, 0]), np.float64(lights[li, 1]), np.float64(lights[li, 2])
                il = math.sqrt(ix * ix + iy * iy + iz * iz)
                ix, iy, iz = ix / il, iy / il, iz / il
                sin_i = min(max(ix * tx + iy * ty + iz * tz, -1.0), 1.0)
                cos_i = math.sqrt(1.0 - sin_i * sin_i)
                # phi_i - phi_o about t: atan2(t . (wo x wi), wo . wi - sin_o sin_i)
                px = ox * ix + oy * iy + oz * iz - sin_o * sin_i
                py = tx * (oy * iz - oz * iy) + ty * (oz * ix - ox * iz) + tz * (ox * iy - oy * ix)
                dphi = math.atan2(py, px)
                m0 = _mp(sin_i, cos_i, s0, c0, inv_v[0], log_norm[0])
                m1 = _mp(sin_i, cos_i, s1, c1, inv_v[1], log_norm[1])
                m2 = _mp(sin_i, cos_i, s2, c2, inv_v[2], log_norm[2])
                m3 = _mp(sin_i, cos_i, sin_o, cos_o, inv_v[3], log_norm[3]) * _INV_TWO_PI
                r = 0.0
                g = 0.0
                bl = 0.0
                e_dphi = math.exp(dphi * inv_s) if factored else 0.0
                for k in range(n_h):
                    m = k if k < n_half else n_h - 1 - k
                    if factored:
                        w0 = m0 * _logistic_factored(dphi - phase[k, 0], e_dphi * lobe_g[k, 0], wrap_down, wrap_up,
                                                     n_scale)
                        w1 = m1 * _logistic_factored(dphi - phase[k, 1], e_dphi * lobe_g[k, 1], wrap_down, wrap_up,
                                                     n_scale)
                        w2 = m2 * _logistic_factored(dphi - phase[k, 2], e_dphi * lobe_g[k, 2], wrap_down, wrap_up,
                                                     n_scale)
                    else:
                        w0 = m0 * _logistic(dphi - phase[k, 0], inv_s, n_scale)
                        w1 = m1 * _logistic(dphi - phase[k, 1], inv_s, n_scale)
                        w2 = m2 * _logistic(dphi - phase[k, 2], inv_s, n_scale)
                    r += w0 * att[m, 0, 0] + w1 * att[m, 1, 0] + w2 * att[m, 2, 0] + m3 * att[m, 3, 0]
                    g += w0 * att[m, 0, 1] + w1 * att[m, 1, 1] + w2 * att[m, 2, 1] + m3 * att[m, 3, 1]
                    bl += w0 * att[m, 0, 2] + w1 * att[m, 1, 2] + w2 * att[m, 2, 2] + m3 * att[m, 3, 2]
                out[seg, li, 0] = r * inv_nh
                out[seg, li, 1] = g * inv_nh
                out[seg, li, 2] = bl * inv_nh


# --------------------------------------------------------------------------------------------
# the environment seen through the hair: a density grid, rays marched through it, and the
# environment's single and dual scattering at the guide segments (see fhm.render.shadow)
# --------------------------------------------------------------------------------------------
@numba.njit(**JIT)
def strided_bounds(points, offsets, stride, frame, out):
    """``out`` (2, 3): the min (row 0) and max (row 1), in the frame of ``frame``'s rows, of the points of
    every ``stride``-th hair (hairs 0, stride, 2 stride, ...: the ones a deep opacity map or a density
    grid is made of); inf and -inf when there are none."""
    for k in range(3):
        out[0, k] = np.inf
        out[1, k] = -np.inf
    for h in range(0, offsets.shape[0] - 1, stride):
        for i in range(offsets[h], offsets[h + 1]):
            for k in range(3):
                v = points[i, 0] * frame[k, 0] + points[i, 1] * frame[k, 1] + points[i, 2] * frame[k, 2]
                out[0, k] = min(out[0, k], v)
                out[1, k] = max(out[1, k], v)


@numba.njit(**PARALLEL)
def density_splat(points, widths, offsets, stride, lo, inv_cell, out):
    """Deposit the mean cross-section of every segment of every ``stride``-th hair (``stride`` times it)
    into ``out`` (C, X, Y, Z) float64, chunk c of those hairs into ``out[c]`` (the caller sums the C
    grids: no shared writes, and the same sums whatever the threads), trilinearly, at samples about a
    cell apart: a segment of length l and diameter d adds ``d l pi / 4`` (the
    projected area of a thin cylinder averaged over isotropic directions; divide by the cell volume
    for the extinction coefficient). Cell (i, j, k) is centred at ``lo + (i + 0.5, j + 0.5, k + 0.5) / inv_cell``."""
    out[:] = 0.0
    hairs = (offsets.shape[0] - 2) // stride + 1 if offsets.shape[0] > 1 else 0
    chunks = out.shape[0]
    for c in numba.prange(chunks):  # chunk c of the hairs into its own grid out[c] (summed by the caller)
        grid = out[c]
        for q in range(c * hairs // chunks, (c + 1) * hairs // chunks):
            h = q * stride
            _splat_hair(points, widths, offsets, h, stride, lo, inv_cell, grid)


@numba.njit(**INLINE)
def _splat_hair(points, widths, offsets, h, stride, lo, inv_cell, out):
    """:func:`density_splat`'s deposit of hair h into the grid ``out``."""
    for i in range(offsets[h], offsets[h + 1] - 1):
        ax, ay, az = points[i, 0], points[i, 1], points[i, 2]
        bx, by, bz = points[i + 1, 0], points[i + 1, 1], points[i + 1, 2]
        ln = math.sqrt((bx - ax) ** 2 + (by - ay) ** 2 + (bz - az) ** 2)
        n = int(ln * inv_cell) + 1
        dep = stride * 0.25 * math.pi * 0.5 * (widths[i] + widths[i + 1]) * ln / n
        for s in range(n):
            f = (s + 0.5) / n
            x = (ax + f * (bx - ax) - lo[0]) * inv_cell - 0.5
            y = (ay + f * (by - ay) - lo[1]) * inv_cell - 0.5
            z = (az + f * (bz - az) - lo[2]) * inv_cell - 0.5
            _corners(out, x, y, z, dep)


@numba.njit(**INLINE)
def _trilinear(grid, x, y, z):
    """``grid`` at fractional cell coordinates (cell centres at integers); 0 outside."""
    return _corners(grid, x, y, z, 0.0)


@numba.njit(**INLINE)
def _corners(grid, x, y, z, dep):
    """The trilinear weights of (x, y, z)'s eight cells inside ``grid`` (cell centres at integers):
    with ``dep`` > 0, ``dep`` times each weight is added to its cell (a splat; returns 0), else the
    weighted sum of the cells is returned (a look-up, :func:`_trilinear`)."""
    nx, ny, nz = grid.shape[0], grid.shape[1], grid.shape[2]
    ix, iy, iz = int(math.floor(x)), int(math.floor(y)), int(math.floor(z))
    fx, fy, fz = x - ix, y - iy, z - iz
    acc = 0.0
    for dx in range(2):
        jx = ix + dx
        if jx < 0 or jx >= nx:
            continue
        wx = fx if dx else 1.0 - fx
        for dy in range(2):
            jy = iy + dy
            if jy < 0 or jy >= ny:
                continue
            wy = fy if dy else 1.0 - fy
            for dz in range(2):
                jz = iz + dz
                if 0 <= jz < nz:
                    if dep > 0.0:
                        grid[jx, jy, jz] += dep * wx * wy * (fz if dz else 1.0 - fz)
                    else:
                        acc += grid[jx, jy, jz] * wx * wy * (fz if dz else 1.0 - fz)
    return acc


@numba.njit(**INLINE)
def _march(sigma, lo, inv_cell, px, py, pz, dx, dy, dz, start, step):
    """Optical depth of the extinction grid ``sigma`` (per metre) along the ray from (px, py, pz)
    in the unit direction (dx, dy, dz), from ``start`` metres out to where it leaves the grid's box,
    by midpoint samples ``step`` apart (trilinear)."""
    t_exit = np.inf
    for ax in range(3):
        o = (px, py, pz)[ax]
        d = (dx, dy, dz)[ax]
        hi = lo[ax] + sigma.shape[ax] / inv_cell
        if d > 1e-12:
            t_exit = min(t_exit, (hi - o) / d)
        elif d < -1e-12:
            t_exit = min(t_exit, (lo[ax] - o) / d)
    if not t_exit > start:
        return 0.0
    steps = int(math.ceil((t_exit - start) / step))
    acc = 0.0
    for s in range(steps):
        t = start + (s + 0.5) * step
        acc += _trilinear(sigma, (px + t * dx - lo[0]) * inv_cell - 0.5, (py + t * dy - lo[1]) * inv_cell - 0.5,
                          (pz + t * dz - lo[2]) * inv_cell - 0.5)
    return acc * step


@numba.njit(**PARALLEL)
def march_kernel(sigma, lo, inv_cell, queries, dirs, start, step, out):
    """``out[q, k]``: :func:`_march` from ``queries[q]`` along ``dirs[k]``."""
    for q in numba.prange(queries.shape[0]):
        for k in range(dirs.shape[0]):
            out[q, k] = _march(sigma, lo, inv_cell, np.float64(queries[q, 0]), np.float64(queries[q, 1]),
                               np.float64(queries[q, 2]), dirs[k, 0], dirs[k, 1], dirs[k, 2], start, step)


@numba.njit(**PARALLEL)
def sweep_optical_depth(sigma, order, dirs, out):
    """``out[k]`` (K, X, Y, Z): the optical depth of the extinction grid ``sigma`` (per cell length:
    multiply by the cell size for metres) from every cell centre along ``dirs[k]`` out of the grid.

    Cells are visited in ``order[k]`` (flat indices by decreasing projection on the direction), and
    ``tau(x) = integral of sigma over [x, x + 2 d] + tau(x + 2 d)`` (Simpson's rule over the two cells'
    length, trilinear): every cell whose value the trilinear look-up at ``x + 2 d`` reads projects
    further along d than x by at least ``2 - sqrt(3)`` of a cell, so it is done before x is."""
    ny, nz = sigma.shape[1], sigma.shape[2]
    for k in numba.prange(dirs.shape[0]):
        dx, dy, dz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
        tau = out[k]
        tau[:, :, :] = 0.0
        for n in range(order.shape[1]):
            f = order[k, n]
            i = f // (ny * nz)
            j = (f // nz) % ny
            m = f % nz
            s0 = sigma[i, j, m]
            s1 = _trilinear(sigma, i + dx, j + dy, m + dz)
            s2 = _trilinear(sigma, i + 2.0 * dx, j + 2.0 * dy, m + 2.0 * dz)
            tau[i, j, m] = (s0 + 4.0 * s1 + s2) / 3.0 + _trilinear(tau, i + 2.0 * dx, j + 2.0 * dy, m + 2.0 * dz)


@numba.njit(**INLINE)
def _theta_node(n, sin_t):
    """``(i, f)``: theta = asin(sin_t) lies between nodes i and i + 1 (fraction f) of n nodes uniform over
    [-pi/2, pi/2]."""
    u = (math.asin(min(max(sin_t, -1.0), 1.0)) / math.pi + 0.5) * (n - 1)
    i = min(int(u), n - 2)
    return i, u - i


@numba.njit(**FAST)
def environment_guides(points, seg_a, eye, response, dirs, opposite, weight, tau_grid, lo, inv_cell, head, center,
                       radii, band, group, forward, back, multiple, d_f, d_b, skin, skin_ambient, lights, irradiance,
                       out):
    """The radiance per unit sky radiance of segments ``points[a] -> points[a + 1]``, ``a = seg_a[s]``,
    under a uniform environment seen through the hair, by Zinke et al. 2008's dual scattering applied
    to each of the directions ``dirs`` (K, 3) (solid angle ``weight`` each) as a directional light,
    the sum of :func:`light_dual`'s terms (the fibre's response to each direction standing for its
    response to the light forward-scattered from about that direction too, as the environment's
    tables are already spread over a direction's patch of sky, wider than the forward spread):

    ``out[s] = sum_k weight v_k (D_k r_k + m (d_f (T_k - D_k) r_k + d_b (D_k + d_f (T_k - D_k)) B_k A_b(theta_k)
    (1 + cos phi_k) / (4 pi)))``

    with ``B_k = 1 - exp(-tau_j)`` the hair behind the fibre to scatter direction k's light back, tau_j
    the optical depth along ``dirs[opposite[k]]``, the direction most nearly opposite k's;

    ``D_k = exp(-tau_k)`` is the direct fraction (tau_k the expected number of fibres crossed: the
    optical depth along ``dirs[k]`` from a cell beyond the midpoint, trilinear in ``tau_grid[k]``,
    :func:`sweep_optical_depth`; ``lo`` and ``inv_cell`` place its cells); ``T_k = exp(-tau_k (1 -
    a_f(theta_k)))`` the global forward-scattering transmittance (Zinke et al.'s ``a_f^n``, averaged
    over a Poisson number n of crossings of mean tau_k), ``d_f`` and ``d_b`` their density factors,
    ``A_b`` the local back-scattering (:func:`fhm.render.hair.back_scattering`). ``forward`` and ``back``
    (G, T, 3) are the fibre's a_f and A_b over theta in [-pi/2, pi/2] of absorption group ``group[s]``; ``v_k``
    the head's visibility (when ``head``); ``r_k = response[s, k]`` the fibre's response to direction k
    (its patch of sky).

    Where the head hides direction k (the part ``1 - v_k / weight``), the fibre sees the skin instead:
    the same terms again, of the skin's radiance per unit sky radiance, ``skin`` (3,) (its reflectance
    over the sky's radiance; zeros: none) times ``skin_ambient`` plus each of ``lights`` (L, 3)'s
    ``irradiance`` (L,) times ``cos / pi`` at the ray's hit (:func:`_skin_radiance`), the Lambert skin of
    the head image without the hair's shadow on it (hair over skin forward-scatters most of the light
    it takes; on the paper head the skin shadowed by the deep opacity map scored masked FLIP 0.2155
    against the path-traced reference, unshadowed 0.2134, and the look-ups cost twice as much)."""
    n_dirs = dirs.shape[0]
    skin_lit = skin[0] > 0.0 or skin[1] > 0.0 or skin[2] > 0.0
    for s in numba.prange(seg_a.shape[0]):
        mx, my, mz, tx, ty, tz, vx, vy, vz = _segment_frame(points, seg_a[s], eye)
        sin_o = tx * vx + ty * vy + tz * vz
        g = group[s]
        # the grid's optical depth a cell out along each direction (the fibre's own cell left behind)
        taus = np.empty(n_dirs)
        directs = np.empty(n_dirs)  # exp(-tau) of each direction: its direct fraction, and the opposite's hair behind
        for k in range(n_dirs):
            taus[k] = _trilinear(tau_grid[k], (mx - lo[0]) * inv_cell + dirs[k, 0] - 0.5,
                                 (my - lo[1]) * inv_cell + dirs[k, 1] - 0.5, (mz - lo[2]) * inv_cell + dirs[k, 2] - 0.5)
            directs[k] = math.exp(-taus[k])
        r0 = r1 = r2 = 0.0
        for k in range(n_dirs):
            dx, dy, dz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
            v = weight
            hit = 0.0
            if head:
                vis = _head_vis_dir(mx, my, mz, dx, dy, dz, center, radii, band)
                v *= vis
                if vis < 1.0 and skin_lit:
                    hit = weight * (1.0 - vis) * _skin_radiance(mx, my, mz, dx, dy, dz, center, radii, skin_ambient,
                                                                lights, irradiance)
            if v <= 0.0 and hit <= 0.0:
                continue
            tau = taus[k]
            direct = directs[k]
            sin_k = tx * dx + ty * dy + tz * dz
            # back-scattered by the hair behind the fibre seen from direction k (that along the opposite one)
            lobe = _azimuth_lobe(tx, ty, tz, sin_k, dx, dy, dz, sin_o, vx, vy, vz) * (1.0 - directs[opposite[k]])
            ik, fk = _theta_node(forward.shape[1], sin_k)
            r0 += (v + hit * skin[0]) * _dual(0, g, ik, fk, forward, back, tau, direct, response[s, k, 0],
                                                 response[s, k, 0], lobe, multiple, d_f, d_b)
            r1 += (v + hit * skin[1]) * _dual(1, g, ik, fk, forward, back, tau, direct, response[s, k, 1],
                                                 response[s, k, 1], lobe, multiple, d_f, d_b)
            r2 += (v + hit * skin[2]) * _dual(2, g, ik, fk, forward, back, tau, direct, response[s, k, 2],
                                                 response[s, k, 2], lobe, multiple, d_f, d_b)
        out[s, 0] = r0
        out[s, 1] = r1
        out[s, 2] = r2


@numba.njit(**INLINE)
def _skin_radiance(px, py, pz, dx, dy, dz, center, radii, ambient, lights, irradiance):
    """Radiance per unit skin reflectance of the ellipsoid head where the ray from (px, py, pz) along the
    unit (dx, dy, dz) meets it (its closest approach when it passes within the soft edge): ``ambient``
    plus each light's ``E cos / pi``, the Lambert skin of :func:`fhm.render._kernels.head_ellipsoid_lit`
    without the hair's shadow on it (see :func:`environment_guides`)."""
    ox, oy, oz = (px - center[0]) / radii[0], (py - center[1]) / radii[1], (pz - center[2]) / radii[2]
    ux, uy, uz = dx / radii[0], dy / radii[1], dz / radii[2]
    dd = ux * ux + uy * uy + uz * uz
    b = (ox * ux + oy * uy + oz * uz) / dd
    disc = b * b - (ox * ox + oy * oy + oz * oz - 1.0) / dd
    t = -b - math.sqrt(disc) if disc > 0.0 else -b
    if t < 0.0:
        t = 0.0
    hx, hy, hz = ox + t * ux, oy + t * uy, oz + t * uz
    nx, ny, nz = hx / radii[0], hy / radii[1], hz / radii[2]
    nl = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx / nl, ny / nl, nz / nl
    shade = ambient
    for li in range(lights.shape[0]):
        cos_l = nx * lights[li, 0] + ny * lights[li, 1] + nz * lights[li, 2]
        if cos_l > 0.0:
            shade += irradiance[li] * cos_l / math.pi
    return shade


@numba.njit(**INLINE)
def _dual(c, g, ik, fk, forward, back, tau, direct, response, spread, lobe, multiple, d_f, d_b):
    """Channel c of the dual-scattering sum for one light, per unit irradiance reaching the point:
    ``D response + m (d_f (T - D) spread + d_b (D + d_f (T - D)) A_b lobe / (4 pi))`` (:func:`light_rows`)."""
    af = (1.0 - fk) * forward[g, ik, c] + fk * forward[g, ik + 1, c]
    t = math.exp(-tau * (1.0 - af))
    ab = (1.0 - fk) * back[g, ik, c] + fk * back[g, ik + 1, c]
    scattered = d_f * max(t - direct, 0.0)
    return direct * response + multiple * (scattered * spread + d_b * (direct + scattered) * ab * lobe * (0.25 / math.pi))


@numba.njit(**INLINE)
def _azimuth_lobe(tx, ty, tz, sin_i, lx, ly, lz, sin_o, vx, vy, vz):
    """``1 + cos phi``, phi the azimuth between the unit directions l and v about the unit tangent t
    (sin_i = l.t, sin_o = v.t): the back-scattered light's cosine lobe about the light's side, mean 1."""
    px, py, pz = lx - sin_i * tx, ly - sin_i * ty, lz - sin_i * tz
    qx, qy, qz = vx - sin_o * tx, vy - sin_o * ty, vz - sin_o * tz
    nn = math.sqrt((px * px + py * py + pz * pz) * (qx * qx + qy * qy + qz * qz))
    return 1.0 + ((px * qx + py * qy + pz * qz) / nn if nn > 1e-12 else 0.0)


@numba.njit(**PARALLEL)
def light_rows(points, seg_a, eye, lights, group, forward, back, response, spread, multiple, d_f, d_b, coef, af_out):
    """The light-direction parts of Zinke et al. 2008's dual scattering of each light at segments
    ``seg_a`` (the looked-up rows: each bundle guide's, or every segment's), what :func:`light_dual`
    combines with each segment's own optical depth tau towards the light:

    ``D response + m (d_f (T - D) spread + d_b (D + d_f (T - D)) A_b (1 + cos phi) / (4 pi))
    = D coef[.., 0] + T coef[.., 1] + (D + d_f (T - D)) coef[.., 2]``

    (Zinke et al.'s sum: the local back-scattering of the light that arrives unscattered, D, and of the
    forward-scattered light, weighted as that is, ``d_f (T - D)``)

    with ``D = exp(-tau)`` the light arriving unscattered, ``T = exp(-tau (1 - a_f))`` the global
    forward-scattering transmittance (Zinke et al.'s ``a_f^n`` averaged over a Poisson number n of
    fibres crossed, of mean tau), ``response`` (R, L, 3) the fibre's response to the light,
    ``spread`` (R, L, 3) its response to the light forward-scattered on its way (Zinke et al.'s
    ``f_s^G``), ``A_b`` the local back-scattering of the fibres about the point (Zinke et al.'s
    ``d_b f_back``, :func:`fhm.render.hair.back_scattering`) returned to the light's side of the fibre (a cosine lobe in
    the azimuth phi between light and eye about the fibre, mean 1), and ``m`` the multiple-scattering
    weight. ``forward`` and ``back`` (G, T, 3) are a_f and A_b over theta in [-pi/2, pi/2] of the
    absorption group ``group[r]``, looked up at the light's theta. Writes ``coef`` (R, L, 3, 3) (the
    local back-scattering apart, for :func:`light_dual` to weigh by the hair behind the point) and
    ``af_out`` (R, L, 3) (a_f)."""
    for r in numba.prange(seg_a.shape[0]):
        _, _, _, tx, ty, tz, vx, vy, vz = _segment_frame(points, seg_a[r], eye)
        sin_o = tx * vx + ty * vy + tz * vz
        g = group[r]
        for li in range(lights.shape[0]):
            lx, ly, lz = lights[li, 0], lights[li, 1], lights[li, 2]
            sin_i = tx * lx + ty * ly + tz * lz
            lobe = _azimuth_lobe(tx, ty, tz, sin_i, lx, ly, lz, sin_o, vx, vy, vz)
            ik, fk = _theta_node(forward.shape[1], sin_i)
            for c in range(3):
                sp = multiple * d_f * spread[r, li, c]
                coef[r, li, 0, c] = response[r, li, c] - sp
                coef[r, li, 1, c] = sp
                coef[r, li, 2, c] = multiple * d_b * (0.25 / math.pi) * lobe * (
                    (1.0 - fk) * back[g, ik, c] + fk * back[g, ik + 1, c])
                af_out[r, li, c] = (1.0 - fk) * forward[g, ik, c] + fk * forward[g, ik + 1, c]


@numba.njit(**INLINE)
def dom_packed(px, py, pz, frame, origin, inv_texel, packed, layer_depth, bias):
    """Optical depth towards the light at world point (px, py, pz) of a deep opacity map packed by
    :func:`fhm.render.shadow.stack_packed` (``packed`` (S, S, 1 + K): each texel's front depth, then
    its K cumulative layers): the look-up of :func:`fhm.render._kernels._dom_bilinear` (the point moved
    ``bias`` towards the light, bilinear over texels, texel centres at +0.5, linear within a layer,
    the last layer's total beyond it) reading each texel's numbers from one place. Returns ``(tau,
    behind)``: also the optical depth of the hair behind the point, away from the light (the
    texels' totals less tau)."""
    size = packed.shape[0]
    layers = packed.shape[2] - 1
    x, y, z = _map_coords(px, py, pz, frame, origin, inv_texel, bias)
    ix, iy = int(math.floor(x)), int(math.floor(y))
    fx, fy = x - ix, y - iy
    inv_depth = 1.0 / layer_depth
    acc = 0.0
    total = 0.0
    for oy in range(2):
        jy = iy + oy
        if jy < 0 or jy >= size:
            continue
        for ox in range(2):
            jx = ix + ox
            if jx < 0 or jx >= size:  # outside the map: no hair
                continue
            texel = packed[jy, jx]
            w = (fx if ox else 1.0 - fx) * (fy if oy else 1.0 - fy)
            total += w * texel[layers]
            if not z > texel[0]:
                continue
            u = (z - texel[0]) * inv_depth
            k = int(u)
            if k >= layers:
                tau = texel[layers]
            else:
                before = texel[k] if k > 0 else 0.0
                tau = before + (u - k) * (texel[k + 1] - before)
            acc += w * tau
    return acc, max(total - acc, 0.0)


@numba.njit(**FAST)
def light_dual(points, seg_a, coef, af, response_row, lights, irradiance, frames, origins, inv_texels, packed,
               layer_depths, biases, head, center, radii, bands, cull, eye, occ_o, occ_inv_r, occ_c, sky_rows, sky_rgb,
               d_f, out):
    """The directional lights' radiance of segments ``points[a] -> points[a + 1]``, ``a = seg_a[s]``, at
    the segment's midpoint, by Zinke et al. 2008's dual scattering, summed over ``lights`` (L, 3) (unit,
    towards the light) of ``irradiance`` (L,): ``sum_l E_l v_l (D coef[r, l, 0] + T coef[r, l, 1] +
    (D + d_f (T - D)) (1 - exp(-tau_b)) coef[r, l, 2])`` (:func:`light_rows`; r = ``response_row[s]``, the segment's own
    row or its bundle guide's), with ``D = exp(-tau)``, ``T = exp(-tau (1 - af[r, l]))``, tau the
    optical depth of light l's deep opacity map at the segment and tau_b that of the hair behind it
    (the local back-scattering needs hair there to scatter the light back) (:func:`dom_packed`; stacked by :func:`fhm.render.shadow.stack_packed`,
    ``frames`` (L, 3, 3) ... ``biases`` (L,); no stack, no shadow); ``v_l`` the light the ellipsoid
    head lets through (when ``head``; ``bands`` (L,) its soft edge). Plus the sky's row of the segment,
    ``sky_rgb * sky_rows[r]`` (:func:`environment_guides`; none when ``sky_rows`` has no rows).

    With ``cull``, a segment whose two ends the ellipsoid ``occ_o``, ``occ_inv_r``, ``occ_c`` (of
    :func:`fhm.render._kernels.occluder_frame`, seen from ``eye``) hides gets 0 and costs no look-up:
    the caller passes the head shrunk a little, so that such a segment is one the compositors' own
    test (:func:`fhm.render._kernels.project_points`) hides too, and never draws."""
    shadowed = packed.shape[0] > 0
    add_sky = sky_rows.shape[0] > 0
    d_f = np.float32(d_f)
    for s in numba.prange(seg_a.shape[0]):
        a = seg_a[s]
        if cull and _behind_ellipsoid(points[a, 0] - eye[0], points[a, 1] - eye[1], points[a, 2] - eye[2], occ_o,
                                      occ_inv_r, occ_c) and \
                _behind_ellipsoid(points[a + 1, 0] - eye[0], points[a + 1, 1] - eye[1], points[a + 1, 2] - eye[2],
                                  occ_o, occ_inv_r, occ_c):
            out[s, 0] = 0.0
            out[s, 1] = 0.0
            out[s, 2] = 0.0
            continue
        mx = 0.5 * (points[a, 0] + points[a + 1, 0])
        my = 0.5 * (points[a, 1] + points[a + 1, 1])
        mz = 0.5 * (points[a, 2] + points[a + 1, 2])
        rr = response_row[s]
        r0 = r1 = r2 = 0.0
        for li in range(lights.shape[0]):
            v = irradiance[li]
            if head:
                v *= _head_vis_dir(mx, my, mz, lights[li, 0], lights[li, 1], lights[li, 2], center, radii, bands[li])
            if v <= 0.0:
                continue
            tau = 0.0
            behind = 0.0
            if shadowed:
                tau, behind = dom_packed(mx, my, mz, frames[li], origins[li], inv_texels[li], packed[li],
                                         layer_depths[li], biases[li])
            t32 = np.float32(tau)  # float32 exponentials: the coefficients are float32
            direct = math.exp(-t32)
            near = np.float32(1.0) - math.exp(-np.float32(behind))  # hair there to scatter it back
            tf = math.exp(t32 * (af[rr, li, 0] - np.float32(1.0)))
            r0 += v * (direct * coef[rr, li, 0, 0] + tf * coef[rr, li, 1, 0] + (
                direct + d_f * (tf - direct)) * near * coef[rr, li, 2, 0])
            tf = math.exp(t32 * (af[rr, li, 1] - np.float32(1.0)))
            r1 += v * (direct * coef[rr, li, 0, 1] + tf * coef[rr, li, 1, 1] + (
                direct + d_f * (tf - direct)) * near * coef[rr, li, 2, 1])
            tf = math.exp(t32 * (af[rr, li, 2] - np.float32(1.0)))
            r2 += v * (direct * coef[rr, li, 0, 2] + tf * coef[rr, li, 1, 2] + (
                direct + d_f * (tf - direct)) * near * coef[rr, li, 2, 2])
        out[s, 0] = r0
        out[s, 1] = r1
        out[s, 2] = r2
        if add_sky:
            out[s, 0] += sky_rgb[0] * sky_rows[rr, 0]
            out[s, 1] += sky_rgb[1] * sky_rows[rr, 1]
            out[s, 2] += sky_rgb[2] * sky_rows[rr, 2]
