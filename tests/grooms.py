"""Small random test objects shared by the test modules (not fixtures: plain functions)."""

from __future__ import annotations

import numpy as np

import fhm


def random_groom(rng: np.random.Generator, bundles: int = 6, points: int = 20, *, head: bool = True,
                 color: bool = False) -> fhm.Groom:
    """A valid Groom with random guides and attributes."""
    d = rng.normal(size=(bundles, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return fhm.Groom(
        guides=rng.normal(scale=0.1, size=(bundles, points, 3)),
        branch_count=rng.integers(0, 100, bundles),
        thickness=rng.uniform(0, 0.01, bundles),
        randomness=rng.uniform(0, 0.3, bundles),
        scalp_direction=d,
        seed=int(rng.integers(0, 2**31 - 1)),
        hair_width=float(rng.uniform(20e-6, 120e-6)),
        color=rng.uniform(0, 1, (bundles, 3)) if color else None,
        head=fhm.Head.ellipsoid((0.075, 0.095, 0.09), rings=6, segments=8) if head else None,
    )


def random_strands(rng: np.random.Generator, hairs: int = 9, *, ragged: bool = True) -> fhm.Strands:
    """Valid Strands; ragged ones have differing point counts and per-point widths."""
    counts = rng.integers(2, 12, hairs) if ragged else np.full(hairs, 8)
    m = int(counts.sum())
    return fhm.Strands(
        rng.normal(size=(m, 3)), counts,
        bundle_id=rng.integers(-1, 4, hairs),
        is_guide=rng.random(hairs) < 0.3,
        widths=rng.uniform(1e-5, 1e-4, m) if ragged else 5e-5,
    )
