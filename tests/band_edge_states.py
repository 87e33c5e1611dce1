"""A state of the Appendix A gear near a freeplay band edge, for the tests of the exact flow's
initial mode (tests/test_kernel_newton.py, tests/test_perf_lean.py)."""

import numpy as np


def state_near_band_edge(flow, edge, ulps, tol_mult, rate, y):
    """(theta_dot, theta, y) with theta at ``edge`` half widths (the band edge at +-1, its middle at 0),
    ``tol_mult`` region tolerances off it, then ``ulps`` floats further (signed)."""
    h = max([flow.terms[j].half_width for j in flow.freeplay] + [1e-4])
    tol = flow.region_tol(flow.freeplay[0]) if flow.freeplay else 1e-12
    x = edge * h + tol_mult * tol * (1.0 if ulps >= 0 else -1.0)
    for _ in range(abs(ulps)):
        x = np.nextafter(x, np.inf if ulps > 0 else -np.inf)
    return np.array([rate, x, y])
