"""Guide dynamics under wind: position-based, inextensible, shape-keeping guides on an ellipsoid or mesh head.

PAPER.md §4 animates the guides only ("bundles are independent, so each guide can be deformed
by its own amount"); the branches follow because they are expanded from the moving guides. Each
guide's constraints are solved on its own, which makes the step parallel and deterministic; the
guides are coupled only through the volume term (item 0 below), a grid pass over all of them.

Model (metres, seconds; per unit mass)
--------------------------------------
State: positions ``x_i`` and velocities ``v_i`` of the P guide points, float64, root ``i = 0``
**pinned** to its rest position ``X_0`` on the scalp (the head does not move). Once per frame:

0. **Volume** (Petrovic et al. 2005, "Volumetric methods for simulation and rendering of hair"),
   when ``volume`` K or ``volume_friction`` is > 0: every guide point splats a unit mass (and its
   velocity) trilinearly onto a grid of ``volume_cell`` (2 cm) cells over all the hair (serially, in
   a fixed order: no shared writes from threads, bit-identical reruns). At each non-root point the
   density of the *other* points ``rho`` (its own splat removed exactly, so a lone point feels
   nothing) and its gradient are interpolated back; where ``rho`` exceeds the point's rest density
   ``rho_0`` (the same quantity in the rest pose), the point is pushed down the gradient,
   ``v -= T K (1 - rho_0 / rho) grad(rho) / max(rho, 1)`` over the frame time T (a pressure that
   grows with the excess, continuous at ``rho = rho_0``, fading out below one point's worth of
   density, :data:`fhm.animate._kernels.DENSITY_FLOOR`); with ``volume_friction`` s the velocity is also blended
   towards the grid's, ``v += s (v_grid - v)`` (PIC smoothing, hair-hair friction; off by default).
   Crowded bundles are pushed apart, so the hair keeps its volume instead of moving as one sheet
   through itself (:func:`fhm.animate.spread` measures it). The rest pose is untouched (zero
   velocities, ``rho = rho_0`` exactly); ``volume = volume_friction = 0`` is the independent-guide
   model bit for bit. The pass runs once per frame, not per substep: the grid field changes slowly
   next to the constraints, and per substep it would cost eight times as much.

Then per substep of ``dt = 1 / (fps substeps)``, position-based dynamics with follow-the-leader
inextensibility (Müller et al. 2012, "Fast simulation of inextensible hair and fur"):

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
   wins. Then the **segment** between the two points: in the ellipsoid's normalised coordinates
   (where it is the unit sphere) the level along the segment is a quadratic in its parameter t,
   minimal at ``t* = -A.D / D.D`` (A = point i, D = the segment). When ``0 < t* < 1`` and that
   minimum is below 1, the segment cuts through the head between two points that are outside it
   (a chord: 16 mm segments on a 9 cm head dip 0.35 mm, more than the margin); its direction is
   then turned about point i, in the plane of the direction and the radius through point i, onto
   the cone of rays from point i that touch the ellipsoid (the tangent plane when point i lies on
   it), and point i + 1 is put at ``l_i`` along it. A ray tangent in normalised coordinates is
   tangent in world space, so afterwards no point of the segment is inside the collision
   ellipsoid and its length is exact: with the sweep, **no point of any guide segment is inside
   the head** at any frame (the hair lies on the head as a polygon circumscribing it, its points
   lifted by at most the sagitta).

   **Mesh heads** (``groom.head`` without an ellipsoid) collide through the head's signed distance
   field ``phi`` (:func:`fhm.generate.signed_distance_field`, built once by :func:`prepare`, trilinear
   with its exact gradient), made conservative on the surface first (:func:`collision_field`: the
   trilinear field over-estimates the distance at sharp convex features, 0.5 mm at the test head's
   ears, so the grid is lowered around every vertex, edge midpoint and face centroid until the field
   there is <= 0). The collision surface is the level ``phi = collision_margin``:

   4b'. **point**: if ``phi(p_{i+1}) < margin`` the point is pushed by ``margin - phi`` along the
   normalised gradient and put back at ``l_i`` from point i, up to :data:`COLLIDE_ITERATIONS` times
   (it slides over the head); if still inside, up to
   :data:`~fhm.animate._kernels.SDF_PUSH_ITERATIONS` pushes without the length (the push wins).
   4c'. **segment**: on the last substep of each frame ``n = ceil(l_i / SEGMENT_SAMPLE_SPACING) - 1``
   interior samples (1 to :data:`~fhm.animate._kernels.MAX_SEGMENT_SAMPLES`, at ``t = k / (n + 1)``; 3 on
   the paper's 18 mm segments), on the frame's other substeps the midpoint alone (``t = 1/2``,
   :data:`~fhm.animate._kernels.MIDPOINT_ONLY`: a chord over a convex patch dips deepest near its middle,
   and every frame written is checked on all its samples) are looked up; while the deepest is below the
   margin (up to :data:`~fhm.animate._kernels.SEGMENT_ITERATIONS` times) the segment is **turned about point i**
   so as to lift that sample by its shortfall along its gradient, aiming 1 micrometre above the
   surface (:data:`~fhm.animate._kernels.SEGMENT_LIFT`, so that rounding does not leave it just below
   and turn it again; the end point moves ``1 / t`` as far, then back at ``l_i``); if the turn left
   the end point inside, 4b''s final pushes lift it.
   Skipped when the ends rule contact out: a distance is 1-Lipschitz, so nothing of the segment is
   below ``(phi_i + phi_{i+1} - l_i) / 2``, and no sample at t below ``phi_i - t l_i`` or
   ``phi_{i+1} - (1 - t) l_i`` (such a sample is not looked up: it cannot be the deepest). Look-ups far from the head are skipped too, on a lower
   bound carried from the point's previous position (``Dynamics.sdf_bound``; it saves time only), and
   so are a segment's samples when the bound carried from their smallest value at the previous substep
   (lowered by ``SDF_LIPSCHITZ`` x the farther end's move) rules out contact (not on a substep whose
   samples are not those of the previous one: the midpoint's bound says nothing of the other samples).

   What is guaranteed (to the field's accuracy, a few micrometres on the skull at 2 mm spacing, and
   once the iterations converge, which they do in the tests): after the sweep of a frame's last substep
   (every frame written) every guide point and every segment sample has ``phi >= margin`` (on the other
   substeps, every point and segment midpoint) and every length is exact except where a push won.
   Between samples h apart, a segment over a patch of curvature radius R can dip ``h^2 / (8 R)``
   below its samples (0.03 mm for h = 5 mm on a 10 cm skull; more over the ears and facet edges of a
   coarse mesh): unlike the ellipsoid's, the mesh test is sampled, not continuous. Counted on the
   test head (5120 triangles, 300 guides, 40 frames, default wind and a 12,0,-2 gale): no guide
   point and no segment sample inside the head (exact ray-parity test on the mesh), against
   thousands inside without collision.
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

Without a head (``groom.head`` is None) there is no collision: the guides move freely. Rest points
already inside the collision surface (not the case for the paper head, whose points are at least
0.2 mm outside, nor for :func:`fhm.generate.mesh_groom`'s) are pushed out on the first substep.

Defaults (chosen on the paper head at 24 fps): ``substeps`` 8 (dt = 5.2 ms), ``bend_stiffness``
0.5, ``damping`` 3 /s, ``ftl_damping`` 1, ``collision_margin`` 0.1 mm, gravity 9.81 m/s^2, wind
:data:`~fhm.animate.wind.DEFAULT_WIND` towards +X, the ``"gusty"`` wind model with gust 0.35,
``volume`` 1 m^2/s^2 (on the paper groom at frame 20 it cuts the share of crowded points by a
third in the default wind and by nearly half in a 12,0,-2 gale: :func:`fhm.animate.spread`), ``volume_friction`` 0, ``volume_cell`` 2 cm. The bending stiffness is per
substep (PBD): changing ``substeps`` changes how stiff the hair bends, so compare runs at equal
substeps; the restoring pull and the damping are rates and do not depend on it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from ..errors import LimitError, ValidationError
from ..generate.sdf import SignedDistanceField, signed_distance_field
from ..model import Animation, Groom, limits
from . import _kernels, _reference
from .randomness import randomness_schedule
from .wind import DEFAULT_GUST, DEFAULT_WIND, DEFAULT_WIND_MODEL, WindField, _finite, arc_length

__all__ = ["simulate", "Dynamics", "prepare", "MIN_FPS", "MAX_FPS", "MAX_ACCELERATION", "MAX_RANDOMNESS_GAIN", "MAX_FRAMES", "MAX_SUBSTEPS", "DEFAULT_SUBSTEPS", "DEFAULT_BEND_STIFFNESS", "GRAVITY", "PENDULUM_MIN_LENGTH",
           "DEFAULT_DAMPING", "DEFAULT_FTL_DAMPING", "DEFAULT_COLLISION_MARGIN", "COLLIDE_ITERATIONS",
           "SEGMENT_SAMPLE_SPACING", "DEFAULT_VOLUME",
           "DEFAULT_VOLUME_FRICTION", "DEFAULT_VOLUME_CELL", "MAX_VOLUME", "MAX_VOLUME_CELLS"]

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

SEGMENT_SAMPLE_SPACING = 0.005
"""Largest spacing (m) of the interior samples of a segment tested against a mesh head (model step 4c')."""

DEFAULT_VOLUME = 1.0
"""Strength K (m^2/s^2) of the volume term's density push (0: off, guides independent)."""

DEFAULT_VOLUME_FRICTION = 0.0
"""Velocity smoothing of the volume term: fraction of the way to the grid velocity per substep (0: off)."""

DEFAULT_VOLUME_CELL = 0.02
"""Cell size (m) of the volume term's grid."""

MAX_VOLUME = 1e4
"""Largest ``volume`` (m^2/s^2)."""

MAX_VOLUME_CELLS = 1 << 24
"""Most cells the volume grid may need (the guides' reach over the cell size, cubed)."""


def collision_field(sdf: SignedDistanceField, head) -> np.ndarray:
    """The grid of a mesh head's collision field: ``sdf.grid`` made conservative on the surface (model 4b').

    The trilinear field over-estimates the distance near sharp convex features (0.5 mm at the test
    head's ears at 2 mm spacing), which would let hair through them. Surface samples - every vertex,
    edge midpoint and face centroid, whose true distance is 0 - are looked up; where the field there
    is d > 0, the 8 grid points of the cell holding the sample are lowered by d (each by the largest
    such d of the cells it belongs to). The interpolant at a sample is a convex combination of its
    cell's corners, so afterwards it is <= 0 at every sample (float32 rounding aside); elsewhere the
    field only went down (hair is kept a little farther out near the features).
    """
    grid = np.array(sdf.grid, np.float32)
    v = np.asarray(head.vertices, np.float64)
    f = np.asarray(head.faces, np.int64)
    pts = np.concatenate([v, 0.5 * (v[f] + v[np.roll(f, -1, axis=1)]).reshape(-1, 3), v[f].mean(axis=1)])
    d = sdf.distance(pts)
    over = d > 0
    if not over.any():
        return grid
    n = np.asarray(grid.shape)
    c = np.clip((pts[over] - sdf.origin) / sdf.spacing, 0.0, n - 1.0)
    i = np.minimum(c.astype(np.int64), n - 2)
    need = np.zeros(grid.shape)
    for corner in np.ndindex(2, 2, 2):
        j = i + corner
        np.maximum.at(need, (j[:, 0], j[:, 1], j[:, 2]), d[over])
    grid -= need.astype(np.float32)
    return np.ascontiguousarray(grid)


class Dynamics:
    """The precomputed float64 arrays of one simulation and its state; :meth:`step` advances one frame.

    Built by :func:`prepare`; used by :func:`simulate` and the benchmark (which times
    :meth:`step` with the kernel against the NumPy reference).
    """

    def __init__(self, groom: Groom, field: WindField, *, fps: float, substeps: int, bend_stiffness: float,
                 damping: float, ftl_damping: float, collision_margin: float, gravity: float = GRAVITY,
                 volume: float = 0.0, volume_friction: float = 0.0, volume_cell: float = DEFAULT_VOLUME_CELL,
                 sdf: SignedDistanceField | None = None) -> None:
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
        self.margin = float(collision_margin)
        self.sdf_collide = head is not None and not head.is_ellipsoid
        self.sdf = None
        self.sdf_seconds = 0.0
        if self.sdf_collide:
            t0 = time.perf_counter()
            self.sdf = signed_distance_field(head) if sdf is None else sdf
            self.sdf_seconds = time.perf_counter() - t0 if sdf is None else 0.0
            self.sdf_grid = collision_field(self.sdf, head)
            self.sdf_origin = np.ascontiguousarray(self.sdf.origin, np.float64)
            self.sdf_spacing = float(self.sdf.spacing)
        else:
            self.sdf_grid, self.sdf_origin, self.sdf_spacing = np.zeros((2, 2, 2), np.float32), np.zeros(3), 1.0
        self.sdf_bound = np.full(rest.shape[:2] + (2,), -np.inf)  # point, segment samples (model 4b', 4c')
        self.length = self.seglen.sum(axis=1)
        self.volume = float(volume)
        self.volume_friction = float(volume_friction)
        self.volume_cell = float(volume_cell)
        self._volume_grid(rest)
        self.pack = _kernels.pack_guides(rest, self.amp, self.restore, self.seglen, self.bendlen, self.phase)
        self.x = rest.copy()
        self.v = np.zeros_like(rest)
        self.shift = np.zeros(len(rest))
        self.frame = 0

    def _volume_grid(self, rest: np.ndarray) -> None:
        """The volume term's lattice, its scratch (sized for every point within its guide's length of its
        root) and the rest density of every point."""
        self.inv_h = 1.0 / self.volume_cell
        self.box = np.zeros(6, np.int64)
        if self.volume == 0.0 and self.volume_friction == 0.0:
            self.origin = np.zeros(3)
            self.grid = np.zeros((4, 1))
            self.rest_density = np.zeros(rest.shape[:2])
            return
        reach = float(self.length.max()) + 2.0 * self.volume_cell
        lo, hi = rest[:, 0].min(axis=0) - reach, rest[:, 0].max(axis=0) + reach
        cells = np.floor((hi - lo) * self.inv_h) + 3
        if float(np.prod(cells)) > MAX_VOLUME_CELLS:
            raise ValidationError(f"a grid of {self.volume_cell:g} m cells over the guides' reach needs "
                                  f"{int(np.prod(cells)):,} cells, over the cap of {MAX_VOLUME_CELLS:,}: give a "
                                  "larger cell", attribute="volume_cell")
        self.origin = np.ascontiguousarray(lo)
        self.grid = np.zeros((4, int(np.prod(cells))))  # mass, momentum (3): rows
        self.rest_density = np.zeros(rest.shape[:2])
        _kernels.grid_box(rest, self.origin, self.inv_h, self.box)
        _kernels.density(rest, self.origin, self.inv_h, self.box, self.grid, self.rest_density)

    def table(self, frame: int) -> np.ndarray:
        """(substeps, 1 + 2 J) wind time table of the substeps that lead to ``frame`` (>= 1)."""
        s = np.arange(1, self.substeps + 1, dtype=np.float64)
        return self.field.time_table(((frame - 1) * self.substeps + s) * self.dt)

    def step(self, out: np.ndarray, *, reference: bool = False) -> np.ndarray:
        """Advance one frame (all substeps) and write it, float32, into ``out`` (B, P, 3)."""
        self.frame += 1
        table = self.table(self.frame)
        if reference:
            _reference.step_frame(self.x, self.v, self.rest, self.seglen, self.bendlen, self.restore, self.amp,
                                  self.phase, self.wind, table, self.dt, self.bend_stiffness, self.ftl_damping,
                                  self.decay, self.center, self.radii, self.collide, COLLIDE_ITERATIONS, out,
                                  self.shift, self.volume, self.volume_friction, self.rest_density, self.origin,
                                  self.inv_h, self.box, self.grid, self.sdf_grid, self.sdf_origin, self.sdf_spacing,
                                  self.sdf_collide, self.margin, SEGMENT_SAMPLE_SPACING, self.sdf_bound)
        else:
            _kernels.step_frame(self.x, self.v, self.pack, self.wind, table, self.dt, self.bend_stiffness,
                                self.ftl_damping, self.decay, self.center, self.radii, self.collide, COLLIDE_ITERATIONS,
                                out, self.shift, self.volume, self.volume_friction, self.rest_density, self.origin,
                                self.inv_h, self.box, self.grid, self.sdf_grid, self.sdf_origin, self.sdf_spacing,
                                self.sdf_collide, self.margin, SEGMENT_SAMPLE_SPACING, self.sdf_bound)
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
            collision_margin: float = DEFAULT_COLLISION_MARGIN, gravity: float = GRAVITY,
            volume: float = DEFAULT_VOLUME, volume_friction: float = DEFAULT_VOLUME_FRICTION,
            volume_cell: float = DEFAULT_VOLUME_CELL, wind_model: str | None = None,
            sdf: SignedDistanceField | None = None) -> Dynamics:
    """Validate the parameters of :func:`simulate` and build its :class:`Dynamics` (at rest, frame 0).

    With a mesh head (``groom.head`` not an ellipsoid) the head's signed distance field is built here,
    once (:func:`fhm.generate.signed_distance_field`, default spacing; ``Dynamics.sdf_seconds`` is its
    build time), unless ``sdf`` gives it.
    """
    if not isinstance(groom, Groom):
        raise ValidationError(f"must be a fhm.Groom, got {type(groom).__name__}", attribute="groom")
    if sdf is not None and not isinstance(sdf, SignedDistanceField):
        raise ValidationError(f"must be a fhm.generate.SignedDistanceField or None, got {type(sdf).__name__}",
                              attribute="sdf")
    if sdf is not None and (groom.head is None or groom.head.is_ellipsoid):
        raise ValidationError("a distance field is only used with a mesh head (this groom's head is "
                              f"{'missing' if groom.head is None else 'an ellipsoid'})", attribute="sdf")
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
    volume = _finite("volume", volume, minimum=0.0, maximum=MAX_VOLUME)
    volume_friction = _finite("volume_friction", volume_friction, minimum=0.0, maximum=1.0)
    volume_cell = _finite("volume_cell", volume_cell, minimum=1e-4, maximum=10.0)
    if isinstance(wind, WindField):
        if wind_model is not None:
            raise ValidationError("names a model for a wind vector; the WindField given as wind sets every term "
                                  "itself", attribute="wind_model")
        field = wind
    else:
        field = WindField.named(DEFAULT_WIND_MODEL if wind_model is None else wind_model, DEFAULT_WIND if wind is None else wind,
                                gust=gust, seed=groom.seed if seed is None else seed)
    return Dynamics(groom, field, fps=fps, substeps=substeps, bend_stiffness=bend_stiffness, damping=damping,
                    ftl_damping=ftl_damping, collision_margin=margin, gravity=gravity, volume=volume,
                    volume_friction=volume_friction, volume_cell=volume_cell, sdf=sdf)


def simulate(groom: Groom, frames: int = 20, wind=None, *, randomness_gain: float = 0.0, fps: float = 24.0,
             substeps: int = DEFAULT_SUBSTEPS, gust: float = DEFAULT_GUST, seed: int | None = None,
             progress: Callable[[int], object] | None = None, bend_stiffness: float = DEFAULT_BEND_STIFFNESS,
             damping: float = DEFAULT_DAMPING, ftl_damping: float = DEFAULT_FTL_DAMPING,
             collision_margin: float = DEFAULT_COLLISION_MARGIN, gravity: float = GRAVITY,
             start_frame: float = 1.0, volume: float = DEFAULT_VOLUME,
             volume_friction: float = DEFAULT_VOLUME_FRICTION, volume_cell: float = DEFAULT_VOLUME_CELL,
             wind_model: str | None = None, sdf: SignedDistanceField | None = None) -> Animation:
    """Animate a groom's guides under wind (PAPER.md §4, Fig. 7-9).

    Parameters
    ----------
    groom : Groom
        The rest groom; its guides are the rest pose (frame 0). The guides collide with its head:
        analytically with an ellipsoid head (``groom.head.is_ellipsoid``), through the signed
        distance field of a mesh head otherwise; without a head they move freely.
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
    volume, volume_friction, volume_cell : float
        The volume term (model item 0): density push strength K (m^2/s^2, in [0, :data:`MAX_VOLUME`];
        0 turns it off), velocity smoothing per frame (in [0, 1]) and grid cell size (m).
    wind_model : {"constant", "gusty"} or None
        Named wind model (:meth:`WindField.named <fhm.animate.wind.WindField.named>`): ``"constant"``
        is the paper's Fig. 7 wind (constant direction and strength; ``gust`` is ignored),
        ``"gusty"`` fhm's field; None: :data:`~fhm.animate.wind.DEFAULT_WIND_MODEL` (gusty). Not with
        a WindField as ``wind``.
    start_frame : float
        USD time code of frame 0.
    sdf : SignedDistanceField or None
        A mesh head's distance field, if already built (e.g. the one :func:`fhm.generate.mesh_groom`
        used); None builds it. Only with a mesh head.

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
                  damping=damping, ftl_damping=ftl_damping, collision_margin=collision_margin, gravity=gravity,
                  volume=volume, volume_friction=volume_friction, volume_cell=volume_cell, wind_model=wind_model,
                  sdf=sdf)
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
