"""Make tests/data/heads/head.ply: a small, closed, head-like triangle mesh (generated, no licence needed).

An icosphere from pymeshlab (``create_sphere(subdiv=4)``: 2562 vertices, 5120 triangles) is mapped
onto the paper head's ellipsoid (semi-axes 7.5 x 9.5 x 9 cm, Y up, face towards +Z, metres) and
deformed radially by smooth bumps: a tapering jaw and chin, a nose, brow ridges, eye sockets, ears
and the bulge of the back of the skull. The result is written as binary little-endian PLY (~100 KB).

Run from the repository root: ``.venv/bin/python tests/data/heads/make_head.py``. Deterministic:
rerunning it rewrites the same file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pymeshlab

RADII = np.array([0.075, 0.095, 0.09])


def _unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _bump(u, direction, width):
    """exp(-angle^2 / (2 width^2)) of the angle between unit rows u and ``direction``."""
    c = np.clip(u @ _unit(direction), -1.0, 1.0)
    return np.exp(-0.5 * (np.arccos(c) / width) ** 2)


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def head_vertices(u: np.ndarray) -> np.ndarray:
    """Deformed head points for unit directions ``u`` (N, 3)."""
    x, y, z = u.T
    p = u * RADII
    low = _smoothstep(0.0, -0.8, y)  # 0 above eye level, 1 at the chin
    p[:, 0] *= 1.0 - 0.25 * low  # the jaw narrows
    p[:, 2] *= 1.0 - 0.18 * low * (z < 0)  # the neck side of the lower back
    bump = (0.018 * _bump(u, (0, -0.12, 1), 0.11)  # nose
            + 0.006 * _bump(u, (0, -0.62, 0.78), 0.2)  # chin
            + 0.005 * _bump(u, (0.3, 0.28, 0.91), 0.12) + 0.005 * _bump(u, (-0.3, 0.28, 0.91), 0.12)  # brows
            - 0.007 * _bump(u, (0.36, 0.12, 0.92), 0.1) - 0.007 * _bump(u, (-0.36, 0.12, 0.92), 0.1)  # eye sockets
            + 0.011 * _bump(u, (1, 0.02, -0.12), 0.12) + 0.011 * _bump(u, (-1, 0.02, -0.12), 0.12)  # ears
            + 0.008 * _bump(u, (0, 0.3, -1), 0.45))  # back of the skull
    return p + bump[:, None] * u


OUT = Path(__file__).with_name("head.ply")


def main(out: Path = OUT) -> None:
    ms = pymeshlab.MeshSet()
    ms.create_sphere(radius=1.0, subdiv=4)
    m = ms.current_mesh()
    u = _unit(m.vertex_matrix())
    v = head_vertices(u)
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v, face_matrix=m.face_matrix()))
    ms.save_current_mesh(str(out), binary=True, save_vertex_normal=False, save_vertex_color=False,
                         save_face_color=False, save_wedge_texcoord=False, save_wedge_normal=False)
    print(f"wrote {out}: {len(v)} vertices, {m.face_number()} triangles, {out.stat().st_size:,} bytes")


if __name__ == "__main__":
    main()
