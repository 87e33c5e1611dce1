"""The exact flow in concurrent threads of one process (a Dask worker with several threads, a
user's thread pool): each thread's propagations are those of a lone thread, bit for bit.

The driver's tables and work arrays are mutable (rows added on first sight, events written
during a propagation); each thread has its own (:class:`shimmylib.exact.flow._TableView`), so
threads that propagate the same gear at the same speeds do not write into each other's.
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
