"""The ``shimmy`` command line (the contract of ``design.md``).

``shimmy`` and ``python -m shimmylib`` are the same program. Quantities are pint strings
(``"100 lbf*in"``, ``"1e-4 rad"``). Every command takes ``--params FILE`` (a TOML gear
file; default: Appendix B) and ``--json``. Bad input exits with status 2 and one line on
standard error naming the parameter; never a traceback.
"""

import argparse
import json
import os
import sys

from . import api
from .errors import ShimmyInputError
from .units import Q_

__all__ = ["main", "build_parser"]

_EPILOG = """examples:
  shimmy critical --json
  shimmy limit-cycles --speed-ratio 1.32 --coulomb "100 lbf*in" --freeplay "1e-4 rad" --method perturbation
  shimmy branch --coulomb "100 lbf*in" --freeplay "1e-4 rad" --from 0.5 --to 2.0 --method shooting --json
  shimmy map --vary coulomb_friction --from "20 lbf*in" --to "400 lbf*in" --freeplay "1e-4 rad" --json
  shimmy design --speed-ratio 1.32 --max-speed-ratio 1.5 --coulomb "100 lbf*in" --freeplay "1e-4 rad" --json
  shimmy report
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise ShimmyInputError(f"{self.prog}: {message}")


def _common(p):
    p.add_argument("--params", metavar="FILE", default=None, help="TOML gear file (default: Appendix B of the paper)")
    p.add_argument("--json", action="store_true", help="print JSON (the stable contract) instead of a table")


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
    p.add_argument("--method", choices=tuple(api.CYCLE_METHODS), default=api.DEFAULT_METHOD,
                   help="how the cycles are found (default: %(default)s, the paper's multiple scales)")

    p = sub.add_parser("branch", help="a branch of limit cycles against ground speed, with turning points")
    _common(p)
    _nonlinear(p)
    p.add_argument("--from", dest="ratio_from", type=float, required=True, metavar="R1", help="lowest V/V0")
    p.add_argument("--to", dest="ratio_to", type=float, required=True, metavar="R2", help="highest V/V0")
    p.add_argument("--method", choices=tuple(api.BRANCH_METHODS), default=api.DEFAULT_METHOD,
                   help="how the branch is found (default: %(default)s, the paper's multiple scales)")

    p = sub.add_parser("map", help="stability map in (V, p): Hopf and fold curves of a named parameter")
    _common(p)
    _nonlinear(p)
    p.add_argument("--vary", required=True, metavar="NAME",
                   help="the parameter varied: coulomb_friction, freeplay, torsional_damping or any gear parameter")
    p.add_argument("--from", dest="value_from", required=True, metavar="Q", help="lowest value, e.g. '20 lbf*in'")
    p.add_argument("--to", dest="value_to", required=True, metavar="Q", help="highest value, e.g. '400 lbf*in'")
    p.add_argument("--method", choices=("perturbation", "shooting"), default=api.DEFAULT_METHOD,
                   help="how the fold curves are found (default: %(default)s)")

    p = sub.add_parser("design", help="largest safe disturbance at a speed; damping/friction/freeplay limits up to a speed")
    _common(p)
    _nonlinear(p)
    at = p.add_mutually_exclusive_group()
    at.add_argument("--speed-ratio", type=float, metavar="R", help="speed of the safe-disturbance answer, V/V0")
    at.add_argument("--speed", metavar="Q", help="the same as a quantity, e.g. '8 m/s'")
    up = p.add_mutually_exclusive_group()
    up.add_argument("--max-speed-ratio", type=float, metavar="R", help="maximum speed of the design limits, V/V0")
    up.add_argument("--max-speed", metavar="Q", help="the same as a quantity")
    p.add_argument("--method", choices=("perturbation", "shooting"), default=api.DEFAULT_METHOD,
                   help="how the cycles and folds are found (default: %(default)s)")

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
    from .api import critical_speeds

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
    cycles = api.limit_cycles(model, speed, method=args.method)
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
    branch = api.branch(model, r1 * V0, r2 * V0, method=args.method)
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


def _unit_of(text, name):
    """The unit written in a quantity string (``"20 lbf*in"`` -> ``"lbf*in"``)."""
    import re

    from .units import quantity

    quantity(text, name)  # a readable quantity, or a one-line error naming ``name``
    m = re.match(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*(.*?)\s*$", str(text))
    unit = m.group(3) if m else ""
    if not unit:
        raise ShimmyInputError(f"{name}: got '{text}'; expected a quantity with units, such as '20 lbf*in'")
    return unit


def _map(args, out):
    from .maps import parameter_kind, parameter_to_si

    parameter_kind(args.vary)
    lo = parameter_to_si(args.vary, args.value_from)
    hi = parameter_to_si(args.vary, args.value_to)
    unit = _unit_of(args.value_from, "from")
    result = api.stability_map(_model(args), args.vary, lo, hi, method=args.method)
    data = result.as_dict(unit)
    if args.json:
        json.dump(data, out, indent=2)
        out.write("\n")
        return
    out.write(f"map of {args.vary} from {args.value_from} to {args.value_to}, method: {args.method}\n")
    if not data["curves"]:
        out.write("no curve in this range\n")
    for c in data["curves"]:
        pts = c["points"]
        out.write(f"{c['kind']} curve ({c['method']}), {len(pts)} points; {c['end_reason']}\n")
        for p in pts[:: max(len(pts) // 12, 1)]:
            out.write(f"  V/V0 {p['speed_ratio']:9.5f}   {args.vary} {p['value']:12.6g} {unit}   "
                      f"theta peak {p['amplitude_rad']:.4g} rad\n")
    for e in data["fold_ends"]:
        out.write(f"fold curve ends at V/V0 = {e['speed_ratio']:.6g}, {args.vary} = {e['value']:.6g} {unit}\n")


def _design(args, out):
    from .linear import linear_shimmy_speed
    from .units import to_si

    model = _model(args)
    V0 = linear_shimmy_speed(model).speed

    def speed_of(ratio, text, name):
        if text is not None:
            return to_si(text, "speed", name, strictly_positive=True)
        if ratio is not None:
            return _positive_ratio(name, ratio) * V0
        return None

    speed = speed_of(args.speed_ratio, args.speed, "speed-ratio" if args.speed is None else "speed")
    vmax = speed_of(args.max_speed_ratio, args.max_speed, "max-speed-ratio" if args.max_speed is None else "max-speed")
    if speed is None and vmax is None:
        raise ShimmyInputError("design: give --speed-ratio/--speed, --max-speed-ratio/--max-speed, or both")
    data = api.design(model, speed, vmax, method=args.method)
    if args.json:
        json.dump(data, out, indent=2)
        out.write("\n")
        return
    if speed is not None:
        a = data["largest_safe_disturbance_rad"]
        out.write(f"at V/V0 = {data['speed_ratio']:.6g}: {data['safe_disturbance']}"
                  f"{'' if a is None else f'; largest safe disturbance {a:.6g} rad'}\n")
    if vmax is not None:
        out.write(f"no divergent shimmy up to V/V0 = {data['max_speed_ratio']:.6g} ({args.method}):\n")
        for d in data["limits"]:
            v = "none in the range searched" if d["value"] is None else f"{d['value']:.6g} {d['unit']}"
            out.write(f"  {d['parameter']:18s} {d['bound']:8s} {v}   {d['note']}\n")


def _report(args, out):
    from .report import build_report

    build_report(output_dir=args.output)


_COMMANDS = {"critical": _critical, "limit-cycles": _limit_cycles, "branch": _branch, "map": _map,
             "design": _design, "report": _report}


def main(argv=None, out=None):
    """Run ``shimmy``; returns the exit status (0 ok, 2 bad input, 1 a failed computation)."""
    out = out or sys.stdout
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(out)
            return 2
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
    except Exception as exc:  # a computation that failed: one line, not a traceback (SHIMMY_DEBUG=1 shows it)
        if os.environ.get("SHIMMY_DEBUG"):
            raise
        print(f"shimmy: error: {type(exc).__name__}: {exc}".splitlines()[0], file=sys.stderr)
        return 1
    return 0
