"""The ``shimmy`` command line (the contract of ``design.md``).

``shimmy`` and ``python -m shimmylib`` are the same program. Quantities are pint strings
(``"100 lbf*in"``, ``"1e-4 rad"``). Every command takes ``--params FILE`` (a TOML gear
file; default: Appendix B) and ``--json``. Bad input exits with status 2 and one line on
standard error naming the parameter; never a traceback.
"""

import argparse
import contextlib
import json
import os
import sys

from .errors import ShimmyInputError
from .units import Q_

__all__ = ["main", "build_parser"]

_EPILOG = """examples:
  shimmy critical --json
  shimmy limit-cycles --speed-ratio 1.32 --coulomb "100 lbf*in" --freeplay "1e-4 rad" --method perturbation
  shimmy branch --coulomb "100 lbf*in" --freeplay "1e-4 rad" --from 0.5 --to 2.0 --method shooting --json
  shimmy report
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise ShimmyInputError(f"{self.prog}: {message}")


def _common(p):
    p.add_argument("--params", metavar="FILE", default=None, help="TOML gear file (default: Appendix B of the paper)")
    p.add_argument("--json", action="store_true", help="print JSON (the stable contract) instead of a table")
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="wall-clock budget of the command, s (default 600); the exact methods also refuse, "
                        "with one line, a speed needing over 2.5e4 flow steps per period (shimmylib.budget)")


def _nonlinear(p, required=False):
    p.add_argument("--coulomb", default="0 lbf*in", required=required, metavar="Q", help="Coulomb friction moment C_cf, e.g. '100 lbf*in' (default 0)")
    p.add_argument("--freeplay", default="0 rad", required=required, metavar="Q", help="torsional freeplay theta_fp, e.g. '1e-4 rad' (default 0)")
    p.add_argument(
        "--ungated-friction",
        action="store_true",
        help="keep friction on inside the freeplay band (default: off there, Eq. 99, the paper's choice)",
    )


def build_parser():
    """The argument parser of ``shimmy``."""
    parser = _Parser(
        prog="shimmy",
        description="Nonlinear wheel shimmy after Gordon (2002): critical speeds, limit cycles, branches.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("critical", help="every critical speed of the linear gear, with frequency and crossing")
    _common(p)

    p = sub.add_parser("limit-cycles", help="all limit cycles at one ground speed")
    _common(p)
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--speed-ratio", type=float, metavar="R", help="ground speed as V/V0")
    where.add_argument("--speed", metavar="Q", help="ground speed as a quantity, e.g. '200 in/s' or '5 m/s'")
    _nonlinear(p)
    p.add_argument("--method", choices=("perturbation", "shooting", "integration"), default="perturbation")

    p = sub.add_parser("branch", help="a branch of limit cycles against ground speed, with turning points")
    _common(p)
    _nonlinear(p)
    p.add_argument("--from", dest="ratio_from", type=float, required=True, metavar="R1", help="lowest V/V0")
    p.add_argument("--to", dest="ratio_to", type=float, required=True, metavar="R2", help="highest V/V0")
    p.add_argument("--method", choices=("perturbation", "shooting"), default="perturbation")

    p = sub.add_parser("sweep", help="a Monte Carlo tolerance study over gear parameters, on Dask (resumable CSV)")
    _common(p)
    _nonlinear(p)
    from .sweep import add_arguments

    add_arguments(p)

    p = sub.add_parser("report", help="run every notebook into reports/ (what `make report` does)")
    p.add_argument("--output", default="reports", metavar="DIR", help="report directory (default reports/)")
    return parser


def _model(args):
    from .model import ShimmyModel
    from .parameters import APPENDIX_B_FILE, load_gear, nonlinearities_from

    gear = load_gear(args.params or APPENDIX_B_FILE)
    nonlinear = nonlinearities_from(
        getattr(args, "coulomb", "0 N*m"),
        getattr(args, "freeplay", "0 rad"),
        friction_gated_by_freeplay=not getattr(args, "ungated_friction", False),
    )
    return ShimmyModel(gear, nonlinear)


def _positive_ratio(name, value):
    if not (value == value and 0 < value < float("inf")):
        raise ShimmyInputError(f"{name}: got {value!r}; expected a speed ratio V/V0 greater than zero")
    return value


def _critical(args, out):
    from .linear import critical_speeds

    speeds = critical_speeds(_model(args))
    if args.json:
        json.dump({"critical_speeds": [c.as_dict() for c in speeds]}, out, indent=2)
        out.write("\n")
        return
    if not speeds:
        out.write("no critical speed: the linear gear is stable at every speed scanned\n")
    out.write(f"{'V (m/s)':>12} {'V (in/s)':>12} {'V (ft/s)':>12} {'omega (rad/s)':>14} {'f (Hz)':>9}  crossing\n")
    for c in speeds:
        out.write(
            f"{c.speed:12.6g} {Q_(c.speed, 'm/s').to('in/s').m:12.6g} {Q_(c.speed, 'm/s').to('ft/s').m:12.6g} "
            f"{c.omega:14.6g} {c.frequency_hz:9.5g}  {c.crossing}\n"
        )


def _limit_cycles(args, out):
    from .linear import linear_shimmy_speed
    from .units import to_si

    model = _model(args)
    V0 = linear_shimmy_speed(model).speed
    if args.speed is not None:
        speed = to_si(args.speed, "speed", "speed", strictly_positive=True)
        ratio = speed / V0
    else:
        ratio = _positive_ratio("speed-ratio", args.speed_ratio)
        speed = ratio * V0
    _budget_and_notes(model, speed, "speed" if args.speed is not None else "speed-ratio", V0, args.method)
    if args.method == "perturbation":
        from .multiple_scales import limit_cycles

        cycles = limit_cycles(model, speed)
    elif args.method == "shooting":
        from .orbits import limit_cycles

        cycles = limit_cycles(model, speed)
    else:
        from .integration import stable_limit_cycle

        found = stable_limit_cycle(model, speed)
        cycles = [] if found is None else [found]
    cycles = sorted(cycles, key=lambda c: c.amplitude)
    if args.json:
        json.dump({"speed_ratio": ratio, "limit_cycles": [c.as_dict() for c in cycles]}, out, indent=2)
        out.write("\n")
        return
    out.write(f"V/V0 = {ratio:.6g} (V = {speed:.6g} m/s = {Q_(speed, 'm/s').to('in/s').m:.6g} in/s), method: {args.method}\n")
    if not cycles:
        out.write("no limit cycle\n")
    for c in cycles:
        out.write(f"  theta peak {c.amplitude:.6g} rad   f {c.frequency_hz:.6g} Hz   {'stable' if c.stable else 'unstable'}\n")


def _branch(args, out):
    from .linear import linear_shimmy_speed

    model = _model(args)
    r1 = _positive_ratio("from", args.ratio_from)
    r2 = _positive_ratio("to", args.ratio_to)
    if not r1 < r2:
        raise ShimmyInputError(f"to: got {r2!r}; expected a speed ratio above --from {r1!r}")
    V0 = linear_shimmy_speed(model).speed
    _budget_and_notes(model, r2 * V0, "to", V0, args.method)
    if args.method == "perturbation":
        from .multiple_scales import perturbation_branch

        branch = perturbation_branch(model, r1 * V0, r2 * V0)
    else:
        from .orbits import continue_branch

        branch = continue_branch(model, r1 * V0, r2 * V0)
    data = branch.as_dict()
    if args.json:
        json.dump(data, out, indent=2)
        out.write("\n")
        return
    out.write(f"{len(data['points'])} points, method: {args.method}; {data.get('end_reason', '')}\n")
    out.write(f"{'V/V0':>10} {'theta peak (rad)':>17} {'f (Hz)':>9}  stability\n")
    for p in data["points"]:
        out.write(f"{p['speed_ratio']:10.5f} {p['amplitude_rad']:17.6g} {p['frequency_hz']:9.5g}  {'stable' if p['stable'] else 'unstable'}\n")
    for t in data["turning_points"]:
        out.write(f"turning point: V/V0 = {t['speed_ratio']:.5f}, theta peak = {t['amplitude_rad']:.6g} rad\n")


def _budget_and_notes(model, speed, name, V0, method):
    """Refuse a speed the exact methods cannot do within budget; note a speed past the stabilizing one."""
    from . import budget

    if method != "perturbation":
        budget.check_exact(model, speed, name, V0, method)
    for note in budget.speed_notes(model, speed, V0):
        print(f"shimmy: note: {note}", file=sys.stderr)


def _report(args, out):
    from .report import build_report

    build_report(output_dir=args.output)


def _sweep(args, out):
    from .sweep import command

    command(args, out)


_COMMANDS = {"critical": _critical, "limit-cycles": _limit_cycles, "branch": _branch, "sweep": _sweep,
             "report": _report}
#: Commands with no wall-clock budget unless --time-limit is given (long by design, resumable or atomic).
_UNTIMED = ("sweep", "report")


class _TimeBudget(Exception):
    pass


@contextlib.contextmanager
def _time_budget(seconds, untimed=False):
    """Stop the command after ``seconds`` of wall-clock time (default budget.DEFAULT_TIME_LIMIT) with one line."""
    import signal
    import threading

    from .budget import DEFAULT_TIME_LIMIT

    if seconds is None and untimed:
        yield
        return
    seconds = DEFAULT_TIME_LIMIT if seconds is None else seconds
    if not (seconds == seconds and seconds > 0):
        raise ShimmyInputError(f"time-limit: got {seconds!r}; expected a number of seconds above 0")
    if not hasattr(signal, "setitimer") or threading.current_thread() is not threading.main_thread():
        yield  # no alarm off the main thread: the structural budgets still hold
        return

    def on_alarm(signum, frame):
        raise _TimeBudget(f"time-limit: stopped after {seconds:g} s without an answer (raise it with --time-limit S)")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, min(seconds, 1e9))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def main(argv=None, out=None):
    """Run ``shimmy``; returns the exit status (0 ok, 2 bad input, 1 a failed computation)."""
    out = out or sys.stdout
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(out)
            return 2
        with _time_budget(getattr(args, "time_limit", None), untimed=args.command in _UNTIMED):
            _COMMANDS[args.command](args, out)
    except ShimmyInputError as exc:
        print(f"shimmy: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (``shimmy ... | head``): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("shimmy: interrupted", file=sys.stderr)
        return 130
    except _TimeBudget as exc:
        print(f"shimmy: error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # a computation that failed: one line, not a traceback (SHIMMY_DEBUG=1 shows it)
        if os.environ.get("SHIMMY_DEBUG"):
            raise
        print(f"shimmy: error: {type(exc).__name__}: {exc}".splitlines()[0], file=sys.stderr)
        return 1
    return 0
