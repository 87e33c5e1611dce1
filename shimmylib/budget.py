"""Bounded work for every input: the budgets each analysis works within, checked up front.

Every command answers, or stops with a one-line error naming the budget it would exceed,
within the budgets below; none of them depends on the input being "reasonable".

Budgets
-------
``MAX_STEPS_PER_PERIOD`` (exact flow: shooting, continuation, long integration)
    The exact piecewise-affine flow brackets its events on a sampling grid of step
    ``0.4 / |lambda|_max`` (the fastest eigenvalue of the linear modes), so one shimmy
    period ``2 pi / omega`` costs ``2 pi |lambda|_max / (0.4 omega)`` samples. With the
    stretched-string tyre ``|lambda|_max`` grows as ``V / lambda`` (the tyre's relaxation
    rate) while ``omega`` stays near the shimmy frequency, so the cost per period grows
    with speed: for Appendix B it is 16 samples at V/V0 = 1, 2.2e4 at V/V0 = 1e4 (a
    shooting solve of about 4 s) and 2.2e9 at V/V0 = 1e9 (hours). Speeds whose cost per
    period exceeds the budget are refused for the exact methods with a one-line error
    (the perturbation method, whose cost does not depend on speed, still answers).
``Newton iterations``
    :func:`shimmylib.orbits.periodic_orbit` stops after ``max_iter`` (40) iterations.
``Simulated time`` (``MAX_INTEGRATION_STEPS``)
    :func:`shimmylib.integration.stable_limit_cycle` stops after ``max_periods`` (4000)
    periods with a one-line error; a speed at which those periods would cost more than
    ``MAX_INTEGRATION_STEPS`` sampling steps is refused up front (shooting still answers).
``Events``
    A propagation stops after ``max_events`` switchings.
``MAX_SMOOTH_STEPS`` (a gear with an orifice damper: its DOP853 flow)
    One segment of the damper's flow (between two switchings, at most half a period of the
    output angle) stops after this many DOP853 steps, accepted or rejected, with a one-line
    error. Its compiled loop does not return to Python while it runs, so the time limit
    below cannot stop it; the paper's gear with the damper takes at most 66 steps a segment
    (the damper tests).
``time_limit`` (the command line's ``--time-limit``)
    A wall-clock budget for the whole command (default :data:`DEFAULT_TIME_LIMIT`), the
    last guard: the command stops with one line saying so.

Speeds beyond the gear's second (stabilizing) critical speed are analysed, not refused:
:func:`speed_notes` says that the linear gear is stable again there.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ShimmyInputError

__all__ = [
    "MAX_STEPS_PER_PERIOD",
    "MAX_INTEGRATION_STEPS",
    "INTEGRATION_PERIODS",
    "MAX_SMOOTH_STEPS",
    "DEFAULT_TIME_LIMIT",
    "BudgetExceeded",
    "exact_steps_per_period",
    "check_exact",
    "speed_notes",
]

#: Sampling steps of the exact flow per shimmy period (see the module docstring).
MAX_STEPS_PER_PERIOD = 2.5e4

#: Sampling steps of one long integration to a stable cycle (``max_periods`` periods at most).
MAX_INTEGRATION_STEPS = 2e6

#: Periods a long integration may run (:func:`shimmylib.integration.stable_limit_cycle`).
INTEGRATION_PERIODS = 4000

#: DOP853 steps (accepted and rejected) of one segment of a damper's flow (a second or two).
MAX_SMOOTH_STEPS = 1_000_000

#: Wall-clock budget of one command line call, s.
DEFAULT_TIME_LIMIT = 600.0

#: Sampling step of the exact flow's event bracketing, times |lambda|_max (the flow's own constant).
from .exact.tolerances import SAMPLE_FRACTION as _SAMPLES_PER_RATE  # noqa: E402


class BudgetExceeded(ShimmyInputError):
    """The input asks for more work than the stated budget of the method (one line)."""


def _rates(model, speed):
    """|lambda|_max over the flow's linear modes (every pattern of engaged freeplay springs, as
    the exact flow builds them) and the lowest oscillatory omega among them, 1/s."""
    from itertools import product

    from .system import FreeplaySpring, as_system

    system = as_system(model)
    M = system.mass_matrix()
    K = system.stiffness_matrix(float(speed))
    springs = [t for t in system.nonlinearities if isinstance(t, FreeplaySpring)]
    lam_max, omega = 0.0, math.inf
    for engaged in product((True, False), repeat=len(springs)):
        Kt = K
        for t, e in zip(springs, engaged):
            if e:
                Kt = Kt + t.engaged_stiffness()
        lam = np.linalg.eigvals(-np.linalg.solve(M, Kt))
        if not np.all(np.isfinite(lam)):
            return math.inf, math.nan
        lam_max = max(lam_max, float(np.abs(lam).max()))
        osc = lam[lam.imag > 1e-9]
        if len(osc):
            omega = min(omega, float(osc.imag.max()))
    return lam_max, omega


def exact_steps_per_period(model, speed):
    """Sampling steps the exact flow takes per shimmy period at ``speed`` (m/s).

    Without an oscillatory linear mode the period is taken from the fastest rate
    (one sample per ``0.4 / |lambda|_max`` over ``2 pi / |lambda|_max``).
    """
    lam_max, omega = _rates(model, speed)
    if not math.isfinite(lam_max):
        return math.inf
    if not (math.isfinite(omega) and omega > 0):
        omega = lam_max
    return 2.0 * math.pi * lam_max / (_SAMPLES_PER_RATE * omega)


def check_exact(model, speed, name="speed", v0=None, method="shooting"):
    """Refuse, with one line naming ``name``, a speed the exact flow cannot do within budget.

    Raises
    ------
    BudgetExceeded
        If :func:`exact_steps_per_period` exceeds :data:`MAX_STEPS_PER_PERIOD`.
    """
    steps = exact_steps_per_period(model, speed)
    where = f"V/V0 = {speed / v0:.6g}" if v0 else f"V = {speed:.6g} m/s"
    if method == "integration" and steps * INTEGRATION_PERIODS > MAX_INTEGRATION_STEPS and steps <= MAX_STEPS_PER_PERIOD:
        raise BudgetExceeded(
            f"{name}: at {where} a long integration may need {INTEGRATION_PERIODS} periods of {steps:.3g} sampling "
            f"steps each ({steps * INTEGRATION_PERIODS:.3g}); the budget is {MAX_INTEGRATION_STEPS:.3g} steps: "
            "use --method shooting (or perturbation), or a lower speed"
        )
    if steps <= MAX_STEPS_PER_PERIOD:
        return steps
    lam_max, omega = _rates(model, speed)
    raise BudgetExceeded(
        f"{name}: at {where} the exact flow ({method}) needs {steps:.3g} sampling steps per shimmy period "
        f"(fastest linear rate {lam_max:.3g} 1/s, the tyre's V/lambda, against omega = {omega:.4g} rad/s); "
        f"the budget is {MAX_STEPS_PER_PERIOD:.3g} steps per period: use --method perturbation, or a lower speed"
    )


def speed_notes(model, speed, v0=None):
    """Notes on the speed regime: above the second (stabilizing) critical speed, or below V0."""
    from .linear import critical_speeds

    notes = []
    try:
        crits = critical_speeds(model)
    except Exception:  # the notes are advice; the analysis itself reports its own errors
        return notes
    stab = [c for c in crits if c.crossing == "stabilizing"]
    above = [c for c in stab if speed > c.speed]
    if above:
        c = above[-1]
        ratio = f" (V/V0 = {c.speed / v0:.4g})" if v0 else ""
        notes.append(
            f"V = {speed:.6g} m/s is above the gear's stabilizing critical speed {c.speed:.6g} m/s{ratio}: "
            "the linear gear is stable again there; analysed all the same"
        )
    return notes
