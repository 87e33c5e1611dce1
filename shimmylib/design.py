"""Design answers for a gear (issue 9): how large a disturbance is safe, and which damping,
friction or freeplay keeps the gear free of divergent shimmy up to a speed.

Definitions
-----------
* The **largest safe disturbance** at a speed is the peak theta of the smallest unstable
  limit cycle there: it bounds the basin of the state of rest (or of the small stable
  cycle); a disturbance beyond it grows (Sec. IV, the cases gamma_R > 0). With no unstable
  cycle it is ``inf`` below V0 (every disturbance settles) and ``0`` above V0 (the gear is
  divergent: every disturbance grows).
* The gear has **divergent shimmy** at V when no cycle bounds the growth of any disturbance.
  Above V0 this holds beyond the fold of cycles (the turning point where the stable and the
  unstable cycles meet, Figs. 3-5), or from V0 on when there is no fold (below the end of
  the fold curve, C_cf / (k_theta theta_fp) < r*). The **speed of divergence** V_div(p) is
  the fold speed, else V0(p).
* A **design limit** for a parameter p and a maximum speed V_max is the value p_b with
  V_div(p_b) = V_max: the least torsional damping, the least friction or the most freeplay
  (whichever side V_div > V_max lies on) with no divergent shimmy up to V_max.
* **Any other named parameter** (:meth:`~shimmylib.system.ShimmySystem.with_parameter`: a
  gear field, or ``<entry>.<field>`` of a term, e.g. ``damper.coefficient`` of an orifice
  damper) is searched through one-parameter branches (:func:`branch_divergence_speed`):
  V_div(p) is the speed of the first fold met by the stable cycle of V0(p) followed up in
  speed, ``inf`` when the branch has no fold. A term that grows with amplitude (the
  quadratic damper, c theta_dot |theta_dot|) bounds every motion, so past that fold the gear
  does not diverge but jumps to a larger damper-limited cycle; the limit is then the least
  value with no fold (no jump) up to V_max, which may be the cusp where the branch's two
  folds meet (V_div jumps there from a fold speed to ``inf``: the search brackets the jump).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .errors import ShimmyInputError
from .maps.curves import PARAMETER_KINDS, linear_shimmy_speed, with_parameter
from .units import DIMENSIONS

__all__ = [
    "SafeDisturbance",
    "DesignLimit",
    "largest_safe_disturbance",
    "divergence_speed",
    "design_limit",
    "design_answers",
    "DESIGN_PARAMETERS",
    "branch_divergence_speed",
]

#: The limits of ``shimmy design``: parameter -> (unit of the answer, default search range as
#: factors of the gear's value, the value used when the gear has none, SI).
DESIGN_PARAMETERS = {
    "torsional_damping": ("lbf*in*s/rad", (0.2, 5.0), None),
    "coulomb_friction": ("lbf*in", (0.05, 20.0), 11.298482902761),  # 100 lbf*in
    "freeplay": ("rad", (0.05, 20.0), 1e-4),
}


#: Relative tolerance of a limit found from exact branches: each step is a continuation of
#: several seconds, and near a cusp the continuation resolves the fold pair to about 1e-2
#: anyway (the damper example: the same cusp bracket with 12x smaller steps).
BRANCH_LIMIT_RTOL_SHOOTING = 1e-4
#: Largest continuation step (scaled unknowns, about ln of the amplitude) on the steepest
#: stretch of an exact branch without a fold, looked at again for a close pair of folds.
CUSP_STEP = 0.01


@dataclass(frozen=True)
class SafeDisturbance:
    """The largest safe disturbance at one speed.

    Attributes
    ----------
    speed : float
        m/s.
    amplitude : float
        Peak theta of the smallest unstable cycle, rad (``inf``: every disturbance settles;
        ``0``: divergent).
    method : str
    cycles : tuple of LimitCycle
    """

    speed: float
    amplitude: float
    method: str
    cycles: tuple = ()


@dataclass(frozen=True)
class DesignLimit:
    """The value of a parameter at which the divergence speed equals a maximum speed.

    Attributes
    ----------
    parameter : str
    bound : str
        ``"minimum"`` (safe at larger values) or ``"maximum"`` (safe at smaller values);
        ``"none"`` if the range holds no such value (see ``note``).
    value : float
        SI (nan with ``bound="none"``).
    max_speed : float
        m/s.
    method : str
    note : str
    """

    parameter: str
    bound: str
    value: float
    max_speed: float
    method: str
    note: str = ""
    si_unit: str = ""

    def as_dict(self, unit=None):
        from .units import Q_

        si = self.si_unit or DIMENSIONS[PARAMETER_KINDS[self.parameter]][0]
        unit = unit or (_pretty(si) if self.si_unit else si)
        v = float(Q_(self.value, si).to(unit).magnitude) if math.isfinite(self.value) else None
        return {"parameter": self.parameter, "bound": self.bound, "value": v, "unit": unit,
                "method": self.method, "note": self.note}


def largest_safe_disturbance(model, speed, method="perturbation"):
    """The largest safe disturbance (peak theta, rad) at ``speed`` (m/s) by ``method``.

    Returns
    -------
    SafeDisturbance
    """
    from . import api

    cycles = tuple(api.limit_cycles(model, speed, method=method))
    unstable = [c.amplitude for c in cycles if not c.stable]
    if unstable:
        amp = min(unstable)
    else:
        amp = math.inf if speed < linear_shimmy_speed(model).speed else 0.0
    return SafeDisturbance(speed=float(speed), amplitude=float(amp), method=method, cycles=cycles)


def _v0_at(model, name, p, speed=None):
    """V0 at p; with no destabilizing critical speed, inf if the linear gear is stable at
    ``speed`` (stable at every speed scanned) and 0 if not (unstable at every speed)."""
    from .linear import eigenvalues
    from .maps.hopf import critical_near

    mp = with_parameter(model, name, p)
    if name in ("coulomb_friction", "freeplay"):
        return _base_critical(model).speed  # the linear gear does not change
    try:
        base = _base_critical(model)
        near = critical_near(mp, base.speed, base.omega)  # Newton from the gear's V0: cheap
        if near is not None and near.crossing == "destabilizing":
            return near.speed
        return linear_shimmy_speed(mp).speed
    except ShimmyInputError:
        probe = speed if speed is not None else 1.0
        return math.inf if np.all(eigenvalues(mp, probe).real < 0) else 0.0


def divergence_speed(model, name, p, curves, method, speed_probe=None):
    """V_div at parameter p (SI): the highest fold speed of ``curves`` at p, refined, else V0(p).

    ``curves`` are fold curves of ``method`` in ``name`` (:func:`shimmylib.maps.stability_map`),
    read at the bracketing points and refined at p exactly. Where p has no fold but an
    unstable cycle still exists at ``speed_probe`` (m/s; the exact gear past the cusp where
    its two folds meet, C_cf / (k_theta theta_fp) > 0.63 for Appendix B), the gear is not
    divergent there: ``inf``.
    """
    from .maps import exact, perturbation

    refine = perturbation.fold_at if method == "perturbation" else exact.fold_at
    best = None
    for c in curves:
        for a, b in zip(c.points[:-1], c.points[1:]):
            if min(a.value, b.value) <= p <= max(a.value, b.value):
                near = a if abs(a.value - p) <= abs(b.value - p) else b
                q = near if near.value == p else refine(model, name, p, near)
                if q is not None and (best is None or q.speed > best.speed):
                    best = q
    v0 = _v0_at(model, name, p, speed_probe)
    if best is not None:
        return max(best.speed, v0)
    if speed_probe is None or v0 >= speed_probe or v0 == 0.0:
        return v0
    return math.inf if _bounded_at(model, name, p, speed_probe, method) else v0


@lru_cache(maxsize=64)
def _base_critical(model):
    return linear_shimmy_speed(model)


def _bounded_at(model, name, p, speed, method, samples=300):
    """Whether an unstable cycle bounds the growth of small disturbances at ``speed`` (not divergent).

    Perturbation: an unstable crossing of the level ``speed`` by the branch V_b(A) (Eq. 39 solved
    for V, sampled as in :func:`shimmylib.maps.region_map`); shooting: an unstable cycle among
    :func:`shimmylib.orbits.limit_cycles`.
    """
    from . import api
    from .maps.hopf import critical_near
    from .multiple_scales import multiple_scales

    mp = with_parameter(model, name, p)
    if not (mp.nonlinear.has_friction or mp.nonlinear.has_freeplay):
        return False
    try:
        if method != "perturbation":
            return any(not c.stable for c in api.limit_cycles(mp, speed, method=method))
        base = _base_critical(model)
        crit = critical_near(mp, base.speed, base.omega)
        if crit is None or crit.crossing != "destabilizing":
            crit = linear_shimmy_speed(mp)
        ms = multiple_scales(mp, critical=crit)
    except ShimmyInputError:
        return False
    kinks = ms.kink_amplitudes()
    hi = 0.5
    grid = (kinks[-1] * (1 + np.geomspace(1e-9, hi / kinks[-1] - 1, samples)) if kinks and kinks[-1] < hi
            else np.geomspace(1e-9, hi, samples))
    d = np.array([ms.branch_speed(a) for a in grid]) - speed
    slope_sign = -np.sign(ms.beta_per_speed.real)  # dG/dA = -beta'_R A dV_b/dA at a root
    cross = np.nonzero(d[:-1] * d[1:] < 0)[0]
    return any(slope_sign * (d[k + 1] - d[k]) < 0 for k in cross)


def _first_fold_perturbation(system, v_start):
    """Speed of the first turning point of the perturbation branch V_b(A) (Eq. 39 solved for V)
    met by the smallest stable cycle at ``v_start`` followed toward higher speed; inf if none."""
    from .multiple_scales import multiple_scales

    ms = multiple_scales(system)
    stable = [c for c in ms.limit_cycles(v_start) if c.stable]
    if not stable:
        return v_start  # no stable cycle above V0: every disturbance grows from V0 on
    a0 = stable[0].amplitude / 2  # A of Eq. (39); the cycle's peak is 2A
    h = 1e-7 * a0
    up = ms.branch_speed(a0 + h) > ms.branch_speed(a0 - h)  # the side of A on which V rises
    turning = ms.branch(1e-3 * v_start, 1e3 * v_start).turning_points
    ahead = sorted((t for t in turning if (t.amplitude / 2 > a0) == up), key=lambda t: abs(t.amplitude / 2 - a0))
    return ahead[0].speed if ahead else math.inf


def _first_fold_shooting(system, v_start, max_speed):
    """Speed of the first fold of the exact branch of the smallest stable cycle at ``v_start``,
    continued toward ``max_speed`` (:func:`shimmylib.exact.continue_branch`); inf if none."""
    from .exact import continuation, periodic_orbit
    from .exact import limit_cycles as exact_cycles
    from .exact.simulation import ConvergenceError
    from .multiple_scales import limit_cycles as perturbation_cycles

    def start_at(v):
        try:
            guess = [c for c in perturbation_cycles(system, v) if c.stable]
            lc = periodic_orbit(system, v, guess[0]) if guess else None
        except (ConvergenceError, ShimmyInputError):
            lc = None
        if lc is None or not lc.stable:
            stable = [c for c in exact_cycles(system, v) if c.stable]
            lc = stable[0] if stable else None
        return lc

    start = start_at(v_start)
    if start is None:
        return v_start  # no stable cycle above V0: every disturbance grows from V0 on
    # a start cycle that grazes the band (a large damper pulls it there) cannot be continued:
    # start a little higher (up to 10 % above V0, said in the message if that fails too)
    for k in range(6):
        v = v_start * (1 + 0.02 * k)
        if k:
            start = start_at(v)
            if start is None:
                continue
        try:
            b = continuation.continue_branch(system, v, max_speed, start=start)
            break
        except ShimmyInputError:
            continue
    else:
        raise ConvergenceError(f"design: the exact branch of the stable cycle cannot be continued from "
                               f"V = {v_start:g} to {1.1 * v_start:g} m/s")
    if b.turning_points:
        return b.turning_points[0].speed
    if b.end_reason.startswith(continuation.END_RANGE):
        # near a cusp the two folds are closer than a step: follow the steepest stretch again
        # with small steps (a pair of folds 2 % apart in amplitude is then seen)
        pts = b.points
        rise = [(math.log(q.amplitude / p.amplitude) / (q.speed - p.speed), i)
                for i, (p, q) in enumerate(zip(pts[:-1], pts[1:])) if q.speed > p.speed]
        if rise:
            i = max(rise)[1]
            a, z = pts[max(i - 1, 0)], pts[min(i + 2, len(pts) - 1)]
            fine = continuation.continue_branch(system, a.speed, z.speed, start=a, ds=CUSP_STEP / 2, ds_max=CUSP_STEP)
            if fine.turning_points:
                return fine.turning_points[0].speed
        return math.inf
    if b.end_reason.startswith(continuation.END_AMPLITUDE_UNBOUNDED):
        return b.points[-1].speed
    raise ConvergenceError(f"design: the exact branch from V = {v_start:g} m/s ends before the maximum speed "
                           f"without a fold ({b.end_reason})")


def branch_divergence_speed(model, name, p, max_speed, method="perturbation"):
    """V_div at parameter value p (SI) from the one-parameter branch of the gear at p.

    The stable cycle at V0(p) (the smallest) is followed up in speed: by the perturbation
    branch V_b(A) of Eq. (39) (its turning points located by Brent's method), or by
    pseudo-arclength continuation of the exact cycles (shooting). V_div is the speed of the
    first fold met; ``inf`` when the branch has none (up to ``max_speed`` for shooting); V0(p)
    when there is no stable cycle at V0(p) (every disturbance grows from V0 on).

    Parameters
    ----------
    model : ShimmySystem or ShimmyModel
    name : str
        Any name of :meth:`ShimmySystem.with_parameter` (``damper.coefficient``, ...).
    p : float
        SI.
    max_speed : float
        m/s; a gear with V0(p) above it, or with no destabilizing critical speed, gives ``inf``.
    method : {"perturbation", "shooting"}

    Returns
    -------
    float
        m/s.
    """
    from .system.system import as_system

    system = as_system(model).with_parameter(name, float(p))
    try:
        v_start = linear_shimmy_speed(system).speed
    except ShimmyInputError:
        return math.inf  # no destabilizing critical speed: the state of rest holds
    if v_start >= max_speed:
        return math.inf
    if method == "perturbation":
        return _first_fold_perturbation(system, v_start)
    return _first_fold_shooting(system, v_start, max_speed)


def _first_sign_change(grid, vals):
    """The first interval of ``grid`` where D = V_div - V_max changes sign, as ``(a, b, D(a), D(b),
    bound)`` (``bound`` "minimum" where D rises with the parameter, else "maximum"); where it never
    does, the note that says which side of the maximum speed the whole range is on."""
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if fa == 0 or fa * fb < 0:
            return a, b, fa, fb, ("minimum" if fb > fa else "maximum")
    if all(v > 0 for v in vals):
        return "no divergent shimmy up to the maximum speed anywhere in the range"
    return "divergent shimmy below the maximum speed everywhere in the range"


def _branch_design_limit(model, name, max_speed, lo, hi, method, tol):
    """:func:`design_limit` for any named parameter: V_div of :func:`branch_divergence_speed`,
    bracketed on a geometric grid and refined by Brent's method in log p."""
    from .system.system import as_system

    system = as_system(model)
    si_unit = system.parameter_unit(name)
    if method != "perturbation":
        tol = max(tol, BRANCH_LIMIT_RTOL_SHOOTING)
    if not lo > 0:
        raise ShimmyInputError(f"{name}: the range searched starts at {lo!r}; expected values above 0")

    def D(p):
        return min(branch_divergence_speed(system, name, p, max_speed, method), 10 * max_speed) - max_speed

    grid = np.geomspace(lo, hi, 5)
    found = _first_sign_change(grid, [D(p) for p in grid])
    if isinstance(found, str):
        return DesignLimit(name, "none", float("nan"), float(max_speed), method, found, si_unit)
    a, b, fa, fb, bound = found
    from scipy.optimize import brentq

    # Brent's method in log p: bisection where the secant does not help, so it also closes on a
    # jump of V_div (the cusp where the fold disappears) as on a root of a continuous D
    z = brentq(lambda z: D(math.exp(z)), math.log(a), math.log(b), xtol=tol, rtol=4 * np.finfo(float).eps,
               maxiter=200)
    return DesignLimit(name, bound, float(math.exp(z)), float(max_speed), method,
                       "the first fold of the branch from V0 is at the maximum speed, or the branch loses its "
                       f"fold (a cusp) here (to {tol:.0e} relative)", si_unit)


def design_limit(model, name, max_speed, value_from, value_to, method="perturbation", *, curves=None, tol=1e-10):
    """The value of ``name`` at which the divergence speed equals ``max_speed`` (module docstring).

    Parameters
    ----------
    model : ShimmyModel
    name : str
        ``torsional_damping``, ``coulomb_friction``, ``freeplay`` or any named parameter.
    max_speed : float
        m/s.
    value_from, value_to : float
        The range searched, SI.
    method : {"perturbation", "shooting"}
    curves : list of MapCurve, optional
        Fold curves already computed for this range (default: computed here).

    Returns
    -------
    DesignLimit
    """
    from .maps import stability_map

    lo, hi = sorted((float(value_from), float(value_to)))
    if name not in PARAMETER_KINDS:  # a name the maps do not vary: one-parameter branches
        return _branch_design_limit(model, name, max_speed, lo, hi, method, tol)
    if curves is None:
        curves = [c for c in stability_map(model, name, lo, hi, method).curves if c.kind == "fold"]

    def D(p):
        return min(divergence_speed(model, name, p, curves, method, speed_probe=max_speed), 10 * max_speed) - max_speed

    on_curves = sorted({q.value for c in curves for q in c.points if lo <= q.value <= hi})
    grid = sorted({lo, hi, *on_curves[:: max(len(on_curves) // 16, 1)], *np.linspace(lo, hi, 9).tolist()})
    found = _first_sign_change(grid, [D(p) for p in grid])
    if isinstance(found, str):
        return DesignLimit(name, "none", float("nan"), float(max_speed), method, found)
    a, b, fa, fb, bound = found
    # Illinois iteration on D(p) = 0 in [a, b]
    side = 0
    for _ in range(60):
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        fc = D(c)
        if fc == 0 or abs(b - a) <= tol * max(abs(c), 1e-300):
            break
        if fc * fb < 0:
            a, fa = b, fb
            side = 0
        else:
            fa = fa / 2 if side == -1 else fa
            side = -1
        b, fb = c, fc
    return DesignLimit(name, bound, float(c), float(max_speed), method,
                       "here the divergence speed (the fold of cycles, or V0) equals the maximum speed")


def parameter_si(model, name, value):
    """The SI float of a value (float, pint string or Quantity) of any named parameter of ``model``
    (:func:`shimmylib.maps.curves.parameter_to_si`)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    from .maps import parameter_to_si

    return parameter_to_si(name, value, model)


def _pretty(unit):
    """A unit string as pint writes it briefly (``N*m*s**2/rad**2``)."""
    from .units import Q_

    return format(Q_(1.0, unit).units, "~C")


def design_answers(model, speed=None, max_speed=None, method="perturbation", *, vary=None, value_from=None,
                   value_to=None, unit=None):
    """The answers of ``shimmy design`` as a JSON-ready dict.

    Parameters
    ----------
    model : ShimmyModel
    speed : float, optional
        m/s: give the largest safe disturbance there.
    max_speed : float, optional
        m/s: give the least torsional damping, the least friction and the most freeplay
        with no divergent shimmy up to this speed, each searched over
        :data:`DESIGN_PARAMETERS` factors of the gear's value (the others held).
    method : {"perturbation", "shooting"}
    vary : str, optional
        Only this parameter's limit, searched from ``value_from`` to ``value_to`` (SI floats
        or quantities; ``unit`` of the answer, default that of ``value_from`` or SI): any name
        of :meth:`ShimmySystem.with_parameter`, e.g. ``damper.coefficient``.

    Returns
    -------
    dict
        ``{"method", "speed_ratio", "largest_safe_disturbance_rad", "safe_disturbance",
        "max_speed_ratio", "limits": [{"parameter", "bound", "value", "unit", "method", "note"}]}``;
        ``largest_safe_disturbance_rad`` is null when every disturbance settles.
    """
    from .maps.curves import parameter_value

    v0 = linear_shimmy_speed(model).speed
    out = {"method": method, "speed_ratio": None, "largest_safe_disturbance_rad": None, "safe_disturbance": None,
           "max_speed_ratio": None, "limits": []}
    if speed is not None:
        s = largest_safe_disturbance(model, speed, method)
        out["speed_ratio"] = speed / v0
        if math.isinf(s.amplitude):
            out["safe_disturbance"] = "every disturbance settles (no unstable cycle)"
        elif s.amplitude == 0.0:
            out["safe_disturbance"] = "divergent: every disturbance grows"
            out["largest_safe_disturbance_rad"] = 0.0
        else:
            out["safe_disturbance"] = "bounded by the unstable limit cycle"
            out["largest_safe_disturbance_rad"] = s.amplitude
    if max_speed is not None and vary is not None:
        out["max_speed_ratio"] = max_speed / v0
        if value_from is None or value_to is None:
            raise ShimmyInputError(f"vary: {vary} needs the range searched (from and to)")
        lo, hi = parameter_si(model, vary, value_from), parameter_si(model, vary, value_to)
        d = design_limit(model, vary, max_speed, lo, hi, method)
        out["limits"].append(d.as_dict(unit))
    elif max_speed is not None:
        out["max_speed_ratio"] = max_speed / v0
        for name, (unit, (f_lo, f_hi), fallback) in DESIGN_PARAMETERS.items():
            base = parameter_value(model, name) or fallback
            m = model if parameter_value(model, name) else with_parameter(model, name, base)
            d = design_limit(m, name, max_speed, f_lo * base, f_hi * base, method)
            out["limits"].append(d.as_dict(unit))
    return out
