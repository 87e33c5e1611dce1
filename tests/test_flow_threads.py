"""The exact flow in concurrent threads of one process (a Dask worker with several threads, a
user's thread pool): each thread's propagations are those of a lone thread, bit for bit.

The flows of one system share mutable parts (the modes built at each speed, the driver's tables
and work arrays: rows added on first sight, events written during a propagation); a thread holds
the system's lock while it uses them (``flow._one_thread_at_a_time``). Without it, four threads
at the same speeds crash (IndexError, ZeroDivisionError) or, in most runs, all get other numbers.
"""

import sys
import threading

import numpy as np

from shimmylib.exact import flow as flow_mod
from shimmylib.parameters import appendix_b
from shimmylib.system import appendix_a_system

SYSTEM = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
SPEEDS = (150.0, 180.0, 200.0, 230.0)  # m/s, below and above V0 = 196 m/s
HORIZON = 0.4  # s: several cycles, dozens of events


def _start():
    q0 = np.zeros(SYSTEM.n_states)
    q0[SYSTEM.output] = 4e-4
    return q0


def _propagations():
    """(q, Phi, dq/dV, event times) at each speed, in a fresh flow of this thread."""
    out = []
    for v in SPEEDS:
        res = flow_mod.PiecewiseAffineFlow(SYSTEM, v).propagate(_start(), HORIZON, jacobian=True, speed_derivative=True)
        out.append((res.q.copy(), res.Phi.copy(), np.array(res.dq_dspeed), np.array([e.time for e in res.events])))
    return out


def _equal(a, b):
    return all(all(np.array_equal(x, y) for x, y in zip(pa, pb)) for pa, pb in zip(a, b))


def test_threads_propagating_the_same_gear_at_the_same_speeds_get_a_lone_threads_numbers():
    flow_mod.clear_caches()
    alone = _propagations()
    assert all(len(p[3]) > 10 for p in alone), "each propagation crosses many switching surfaces"
    flow_mod.clear_caches()  # the threads build the tables anew, at once
    results, errors = {}, []
    start = threading.Barrier(4)

    def work(k):
        try:
            start.wait()
            results[k] = [_propagations() for _ in range(3)]
        except Exception as exc:  # noqa: BLE001 - reported below, with the thread
            errors.append(f"thread {k}: {exc!r}")

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter allows
    try:
        threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=300)
    finally:
        sys.setswitchinterval(old)
    assert not errors, errors
    assert sorted(results) == [0, 1, 2, 3]
    differing = [(k, r) for k, runs in results.items() for r, got in enumerate(runs) if not _equal(got, alone)]
    assert not differing, f"(thread, run) whose numbers differ from a lone thread's: {differing}"


def test_a_shooting_evaluation_in_one_thread_is_read_in_another():
    """Newton's evaluation in a worker thread, its events and peak read in the calling thread (as a
    thread pool returns a problem to its caller): the same as in one thread."""
    from shimmylib.exact.section import ShootingProblem

    def evaluated(problem, x, in_thread):
        if in_thread:
            t = threading.Thread(target=problem.newton_eval, args=(x,))
            t.start()
            t.join(timeout=60)
        else:
            problem.newton_eval(x)
        return problem.last_peak(), [(e.kind, e.time) for e in problem.last[1].events]

    flow_mod.clear_caches()
    p = ShootingProblem(SYSTEM, 230.0, half=True)
    x = p.x_of(p.section_state(4e-4), np.pi / p.omega_lin)
    alone = evaluated(p, x, False)
    assert len(alone[1]) >= 2 and alone[0] > 0
    flow_mod.clear_caches()
    p = ShootingProblem(SYSTEM, 230.0, half=True)
    assert evaluated(p, x, True) == alone
