"""The orifice-damper design example of the README (issue 8): the least quadratic-damper
coefficient with no divergent shimmy (no fold of the small stable cycles) up to V/V0 = 2 on the
Fig. 3 gear (C_cf = 100 lbf*in, theta_fp = 1e-4 rad), by perturbation and by shooting.

Run: ``.venv/bin/python docs/damper_example.py`` (about 2 min on the loaded 2-core machine with
the compiled DOP853 of the smooth flow; 7 min CPU with scipy's solve_ivp before, the same numbers
bitwise); writes docs/damper.png and prints the numbers quoted in the README. With two numbers
(the perturbation and exact answers of an earlier run) it only draws the figure.
"""

import math
import sys
import time
from pathlib import Path

import numpy as np

from shimmylib import QuadraticDamper, appendix_a_system, appendix_b, figures
from shimmylib import multiple_scales as ms
from shimmylib.design import design_limit
from shimmylib.exact import continue_branch, periodic_orbit
from shimmylib.exact import limit_cycles as exact_cycles
from shimmylib.linear import linear_shimmy_speed
from shimmylib.units import Q_

UNIT = Q_("1 lbf*in*s**2/rad**2").to("N*m*s**2/rad**2").m
RMAX = 2.0


def gear(c):
    base = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
    return base.with_nonlinearities(base.nonlinearities + (QuadraticDamper("damper", 0, 0, coefficient=c * UNIT),))


def settled(cycles, first_fold, v):
    """Peak of the stable cycle the gear is on at v, coming up from V0: the small one below the first fold,
    else the largest (damper-limited) one."""
    stable = [c.amplitude for c in cycles if c.stable]
    if not stable:
        return math.nan
    return min(stable) if first_fold > v else max(stable)


def main():
    V0 = linear_shimmy_speed(gear(0.0)).speed
    t0 = time.time()
    if len(sys.argv) == 3:  # the answers of an earlier run (lbf*in*s**2/rad**2): only the figure
        answers = {"perturbation": float(sys.argv[1]), "shooting": float(sys.argv[2])}
    else:
        answers = {m: design_limit(gear(50.0), "damper.coefficient", RMAX * V0, 1e3 * UNIT, 1e5 * UNIT, m).value
                   / UNIT for m in ("perturbation", "shooting")}
    print("answers (lbf*in*s**2/rad**2):", answers, f"{time.time() - t0:.0f} s")
    # exact from 50: at 10 the continuation of the DOP853 flow fails at 1.026 V0 (a known limit)
    values = {"perturbation": list(np.geomspace(10, 3e4, 60)),
              "shooting": [50.0, 300.0, 1e3, 3e3, 6e3, 1e4, 1.2e4, 1.3e4, 2e4]}
    folds = {m: [] for m in values}
    amps = {m: [] for m in values}
    for c in values["perturbation"]:
        s = gear(c)
        sol = ms.multiple_scales(s)
        tps = sorted(sol.branch(0.2 * V0, 3 * V0).turning_points, key=lambda t: t.amplitude)
        folds["perturbation"].append([t.speed / V0 for t in tps])
        first = tps[0].speed if tps else math.inf
        amps["perturbation"].append(settled(ms.limit_cycles(s, RMAX * V0), first, RMAX * V0))
    for c in values["shooting"]:
        s = gear(c)
        start = periodic_orbit(s, V0, [lc for lc in ms.limit_cycles(s, V0) if lc.stable][0])
        b = continue_branch(s, V0, RMAX * V0, start=start)
        folds["shooting"].append([t.speed / V0 for t in b.turning_points])
        first = b.turning_points[0].speed if b.turning_points else math.inf
        cyc = exact_cycles(s, RMAX * V0)
        amps["shooting"].append(settled(cyc, first, RMAX * V0))
        print(f"exact c = {c:g}: folds {folds['shooting'][-1]}, settles at 2 V0 on {amps['shooting'][-1]:.4g} rad "
              f"({[(round(x.amplitude, 6), x.stable) for x in cyc]}), {time.time() - t0:.0f} s", flush=True)
    fig = figures.design_figure(values, folds, amps, answers, RMAX,
                                title="Fig. 3 gear (100 lbf*in, 1e-4 rad) with an orifice damper on theta_dot")
    figures.save_figure(fig, Path(__file__).with_name("damper"), formats=("png",))


if __name__ == "__main__":
    main()
