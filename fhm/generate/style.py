"""Guide styling: long straight hair that leaves the scalp, falls under gravity and drapes the head.

:func:`drape` grows every guide at once (vectorised over bundles) in small steps: the hair leaves
the root along the scalp normal; its direction turns, with a bending radius, towards gravity plus a
combing ``flow`` that fades with the distance from the root; a point that would enter the head is
pushed radially out onto a *clearance* ellipsoid a few millimetres outside the scalp, so the hair
slides over the head. The clearance grows from the root outwards and is larger for hair rooted
higher up (``layer``), so hair from the crown lies over hair from the nape. Each fine polyline is
then cut where it first drops below its ``cut_height`` (a blunt cut: straight bangs in front, an
even line at the back) and :func:`resample` turns it into the P-point guide, with short segments
near the root where the hair bends and long ones where it hangs straight.
"""

from __future__ import annotations

import numpy as np

__all__ = ["drape", "resample", "cut_lengths", "arc_fractions"]

GRAVITY = np.array([0.0, -1.0, 0.0])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _smoothstep(e0, e1, x):
    t = np.clip((np.asarray(x, np.float64) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def drape(root, normal, flow, layer, radii, center, *, step: float = 0.002, length: float = 0.6,
          bend_radius: float = 0.005, flow_strength: float = 0.9, flow_decay: float = 0.07,
          lift: float = 2e-4, clearance: float = 1.5e-3, layer_clearance: float = 4e-3,
          clearance_ramp: float = 0.03, stand: float = 0.004) -> np.ndarray:
    """Fine draped polylines of every guide.

    Parameters
    ----------
    root, normal : (B, 3) float64
        Root points (on or just outside the head) and outward unit scalp normals.
    flow : (B, 3) float64
        Combing direction per root (a tangent vector, may be zero).
    layer : (B,) float64 in [0, 1]
        Stacking order: higher values drape further out.
    radii, center : (3,) float64
        The head ellipsoid.
    step : float
        Length of a fine step (metres).
    length : float
        Length of the fine polylines; cut them with :func:`cut_lengths`.
    bend_radius, flow_strength, flow_decay, stand : float
        Direction turns towards ``gravity + flow_strength * exp(-s / flow_decay) * flow`` at a
        rate of one radian per ``bend_radius`` of arc length s, ramped in over the first
        ``stand`` metres (smoothstep) so that the hair leaves the scalp along the normal.
    lift, clearance, layer_clearance, clearance_ramp : float
        Clearance over the scalp at arc length s: ``lift + smoothstep(0, clearance_ramp, s) *
        (clearance + layer * layer_clearance)``.

    Returns
    -------
    (B, S + 1, 3) float64
        S = ceil(length / step) steps; every point lies outside the head ellipsoid.
    """
    radii = np.asarray(radii, np.float64)
    center = np.asarray(center, np.float64)
    n_steps = int(np.ceil(length / step))
    p = np.array(root, np.float64)
    d = _unit(np.array(normal, np.float64))
    flow = np.asarray(flow, np.float64)
    out = np.empty((len(p), n_steps + 1, 3))
    out[:, 0] = p
    gain = step / bend_radius
    for s in range(1, n_steps + 1):
        arc = s * step
        target = _unit(GRAVITY + (flow_strength * np.exp(-arc / flow_decay)) * flow)
        d = _unit(d + (gain * _smoothstep(0.0, stand, arc)) * target)
        q = p + step * d
        h = lift + _smoothstep(0.0, clearance_ramp, arc) * (clearance + layer * layer_clearance)
        rc = radii + h[:, None]
        v = (q - center) / rc
        lv = (v * v).sum(axis=1)
        inside = lv < 1.0
        if inside.any():
            q[inside] = center + rc[inside] * v[inside] / np.sqrt(lv[inside])[:, None]
            d[inside] = _unit(q[inside] - p[inside])
        p = q
        out[:, s] = p
    return out


def cut_lengths(fine: np.ndarray, cut_height: np.ndarray) -> np.ndarray:
    """Arc length at which each fine polyline first drops below ``cut_height`` (its full length if never).

    Parameters
    ----------
    fine : (B, S + 1, 3) float64
    cut_height : (B,) float64
        World y of the cut.

    Returns
    -------
    (B,) float64
    """
    seg = np.linalg.norm(np.diff(fine, axis=1), axis=2)
    arc = np.concatenate([np.zeros((len(fine), 1)), np.cumsum(seg, axis=1)], axis=1)
    y = fine[:, :, 1]
    below = y < cut_height[:, None]
    below[:, 0] = False
    any_below = below.any(axis=1)
    j = np.where(any_below, np.argmax(below, axis=1), fine.shape[1] - 1)
    rows = np.arange(len(fine))
    y0, y1 = y[rows, j - 1], y[rows, j]
    t = np.where(any_below, (y0 - cut_height) / np.where(y0 != y1, y0 - y1, 1.0), 1.0)
    return arc[rows, j - 1] + np.clip(t, 0.0, 1.0) * seg[rows, j - 1]


def arc_fractions(points: int, root_share: float = 0.3) -> np.ndarray:
    """Arc-length fractions of the P guide points: ``f(t) = a t + (1 - a) t^2`` at t = i / (P - 1).

    Segments grow linearly from the root (``a = root_share`` sets the first one's size): short
    where the hair bends over the head, long where it hangs straight.
    """
    t = np.linspace(0.0, 1.0, points)
    return root_share * t + (1.0 - root_share) * t * t


def resample(fine: np.ndarray, lengths: np.ndarray, points: int, root_share: float = 0.3) -> np.ndarray:
    """P points along each fine polyline at arc lengths ``lengths * arc_fractions(P)``.

    Parameters
    ----------
    fine : (B, S + 1, 3) float64
    lengths : (B,) float64
        Hair lengths (<= the fine polylines' lengths).
    points : int

    Returns
    -------
    (B, P, 3) float64
        Point 0 is the fine polyline's first point exactly.
    """
    seg = np.linalg.norm(np.diff(fine, axis=1), axis=2)
    arc = np.concatenate([np.zeros((len(fine), 1)), np.cumsum(seg, axis=1)], axis=1)
    want = lengths[:, None] * arc_fractions(points, root_share)[None, :]
    out = np.empty((len(fine), points, 3))
    for b in range(len(fine)):
        j = np.clip(np.searchsorted(arc[b], want[b], side="right") - 1, 0, fine.shape[1] - 2)
        t = np.clip((want[b] - arc[b, j]) / np.maximum(seg[b, j], 1e-300), 0.0, 1.0)
        out[b] = fine[b, j] + t[:, None] * (fine[b, j + 1] - fine[b, j])
    out[:, 0] = fine[:, 0]
    return out
