"""Every tolerance of the exact numerics, in one place, with what it is for."""

import numpy as np

__all__ = ["EPS", "REGION_TOL", "SIDE_TOL", "ROOT_NOISE", "PARALLEL_TOL", "CONSTANT_TOL", "DEFECTIVE_COND",
           "SINGULAR_COND", "SAMPLE_FRACTION", "SAMPLES_PER_CHUNK", "NEWTON_TOL", "STALL_TOL", "BRANCH_TOL", "BRANCH_TOL_SMOOTH_MAX",
           "SAME_CYCLE_RTOL", "SYMMETRIC_RTOL", "SMOOTH_RTOL", "SMOOTH_ATOL", "CYCLE_RTOL_EXACT", "CYCLE_RTOL_PAPER", "ROUNDING_NOISE",
           "BAND_EDGE_RTOL", "ARC_MIN", "KINK_SIDE", "KINK_GRID_START", "ROOT_XTOL", "ROOT_RTOL",
           "EXTREMUM_XTOL", "TURNING_XTOL", "SAME_ROOT_RTOL", "SLOPE_STEP", "FLAT_NOISE"]

EPS = float(np.finfo(float).eps)
#: A state within this many ulps (times the band half width) of a freeplay edge is on it.
REGION_TOL = 8 * EPS
#: A switching function within this many ulps of its scale is on its surface (side from the motion).
SIDE_TOL = 64 * EPS
#: The root finder stops when |g| is below this many ulps of the size of its terms.
ROOT_NOISE = 4 * EPS
#: Two surface rows are parallel (one the derivative of the other) to this relative tolerance.
PARALLEL_TOL = 1e-12
#: A switching function whose rate is below this (relative) is constant in the mode.
CONSTANT_TOL = 1e-13
#: Eigenvector matrices worse conditioned than this: the mode is propagated by expm.
DEFECTIVE_COND = 1e10
#: Mode matrices worse conditioned than this: the particular solution comes from the augmented system.
SINGULAR_COND = 1e12
#: Event bracketing step: this over the largest |eigenvalue| (about 1/16 of the fastest period).
SAMPLE_FRACTION = 0.4
#: Samples per bracketing chunk.
SAMPLES_PER_CHUNK = 24
#: Relative residual of the shooting problem.
NEWTON_TOL = 1e-12
#: Newton may stall at rounding level short of NEWTON_TOL on an ill-conditioned cycle (near a
#: grazing); a residual below this is accepted (and reported).
STALL_TOL = 1e-10
#: Corrector tolerance of the continuation.
BRANCH_TOL = 1e-11
#: The most the corrector allows for a smooth (DOP853) flow's own accuracy (its steps times its
#: tolerances): the numbers are held to 1e-9; a flow less accurate than that fails the corrector.
BRANCH_TOL_SMOOTH_MAX = 1e-9
#: Cycles closer than this (relative, amplitude and frequency) are the same.
SAME_CYCLE_RTOL = 1e-6
#: A start cycle whose half-period residual is below this is symmetric.
SYMMETRIC_RTOL = 1e-6
#: Default convergence tolerance of long integration, exact and paper methods.
CYCLE_RTOL_EXACT = 1e-11
CYCLE_RTOL_PAPER = 1e-3
#: DOP853 tolerances of the smooth flow (relative; absolute per unit of the state's size).
SMOOTH_RTOL = 1e-11
SMOOTH_ATOL = 1e-13
#: Successive differences below this many ulps pass as rounding noise.
ROUNDING_NOISE = 100 * EPS
#: A perturbation / harmonic-balance root whose peak lies within this (relative) of a freeplay band
#: edge is the band-edge stop, not a limit cycle (the gated friction switches on at the edge and
#: holds the gear there: :meth:`shimmylib.multiple_scales.MultipleScales.band_edge_stops`).
BAND_EDGE_RTOL = 1e-6

# ---- the frequency-domain methods (multiple scales, harmonic balance) --------------------------
#: Quadrature arcs (rad of the phase psi) shorter than this between switching angles are dropped.
ARC_MIN = 1e-15
#: A kink amplitude k gets grid points at k (1 -+ KINK_SIDE) on both sides.
KINK_SIDE = 1e-12
#: Above the largest kink the amplitude grid is k (1 + geomspace(KINK_GRID_START, ...)).
KINK_GRID_START = 1e-9
#: Brent's method on an amplitude bracket [a, b]: xtol = ROOT_XTOL a, rtol = ROOT_RTOL.
ROOT_XTOL = 1e-15
ROOT_RTOL = 1e-14
#: Bounded minimisation for an extremum hiding two roots (xatol relative to the grid point).
EXTREMUM_XTOL = 1e-14
#: Bounded minimisation for a turning point of a branch V(A) (xatol relative to the grid point).
TURNING_XTOL = 1e-13
#: Roots closer than this (relative) are the same root.
SAME_ROOT_RTOL = 1e-10
#: Relative step of the central difference of a growth function's slope (stability).
SLOPE_STEP = 1e-6
#: Values below this fraction of the largest on the grid are rounding noise (a flat function).
FLAT_NOISE = 1e-13
