"""Benchmark (``make bench``): exact shooting against brute-force solve_ivp on the same stable cycle.

For V/V0 = 0.92 with freeplay only (1e-4 rad) and with both nonlinearities (100 lbf*in,
1e-4 rad), in one process:

* **shooting** -- :func:`shimmylib.exact.periodic_orbit` from the perturbation method's
  cycle (the guess the tool itself uses), exact piecewise flow, relative residual <= 1e-10;
  timed in five batches of 20, one before each baseline run, as a first solve at a new speed
  (mode tables forgotten: the speedup line is the median of the five ratios of a baseline run to
  the best of the batch before it, robust to a slow moment of the machine on two of them;
  the system's knowledge of which modes and switchings it has is kept, as for any new speed of
  a known system), and again at a speed whose mode tables are built;
* **brute force** -- ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-8, atol 1e-12) on the
  plain right-hand side of Eq. (95) (sgn(0) = 0), from the same guess on the linear mode,
  timed five times (each run after a batch of the shooting's), run in chunks of 20 periods until the per-cycle peak and period pass the convergence
  test of :func:`shimmylib.exact.stable_limit_cycle` at rtol 1e-5 (successive
  agreement and the geometric tail bound), peaks and zero crossings located by
  solve_ivp's events. Started *on* the exact cycle, RK45 at rtol 1e-8 drifts off it by
  ~3e-6 in amplitude with cycle-to-cycle noise of ~1e-6 (freeplay only, V/V0 = 0.92), so
  a finer test does not pass in 600 s of simulated time.

Both start from the same guess: the perturbation method's stable cycle with its
amplitude doubled, i.e. above the cycle. From below it the transient sticks, and RK45
with ``sgn(theta_dot)`` chatters at the stick: its step falls to ~1e-12 s and it does
not get through 2 ms of sticking in 10 minutes (a finding about the brute-force
baseline; the exact method integrates sticking in closed form).
* **reference** -- an independent converged solution: shooting (Newton, finite-difference
  Jacobian) on a *different* flow, DOP853 at rtol 1e-13 restarted at every switching
  located by its event functions, started from the shooting solution.

Errors are the larger of the relative amplitude and frequency errors against the
reference. The last line is ``speedup: <N>x, error: <M>x smaller`` for the worse of the
two cases (target N >= 1000, M >= 10).

Also, each against a baseline timed in this process:

* cycles per second of shooting and of brute force (the speedup above also measures the
  baseline's transient: 360 simulated cycles for freeplay only, 17 for 'both');
* the Fig. 3 set: the stable cycles at several speeds of the Fig. 3 branch by shooting and
  by brute force from the same guesses, and the 100-point branch through the fold
  (target < 0.5 s), with dR/dV by the variational equations and by the central difference;
* the pre-refactor exact code (the commit before ``shimmylib/exact`` existed, extracted with
  ``git archive`` into a temporary package ``shimmylib_pre``; skipped without git history):
  the same shooting solve and branch, so "not slower than before" is measured, not recalled;
* the compiled kernel against the very same kernel run as plain Python
  (:func:`shimmylib.exact.kernel.interpreted`);
* the compiled driver (:func:`shimmylib.exact.kernel.drive`: one call propagates the whole
  half period through the tabulated modes and switchings) against the flow's Python loop on
  the same segments (events switched in Python, one kernel call per segment): one propagation
  of the 'both' cycle with its Jacobian, at a speed whose tables are built;
* issue 9: a perturbation fold curve in (V, C_cf) (target < 2 s) and a 50-point exact fold
  curve (target < 60 s), by the public functions of :mod:`shimmylib.maps`.

Timings are wall-clock on this machine; nothing here is a test.
"""

import contextlib
import importlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.integrate import solve_ivp

from shimmylib import ShimmyModel, appendix_b, nonlinearities_from
from shimmylib.exact import PiecewiseAffineFlow, continue_branch, converged, oscillatory_eigenvector, periodic_orbit
from shimmylib.exact import continuation as _continuation
from shimmylib.exact.flow import clear_caches
from shimmylib.exact.kernel import COMPILED, interpreted
from shimmylib.exact.section import ShootingProblem
from shimmylib.linear import linear_shimmy_speed
from shimmylib.model import ANGLE, RATE
from shimmylib.system import STUCK

CASES = [("freeplay only", "0 lbf*in", "1e-4 rad"), ("both", "100 lbf*in", "1e-4 rad")]
RATIO = 0.92
#: the last commit before shimmylib/exact (the pre-refactor exact flow, shimmylib.integration._Flow)
PRE_REFACTOR = "8c830b2"
LBFIN = 0.112984829027617  # N*m


# --------------------------------------------------------------------------------------
# brute force: solve_ivp RK45 to steady state
# --------------------------------------------------------------------------------------
def brute_force(model, speed, q0, period_guess, rtol_cycle=1e-5, n_cycles=5, max_time=600.0):
    M = model.mass_matrix()
    K = model.stiffness_matrix(speed)
    Minv = np.linalg.inv(M)

    def rhs(t, q):
        return Minv @ (model.nonlinear_force(q) - K @ q)

    def ev_peak(t, q):
        return q[RATE]

    def ev_zero(t, q):
        return q[ANGLE]

    ev_zero.direction = 1.0
    t0, q = 0.0, np.array(q0, dtype=float)
    peaks, zeros = [], []
    chunk = 20 * period_guess
    while t0 < max_time:
        sol = solve_ivp(rhs, (t0, t0 + chunk), q, method="RK45", rtol=1e-8, atol=1e-12,
                        events=(ev_peak, ev_zero))
        peaks += list(zip(sol.t_events[0], np.abs(sol.y_events[0][:, ANGLE])))
        zeros += list(sol.t_events[1])
        q = sol.y[:, -1]
        t0 = sol.t[-1]
        if len(zeros) > n_cycles + 2:
            z = np.array(zeros[-(n_cycles + 2):])
            per = np.diff(z)
            pt = np.array([p[0] for p in peaks])
            pv = np.array([p[1] for p in peaks])
            amp = np.array([pv[(pt >= a) & (pt < b)].max() for a, b in zip(z[:-1], z[1:])])
            if converged(amp, rtol_cycle) and converged(per, rtol_cycle):
                return amp[-1], 2 * np.pi / per[-1], t0
    raise RuntimeError("brute force did not reach steady state")


# --------------------------------------------------------------------------------------
# reference: event-located DOP853 at rtol 1e-13, restarted at each switching
# --------------------------------------------------------------------------------------
def dop853_flow(flow, q0, T, peaks=None):
    """Integrate the piecewise-affine field with DOP853 between switchings located by events.

    The modes, their fields and the switching rules are the flow's; the motion between
    switchings is DOP853's, not the closed form.
    """
    q = np.array(q0, dtype=float)
    mode = flow.initial_mode(q)
    t = 0.0
    sides = None
    while t < T:
        if STUCK in mode:
            raise RuntimeError("the reference integrator does not handle sticking")
        md = flow.mode_data(mode)

        def f(_t, x, A=md.A, b=md.b):
            return A @ x + b

        evs = []
        fq = md.field(q)
        for surf in md.surfaces:
            g0 = surf.c @ q - surf.d
            if sides is not None and surf.key in sides:
                side = sides[surf.key]
            elif abs(g0) > 1e-12 * max(abs(surf.d), abs(surf.c @ q), 1e-300):
                side = math.copysign(1.0, g0)
            else:
                side = math.copysign(1.0, surf.c @ fq)

            def ev(_t, x, c=surf.c, d=surf.d):
                return c @ x - d

            ev.terminal = True
            ev.direction = -side
            evs.append((ev, surf, side))
        sol = solve_ivp(f, (0.0, T - t), q, method="DOP853", rtol=1e-13, atol=1e-18, events=[e[0] for e in evs])
        hit = [(sol.t_events[i][0], i) for i in range(len(evs)) if len(sol.t_events[i])
               and sol.t_events[i][0] > 1e-13]
        if not hit:
            return sol.y[:, -1]
        dt, i = min(hit)
        q = sol.y_events[i][0].copy()
        t += dt
        _, surf, side = evs[i]
        kind, mode, _, peak, sides = flow._switch(md, q, surf, side)
        if peak:
            if peaks is not None:
                peaks.append(abs(q[ANGLE]))
            q[RATE] = 0.0
    return q


def reference_cycle(model, speed, lc):
    """Newton shooting (FD Jacobian) on the DOP853 flow from the exact cycle; (amplitude, omega)."""
    flow = PiecewiseAffineFlow(model, speed)
    sec = ShootingProblem(model, speed)
    x = sec.x_of(np.array(lc.state), lc.period / 2)

    def R(x):
        q0 = sec.state_of(x)
        return dop853_flow(flow, q0, x[-1]) + q0

    for _ in range(3):
        r0 = R(x)
        J = np.zeros((3, 3))
        for j in range(3):
            h = 1e-6 * abs(x[j])
            d = np.zeros(3)
            d[j] = h
            J[:, j] = (R(x + d) - R(x - d)) / (2 * h)
        x = x - np.linalg.solve(J, r0)
    peaks = []
    dop853_flow(flow, sec.state_of(x), 2 * x[-1], peaks)
    return max(peaks), np.pi / x[-1]


@contextlib.contextmanager
def pre_refactor():
    """The package as of :data:`PRE_REFACTOR`, importable as ``shimmylib_pre`` (None without git)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    tmp = tempfile.mkdtemp(prefix="shimmy_pre_")
    try:
        try:
            tar = subprocess.run(["git", "-C", root, "archive", PRE_REFACTOR, "shimmylib", "data"],
                                 capture_output=True, check=True).stdout
            subprocess.run(["tar", "-x", "-C", tmp], input=tar, check=True)
        except (OSError, subprocess.CalledProcessError):
            yield None
            return
        os.rename(os.path.join(tmp, "shimmylib"), os.path.join(tmp, "shimmylib_pre"))
        sys.path.insert(0, tmp)
        try:
            yield importlib.import_module("shimmylib_pre")
        finally:
            sys.path.remove(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


class _PythonLoopFlow(PiecewiseAffineFlow):
    """The same flow with every segment in the Python loop of ``propagate`` (``_step`` overridden)."""

    def _step(self, md, q, horizon, observe_zero, sides, Phi):
        return PiecewiseAffineFlow._step(self, md, q, horizon, observe_zero, sides, Phi)


#: pairs of (a batch of 20 first solves by shooting, one brute-force run) timed in turn; the
#: speedup is the median of their ratios
PAIRS = 5


def best_of(f, n=3):
    """(smallest wall time of n calls, the last result)."""
    times = []
    for _ in range(n):
        t = time.perf_counter()
        r = f()
        times.append(time.perf_counter() - t)
    return min(times), r


def fig3_branch(model, v0, variational=True):
    _continuation._Continuation.variational = variational
    try:
        return continue_branch(model, 0.9 * v0, 2.0 * v0, max_points=100, ds_max=0.08)
    finally:
        _continuation._Continuation.variational = True


def main():
    gear = appendix_b()
    v0 = linear_shimmy_speed(ShimmyModel(gear)).speed
    worst_speedup, worst_ratio = math.inf, math.inf
    print(f"V0 = {v0:.6f} m/s; V/V0 = {RATIO}")
    for label, cf, fp in CASES:
        model = ShimmyModel(gear, nonlinearities_from(cf, fp))
        V = RATIO * v0
        from shimmylib import multiple_scales

        pert = [c for c in multiple_scales.limit_cycles(model, V) if c.stable][0]
        guess = (2 * pert.amplitude, pert.omega)
        # shooting (PAIRS batches of 20 timings, one before each of the baseline's runs), each as a first solve at a
        # new speed: the flows' mode tables (shared by every flow of one system at one speed) forgotten
        # before each, so each solve builds its modes (what is computed once per system is kept: which
        # modes and switchings the system has, not their numbers at any speed); then again at a speed
        # already set up. Brute force from the same guess, on the linear mode (PAIRS runs). The two are
        # timed in turn so that both see the same states of the machine: a batch of 20 solves lasts
        # 10 ms, a baseline run 0.5 s, and a slow moment that fell on the only batch of shooting (as
        # before) made the ratio 690x in one run where the runs around it gave 1094x and 1273x.
        lam, u = oscillatory_eigenvector(model, V)
        q0 = (guess[0] * u).real
        times, warm, t_bfs = [], [], []
        for _ in range(PAIRS):
            for _ in range(20):
                clear_caches(systems=False)
                t = time.perf_counter()
                lc, info = periodic_orbit(model, V, guess, full_output=True)
                times.append(time.perf_counter() - t)
            t_bf, (amp_bf, om_bf, t_sim) = best_of(lambda: brute_force(model, V, q0, 2 * np.pi / guess[1]), 1)
            t_bfs.append(t_bf)
        for _ in range(20):
            t = time.perf_counter()
            periodic_orbit(model, V, guess)
            warm.append(time.perf_counter() - t)
        t_shoot, t_warm, t_bf = min(times), min(warm), min(t_bfs)
        # reference
        t = time.perf_counter()
        amp_ref, om_ref = reference_cycle(model, V, lc)
        t_ref = time.perf_counter() - t
        err_shoot = max(abs(lc.amplitude / amp_ref - 1), abs(lc.omega / om_ref - 1))
        err_bf = max(abs(amp_bf / amp_ref - 1), abs(om_bf / om_ref - 1))
        # the median of the paired ratios: each baseline run against the batch of shooting just
        # before it (the same state of the machine), not the best of 60 short timings against the
        # best of 3 long ones (which would let the short ones gain more from picking their moment)
        pairs = sorted(t_bfs[i] / min(times[20 * i:20 * (i + 1)]) for i in range(PAIRS))
        speedup = pairs[PAIRS // 2]
        ratio = err_bf / max(err_shoot, 1e-16)
        print(f"\n[{label}] C_cf = {cf}, theta_fp = {fp}")
        print(f"  perturbation cycle : amplitude {pert.amplitude:.6e} rad, {pert.frequency_hz:.4f} Hz "
              f"(guess: twice that amplitude)")
        print(f"  reference (DOP853 rtol 1e-13, events, shooting; {t_ref:.1f} s): "
              f"amplitude {amp_ref:.12e} rad, {om_ref / (2 * np.pi):.12f} Hz")
        print(f"  shooting           : {t_shoot * 1e3:9.2f} ms  amplitude {lc.amplitude:.12e} rad, "
              f"{lc.frequency_hz:.12f} Hz, residual {info.residual:.1e}, error {err_shoot:.1e}")
        print(f"  shooting again     : {t_warm * 1e3:9.2f} ms  at the same speed (its mode tables built): "
              f"{t_bf / t_warm:.0f}x")
        print(f"  solve_ivp RK45     : {t_bf * 1e3:9.2f} ms  amplitude {amp_bf:.12e} rad, "
              f"{om_bf / (2 * np.pi):.12f} Hz ({t_sim:.1f} s simulated), error {err_bf:.1e}")
        print(f"  speedup {speedup:.0f}x (median of the paired ratios {', '.join(f'{r:.0f}x' for r in pairs)}), "
              f"error {ratio:.0f}x smaller"
              + ("  (shooting error at the reference's own accuracy)" if err_shoot < 1e-12 else ""))
        assert info.residual <= 1e-10
        worst_speedup = min(worst_speedup, speedup)
        worst_ratio = min(worst_ratio, ratio)
        print(f"  cycles per second  : shooting {1 / t_shoot:.0f} (one exact cycle per solve), brute force "
              f"{t_sim * guess[1] / (2 * np.pi) / t_bf:.0f} simulated cycles/s ({t_sim * guess[1] / (2 * np.pi):.0f} "
              f"cycles to reach the steady state)")
        if label == "both":
            both = (model, V, guess, t_shoot)
    model = ShimmyModel(gear, nonlinearities_from("100 lbf*in", "1e-4 rad"))
    # ---- the Fig. 3 set ----------------------------------------------------------------------
    t_var, br = best_of(lambda: fig3_branch(model, v0, True), 2)
    t_cd, br_cd = best_of(lambda: fig3_branch(model, v0, False), 1)
    tp = ", ".join(f"V/V0 = {p.speed / v0:.9f} (amplitude {p.amplitude:.6e} rad)" for p in br.turning_points)
    print(f"\nFig. 3 branch: {len(br.points)} points in {t_var:.2f} s (target < 0.5 s; dR/dV by central differences: "
          f"{t_cd:.2f} s, turning point moves {abs(br.turning_points[0].speed / br_cd.turning_points[0].speed - 1):.1e}"
          f"); turning point {tp}; ended: {br.end_reason}")
    stable = [p for p in br.points if p.stable and p.speed <= 1.6 * v0]
    picks = [stable[int(round(k * (len(stable) - 1) / 3))] for k in range(4)]
    t_sh = t_brute = 0.0
    worst = 0.0
    for p in picks:
        # both from 1.05 times the cycle's amplitude on the linear mode: the unstable cycle above
        # it is close (from twice it the brute-force transient diverges), and below it sticks
        g = (1.05 * p.amplitude, p.omega)
        clear_caches(systems=False)  # as a first solve at that speed (the branch built its modes)
        t = time.perf_counter()
        lc = periodic_orbit(model, p.speed, g)
        t_sh += time.perf_counter() - t
        lam, u = oscillatory_eigenvector(model, p.speed)
        t = time.perf_counter()
        amp_bf, _, _ = brute_force(model, p.speed, (g[0] * u).real, 2 * np.pi / g[1])
        t_brute += time.perf_counter() - t
        worst = max(worst, abs(amp_bf / lc.amplitude - 1))
    print(f"Fig. 3 set at {len(picks)} stable speeds (V/V0 {picks[0].speed / v0:.3f} ... {picks[-1].speed / v0:.3f}): "
          f"shooting {t_sh:.3f} s, brute force {t_brute:.1f} s ({t_brute / t_sh:.0f}x; largest amplitude difference "
          f"{worst:.1e}); the whole figure (branch of {len(br.points)} cycles, both stabilities, and these) "
          f"{t_var + t_sh:.2f} s against {t_brute:.1f} s of brute force for {len(picks)} stable cycles")
    # ---- old against new, in this process ---------------------------------------------------
    m_both, V_both, g_both, t_new = both
    with pre_refactor() as old:
        if old is None:
            print("pre-refactor code: not available (no git history here); line skipped")
        else:
            o_orbits = importlib.import_module("shimmylib_pre.orbits")
            mo = old.ShimmyModel(old.appendix_b(), old.nonlinearities_from("100 lbf*in", "1e-4 rad"))
            t_old = t_new2 = math.inf
            for _ in range(5):  # old and new in turn, the best of each
                t, lco = best_of(lambda: o_orbits.periodic_orbit(mo, V_both, g_both), 1)
                t_old = min(t_old, t)
                t, lcn = best_of(lambda: periodic_orbit(m_both, V_both, g_both), 1)
                t_new2 = min(t_new2, t)
            t_obr, bro = best_of(lambda: o_orbits.continue_branch(mo, 0.9 * v0, 2.0 * v0, max_points=100, ds_max=0.08), 1)
            print(f"pre-refactor ({PRE_REFACTOR}) in this process: 'both' shooting {t_old * 1e3:.2f} ms vs "
                  f"{t_new2 * 1e3:.2f} ms now ({t_old / t_new2:.1f}x faster now; amplitudes differ by "
                  f"{abs(lcn.amplitude / lco.amplitude - 1):.1e}); Fig. 3 branch {t_obr:.2f} s vs {t_var:.2f} s now "
                  f"({t_obr / t_var:.1f}x; turning points differ by "
                  f"{abs(br.turning_points[0].speed / bro.turning_points[0].speed - 1):.1e})")
    if COMPILED:
        t_c, lc_c = best_of(lambda: periodic_orbit(m_both, V_both, g_both))
        with interpreted():
            t_i, lc_i = best_of(lambda: periodic_orbit(m_both, V_both, g_both), 1)
        print(f"kernel compiled vs the same kernel interpreted (plain Python), 'both' shooting: {t_c * 1e3:.2f} ms vs "
              f"{t_i * 1e3:.2f} ms ({t_i / t_c:.0f}x; amplitudes differ by {abs(lc_c.amplitude / lc_i.amplitude - 1):.1e})")
    else:
        print("kernel: numba not available or disabled, the kernel runs as plain Python")
    sec = ShootingProblem(m_both, V_both)
    _, info_b = periodic_orbit(m_both, V_both, g_both, full_output=True)
    q_b, tau_b = sec.state_of(info_b.x), info_b.x[-1]
    driver = PiecewiseAffineFlow(m_both, V_both)
    loop = _PythonLoopFlow(m_both, V_both)
    t_d = t_l = math.inf
    for _ in range(5):  # in turn, the best of each
        t, r_d = best_of(lambda: driver.propagate(q_b, tau_b, jacobian=True, record=False), 20)
        t_d = min(t_d, t)
        t, r_l = best_of(lambda: loop.propagate(q_b, tau_b, jacobian=True, record=False), 20)
        t_l = min(t_l, t)
    print(f"compiled driver vs the Python loop, one 'both' half period with its Jacobian ({len(r_d.events)} events): "
          f"{t_d * 1e6:.0f} us vs {t_l * 1e6:.0f} us ({t_l / t_d:.1f}x; end states differ by "
          f"{np.abs(r_d.q - r_l.q).max() / np.abs(r_l.q).max():.1e}, Phi by "
          f"{np.abs(r_d.Phi - r_l.Phi).max() / np.abs(r_l.Phi).max():.1e})")
    # ---- issue 9: fold curves ------------------------------------------------------------------
    from shimmylib.maps import exact_fold_curves, perturbation_fold_curves

    t = time.perf_counter()
    pcurves, _ = perturbation_fold_curves(model, "coulomb_friction", 20 * LBFIN, 400 * LBFIN)
    t_pf = time.perf_counter() - t
    print(f"perturbation fold curve in (V, C_cf), 20-400 lbf*in: {sum(len(c.points) for c in pcurves)} points in "
          f"{t_pf:.2f} s (target < 2 s)")
    t = time.perf_counter()
    ecurves, _ = exact_fold_curves(model, "coulomb_friction", 20 * LBFIN, 400 * LBFIN, seeds=[100 * LBFIN],
                                   max_points=50, ds=0.02)
    t_ef = time.perf_counter() - t
    print(f"exact fold curve in (V, C_cf), from 100 lbf*in, at most 50 points each way: "
          f"{sum(len(c.points) for c in ecurves)} points in {t_ef:.1f} s (target < 60 s)")
    print(f"speedup: {worst_speedup:.0f}x, error: {worst_ratio:.0f}x smaller")


if __name__ == "__main__":
    main()
