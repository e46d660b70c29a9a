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

The series coefficients of I0 are the oracle's arrays (frozen into the compiled kernel: numba's
cache does not see a change to them in ``__init__.py``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..._numba import FAST, JIT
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
