"""Our numbers for the claims: a :class:`Study` of one setting (limit cycles by both methods,
cached by speed ratio), parallel prefetch, and cycle selection.

Split out of :mod:`shimmylib.claims` (which re-exports everything).
"""

import math
from dataclasses import dataclass, field

from ..parameters import appendix_b, load_gear, nonlinearities_from
from .data import METHODS

__all__ = ["Study", "prefetch", "paper_procedure_frequency", "distinct_cycles", "select_cycle"]


# ------------------------------------------------------------------------------------------
# Our numbers: a study of one setting
# ------------------------------------------------------------------------------------------
def _default_cycles(method):
    """f(model, speed): the perturbation, harmonic-balance or exact cycles, through :mod:`shimmylib.cache`."""
    from functools import partial

    from .. import cache

    return partial(cache.limit_cycles, method=method)


def _default_branch(method):
    """f(model, v1, v2): the perturbation, harmonic-balance or exact branch, through :mod:`shimmylib.cache`."""
    from functools import partial

    from .. import cache

    return partial(cache.branch, method=method)


@dataclass
class Study:
    """Our limit cycles of one gear and nonlinearity, by both methods, cached by speed ratio.

    Parameters
    ----------
    model : ShimmyModel
    critical : CriticalSpeed, optional
        V0 and omega0 (default: :func:`shimmylib.linear.linear_shimmy_speed`).
    solvers : dict, optional
        ``{"perturbation": f, "exact": g}`` with ``f(model, speed) -> list[LimitCycle]``.
        Default: :func:`shimmylib.multiple_scales.limit_cycles` and
        :func:`shimmylib.orbits.limit_cycles` (shooting: stable and unstable cycles);
        ``"harmonic-balance"`` (the scorecard's third column):
        :func:`shimmylib.harmonic_balance.limit_cycles`.
    branchers : dict, optional
        ``{"perturbation": f, "exact": g}`` with ``f(model, speed_from, speed_to) -> Branch``.
        Default: :func:`shimmylib.multiple_scales.perturbation_branch` and
        :func:`shimmylib.orbits.continue_branch`; ``"harmonic-balance"``:
        :func:`shimmylib.harmonic_balance.harmonic_balance_branch`.
    """

    model: object
    critical: object = None
    solvers: dict = field(default_factory=dict)
    branchers: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.critical is None:
            from ..cache import critical  # linear_shimmy_speed, computed once per gear

            self.critical = critical(self.model)
        self._cycles = {}
        self._branches = {}
        self.extra = {}  # other cached results (reconstructions, variants), by key
        self._variants = {}

    @classmethod
    def from_parameters(cls, gear_file="", coulomb_friction="0 lbf*in", freeplay="0 rad", **kwargs):
        """A study from notebook parameters (pint strings; ``gear_file`` empty: Appendix B)."""
        from ..model import ShimmyModel

        gear = load_gear(gear_file) if gear_file else appendix_b()
        return cls(ShimmyModel(gear, nonlinearities_from(coulomb_friction, freeplay)), **kwargs)

    @classmethod
    def from_setting(cls, setting, **kwargs):
        """A study of a :class:`Setting` of the claims file."""
        return cls(setting.model(), **kwargs)

    def variant(self, name, delta):
        """The same study with gear parameter ``name`` moved by ``delta`` (SI), cached."""
        if self.model is None:  # stand-in solvers (tests): no gear to vary
            return self
        key = (name, float(delta))
        if key not in self._variants:
            import dataclasses

            from ..model import ShimmyModel

            gear = self.model.gear
            moved = dataclasses.replace(gear, **{name: getattr(gear, name) + float(delta)})
            self._variants[key] = Study(ShimmyModel(moved, self.model.nonlinear), solvers=self.solvers,
                                        branchers=self.branchers)
        return self._variants[key]

    @property
    def v0(self):
        """The linear shimmy speed V0, m/s."""
        return self.critical.speed

    @property
    def f0(self):
        """The linear shimmy frequency omega0 / 2 pi, Hz."""
        return self.critical.frequency_hz

    def speed(self, speed_ratio):
        """V (m/s) of a speed ratio V/V0."""
        return float(speed_ratio) * self.v0

    def cycles(self, speed_ratio, method):
        """All limit cycles at ``speed_ratio`` by ``method`` ("perturbation" or "exact")."""
        key = (round(float(speed_ratio), 12), method)
        if key not in self._cycles:
            solver = self.solvers.get(method) or _default_cycles(method)
            self._cycles[key] = distinct_cycles(solver(self.model, self.speed(speed_ratio)))
        return self._cycles[key]

    def cycle(self, speed_ratio, method, stability):
        """The cycle of the stated stability at ``speed_ratio`` (see :func:`select_cycle`)."""
        partner = None
        if method == "exact":
            partner = select_cycle(self.cycles(speed_ratio, "perturbation"), stability)
        elif method == "harmonic-balance":  # the cycle compared with the exact one: nearest it
            partner = self.cycle(speed_ratio, "exact", stability)
        return select_cycle(self.cycles(speed_ratio, method), stability, partner)

    def branch(self, method, ratio_from, ratio_to):
        """The branch of limit cycles between two speed ratios by ``method`` (cached)."""
        key = (round(float(ratio_from), 12), round(float(ratio_to), 12), method)
        if key not in self._branches:
            brancher = self.branchers.get(method) or _default_branch(method)
            self._branches[key] = brancher(self.model, self.speed(ratio_from), self.speed(ratio_to))
        return self._branches[key]

    def cycles_on_grid(self, method, ratio_from, ratio_to, points=8):
        """Every cycle at ``points`` speed ratios evenly spaced over [from, to] (a list, for a figure)."""
        import numpy as np

        return [c for r in np.linspace(ratio_from, ratio_to, points) for c in self.cycles(float(r), method)]

    def turning_point(self, method, ratio_from, ratio_to):
        """V/V0 of the turning point of the branch continued from ``ratio_from`` (or None).

        If the branch folds more than once, the fold at the highest speed ratio (the one
        that ends the stable branch) is returned.
        """
        tps = self.branch(method, ratio_from, ratio_to).turning_points
        if not tps:
            return None
        return max(t.speed for t in tps) / self.v0


def _prefetch_cycles(task):
    model, speed, method = task
    return _default_cycles(method)(model, speed)


def _prefetch_branch(task):
    model, speed_from, speed_to, method = task
    return _default_branch(method)(model, speed_from, speed_to)


def prefetch(claims, studies, processes=None):
    """Compute, in parallel processes, every limit cycle and branch ``claims`` will ask for.

    The results fill the caches of ``studies`` (a dict of :class:`Study` by setting name),
    so that :func:`scorecard` then runs from the cache. Studies with stand-in solvers, or
    settings not in ``studies``, are left to be computed serially on demand.

    Parameters
    ----------
    claims : sequence of Claim
    studies : dict
    processes : int, optional
        Worker processes (default: :func:`shimmylib.cache.default_processes`: the number of
        CPUs, at most 4, or ``$SHIMMY_PROCESSES``). 1: no pool.

    Returns
    -------
    int
        The number of computations done.
    """
    from concurrent.futures import ProcessPoolExecutor

    from ..cache import default_processes

    cyc, br = [], []
    for c in claims:
        for name in c.setting_names:
            st = studies.get(name)
            if st is None or st.solvers or st.branchers:
                continue
            if c.speed_range:
                lo, hi = c.speed_range
                for m in (METHODS if c.quantity == "turning_point" else c.methods):
                    key = (round(float(lo), 12), round(float(hi), 12), m)
                    if key not in st._branches and (st, key) not in br:
                        br.append((st, key))
                continue
            ratios = list(c.speed_ratios) + ([c.speed_ratio] if c.speed_ratio is not None else [])
            for r in ratios:
                for m in METHODS:
                    key = (round(float(r), 12), m)
                    if key not in st._cycles and (st, key) not in cyc:
                        cyc.append((st, key))
    if not cyc and not br:
        return 0
    processes = processes or default_processes(len(cyc) + len(br), at_most=4)
    cyc_tasks = [(st.model, st.speed(k[0]), k[1]) for st, k in cyc]
    br_tasks = [(st.model, st.speed(k[0]), st.speed(k[1]), k[2]) for st, k in br]
    if processes == 1:
        cyc_res = [_prefetch_cycles(t) for t in cyc_tasks]
        br_res = [_prefetch_branch(t) for t in br_tasks]
    else:
        with ProcessPoolExecutor(max_workers=processes) as pool:
            br_fut = [pool.submit(_prefetch_branch, t) for t in br_tasks]  # the longest first
            cyc_res = list(pool.map(_prefetch_cycles, cyc_tasks))
            br_res = [f.result() for f in br_fut]
    for (st, key), res in zip(cyc, cyc_res):
        st._cycles[key] = distinct_cycles(res)
    for (st, key), res in zip(br, br_res):
        st._branches[key] = res
    return len(cyc) + len(br)


def paper_procedure_frequency(model, speed, state, duration=2.0, dt=None):
    """Frequency (Hz) of the motion from ``state`` under the paper's integration procedure.

    Sec. V: “numerical integration using a variable-step Runge-Kutta algorithm and a time step
    Δt = 1.0 × 10^-5 s”. Our interpretation (the sentence names both a variable step and a
    step size): a fixed-step RK4 with that step. The state is integrated by :func:`shimmylib.integration.simulate` with
    ``method="paper"`` (fixed-step RK4, the nonsmooth terms evaluated at every stage) for
    ``duration`` seconds, and the frequency is the mean over the last half of the periods
    between upward zero crossings of theta (interpolated linearly between steps).
    """
    import numpy as np

    from ..integration import PAPER_TIME_STEP, simulate

    dt = PAPER_TIME_STEP if dt is None else dt
    tr = simulate(model, speed, np.asarray(state, dtype=float), float(duration), method="paper", dt=dt)
    t, th = np.asarray(tr.times), np.asarray(tr.states)[:, 1]
    i = np.where((th[:-1] < 0) & (th[1:] >= 0))[0]
    if len(i) < 3:
        return float("nan")
    tc = t[i] - th[i] * (t[i + 1] - t[i]) / (th[i + 1] - th[i])
    periods_found = np.diff(tc)[len(tc) // 2 - 1 :]
    return float(1.0 / periods_found.mean())


def distinct_cycles(cycles, rtol=1e-6):
    """The cycles sorted by amplitude, each orbit once, at its fundamental period.

    A periodic orbit of period T is also periodic with period 2T, 3T, ...; a full-period
    shooting may return the same orbit traversed n times. Two cycles of equal stability
    whose amplitudes agree to ``rtol`` and whose periods are in an integer ratio (to
    ``rtol``) are one orbit; the one with the shortest period (highest frequency) is kept.
    """
    kept = []
    for c in sorted(cycles, key=lambda c: -c.omega):
        same = False
        for k in kept:
            if bool(k.stable) == bool(c.stable) and abs(k.amplitude - c.amplitude) <= rtol * max(k.amplitude, c.amplitude):
                n = k.omega / c.omega
                if abs(n - round(n)) <= rtol * n and round(n) >= 1:
                    same = True
                    break
        if not same:
            kept.append(c)
    return sorted(kept, key=lambda c: c.amplitude)


def select_cycle(cycles, stability, partner=None):
    """The cycle of the stated stability among ``cycles``.

    Parameters
    ----------
    cycles : list of LimitCycle
    stability : {"stable", "unstable"}
    partner : LimitCycle, optional
        If several cycles have that stability, the one nearest ``partner`` in log amplitude
        (the same branch, by continuity); without a partner, the largest.

    Returns
    -------
    LimitCycle or None
    """
    want = stability == "stable"
    matching = [c for c in cycles if bool(c.stable) == want]
    if not matching:
        return None
    if len(matching) == 1:
        return matching[0]
    if partner is not None:
        return min(matching, key=lambda c: abs(math.log(c.amplitude / partner.amplitude)))
    return max(matching, key=lambda c: c.amplitude)


