"""The plant's operations on NumPy arrays: ``sim.plant.assemble`` evaluated in plain Python (the baseline
the benchmarks compare the compiled simulation with)."""

from __future__ import annotations

import numpy as np


class NumpyOps:
    """The operations of ``sim.plant.CasadiOps`` on NumPy arrays."""

    const = staticmethod(lambda v: np.asarray(v, float))
    mtimes, cross, dot, sqrt = (staticmethod(f) for f in (np.dot, np.cross, np.dot, np.sqrt))
    vcat = staticmethod(lambda *a: np.concatenate([np.atleast_1d(np.asarray(v, float)).ravel() for v in a]))
    rows = staticmethod(lambda *r: np.array([[float(np.squeeze(e)) for e in x] for x in r]))
