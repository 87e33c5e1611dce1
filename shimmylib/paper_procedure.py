"""The paper's numerical procedure, as far as its text allows, to explain its numbers.

Sec. V: “The perturbation solutions are compared with ones obtained by numerical
integration using a variable-step Runge-Kutta algorithm and a time step Δt = 1.0 × 10^-5 s.”
The paper says no more about how its integration found a cycle. Our reading (an
interpretation, not the paper's words): a run of a numerical integration settles on a stable
cycle, or grows, or decays, so an unstable cycle's amplitude can only be bracketed by runs
released on either side of it, the amplitude between growth and decay being taken as the
cycle's. The text does not say from which state a run is released; the natural choice, and
the one tested here, is the gear at rest at theta = a0 with an undeflected tyre,
q0 = (0, a0, 0). The paper-style integrator here is a fixed-step RK4 with dt = 1e-5 s: our
interpretation of "a variable-step Runge-Kutta algorithm and a time step", which names both.

That release amplitude is *not* the peak theta of the unstable cycle: the state (0, a0, 0)
is not on the cycle (its tyre deflection y is not zero there), so the threshold a0* is where
the line {theta_dot = 0, y = 0} crosses the cycle's stable manifold. :func:`trial_amplitude`
computes a0*; :mod:`shimmylib.claims` and notebook 02 compare it with the paper's Fig. 1.
"""

import numpy as np

from .errors import ShimmyInputError
from .integration import simulate
from .linear import eigenvalues
from .model import ANGLE

__all__ = ["release_grows", "trial_amplitude", "trial_horizon"]


def trial_horizon(model, speed, growth_periods=8.0, minimum=2.0, maximum=40.0):
    """A run long enough to tell growth from decay: ``growth_periods`` e-folding times of the
    linear shimmy mode at ``speed`` (s), clipped to [minimum, maximum]."""
    lam = eigenvalues(model, speed)
    rate = abs(lam[lam.imag > 0].real).min() if np.any(lam.imag > 0) else 1.0
    return float(np.clip(growth_periods / max(rate, 1e-12), minimum, maximum))


def release_grows(model, speed, amplitude, horizon, method="exact"):
    """Does the motion released at rest from theta = ``amplitude`` (q0 = (0, a0, 0)) grow?

    The last peak of |theta| within ``horizon`` seconds is compared with the second one (the
    first is the release itself); a gear that comes to rest has decayed.

    Parameters
    ----------
    model : ShimmyModel
    speed : float
        m/s.
    amplitude : float
        a0, rad.
    horizon : float
        s.
    method : {"exact", "paper"}
        The integrator (:func:`shimmylib.integration.simulate`): event-driven exact, or the
        paper-style fixed-step RK4 with dt = 1e-5 s (our interpretation of the paper's integrator).
    """
    q0 = np.array([0.0, float(amplitude), 0.0])
    if method == "exact":
        tr = simulate(model, speed, q0, horizon, stop_on=("rest",))
        if tr.at_rest:
            return False
        _, peaks = tr.peaks()
    else:
        tr = simulate(model, speed, q0, horizon, method="paper")
        th = tr.states[:, ANGLE]
        i = np.flatnonzero((np.abs(th[1:-1]) >= np.abs(th[:-2])) & (np.abs(th[1:-1]) > np.abs(th[2:]))) + 1
        peaks = th[i]
    peaks = np.abs(peaks)
    if len(peaks) < 3:
        return bool(len(peaks) and peaks[-1] > amplitude)
    return bool(peaks[-1] > peaks[1])


def trial_amplitude(model, speed, bracket, *, rtol=1e-4, horizon=None, method="exact"):
    """The amplitude at which a run released from rest neither grows nor decays (Sec. V).

    Bisection (geometric) on :func:`release_grows` within ``bracket``, to ``rtol``.

    Parameters
    ----------
    model : ShimmyModel
    speed : float
        m/s.
    bracket : (float, float)
        Release amplitudes (rad), the lower one decaying and the upper one growing.
    rtol : float
        Relative width of the final bracket.
    horizon : float, optional
        Length of each run, s (default :func:`trial_horizon`).
    method : {"exact", "paper"}

    Returns
    -------
    float
        a0*, rad: the threshold release amplitude, the paper's "numerical integration"
        amplitude of an unstable cycle if it was found this way.

    Raises
    ------
    ShimmyInputError
        If the bracket does not straddle the threshold.
    """
    lo, hi = map(float, bracket)
    if not 0 < lo < hi:
        raise ShimmyInputError(f"bracket: got {bracket!r}; expected 0 < low < high (rad)")
    horizon = trial_horizon(model, speed) if horizon is None else float(horizon)
    if release_grows(model, speed, lo, horizon, method) or not release_grows(model, speed, hi, horizon, method):
        raise ShimmyInputError(
            f"bracket: release amplitudes {lo:g} and {hi:g} rad do not straddle a growth threshold at V = {speed:g} m/s"
        )
    while hi / lo - 1 > rtol:
        mid = np.sqrt(lo * hi)
        if release_grows(model, speed, mid, horizon, method):
            hi = mid
        else:
            lo = mid
    return float(np.sqrt(lo * hi))
