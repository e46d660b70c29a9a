"""The wind force field: a deterministic acceleration that varies along each guide, across the head and in time.

PAPER.md §4: the guides deform under "an external force whose size and direction may vary with the
guide's position". Here the direction is constant (Fig. 7: "a force of constant direction") and
the size varies. The acceleration of guide point ``i`` of bundle ``b`` at time ``t`` is

.. math::

    a_{bi}(t) = W \\; \\underbrace{\\mathrm{ramp}(s_{bi})}_{\\text{along the guide}}
                \\; \\underbrace{\\bigl(1 + V\\,\\sigma(X_{bi})\\bigr)}_{\\text{across the head}}
                \\; \\underbrace{\\mathrm{onset}(t)\\,\\max\\bigl(0,\\ 1 + \\gamma(t, X_{bi})\\bigr)}_{\\text{in time}}

- ``W`` (m/s^2) is the wind, an acceleration (force per unit mass): ``wind=(w, 0, 0)`` with
  ``w > 0`` blows towards +X, i.e. from the left of the screen in the paper's camera
  (:meth:`fhm.render.Camera.paper` looks down -Z with +X to the right).
- ``ramp(s) = smoothstep(0, ramp, s)`` of the rest arc length ``s`` from the root: hair near the
  scalp is sheltered by the hair over it; beyond ``ramp`` (default 8 cm) the wind acts in full.
  The root (s = 0) feels none (it is pinned anyway).
- ``sigma(X) = (sin(2 pi k1.X / lambda + phi1) + sin(2 pi k2.X / lambda + phi2)) / 2`` in
  [-1, 1], with seeded unit directions k1, k2 and phases: a smooth variation of the strength
  across the head of relative size ``variation`` (default 0.3) and wavelength ``wavelength``
  (default 30 cm, about the head's girth / 2).
- ``onset(t) = smoothstep(0, onset, t)``: the wind rises over ``onset`` seconds (default 0.15 s)
  after the rest frame, so the first frames are not an impulse.
- ``gamma(t, X) = gust * sum_j c_j sin(2 pi f_j (t - W^.X / U) + psi_j)`` with weights
  c = (0.65, 0.35), seeded frequencies f_1 in [0.4, 0.7] Hz and f_2 in [1.1, 1.6] Hz and phases:
  gusts that sweep over the head in the wind direction ``W^`` at ``gust_speed`` U (default
  3 m/s), so the windward side is hit first. ``gust`` (default 0.35) is their relative amplitude;
  ``gust=0`` is a steady wind.

**Named models** (:meth:`WindField.named`, ``fhm animate --wind-model``):

- ``"constant"`` - the paper's Fig. 7 wind, "a force of constant direction": ``W`` at every point of
  every guide and at every time (no gusts, no variation across the head, no ramp along the guide;
  only the onset, which switches the wind on over ``onset`` seconds so the first frame is not an
  impulse; ``onset=0`` makes it a step);
- ``"gusty"`` - the field above with its defaults (gusts 0.35, variation 0.3, ramp 8 cm): fhm's
  variant, and the default (:data:`DEFAULT_WIND_MODEL`) of :func:`fhm.animate.simulate`, of
  ``fhm animate`` and of fhm's own figures.

The spatial terms are evaluated at each point's *rest* position ``X`` (a field attached to the
hair): the guides move a few centimetres, much less than the field's 30 cm wavelength, and the
terms can then be precomputed once so that a substep costs a few multiply-adds per point. All
random choices come from ``numpy.random.default_rng([seed, 0x57494E44])`` ("WIND"): the same
seed gives the same field.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import ValidationError
from ..model import limits

__all__ = ["WindField", "DEFAULT_WIND", "DEFAULT_GUST", "MAX_WIND", "GUST_WEIGHTS", "smoothstep", "arc_length",
           "CONSTANT", "GUSTY", "WIND_MODELS", "DEFAULT_WIND_MODEL"]

CONSTANT = "constant"
"""The paper's Fig. 7 wind: constant direction and strength (no gusts, no spatial variation)."""

GUSTY = "gusty"
"""fhm's wind: gusts travelling over the head, strength varying across it and ramping in along each guide."""

WIND_MODELS = (CONSTANT, GUSTY)
"""The names :meth:`WindField.named` accepts."""

DEFAULT_WIND_MODEL = GUSTY
"""The model of :func:`fhm.animate.simulate` and ``fhm animate`` when none is named."""

DEFAULT_WIND = (4.0, 0.0, 0.0)
"""Default wind acceleration (m/s^2): from the left of the paper's screen towards +X. The hair
below the head visibly streams to the right within 10-20 frames at 24 fps and stays on the head."""

MAX_WIND = 1e4
"""Largest wind acceleration (m/s^2, about 1000 g): beyond it one substep moves a hair point further
than the head is wide, and float32 positions lose all meaning long before float64 overflows."""

DEFAULT_GUST = 0.35
"""Default relative gust amplitude."""

GUST_WEIGHTS = (0.65, 0.35)
"""Weights c_j of the two gust components (they sum to 1, so gust < 1 keeps the wind positive)."""

_GUST_BANDS = ((0.4, 0.7), (1.1, 1.6))


def smoothstep(e0: float, e1: float, x) -> np.ndarray:
    """3t^2 - 2t^3 of t = clip((x - e0) / (e1 - e0), 0, 1); a step at e0 when e1 <= e0."""
    x = np.asarray(x, np.float64)
    if e1 <= e0:
        return (x >= e0).astype(np.float64)
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def arc_length(guides) -> np.ndarray:
    """(B, P) float64 arc length of every guide point from its root (m)."""
    g = np.asarray(guides, np.float64)
    seg = np.linalg.norm(np.diff(g, axis=1), axis=-1)
    return np.concatenate([np.zeros((len(g), 1)), np.cumsum(seg, axis=1)], axis=1)


def _finite(name: str, value, *, minimum: float | None = None, strict: bool = False,
            maximum: float | None = None) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValidationError(f"must be a number, got {value!r}", attribute=name) from None
    if not np.isfinite(v):
        raise ValidationError(f"must be finite, got {value!r}", attribute=name)
    if minimum is not None and (v < minimum or (strict and v == minimum)):
        raise ValidationError(f"must be {'>' if strict else '>='} {minimum:g}, got {value!r}", attribute=name)
    if maximum is not None and v > maximum:
        raise ValidationError(f"must be <= {maximum:g}, got {value!r}", attribute=name)
    return v


@lru_cache(maxsize=64)
def _seeded_constants(seed: int):
    """The field's random directions k (2, 3), phases phi (2,), gust frequencies (J,) and gust phases psi (J,)
    of ``seed``, drawn once per seed (read-only: :meth:`WindField.time_table` runs every frame)."""
    rng = np.random.default_rng([seed, 0x57494E44])
    k = rng.normal(size=(2, 3))
    k /= np.linalg.norm(k, axis=1, keepdims=True)
    phi = rng.uniform(0.0, 2.0 * np.pi, 2)
    freq = np.array([rng.uniform(lo, hi) for lo, hi in _GUST_BANDS])
    psi = rng.uniform(0.0, 2.0 * np.pi, len(_GUST_BANDS))
    for a in (k, phi, freq, psi):
        a.setflags(write=False)
    return k, phi, freq, psi


@dataclass(frozen=True)
class WindField:
    """The wind of an animation (see the module docstring for the formula).

    Parameters
    ----------
    wind : (3,) float
        Acceleration W (m/s^2); direction constant, size varied by the other terms.
    gust : float
        Relative gust amplitude, >= 0 (0: steady wind).
    seed : int
        Key of the field's random directions, frequencies and phases.
    variation : float
        Relative spatial variation across the head, in [0, 1].
    wavelength : float
        Wavelength (m) of the spatial variation, > 0.
    ramp : float
        Arc length (m) over which the wind ramps in from the root, >= 0.
    onset : float
        Time (s) over which the wind rises after the rest frame, >= 0.
    gust_speed : float
        Speed (m/s) at which gusts travel over the head in the wind direction, > 0.
    """

    wind: tuple = DEFAULT_WIND
    gust: float = DEFAULT_GUST
    seed: int = 0
    variation: float = 0.3
    wavelength: float = 0.3
    ramp: float = 0.08
    onset: float = 0.15
    gust_speed: float = 3.0

    def __post_init__(self) -> None:
        try:
            w = np.asarray(self.wind, np.float64)
        except (TypeError, ValueError):
            raise ValidationError(f"must be three numbers (x, y, z), got {self.wind!r}", attribute="wind") from None
        if w.shape != (3,):
            raise ValidationError(f"must be three numbers (x, y, z), got {self.wind!r}", attribute="wind")
        if not np.isfinite(w).all():
            raise ValidationError(f"must be finite, got {tuple(w.tolist())}", attribute="wind")
        if float(np.abs(w).max()) > MAX_WIND or float(np.linalg.norm(w / MAX_WIND)) > 1.0:
            raise ValidationError(f"|wind| must be at most {MAX_WIND:g} m/s^2 (fhm.animate.wind.MAX_WIND, about 1000 g), "
                                  f"got {tuple(w.tolist())}", attribute="wind")
        set_ = object.__setattr__
        set_(self, "wind", tuple(float(c) for c in w))
        set_(self, "gust", _finite("gust", self.gust, minimum=0.0))
        variation = _finite("variation", self.variation, minimum=0.0)
        if variation > 1.0:
            raise ValidationError(f"must be in [0, 1], got {self.variation!r}", attribute="variation")
        set_(self, "variation", variation)
        set_(self, "wavelength", _finite("wavelength", self.wavelength, minimum=1e-6))
        set_(self, "ramp", _finite("ramp", self.ramp, minimum=0.0))
        set_(self, "onset", _finite("onset", self.onset, minimum=0.0))
        set_(self, "gust_speed", _finite("gust_speed", self.gust_speed, minimum=1e-6, maximum=1e6))
        seed = self.seed
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) \
                or not 0 <= int(seed) <= limits.MAX_SEED:
            raise ValidationError(f"must be an integer in [0, {limits.MAX_SEED}], got {seed!r}", attribute="seed")
        set_(self, "seed", int(seed))

    @classmethod
    def named(cls, model: str, wind=DEFAULT_WIND, *, gust: float = DEFAULT_GUST, seed: int = 0) -> WindField:
        """The field of a named wind model (module docstring): ``"constant"`` (the paper's Fig. 7; ``gust``
        is ignored) or ``"gusty"`` (fhm's default field, with relative gust amplitude ``gust``)."""
        if model == CONSTANT:
            return cls(wind, gust=0.0, seed=seed, variation=0.0, ramp=0.0)
        if model == GUSTY:
            return cls(wind, gust=gust, seed=seed)
        raise ValidationError(f"must be one of {', '.join(WIND_MODELS)}, got {model!r}", attribute="wind_model")

    @property
    def model(self) -> str:
        """``"constant"`` when the strength is the same everywhere and at every time after the onset (no gusts,
        variation or ramp), else ``"gusty"``."""
        return CONSTANT if self.gust == 0.0 and self.variation == 0.0 and self.ramp == 0.0 else GUSTY

    # -- the seeded constants -------------------------------------------------------------------
    def _constants(self):
        return _seeded_constants(self.seed)

    @property
    def gust_frequencies(self) -> np.ndarray:
        """(J,) float64 frequencies f_j (Hz) of the gust components."""
        return self._constants()[2]

    # -- per point (precomputed once) -----------------------------------------------------------
    def point_terms(self, rest) -> tuple[np.ndarray, np.ndarray]:
        """Time-independent terms at the rest guide points ``rest`` (B, P, 3).

        Returns
        -------
        amp : (B, P) float64
            ``ramp(s) (1 + variation sigma(X))``.
        phase : (B, P, 2 J) float64
            ``(gust c_j cos theta_j, gust c_j sin theta_j)`` with ``theta_j = psi_j - 2 pi f_j W^.X / U``,
            so that ``gamma = sum_j sin(2 pi f_j t) phase[2j] + cos(2 pi f_j t) phase[2j + 1]``.
        """
        x = np.asarray(rest, np.float64)
        k, phi, freq, psi = self._constants()
        sigma = 0.5 * (np.sin(2.0 * np.pi * (x @ k[0]) / self.wavelength + phi[0])
                       + np.sin(2.0 * np.pi * (x @ k[1]) / self.wavelength + phi[1]))
        amp = smoothstep(0.0, self.ramp, arc_length(x)) * (1.0 + self.variation * sigma)
        amp[:, 0] = 0.0
        w = np.asarray(self.wind)
        norm = np.linalg.norm(w)
        along = x @ (w / norm) if norm > 0 else np.zeros(x.shape[:2])
        phase = np.empty(x.shape[:2] + (2 * len(freq),))
        for j, (f, c) in enumerate(zip(freq, GUST_WEIGHTS)):
            theta = psi[j] - 2.0 * np.pi * f * along / self.gust_speed
            phase[:, :, 2 * j] = self.gust * c * np.cos(theta)
            phase[:, :, 2 * j + 1] = self.gust * c * np.sin(theta)
        return amp, phase

    # -- per time -------------------------------------------------------------------------------
    def time_table(self, times) -> np.ndarray:
        """(T, 1 + 2 J) float64: onset(t), then (sin(2 pi f_j t), cos(2 pi f_j t)) for each component."""
        t = np.asarray(times, np.float64)
        freq = self.gust_frequencies
        table = np.empty((len(t), 1 + 2 * len(freq)))
        table[:, 0] = smoothstep(0.0, self.onset, t)
        for j, f in enumerate(freq):
            table[:, 1 + 2 * j] = np.sin(2.0 * np.pi * f * t)
            table[:, 2 + 2 * j] = np.cos(2.0 * np.pi * f * t)
        return table

    def acceleration(self, rest, t: float) -> np.ndarray:
        """(B, P, 3) float64 wind acceleration (m/s^2) of the points whose rest positions are ``rest`` at time ``t``."""
        amp, phase = self.point_terms(rest)
        row = self.time_table([t])[0]
        g = 1.0 + sum(row[1 + 2 * j] * phase[:, :, 2 * j] + row[2 + 2 * j] * phase[:, :, 2 * j + 1]
                      for j in range(phase.shape[2] // 2))
        return (amp * row[0] * np.maximum(g, 0.0))[:, :, None] * np.asarray(self.wind)
