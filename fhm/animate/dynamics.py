"""Guide dynamics under wind: position-based, inextensible, shape-keeping guides on an ellipsoid head.

PAPER.md §4 animates the guides only ("bundles are independent, so each guide can be deformed
by its own amount"); the branches follow because they are expanded from the moving guides. Every
guide is simulated on its own (no hair-hair interaction), which makes the step embarrassingly
parallel and deterministic.

Model (metres, seconds; per unit mass)
--------------------------------------
State: positions ``x_i`` and velocities ``v_i`` of the P guide points, float64, root ``i = 0``
**pinned** to its rest position ``X_0`` on the scalp (the head does not move). Per substep of
``dt = 1 / (fps substeps)``, position-based dynamics with follow-the-leader inextensibility
(Müller et al. 2012, "Fast simulation of inextensible hair and fur"):

1. **Predict** under the wind: ``q_i = x_i + dt v_i + dt^2 a_i(t)`` with ``a`` the wind field
   of :mod:`fhm.animate.wind` (an acceleration, m/s^2).
2. **Restoring pull** towards the rest pose (gravity about the draped rest pose, see below):
   ``p_i = q_i + c_i (X_i - q_i)``, ``c_i = min(1, dt^2 |g| / max(s_i, PENDULUM_MIN_LENGTH))``
   with ``s_i`` the rest arc length of point i from the root.
3. **Bending**: distance constraints between points ``i`` and ``i + 2`` at their rest distance,
   one mass-weighted Gauss-Seidel pass (the root immovable), each removing the fraction
   ``bend_stiffness`` of its error: the guide keeps its rest curvature locally.
4. **Inextensibility and collision**, one sweep root -> tip placing point ``i + 1`` given the
   final point i: *follow the leader*, ``p_{i+1} = p_i + l_i (p_{i+1} - p_i) / |...|`` (exact
   rest length ``l_i``; the correction ``d_{i+1}`` is remembered); then, if the point is inside
   the collision ellipsoid (head radii + ``collision_margin``), it is projected out along its
   scaled radius and put back at length ``l_i`` from point i, a few times
   (:data:`COLLIDE_ITERATIONS`), so it slides over the head; if still inside, the projection
   wins (no penetration is the hard constraint; the length then deviates by a fraction of the
   margin).
5. **Velocities**: ``v_i = (p_i - x_i) / dt - s d_{i+1} / dt`` (dynamic follow-the-leader's
   correction, ``s = ftl_damping``, which removes FTL's artificial stiffness), then
   ``v *= exp(-damping dt)`` (air drag and internal friction), ``x = p``.

**Gravity and the rest pose.** The generator's rest guides are already draped under gravity
(:mod:`fhm.generate.style`): the rest pose *is* the equilibrium of gravity, the head's support
and the hair's styling. So the external force is gravity + wind minus the rest-state gravity
load, and the rest-state load is balanced by construction: what is left of gravity is its
*change* as a guide moves away from the draped pose, which we linearise. A point hanging at
arc length s below its root swung by a small angle theta feels the restoring acceleration
``|g| sin(theta) ~ |g| |x - X| / s`` (a pendulum of length s), hence step 2's spring towards
rest of stiffness ``|g| / s`` per unit mass (``gravity`` sets |g|; ``PENDULUM_MIN_LENGTH`` = 1 cm
keeps it finite at the root, and the clamp at 1 makes the pull unconditionally stable). It is a
conservative force (a potential ``|g| |x - X|^2 / 2 s``), so the scheme only loses energy
through damping. Consequences: with zero wind every constraint holds at rest and every velocity
is zero, so the rest pose is an exact equilibrium (no sag, no drift, for any number of frames);
a steady wind ``a`` tilts hanging hair by about ``a / |g|`` radians (the pendulum's
``tan(theta) = a / g`` for small angles). Full gravity against finite PBD stiffness would
instead sag the groom away from the styled rest pose, which the paper's figures (rest at frame 0,
deformation from the wind alone) do not show.

**Frames.** Frame 0 is the rest pose (t = 0, not stepped); frame f >= 1 is the state after
``f * substeps`` substeps (t = f / fps); ``frames`` counts all of them, rest included. Substep
s of frame f samples the wind at the end of the substep, ``t = ((f - 1) substeps + s + 1) dt``.

Without an ellipsoid head (``groom.head`` is None or a plain mesh) there is no collision: the
guides move freely. Rest points already inside the collision ellipsoid (not the case for the
paper head, whose points are at least 0.2 mm outside) are pushed out on the first substep.

Defaults (chosen on the paper head at 24 fps): ``substeps`` 8 (dt = 5.2 ms), ``bend_stiffness``
0.5, ``damping`` 3 /s, ``ftl_damping`` 1, ``collision_margin`` 0.1 mm, gravity 9.81 m/s^2, wind
:data:`~fhm.animate.wind.DEFAULT_WIND` towards +X, gust 0.35. The bending stiffness is per
substep (PBD): changing ``substeps`` changes how stiff the hair bends, so compare runs at equal
substeps; the restoring pull and the damping are rates and do not depend on it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..errors import LimitError, ValidationError
from ..model import Animation, Groom, limits
from . import _kernels, _reference
from .randomness import randomness_schedule
from .wind import DEFAULT_GUST, DEFAULT_WIND, WindField, _finite, arc_length

__all__ = ["simulate", "Dynamics", "prepare", "MIN_FPS", "MAX_FPS", "MAX_ACCELERATION", "MAX_RANDOMNESS_GAIN", "MAX_FRAMES", "MAX_SUBSTEPS", "DEFAULT_SUBSTEPS", "DEFAULT_BEND_STIFFNESS", "GRAVITY", "PENDULUM_MIN_LENGTH",
           "DEFAULT_DAMPING", "DEFAULT_FTL_DAMPING", "DEFAULT_COLLISION_MARGIN", "COLLIDE_ITERATIONS"]

MIN_FPS, MAX_FPS = 0.01, 1e5
"""Frame rates :func:`simulate` accepts (a subnormal fps made the time step overflow)."""

MAX_ACCELERATION = 1e4
"""Largest ``gravity`` (m/s^2, as :data:`fhm.animate.wind.MAX_WIND` for the wind)."""

MAX_RANDOMNESS_GAIN = 1e6
"""Largest ``randomness_gain`` (Fig. 9 uses 20)."""

MAX_FRAMES = 100_000
"""Most frames one simulation may produce (and :class:`fhm.model.limits` caps the points)."""

MAX_SUBSTEPS = 1000
"""Most substeps per frame."""

DEFAULT_SUBSTEPS = 8
"""Substeps per frame (dt = 1 / (24 x 8) s = 5.2 ms at 24 fps)."""

DEFAULT_BEND_STIFFNESS = 0.5
"""Bending stiffness: fraction of the error of each (i, i + 2) rest distance removed per substep."""

DEFAULT_DAMPING = 3.0
"""Velocity damping rate (1/s): velocities decay by exp(-damping dt) per substep."""

DEFAULT_FTL_DAMPING = 1.0
"""Velocity correction of dynamic follow-the-leader (Müller et al. 2012 recommend 0.9-1; 1 keeps the bending pass from feeding energy in)."""

DEFAULT_COLLISION_MARGIN = 1e-4
"""Collision ellipsoid = head ellipsoid grown by this much (m): points stay 0.1 mm off the scalp."""

GRAVITY = 9.81
"""|g| (m/s^2) of the restoring pull towards the draped rest pose."""

PENDULUM_MIN_LENGTH = 0.01
"""Shortest pendulum length (m) of the restoring pull: points nearer the root are held as if 1 cm below it."""

COLLIDE_ITERATIONS = 3
"""Project / re-extend iterations that slide a colliding point over the head at its segment length."""


class Dynamics:
    """The precomputed float64 arrays of one simulation and its state; :meth:`step` advances one frame.

    Built by :func:`prepare`; used by :func:`simulate` and the benchmark (which times
    :meth:`step` with the kernel against the NumPy reference).
    """

    def __init__(self, groom: Groom, field: WindField, *, fps: float, substeps: int, bend_stiffness: float,
                 damping: float, ftl_damping: float, collision_margin: float, gravity: float = GRAVITY) -> None:
        rest = np.ascontiguousarray(groom.guides, np.float64)
        seglen = np.linalg.norm(np.diff(rest, axis=1), axis=-1)
        if not (seglen > 0).all():
            b, i = (int(k) for k in np.argwhere(~(seglen > 0))[0])
            raise ValidationError(f"guide {b} has a zero-length segment {i} - {i + 1}; the dynamics need "
                                  "distinct consecutive points", attribute="guides", index=(b, i))
        self.rest = rest
        self.seglen = np.ascontiguousarray(seglen)
        self.bendlen = np.ascontiguousarray(np.linalg.norm(rest[:, 2:] - rest[:, :-2], axis=-1))
        self.field = field
        self.amp, self.phase = field.point_terms(rest)
        self.wind = np.asarray(field.wind, np.float64)
        self.fps = float(fps)
        self.substeps = int(substeps)
        self.dt = 1.0 / (self.fps * self.substeps)
        arc = arc_length(rest)
        self.restore = np.minimum(1.0, self.dt ** 2 * float(gravity) / np.maximum(arc, PENDULUM_MIN_LENGTH))
        self.restore[:, 0] = 0.0
        self.bend_stiffness = float(bend_stiffness)
        self.ftl_damping = float(ftl_damping)
        self.decay = math.exp(-float(damping) * self.dt)
        head = groom.head
        self.collide = head is not None and head.is_ellipsoid
        if self.collide:
            self.center = np.asarray(head.ellipsoid_center, np.float64)
            self.radii = np.asarray(head.ellipsoid_radii, np.float64) + float(collision_margin)
        else:
            self.center = np.zeros(3)
            self.radii = np.ones(3)
        self.length = self.seglen.sum(axis=1)
        self.x = rest.copy()
        self.v = np.zeros_like(rest)
        self.shift = np.zeros(len(rest))
        self.frame = 0

    def table(self, frame: int) -> np.ndarray:
        """(substeps, 1 + 2 J) wind time table of the substeps that lead to ``frame`` (>= 1)."""
        s = np.arange(1, self.substeps + 1, dtype=np.float64)
        return self.field.time_table(((frame - 1) * self.substeps + s) * self.dt)

    def step(self, out: np.ndarray, *, reference: bool = False) -> np.ndarray:
        """Advance one frame (all substeps) and write it, float32, into ``out`` (B, P, 3)."""
        self.frame += 1
        mod = _reference if reference else _kernels
        mod.step_frame(self.x, self.v, self.rest, self.seglen, self.bendlen, self.restore, self.amp, self.phase,
                       self.wind, self.table(self.frame), self.dt, self.bend_stiffness, self.ftl_damping, self.decay,
                       self.center, self.radii, self.collide, COLLIDE_ITERATIONS, out, self.shift)
        return out

    @property
    def deformation(self) -> np.ndarray:
        """(B,) float64 deformation of the current state (:func:`fhm.animate.deformation`, float64 points)."""
        return self.shift / (self.rest.shape[1] * self.length)


def _int(name: str, value, lo: int, hi: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValidationError(f"must be an integer, got {value!r}", attribute=name)
    if not lo <= int(value) <= hi:
        raise ValidationError(f"must be in [{lo}, {hi}], got {value}", attribute=name)
    return int(value)


def prepare(groom: Groom, wind=None, *, fps: float = 24.0, substeps: int = DEFAULT_SUBSTEPS,
            gust: float = DEFAULT_GUST, seed: int | None = None, bend_stiffness: float = DEFAULT_BEND_STIFFNESS,
            damping: float = DEFAULT_DAMPING, ftl_damping: float = DEFAULT_FTL_DAMPING,
            collision_margin: float = DEFAULT_COLLISION_MARGIN, gravity: float = GRAVITY) -> Dynamics:
    """Validate the parameters of :func:`simulate` and build its :class:`Dynamics` (at rest, frame 0)."""
    if not isinstance(groom, Groom):
        raise ValidationError(f"must be a fhm.Groom, got {type(groom).__name__}", attribute="groom")
    fps = _finite("fps", fps, minimum=MIN_FPS, maximum=MAX_FPS)
    substeps = _int("substeps", substeps, 1, MAX_SUBSTEPS)
    bend_stiffness = _finite("bend_stiffness", bend_stiffness, minimum=0.0)
    if bend_stiffness > 1.0:
        raise ValidationError(f"must be in [0, 1], got {bend_stiffness!r}", attribute="bend_stiffness")
    damping = _finite("damping", damping, minimum=0.0)
    ftl_damping = _finite("ftl_damping", ftl_damping, minimum=0.0)
    if ftl_damping > 1.0:
        raise ValidationError(f"must be in [0, 1], got {ftl_damping!r}", attribute="ftl_damping")
    margin = _finite("collision_margin", collision_margin, minimum=0.0)
    gravity = _finite("gravity", gravity, minimum=0.0, maximum=MAX_ACCELERATION)
    damping = min(damping, 1e9)  # exp(-damping dt) is 0 long before: no overflow in damping * dt
    if isinstance(wind, WindField):
        field = wind
    else:
        field = WindField(DEFAULT_WIND if wind is None else wind, gust=gust,
                          seed=groom.seed if seed is None else seed)
    return Dynamics(groom, field, fps=fps, substeps=substeps, bend_stiffness=bend_stiffness, damping=damping,
                    ftl_damping=ftl_damping, collision_margin=margin, gravity=gravity)


def simulate(groom: Groom, frames: int = 20, wind=None, *, randomness_gain: float = 0.0, fps: float = 24.0,
             substeps: int = DEFAULT_SUBSTEPS, gust: float = DEFAULT_GUST, seed: int | None = None,
             progress: Callable[[int], object] | None = None, bend_stiffness: float = DEFAULT_BEND_STIFFNESS,
             damping: float = DEFAULT_DAMPING, ftl_damping: float = DEFAULT_FTL_DAMPING,
             collision_margin: float = DEFAULT_COLLISION_MARGIN, gravity: float = GRAVITY,
             start_frame: float = 1.0) -> Animation:
    """Animate a groom's guides under wind (PAPER.md §4, Fig. 7-9).

    Parameters
    ----------
    groom : Groom
        The rest groom; its guides are the rest pose (frame 0). Collision needs an ellipsoid head
        (``groom.head.is_ellipsoid``); without one the guides move freely.
    frames : int
        Frames to produce, rest pose included: frame 0 is the rest pose, frames 1 .. frames - 1
        are simulated (1 <= frames <= :data:`MAX_FRAMES`).
    wind : (3,) float, WindField or None
        Wind acceleration in m/s^2 (force per unit mass); ``(w, 0, 0)`` with w > 0 blows towards
        +X, from the left of the paper's screen. None: :data:`~fhm.animate.wind.DEFAULT_WIND`.
        A :class:`~fhm.animate.wind.WindField` sets every term of the field (then ``gust`` and
        ``seed`` are ignored).
    randomness_gain : float
        K of the randomness schedule ``r = r_rest (1 + K d)`` (:mod:`fhm.animate.randomness`);
        0 keeps randomness constant (Fig. 8), :data:`~fhm.animate.FIG9_RANDOMNESS_GAIN` is Fig. 9.
    fps : float
        Frames per second (24 in the paper's setting).
    substeps : int
        Simulation substeps per frame.
    gust : float
        Relative gust amplitude (0: steady wind).
    seed : int or None
        Key of the wind field's random terms; None uses ``groom.seed``.
    progress : callable or None
        Called as ``progress(done)`` after each frame with the number of frames finished so far
        (1 after the rest frame, ``frames`` at the end), e.g. to drive a tqdm bar.
    bend_stiffness, damping, ftl_damping, collision_margin, gravity : float
        See the module docstring.
    start_frame : float
        USD time code of frame 0.

    Returns
    -------
    Animation
        ``points`` (frames, B, P, 3) float32 and ``randomness`` (frames, B) float32; same inputs
        give bit-identical frames.

    Examples
    --------
    >>> import fhm
    >>> anim = fhm.animate.simulate(fhm.generate.paper(), frames=20, wind=(4.0, 0.0, 0.0))  # doctest: +SKIP
    >>> anim.n_frames, anim.frame(10).n_bundles  # doctest: +SKIP
    (20, 1722)
    """
    if not isinstance(groom, Groom):
        raise ValidationError(f"must be a fhm.Groom, got {type(groom).__name__}", attribute="groom")
    frames = _int("frames", frames, 1, MAX_FRAMES)
    b, p = groom.n_bundles, groom.points_per_guide
    if frames * b * p > limits.MAX_POINTS:
        raise LimitError(f"{frames:,} frames x {b * p:,} guide points exceed the cap of {limits.MAX_POINTS:,} "
                         "(fhm.model.limits.MAX_POINTS)", attribute="frames")
    gain = _finite("randomness_gain", randomness_gain, minimum=0.0, maximum=MAX_RANDOMNESS_GAIN)
    if progress is not None and not callable(progress):
        raise ValidationError(f"must be callable or None, got {type(progress).__name__}", attribute="progress")
    start_frame = _finite("start_frame", start_frame)
    dyn = prepare(groom, wind, fps=fps, substeps=substeps, gust=gust, seed=seed, bend_stiffness=bend_stiffness,
                  damping=damping, ftl_damping=ftl_damping, collision_margin=collision_margin, gravity=gravity)
    points = np.empty((frames, b, p, 3), np.float32)
    deform = np.zeros((frames, b))
    points[0] = groom.guides
    if progress is not None:
        progress(1)
    for f in range(1, frames):
        dyn.step(points[f])
        if not np.isfinite(points[f]).all():  # a backstop: the caps above keep every parameter in range
            raise ValidationError(f"the simulation diverged at frame {f} (a guide point is not finite): "
                                  "lower the wind, gravity or fps", attribute="wind")
        deform[f] = dyn.deformation
        if progress is not None:
            progress(f + 1)
    randomness = randomness_schedule(groom.randomness, deform, gain)
    return Animation(groom, points, randomness, fps=dyn.fps, start_frame=start_frame)
