"""Pseudo-arclength continuation of a branch of limit cycles in ground speed (or any named
parameter of the system, through :meth:`~shimmylib.system.ShimmySystem.with_parameter`)."""

from __future__ import annotations

import math

import numpy as np

from ..cycles import Branch, TurningPoint
from ..errors import ShimmyInputError
from ..linear import linear_shimmy_speed
from ..progress import bar
from ..system.nonlinearities import FreeplaySpring
from ..system.system import as_system
from .common import amplitude_scale, check_speed, oscillatory_eigenvector
from .flow import _structure
from .section import ShootingProblem
from .shooting import finish, grazing_margins, limit_cycles, periodic_orbit
from .simulation import ConvergenceError
from .tolerances import BRANCH_TOL, BRANCH_TOL_SMOOTH_MAX, SYMMETRIC_RTOL

__all__ = [
    "continue_branch",
    "END_RANGE",
    "END_GRAZING",
    "END_AMPLITUDE_ZERO",
    "END_AMPLITUDE_UNBOUNDED",
    "END_MAX_POINTS",
    "END_FAILED",
    "END_STICKING",
]

#: Reasons a branch ends (:attr:`shimmylib.cycles.Branch.end_reason` starts with one).
END_RANGE = "range asked for"
END_GRAZING = "grazing the freeplay band"
END_AMPLITUDE_ZERO = "amplitude to zero"
END_AMPLITUDE_UNBOUNDED = "amplitude without bound"
END_MAX_POINTS = "max_points reached"
END_FAILED = "continuation failed"
END_STICKING = "onset of sticking"


class ScaledSection:
    """The scaled unknowns of a shooting section's x (its layout: :class:`ShootingProblem`), shared
    by the branch continuation and the fold curves: z = (ln w, each other state / (w s), tau /
    tau_unit) in x's places (w: the pivot; s: a state's size relative to the pivot on a linear
    mode), the residual scaled by w * rel (rel: every state's such size).

    Parameters
    ----------
    ref : ShootingProblem
        The layout (pivot, other states, n unknowns).
    shape : numpy.ndarray
        The linear mode's magnitudes, one per state.
    tau_unit : float
        The unit of the (half) period.
    """

    def __init__(self, ref, shape, tau_unit):
        self.ip, self.rest, self.others, self.n = ref.ip, list(ref.rest), ref.others, ref.n
        #: size of each state relative to the pivot on the linear mode (a state the mode leaves at 0:
        #: the floor of ShootingProblem.scales)
        self.rel = np.maximum(shape / shape[ref.pivot], 1e-300)
        self.srest = self.rel[[self.others[p] for p in self.rest]]
        self.tau_unit = tau_unit

    def x_of(self, z):
        """x of z[:n]."""
        w = math.exp(z[self.ip])
        x = np.empty(self.n)
        x[self.ip] = w
        x[self.rest] = z[self.rest] * w * self.srest
        x[-1] = z[self.n - 1] * self.tau_unit
        return x

    def z_of(self, x, extra):
        """z: x's n scaled unknowns, then the scaled parameters ``extra``."""
        w = x[self.ip]
        z = np.empty(self.n + len(extra))
        z[self.ip] = math.log(w)
        z[self.rest] = x[self.rest] / (w * self.srest)
        z[self.n - 1] = x[-1] / self.tau_unit
        z[self.n:] = extra
        return z

    def scale(self, w):
        """The residual's scale at pivot value w."""
        return w * self.rel

    def scaled_jacobian(self, J, x, Rs, c):
        """d(R / c)/dz[:n] of dR/dx = J at x (Rs = R / c, c = scale(w))."""
        w = x[self.ip]
        dx_dz = np.zeros((self.n, self.n))
        dx_dz[self.ip, self.ip] = w
        for p_, s in zip(self.rest, self.srest):
            dx_dz[p_, self.ip] = x[p_]
            dx_dz[p_, p_] = w * s
        dx_dz[-1, -1] = self.tau_unit
        Jz = (J @ dx_dz) / c[:, None]
        Jz[:, self.ip] -= Rs  # d(1/w)/d ln w
        return Jz


class _Continuation:
    """Scaled unknowns z = (ln w, other states / (w s), tau omega0 / pi, p / p0) and residual R(z).

    ``p`` is the ground speed (``parameter=None``) or the named parameter, at the fixed speed.
    """

    #: dR/dV by the variational equations (False: the central difference, as for another parameter)
    variational = True
    #: the accuracy of the last residual (relative, as R): 0 on the exact flow (see :meth:`residual`)
    accuracy = 0.0

    def __init__(self, system, v0, omega0, shape0, p0, fd_rel=1e-7, half=True, parameter=None, speed=None):
        self.system = system
        self.half = half
        self.v0 = v0
        self.p0 = p0
        self.omega0 = omega0
        self.fd = fd_rel
        self.parameter = parameter
        self.fixed_speed = speed
        self._problems = {}
        ref = ShootingProblem(system, v0, half=half)
        #: the scaled unknowns (sizes of the states on the linear mode at V0)
        self.section = ScaledSection(ref, shape0, (1.0 if half else 2.0) * math.pi / omega0)
        self.ip, self.rest, self.others, self.n = ref.ip, ref.rest, ref.others, ref.n

    def problem(self, v):
        p = self._problems.get(v)
        if p is None:
            if len(self._problems) > 64:
                self._problems.clear()
            if self.parameter is None:
                p = ShootingProblem(self.system, v * self.p0, half=self.half)
            else:
                p = ShootingProblem(self.system.with_parameter(self.parameter, v * self.p0), self.fixed_speed,
                                    half=self.half)
            self._problems[v] = p
        return p

    def x_of(self, z):
        return self.section.x_of(z)

    def z_of(self, x, value):
        return self.section.z_of(x, (value / self.p0,))

    def rscale(self, w):
        return self.section.scale(w)

    def residual(self, z, jacobian=True):
        """R(z) (n,) and dR/dz (n, n + 1)."""
        x = self.x_of(z)
        w = x[self.ip]
        p = self.problem(z[self.n])
        variational = jacobian and self.variational and self.parameter is None and p.system.piecewise_affine
        steps = getattr(p.flow, "steps_taken", None)
        R, J, res = p.residual(x, jacobian=jacobian, speed_derivative=variational)
        # the accuracy of R: a smooth term's DOP853 flow (rtol 1e-11) holds R to about 1e-10 at best (its
        # local errors add up over the steps), not to BRANCH_TOL (the damper gear at c = 5-20
        # lbf*in*s^2/rad^2 stalled at 2e-11 to 1.4e-10 and the continuation failed at 0.90 V0);
        # the exact flow's R is exact to rounding (0)
        self.accuracy = 0.0 if steps is None else min(p.flow.accuracy(p.flow.steps_taken - steps),
                                                      BRANCH_TOL_SMOOTH_MAX)
        c = self.rscale(w)
        Rs = R / c
        if not jacobian:
            return Rs, None, res
        Jz = self.section.scaled_jacobian(J, x, Rs, c)
        if variational:  # dR/dV by the variational equations; z[n] = V / p0
            Jv = res.dq_dspeed * self.p0 / c
        else:  # another parameter, or a smooth term: central difference on two more flows
            Jv = self.dR_dp_central(z, x, c)
        return Rs, np.column_stack([Jz, Jv]), res

    def dR_dp_central(self, z, x, c):
        """dR/dz[n] by a central difference of two flows at z[n] +- h (the scaled residual)."""
        h = self.fd * max(abs(z[self.n]), 1.0)
        Rp = self.problem(z[self.n] + h).residual(x, jacobian=False)[0] / c
        Rm = self.problem(z[self.n] - h).residual(x, jacobian=False)[0] / c
        return (Rp - Rm) / (2 * h)

    def tangent(self, Jfull, t_prev=None):
        _, _, vt = np.linalg.svd(Jfull)
        t = vt[-1]
        if t_prev is not None and t @ t_prev < 0:
            t = -t
        return t / np.linalg.norm(t)

    def correct(self, z_pred, t, tol=BRANCH_TOL, max_iter=10, fixed_v=None):
        """Newton on [R(z); t.(z - z_pred)] = 0 (or on R with the parameter fixed), to |R| <= tol or to
        the accuracy of R (:attr:`accuracy`, a smooth flow's) where that is larger."""
        z = z_pred.copy()
        last = math.inf
        k_v = self.n
        for k in range(max_iter):
            R, J, res = self.residual(z)
            rn = float(np.max(np.abs(R)))
            tol_k = max(tol, self.accuracy)
            if fixed_v is None:
                F = np.append(R, t @ (z - z_pred))
                A = np.vstack([J, t])
            else:
                F = np.append(R, z[k_v] - fixed_v)
                A = np.vstack([J, np.eye(self.n + 1)[k_v]])
            if rn <= tol_k and abs(F[-1]) <= 1e-12:
                return z, J, k
            if k >= 3 and rn > 0.5 * last:
                return None, None, k
            last = rn
            try:
                dz = np.linalg.solve(A, -F)
            except np.linalg.LinAlgError:
                return None, None, k
            if np.max(np.abs(dz[:k_v])) > 0.5:
                return None, None, k
            z = z + dz
        R, J, res = self.residual(z)
        if float(np.max(np.abs(R))) <= max(tol, self.accuracy):
            return z, J, max_iter
        return None, None, max_iter

    def cycle(self, z, J=None):
        p = self.problem(z[self.n])
        x = self.x_of(z)
        R, _, _ = p.residual(x, jacobian=True)
        rn = float(np.max(np.abs(R) / p.scales(x[p.ip])))
        return finish(p, x, rn)


def continue_branch(model, speed_from, speed_to, *, start=None, max_points=400, ds=0.05, ds_min=1e-6,
                    ds_max=0.25, amplitude_max=None, amplitude_min=None, tol=BRANCH_TOL, half_period=None,
                    graze_tol=1e-4, parameter=None, speed=None, speed_range=None, progress=None):
    """Pseudo-arclength continuation of a branch of limit cycles in ground speed.

    The branch is continued in the scaled unknowns ``z = (ln w, y0/(w ys), tau omega0/pi,
    V/V0)`` of the half-period shooting problem (:mod:`shimmylib.exact.section`): a tangent
    predictor (the null vector of ``[dR/dz]``, ``dR/dV`` by the variational equations of the
    exact flow, a central difference for another parameter or a smooth term), a Newton corrector on the hyperplane normal to the tangent, and step-size
    control. Stability along the branch comes from the Floquet multipliers of each point.
    A turning point (fold) is a sign change of the speed component of the tangent; it is
    located by a secant iteration on the arclength for the zero of that component, to
    ``|dV/ds| < 1e-9`` (far better than 1e-4 in V/V0, since V is stationary there).

    Parameters
    ----------
    model : ShimmySystem or ShimmyModel
    speed_from, speed_to : float
        Ground speeds, m/s. The branch starts at ``speed_from`` and moves toward ``speed_to``.
        With ``parameter``: the values of that parameter (SI) instead.
    start : LimitCycle or (amplitude, omega) or int, optional
        The cycle to start from (refined by shooting at ``speed_from``); an int picks that
        index of :func:`~shimmylib.exact.shooting.limit_cycles` at ``speed_from``; default
        the smallest-amplitude cycle.
    max_points : int
    ds, ds_min, ds_max : float
        Initial, smallest and largest arclength step in the scaled unknowns.
    amplitude_max : float, optional
        Amplitude counted as "without bound"; default min(1, 1e4 x amplitude scale).
    amplitude_min : float, optional
        Amplitude counted as "to zero"; default 1e-3 x amplitude scale.
    half_period : bool or None
        Continue the half-period (symmetric) or the full-period problem; None: the half
        problem if the start cycle is symmetric, else the full one.
    graze_tol : float
        The branch ends at a grazing when a :func:`grazing_margins` value falls below this;
        when the corrector fails, margins below 1e-2 name the cause.
    parameter : str, optional
        Continue in this named parameter of the system (``"torsional_damping"``,
        ``"coulomb_friction"``, ``"<entry>.<field>"``) at the fixed ground ``speed``.
    speed : float, optional
        The ground speed of a ``parameter`` continuation, m/s.
    speed_range : (float, float), optional
        Ground speeds (m/s; with ``parameter``, its values) the branch stays within;
        default ``(speed_from, speed_to)``. A wider range lets the branch run on through a
        fold (issue 12: continue until the branch folds or leaves the range).
    progress : bool or callable, optional
        ``True``: a tqdm bar of the points (:func:`shimmylib.progress.bar`: on a terminal
        only, quiet when piped); a callable: called as ``progress(points, max_points, value)``
        after each point (``value`` the speed, or the parameter's value); None or False:
        nothing.

    Without a destabilizing critical speed (a gear stable at every speed) the unknowns are
    scaled by ``speed_from`` and its linear frequency instead of V0, omega0, messages give
    speeds in m/s, and ``reference_speed`` is NaN.

    Returns
    -------
    Branch
        ``points`` in branch order, ``turning_points``, ``end_reason`` (starting with one of
        the ``END_*`` reasons of this module, with details), ``reference_speed`` V0. With
        ``parameter``, ``Branch.parameter`` names it and ``Branch.values`` holds its value at
        each point (the turning points' ``speed`` is then that parameter's value).

    Raises
    ------
    ShimmyInputError
        For a bad speed, or no limit cycle to continue at ``speed_from``.
    """
    system = as_system(model)
    if parameter is None:
        speed_from = check_speed(speed_from)
        speed_to = check_speed(speed_to)
        system_at = lambda v: (system, v)  # noqa: E731
    else:
        speed = check_speed(speed)
        system.with_parameter(parameter, float(speed_from))  # checks the name and value
        system_at = lambda v: (system.with_parameter(parameter, v), speed)  # noqa: E731
    if speed_from == speed_to:
        raise ShimmyInputError("speed_ratio: the branch needs two different speeds (from and to)")
    # ---- issue 12: a gear without V0 is continued at absolute speeds ------------------
    st = _structure(system)  # V0 once per system (a speed scan of the linear gear)
    if "v0" not in st:
        try:
            st["v0"] = linear_shimmy_speed(system)
        except ShimmyInputError as exc:
            st["v0"] = exc
    try:
        crit = st["v0"]
        if isinstance(crit, ShimmyInputError):
            raise crit
        v0, omega0, has_v0 = crit.speed, crit.omega, True
    except ShimmyInputError:
        v_ref = float(speed_from) if parameter is None else speed
        v0, omega0, has_v0 = v_ref, float(abs(oscillatory_eigenvector(system, v_ref)[0].imag)), False
    p0 = v0 if parameter is None else abs(float(speed_from))

    def at(r):  # a scaled value z[n] = p / p0 in words
        if parameter is not None:
            return f"{parameter} = {r * p0:.6g}"
        return f"V/V0 = {r:.6g}" if has_v0 else f"V = {r * v0:.6g} m/s"
    # ---- end issue 12 -----------------------------------------------------------------
    if not system.nonlinearities:
        raise ShimmyInputError("coulomb/freeplay: both are zero; a branch needs at least one nonlinearity")
    scale = amplitude_scale(system)
    amp_max = amplitude_max if amplitude_max is not None else min(1.0, 1e4 * scale)
    amp_min = amplitude_min if amplitude_min is not None else 1e-3 * scale
    fp_out = [t.half_width for t in system.terms_of(FreeplaySpring) if t.state == system.output]
    # ---- the starting cycle -----------------------------------------------------------
    sys_from, v_from = system_at(float(speed_from))
    if isinstance(start, (int, np.integer)) and not isinstance(start, bool) or start is None:
        cycles = limit_cycles(sys_from, v_from)
        idx = 0 if start is None else int(start)
        if not cycles or not (-len(cycles) <= idx < len(cycles)):
            raise ShimmyInputError(f"speed_ratio: no limit cycle to continue at {at(speed_from / p0)}")
        lc0 = cycles[idx]
    else:
        try:
            lc0 = periodic_orbit(sys_from, v_from, start)
        except ConvergenceError:
            raise ShimmyInputError(
                f"speed_ratio: no limit cycle to continue at {at(speed_from / p0)} from the start given"
            ) from None
    p_ref = ShootingProblem(system, v0, half=True)
    q0 = np.array(lc0.state)
    if half_period is None:  # symmetric start cycle: phi_{T/2}(q0) = -q0
        ps = ShootingProblem(sys_from, v_from, half=True)
        R = ps.residual(ps.x_of(q0, lc0.period / 2), jacobian=False)[0]
        half_period = bool(np.max(np.abs(R) / ps.scales(q0[ps.pivot])) < SYMMETRIC_RTOL)
    cont = _Continuation(system, v0, omega0, p_ref.shape, p0, half=half_period, parameter=parameter, speed=speed)
    kv = cont.n
    z = cont.z_of(p_ref.x_of(q0, lc0.period / (2 if half_period else 1)), float(speed_from))
    zc, J, _ = cont.correct(z, None, tol=tol, fixed_v=z[kv])
    if zc is None:
        raise ShimmyInputError(f"speed_ratio: no limit cycle to continue at {at(speed_from / p0)}")
    z = zc
    t = cont.tangent(J)
    direction = 1.0 if speed_to > speed_from else -1.0
    if t[kv] * direction < 0:
        t = -t
    v_lo, v_hi = sorted(np.array(speed_range if speed_range is not None else (speed_from, speed_to), float) / p0)
    v_target = speed_to / p0
    lc, info = cont.cycle(z)
    margins = grazing_margins(system, info.events)
    points = [lc]
    values = [z[kv] * p0]
    tick, close = _progress(progress, max_points)
    tick(points, values)
    turning = []
    end_reason = ""
    h = ds
    while True:
        if len(points) >= max_points:
            end_reason = f"{END_MAX_POINTS} ({max_points})"
            break
        zn, Jn, its = cont.correct(z + h * t, t, tol=tol)
        if zn is None:
            h *= 0.5
            if h < ds_min:
                where = f"at {at(z[kv])}, amplitude {points[-1].amplitude:.6g} rad"
                if margins["band"] < 1e-2:
                    end_reason = f"{END_GRAZING} ({where}; band margin {margins['band']:.2g})"
                elif margins["stick"] < 1e-2:
                    end_reason = f"{END_STICKING} ({where}; stick margin {margins['stick']:.2g})"
                else:
                    end_reason = f"{END_FAILED} (no convergence {where}, step {h:.3g})"
                break
            continue
        tn = cont.tangent(Jn, t)
        # ---- leaving the range: land exactly on its end -----------------------------
        if zn[kv] > v_hi or zn[kv] < v_lo:
            edge = v_hi if zn[kv] > v_hi else v_lo
            zt, _, _ = cont.correct(z + (zn - z) * (edge - z[kv]) / (zn[kv] - z[kv]), t, tol=tol, fixed_v=edge)
            if zt is not None:
                lc, _ = cont.cycle(zt)
                points.append(lc)
                values.append(zt[kv] * p0)
                tick(points, values)
            where = "reached" if edge == v_target else "left the range at"
            end_reason = f"{END_RANGE} ({where} {at(edge)})"
            break
        # ---- a fold between z and zn --------------------------------------------------
        n_turning = len(turning)
        if t[kv] * tn[kv] < 0:
            zf = _locate_fold(cont, z, t, h, tol)
            if zf is not None:
                lcf, _ = cont.cycle(zf)
                turning.append(TurningPoint(speed=lcf.speed if parameter is None else zf[kv] * p0,
                                            amplitude=lcf.amplitude))
        lc, info = cont.cycle(zn)
        # ---- issue 12: a step that lands inside the freeplay band found no isolated cycle ----
        if fp_out and lc.amplitude < max(fp_out) * (1 - graze_tol):
            del turning[n_turning:]  # a fold "found" on the way there is no fold of the branch
            end_reason = (f"{END_GRAZING} (amplitude {points[-1].amplitude:.6g} rad at {at(z[kv])}; the next step "
                          f"fell inside the freeplay band)")
            break
        # ---- end issue 12 -------------------------------------------------------------
        margins = grazing_margins(system, info.events)
        z, t = zn, tn
        points.append(lc)
        values.append(z[kv] * p0)
        tick(points, values)
        if margins["band"] < graze_tol or (fp_out and lc.amplitude <= max(fp_out) * (1 + graze_tol)):
            end_reason = (f"{END_GRAZING} (amplitude {lc.amplitude:.6g} rad at {at(z[kv])}; "
                          f"band margin {margins['band']:.2g})")
            break
        if margins["stick"] < graze_tol:
            end_reason = f"{END_STICKING} (amplitude {lc.amplitude:.6g} rad at {at(z[kv])})"
            break
        if lc.amplitude >= amp_max:
            end_reason = f"{END_AMPLITUDE_UNBOUNDED} (amplitude {lc.amplitude:.4g} rad at {at(z[kv])})"
            break
        if lc.amplitude <= amp_min:
            end_reason = f"{END_AMPLITUDE_ZERO} (amplitude {lc.amplitude:.4g} rad at {at(z[kv])})"
            break
        if its <= 3:
            h = min(ds_max, h * 1.5)
        elif its >= 6:
            h = max(ds_min, h * 0.5)
    close()
    br = Branch(points=points, turning_points=turning, end_reason=end_reason,
                reference_speed=v0 if has_v0 else float("nan"))
    if parameter is not None:
        br.parameter = parameter
        br.values = values
    return br


def _progress(progress, max_points):
    """(tick(points, values), close()) for the ``progress`` option of :func:`continue_branch`."""
    if callable(progress):
        return (lambda points, values: progress(len(points), max_points, values[-1])), (lambda: None)
    pbar = bar(max_points, "branch", enabled=bool(progress)) if progress else None
    if pbar is None:
        return (lambda points, values: None), (lambda: None)

    def tick(points, values):
        pbar.update(len(points) - pbar.n)

    return tick, pbar.close


def _locate_fold(cont, z, t, h, tol, max_iter=30):
    """Secant iteration on the arclength s in (0, h) from z for the zero of dp/ds."""
    kv = cont.n

    def tv(s):
        zs, Js, _ = cont.correct(z + s * t, t, tol=tol)
        if zs is None:
            return None, None
        return cont.tangent(Js, t)[kv], zs

    a, fa = 0.0, t[kv]
    b = h
    fb, zb = tv(b)
    if fb is None:
        return None
    best = zb
    for _ in range(max_iter):
        s = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (min(a, b) < s < max(a, b)):
            s = 0.5 * (a + b)
        fs, zs = tv(s)
        if fs is None:
            return best
        best = zs
        if abs(fs) < 1e-9:
            return zs
        if (fs > 0) == (fb > 0):
            b, fb = s, fs
            fa *= 0.5
        else:
            a, fa = b, fb
            b, fb = s, fs
    return best
