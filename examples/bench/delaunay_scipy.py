#!/usr/bin/env python3
"""SciPy's Delaunay (Qhull) on the points of crates/frame/examples/delaunay_bench.rs.

python3 examples/bench/delaunay_scipy.py 100000 1000000   (needs numpy and scipy)
"""
import sys
import time

import numpy as np
from scipy.spatial import Delaunay

MASK = (1 << 64) - 1


def points(n):
    # The Rust benchmark's LCG, drawn serially (not timed).
    s = 12345
    out = np.empty(3 * n)
    a, c = 6364136223846793005, 1442695040888963407
    for i in range(3 * n):
        s = (s * a + c) & MASK
        out[i] = (s >> 11) / float(1 << 53)
    return out.reshape(n, 3)


for n in [int(a) for a in sys.argv[1:]] or [100_000]:
    p = points(n)
    t = time.perf_counter()
    d = Delaunay(p)
    s = time.perf_counter() - t
    print(f"{n} points: {len(d.simplices)} tetrahedra, {len(d.convex_hull)} hull faces in {s:.3f} s = {n / s:.0f} points/s (scipy {__import__('scipy').__version__}, Qhull)")
