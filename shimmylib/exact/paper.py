"""Our interpretation of the paper's integrator (Sec. V names "a variable-step Runge-Kutta
algorithm and a time step" of 1.0e-5 s): classical RK4 with the fixed step, the nonsmooth
terms evaluated at every stage as a naive integrator does (``sgn(0) = 0``, Eq. 99; the
clipped freeplay moment, Eq. 102).

It reads the same mode data as the exact flow (one definition of the force): at each stage
every term's mode is read off the stage state and the field is that mode's affine
``A q + b`` (:meth:`shimmylib.exact.flow.PiecewiseAffineFlow.mode_data`). The loop is
generated as Python source for the system at hand (the mode of each term inlined, each
mode's field a function with its coefficients as constants), so that it runs as fast as
a hand-written loop. It exists to reproduce the paper's numbers, not to be accurate.
"""

import numpy as np

from ..errors import ShimmyInputError
from ..system.nonlinearities import CoulombFriction, FreeplaySpring
from ..system.system import as_system

__all__ = ["PAPER_TIME_STEP", "rk4_paper", "paper_events", "sampled_extrema", "RATE_ZERO", "BAND"]

#: The paper's integration step, Delta t = 1.0e-5 s (Sec. V).
PAPER_TIME_STEP = 1.0e-5
#: Paper-method event kinds: the output's rate changes sign between steps; a band edge is crossed.
RATE_ZERO, BAND = "rate_zero", "band"


def sampled_extrema(x):
    """Indices of the sampled extrema of a sequence (peak detection of the paper method)."""
    x = np.asarray(x)
    return np.flatnonzero(((x[1:-1] >= x[:-2]) & (x[1:-1] > x[2:]))
                          | ((x[1:-1] <= x[:-2]) & (x[1:-1] < x[2:]))) + 1


def _mode_expr(flow, i, var):
    """Python expression of term i's mode at the stage state (sgn(0) = 0; no tolerance)."""
    t = flow.terms[i]
    if isinstance(t, FreeplaySpring):
        x, h = var(t.state), repr(float(t.half_width))
        return f"(1 if {x} > {h} else (-1 if {x} < -{h} else 0))"
    if isinstance(t, CoulombFriction):
        x = var(t.state)
        s = f"(1 if {x} > 0.0 else (-1 if {x} < 0.0 else 0))"
        g = flow.gate.get(i)
        if g is None:
            return s
        gx, gh = var(flow.terms[g].state), repr(float(flow.terms[g].half_width))
        return f"({s} if not (-{gh} < {gx} < {gh}) else 0)"
    raise ShimmyInputError(f"method: the paper integrator has no rule for a {t.kind} term")


def _field_source(A, b, n):
    rows = []
    for i in range(n):
        terms = [(f"x{j}" if A[i, j] == 1.0 else f"{float(A[i, j])!r} * x{j}") for j in range(n) if A[i, j] != 0.0]
        if b[i] != 0.0:
            terms.append(repr(float(b[i])))
        rows.append(" + ".join(terms) if terms else "0.0")
    return f"lambda {', '.join(f'x{j}' for j in range(n))}: ({', '.join(rows)},)"


_CACHE = {}


def _compiled(flow):
    """The generated RK4 loop of a flow (cached per system and speed)."""
    key = (flow.system, flow.speed)
    fn = _CACHE.get(key)
    if fn is not None:
        return fn
    n = flow.n
    var = "x{}".format
    modes = [_mode_expr(flow, i, var) for i in range(len(flow.terms))]
    key_expr = f"({', '.join(modes)},)" if modes else "()"
    # the rate whose sign change is an extremum of the output (theta_dot for Appendix A)
    md0 = flow.mode_data(tuple(0 for _ in flow.terms))
    peak = next((s.unit for s in md0.surfaces if s.unit is not None and s.d == 0.0
                 and any(tg[0] == "peak" for tg in s.tags)), None)
    edges = [(flow.terms[j].state, float(flow.terms[j].half_width)) for j in flow.freeplay]
    xs = ", ".join(var(j) for j in range(n))
    lines = [
        f"def run({xs}, n_steps, dt, record_every, fields, field_of):",
        "    times = [0.0]",
        f"    states = [({xs},)]",
        "    events = []",
        "    h2 = 0.5 * dt",
        "    h6 = dt / 6.0",
        "    for k in range(1, n_steps + 1):",
    ]

    def stage(tag, src):
        # derivative k{tag}_j at the state given by expressions src[j]
        out = []
        names = [f"s{tag}_{j}" for j in range(n)]
        for j in range(n):
            out.append(f"        {names[j]} = {src[j]}")
        sub = {var(j): names[j] for j in range(n)}
        kx = key_expr
        for j in reversed(range(n)):
            kx = kx.replace(var(j), sub[var(j)])
        out.append(f"        key = {kx}")
        out.append("        f = fields.get(key)")
        out.append("        if f is None:")
        out.append("            f = field_of(key)")
        out.append(f"        {', '.join(f'k{tag}_{j}' for j in range(n))}, = f({', '.join(names)})")
        return out

    lines += stage(1, [var(j) for j in range(n)])
    lines += stage(2, [f"{var(j)} + h2 * k1_{j}" for j in range(n)])
    lines += stage(3, [f"{var(j)} + h2 * k2_{j}" for j in range(n)])
    lines += stage(4, [f"{var(j)} + dt * k3_{j}" for j in range(n)])
    for j in range(n):
        lines.append(f"        n{j} = {var(j)} + h6 * (k1_{j} + 2 * k2_{j} + 2 * k3_{j} + k4_{j})")
    if peak is not None:
        lines.append(f"        if (n{peak} > 0) != ({var(peak)} > 0) and {var(peak)} != 0.0:")
        lines.append(f"            events.append((k, '{RATE_ZERO}', {var(peak)}, n{peak}))")
    for st, h in edges:
        for lev in (h, -h):
            lines.append(f"        if (n{st} > {lev!r}) != ({var(st)} > {lev!r}):")
            lines.append(f"            events.append((k, '{BAND}', {var(st)} - {lev!r}, n{st} - {lev!r}))")
    lines.append(f"        {xs}, = {', '.join(f'n{j}' for j in range(n))},")
    lines.append("        if k % record_every == 0 or k == n_steps:")
    lines.append("            times.append(k * dt)")
    lines.append(f"            states.append(({xs},))")
    lines.append("    return times, states, events")
    ns = {}
    exec(compile("\n".join(lines), f"<rk4 {flow.system.name or 'system'}>", "exec"), ns)  # noqa: S102
    fields = {}

    def field_of(mode_key):
        md = flow.mode_data(tuple(int(m) for m in mode_key))
        f = eval(_field_source(md.A, md.b, n))  # noqa: S307 - generated from the mode's numbers
        fields[mode_key] = f
        return f

    fn = (ns["run"], fields, field_of)
    if len(_CACHE) > 64:
        _CACHE.clear()
    _CACHE[key] = fn
    return fn


def rk4_paper(system, speed, q0, t_end, dt, record_every):
    """Classical RK4 with a fixed step, nonsmooth terms evaluated at every stage (Sec. V).

    Returns
    -------
    times, states, events
        ``events`` are (step, kind, value before, value after) for sign changes between steps.
    """
    from .flow import PiecewiseAffineFlow

    system = as_system(system)
    flow = PiecewiseAffineFlow(system, speed)
    run, fields, field_of = _compiled(flow)
    n_steps = int(round(t_end / dt))
    times, states, events = run(*(float(x) for x in q0), n_steps, dt, record_every, fields, field_of)
    return np.array(times), np.array(states), events


def paper_events(events, dt, n):
    """SwitchEvents of the paper method, times by linear interpolation within the step."""
    from .flow import SwitchEvent

    out = []
    for k, kind, f0, f1 in events:
        frac = f0 / (f0 - f1) if f1 != f0 else 0.0
        out.append(SwitchEvent((k - 1 + frac) * dt, np.full(n, np.nan), kind))
    return out
