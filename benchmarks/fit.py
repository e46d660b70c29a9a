"""Bundle fitting speed: fitting 10,000 strands into 500 bundles, and its two inner searches.

Input: 10,000 hairs of the paper head (``fhm.generate.paper(seed=0)`` expanded in object space,
whole bundles spread over the head, truncated to 10,000 hairs; 20 points each). Cases:

- ``fit``: :func:`fhm.fit.fit` end to end (resampling, k-means++ seeding, Lloyd iterations,
  guides and attributes), no peer - the time to beat is "seconds, not minutes";
- ``kmeans-assign``: one Lloyd assignment step (N x K squared distances, argmin) by the numba
  kernel, against a NumPy brute force (``|x|^2 - 2 x.c + |c|^2`` by matrix product, in chunks);
- ``nearest-strand``: the geometric-error search (each input strand to its nearest re-expanded
  strand, exact) pruned by bundle balls, against a NumPy brute force over all pairs (chunked),
  both for the first 2,000 input strands (500 in quick mode) against all 10,000 re-expanded ones.

``ratio`` = peer time / our time (> 1: ours is faster). JIT warm-up is excluded (one untimed call).

Run: ``python -m benchmarks.fit [--json OUT] [--quick]``.
"""

from __future__ import annotations

import time

import numpy as np

from ._common import bench_main, result, timed_case

N_STRANDS, N_BUNDLES = 10_000, 500


def _input(n: int):
    import fhm

    groom = fhm.generate.paper(seed=0)
    per = groom.total_hairs / groom.n_bundles
    sel = np.linspace(0, groom.n_bundles - 1, int(np.ceil(n / per * 1.1))).round().astype(np.int64)
    pts = fhm.generate.expand(groom, space="object", bundles=np.unique(sel)).points[:n]
    return fhm.model.Strands(pts, head=groom.head)


def _numpy_assign(x, c, chunk=2048):
    cc = (c * c).sum(1)
    out = np.empty(len(x), np.int64)
    for s in range(0, len(x), chunk):
        xs = x[s:s + chunk]
        d = (xs * xs).sum(1)[:, None] - 2.0 * xs @ c.T + cc[None]
        out[s:s + chunk] = d.argmin(1)
    return out


def _numpy_nearest(q, t, chunk=64):
    out = np.empty(len(q))
    for s in range(0, len(q), chunk):
        out[s:s + chunk] = np.linalg.norm(q[s:s + chunk, None] - t[None], axis=-1).mean(-1).min(1)
    return out


def run(*, quick: bool = False) -> dict:
    import fhm
    from fhm.fit import _kernels
    from fhm.fit.fitting import features
    from fhm.generate import expand_points, hair_offsets

    runs = 3 if quick else 5
    strands = _input(N_STRANDS)
    cases = []
    t0 = time.perf_counter()
    fhm.fit.fit(strands, N_BUNDLES)  # JIT warm-up (from numba's cache after the first run)
    warm = time.perf_counter() - t0
    cases.append(timed_case(f"fit {N_STRANDS}->{N_BUNDLES}", lambda: fhm.fit.fit(strands, N_BUNDLES), runs=runs,
                            warmup=0, strands=N_STRANDS, bundles=N_BUNDLES, first_call_s=warm))

    f = fhm.fit.fit_details(strands, N_BUNDLES)
    x = features(f.points)
    centers = np.ascontiguousarray(x[f.guide_index])
    labels, d2 = np.empty(len(x), np.int64), np.empty(len(x))
    cases.append(timed_case("kmeans-assign", lambda: _kernels.assign(x, centers, labels, d2), runs=runs,
                            peer="NumPy brute force (matrix product)", peer_fn=lambda: _numpy_assign(x, centers),
                            strands=N_STRANDS, bundles=N_BUNDLES, features=x.shape[1]))

    rec = expand_points(f.groom, space="object").astype(np.float64)
    rec_labels = np.repeat(np.arange(f.groom.n_bundles), np.diff(hair_offsets(f.groom)))
    guides = f.groom.guides.astype(np.float64)
    queries = f.points[:500] if quick else f.points[:2000]
    cases.append(timed_case("nearest-strand", lambda: fhm.fit.nearest_strands(queries, rec, rec_labels, guides),
                            runs=3, peer="NumPy brute force (all pairs)",
                            peer_fn=lambda: _numpy_nearest(queries, rec), queries=len(queries), targets=len(rec)))
    return result("fit", cases)


def main(argv=None) -> None:
    bench_main("fit", __doc__, lambda a: run(quick=a.quick), argv=argv)


if __name__ == "__main__":
    main()
