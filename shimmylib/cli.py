"""The ``shimmy`` command line (the contract of ``docs/cli.md``).

``shimmy`` and ``python -m shimmylib`` are the same program. Quantities are pint strings
(``"100 lbf*in"``, ``"1e-4 rad"``). Every command takes ``--params FILE`` (a TOML gear
file; default: Appendix B) and ``--json``. Bad input exits with status 2 and one line on
standard error naming the parameter; never a traceback.
"""

import argparse
import contextlib
import json
import math
import os
import sys
import warnings

from . import api
from .errors import ShimmyInputError
from .progress import working
from .units import Q_, to_si

__all__ = ["main", "build_parser"]

_EPILOG = """defaults (and where they come from):
  --params      data/appendix_b.toml, the gear of Appendix B (Table B2) of the paper
  --coulomb     the gear file's [nonlinear] coulomb_friction, else 0 (Appendix B's file: 100 lbf*in)
  --freeplay    the gear file's [nonlinear] freeplay, else 0 (Appendix B's file gives none)
  --method      perturbation (the paper's multiple scales; needs a destabilizing critical speed V0)
  a gear file holds [gear] (required), [nonlinear] (the defaults above) and [paper_si] (printed SI
  values, checked against the others); anything else in it is refused, nothing is ignored.
  Speeds are absolute ('20 m/s') or ratios V/V0 where the gear has a V0.

examples:
  shimmy critical --json
  shimmy limit-cycles --speed-ratio 1.32 --coulomb "100 lbf*in" --freeplay "1e-4 rad" --method perturbation
  shimmy limit-cycles --params gear.toml --speed "20 m/s" --coulomb "5 N*m" --freeplay "2e-4 rad" --method shooting
  shimmy branch --coulomb "100 lbf*in" --freeplay "1e-4 rad" --from 0.5 --to 2.0 --method shooting --json
  shimmy branch --params gear.toml --coulomb "5 N*m" --freeplay "2e-4 rad" --from "5 m/s" --to "40 m/s" --method shooting
  shimmy map --vary coulomb_friction --from "20 lbf*in" --to "400 lbf*in" --freeplay "1e-4 rad" --json
  shimmy design --speed-ratio 1.32 --max-speed-ratio 1.5 --coulomb "100 lbf*in" --freeplay "1e-4 rad" --json
  shimmy report
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        raise ShimmyInputError(f"{self.prog}: {message}")


def _common(p):
    p.add_argument("--params", metavar="FILE", default=None,
                   help="TOML gear file (default: data/appendix_b.toml, Appendix B of the paper)")
    p.add_argument("--json", action="store_true", help="print JSON (the stable contract) instead of a table")
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="wall-clock budget of the command, s (default 600); the exact methods also refuse, "
                        "with one line, a speed needing over 2.5e4 flow steps per period (shimmylib.budget)")


def _nonlinear(p):
    p.add_argument("--coulomb", default=None, metavar="Q",
                   help="Coulomb friction moment C_cf, e.g. '100 lbf*in' (default: [nonlinear] coulomb_friction "
                        "of the gear file, else 0; Appendix B's file gives 100 lbf*in)")
    p.add_argument("--freeplay", default=None, metavar="Q",
                   help="torsional freeplay theta_fp, e.g. '1e-4 rad' (default: [nonlinear] freeplay of the gear "
                        "file, else 0; Appendix B's file gives none)")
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

    p = sub.add_parser("limit-cycles", help="all limit cycles at one ground speed", epilog=_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(p)
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--speed-ratio", type=float, metavar="R", help="ground speed as V/V0 (needs a gear with a V0)")
    where.add_argument("--speed", metavar="Q", help="ground speed as a quantity, e.g. '200 in/s' or '20 m/s'")
    _nonlinear(p)
    p.add_argument("--method", choices=tuple(api.CYCLE_METHODS), default=api.DEFAULT_METHOD,
                   help="how the cycles are found (default: %(default)s, the paper's multiple scales; shooting "
                        "finds stable and unstable cycles, integration only a stable one)")
    p.add_argument("--initial-amplitude", default=None, metavar="Q",
                   help="--method integration only: the start, peak theta on the linear mode, e.g. '1e-3 rad' "
                        "(default: 10 x max(theta_fp, C_cf/k_theta), or 1e-3 rad for a linear gear)")

    p = sub.add_parser("branch", help="a branch of limit cycles against ground speed, with turning points",
                       epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(p)
    _nonlinear(p)
    p.add_argument("--from", dest="speed_from", required=True, metavar="S1",
                   help="start speed: a ratio V/V0 (e.g. 0.5) or a speed with units (e.g. '5 m/s')")
    p.add_argument("--to", dest="speed_to", required=True, metavar="S2",
                   help="end speed, above --from: a ratio V/V0 or a speed with units")
    p.add_argument("--method", choices=tuple(api.BRANCH_METHODS), default=api.DEFAULT_METHOD,
                   help="how the branch is found (default: %(default)s, the paper's multiple scales; shooting "
                        "continues exact orbits)")
    p.add_argument("--to-end", action="store_true",
                   help="continue on past --to and through every fold until the branch ends, within 0.1 x --from "
                        "to 10 x --to (default: stop at --to)")

    p = sub.add_parser("map", help="stability map in (V, p): Hopf and fold curves of a named parameter")
    _common(p)
    _nonlinear(p)
    p.add_argument("--vary", required=True, metavar="NAME",
                   help="the parameter varied: coulomb_friction, freeplay, torsional_damping or any gear parameter")
    p.add_argument("--from", dest="value_from", required=True, metavar="Q", help="lowest value, e.g. '20 lbf*in'")
    p.add_argument("--to", dest="value_to", required=True, metavar="Q", help="highest value, e.g. '400 lbf*in'")
    from .maps.assemble import MAP_METHODS

    p.add_argument("--method", choices=MAP_METHODS, default=api.DEFAULT_METHOD,
                   help="how the fold curves are found (default: %(default)s)")

    p = sub.add_parser("design", help="largest safe disturbance at a speed; damping/friction/freeplay limits (or any "
                       "named parameter's, --vary) up to a speed")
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
    p.add_argument("--vary", metavar="NAME",
                   help="only this parameter's limit up to the maximum speed: any named parameter, e.g. "
                        "damper.coefficient (a gear file's entry.field); needs --from and --to")
    p.add_argument("--from", dest="value_from", metavar="Q", help="with --vary: lowest value searched")
    p.add_argument("--to", dest="value_to", metavar="Q", help="with --vary: highest value searched")

    p = sub.add_parser("sweep", help="a Monte Carlo tolerance study over gear parameters, on Dask (resumable CSV)")
    _common(p)
    _nonlinear(p)
    from .sweep import add_arguments

    add_arguments(p)

    p = sub.add_parser("report", help="run every notebook into reports/ (what `make report` does)")
    p.add_argument("--output", default="reports", metavar="DIR", help="report directory (default reports/)")
    return parser


class _Context:
    """The system of the command line, where its nonlinear values came from, and its V0 (or None)."""

    def __init__(self, args):
        self.file = args.params
        if args.params is not None and not args.params.strip():  # (a missing, unreadable or not-TOML file:
            # system_from_file's one line naming params)
            raise ShimmyInputError("params: got ''; expected a gear file (omit --params for Appendix B)")
        self.model, self.sources = api.system_from_file(
            args.params,
            coulomb_friction=getattr(args, "coulomb", None),
            freeplay=getattr(args, "freeplay", None),
            friction_gated_by_freeplay=not getattr(args, "ungated_friction", False),
        )
        self.critical = api.reference_speed(self.model)

    @property
    def v0(self):
        return None if self.critical is None else self.critical.speed

    def no_v0(self):
        from .linear import DEFAULT_SPEED_RANGE, speed_range_stability

        lo, hi = DEFAULT_SPEED_RANGE
        state = api.STABILITY_WORDS[speed_range_stability(self.model, DEFAULT_SPEED_RANGE)]
        return f"this gear has no destabilizing critical speed V0 between {lo:g} and {hi:g} m/s (the linear gear is {state})"

    def ratio(self, speed):
        return None if self.v0 is None else speed / self.v0

    def speed(self, text, name):
        """A speed argument: a plain number is a ratio V/V0, anything else a quantity; returns (m/s, label)."""
        try:
            r = float(text)
        except ValueError:
            v = to_si(text, "speed", name, strictly_positive=True)
            return v, f"{text!r}"
        if not (r == r and 0 < r < float("inf")):
            raise ShimmyInputError(f"{name}: got {r!r}; expected a speed ratio V/V0 greater than zero, or a speed with units")
        if self.v0 is None:
            raise ShimmyInputError(f"{name}: got the ratio {r!r}, but {self.no_v0()}; give a speed with units, e.g. '20 m/s'")
        return r * self.v0, f"{r!r}"

    def header(self):
        nl = self.model.nonlinear
        name = self.file or "data/appendix_b.toml (Appendix B)"
        return (f"gear: {name}; C_cf = {nl.coulomb_friction:.6g} N*m ({self.sources['coulomb_friction']}), "
                f"theta_fp = {nl.freeplay:.6g} rad ({self.sources['freeplay']})\n")

    def as_dict(self):
        nl = self.model.nonlinear
        return {"gear_file": self.file or "appendix_b.toml", "coulomb_friction_n_m": nl.coulomb_friction,
                "freeplay_rad": nl.freeplay, "sources": dict(self.sources), "V0_m_s": self.v0}


def _positive_ratio(name, value):
    if not (value == value and 0 < value < float("inf")):
        raise ShimmyInputError(f"{name}: got {value!r}; expected a speed ratio V/V0 greater than zero")
    return value


def _speed_words(ctx, speed):
    r = ctx.ratio(speed)
    where = f"V = {speed:.6g} m/s = {Q_(speed, 'm/s').to('in/s').m:.6g} in/s"
    return where + (f" (V/V0 = {r:.6g}, V0 = {ctx.v0:.6g} m/s)" if r is not None else " (no V0: absolute speed)")


def _annotate(ctx, cycle, method):
    """The per-result notes of issue 12: model range for every method, validity for perturbation."""
    d = {"speed_m_s": cycle.speed, "speed_ratio": ctx.ratio(cycle.speed), **cycle.as_dict(),
         "in_model_range": api.in_model_range(cycle.amplitude)}
    if method == "perturbation" and ctx.critical is not None:
        d["validity"] = api.perturbation_validity(cycle, ctx.critical)
    return d


def _flags(d):
    words = []
    if not d["in_model_range"]:
        words.append(f"outside the model's range (> {math.degrees(api.MODEL_ANGLE_LIMIT):g} deg)")
    v = d.get("validity")
    if v is not None:
        words.append(f"|V-V0|/V0 {v['speed_offset']:.3g}, |w-w0|/w0 {v['frequency_shift']:.3g}"
                     + ("" if v["within_bounds"] else ": check with --method shooting"))
    return ("  [" + "; ".join(words) + "]") if words else ""


def _legend(items, method, out):
    if method == "perturbation" and any(not d["validity"]["within_bounds"] for d in items if "validity" in d):
        b = api.VALIDITY_BOUNDS
        out.write(f"validity: past |V-V0|/V0 = {b['speed_offset']:g} or |w-w0|/w0 = {b['frequency_shift']:g} a "
                  f"perturbation result should be checked with --method shooting ({api.VALIDITY_REASON})\n")
    if any(not d["in_model_range"] for d in items):
        out.write(f"model range: results above {api.MODEL_ANGLE_LIMIT:.4g} rad are outside the model's range "
                  f"({api.MODEL_RANGE_REASON})\n")


def _critical(args, out):
    from .linear import DEFAULT_SPEED_RANGE, speed_range_stability

    ctx = _Context(args)
    speeds = api.critical_speeds(ctx.model)
    state = None if speeds else speed_range_stability(ctx.model, DEFAULT_SPEED_RANGE)
    if args.json:
        data = {"critical_speeds": [c.as_dict() for c in speeds]}
        if state is not None:  # with no crossing, say what the eigenvalues show
            data["linear_gear"] = api.STABILITY_WORDS[state]
        json.dump(data, out, indent=2)
        out.write("\n")
        return
    if not speeds:
        lo, hi = DEFAULT_SPEED_RANGE
        out.write(f"no critical speed between {lo:g} and {hi:g} m/s: the linear gear is {api.STABILITY_WORDS[state]} "
                  "(from its eigenvalues)\n")
        return
    out.write(f"{'V (m/s)':>12} {'V (in/s)':>12} {'V (ft/s)':>12} {'omega (rad/s)':>14} {'f (Hz)':>9}  crossing\n")
    for c in speeds:
        out.write(
            f"{c.speed:12.6g} {Q_(c.speed, 'm/s').to('in/s').m:12.6g} {Q_(c.speed, 'm/s').to('ft/s').m:12.6g} "
            f"{c.omega:14.6g} {c.frequency_hz:9.5g}  {c.crossing}\n"
        )


def _limit_cycles(args, out):
    ctx = _Context(args)
    if args.speed is not None:
        speed = to_si(args.speed, "speed", "speed", strictly_positive=True)
        ratio = ctx.ratio(speed)
    else:
        if ctx.v0 is None:
            raise ShimmyInputError(f"speed-ratio: {ctx.no_v0()}; give --speed with units, e.g. '20 m/s'")
        ratio = _positive_ratio("speed-ratio", args.speed_ratio)
        speed = ratio * ctx.v0
    regime = _budget_and_notes(ctx.model, speed, "speed" if args.speed is not None else "speed-ratio", ctx.v0,
                               args.method)
    options = {}
    if args.initial_amplitude is not None:
        if args.method != "integration":
            raise ShimmyInputError(f"initial-amplitude: only --method integration starts from an amplitude (method {args.method})")
        options["initial_amplitude"] = to_si(args.initial_amplitude, "angle", "initial-amplitude", strictly_positive=True)
    with working(f"limit cycles by {args.method}", enabled=not args.json):
        cycles, notes = api.limit_cycles(ctx.model, speed, method=args.method, full_output=True, **options)
    notes = regime + list(notes)
    items = [_annotate(ctx, c, args.method) for c in cycles]
    if not cycles and args.method != "integration":
        notes.append(f"no limit cycle found by {args.method} at this speed")
    if not cycles and args.method == "perturbation":  # "no cycle" is a perturbation result too
        offset = abs(speed - ctx.v0) / ctx.v0
        if offset > api.VALIDITY_BOUNDS["speed_offset"]:
            notes.append(f"|V - V0|/V0 = {offset:.3g} > {api.VALIDITY_BOUNDS['speed_offset']:g}, outside the perturbation "
                         "expansion's range: check with --method shooting")
    if args.json:
        json.dump({"speed_ratio": ratio, "speed_m_s": speed, **ctx.as_dict(), "method": args.method,
                   "limit_cycles": items, "notes": notes}, out, indent=2)
        out.write("\n")
        return
    out.write(ctx.header())
    out.write(f"{_speed_words(ctx, speed)}, method: {args.method}\n")
    if not cycles:
        out.write("no limit cycle\n")
    for c, d in zip(cycles, items):
        out.write(f"  theta peak {c.amplitude:.6g} rad   f {c.frequency_hz:.6g} Hz   "
                  f"{'stable' if c.stable else 'unstable'}{_flags(d)}\n")
    for n in notes:
        out.write(n + "\n")
    _legend(items, args.method, out)


def _branch(args, out):
    from types import SimpleNamespace

    ctx = _Context(args)
    v1, l1 = ctx.speed(args.speed_from, "from")
    v2, l2 = ctx.speed(args.speed_to, "to")
    if not v1 < v2:
        raise ShimmyInputError(f"to: got {l2} (V = {v2:.6g} m/s); expected a speed above --from {l1} (V = {v1:.6g} m/s)")
    for note in _budget_and_notes(ctx.model, v2, "to", ctx.v0, args.method):
        print(f"shimmy: note: {note}", file=sys.stderr)
    if args.to_end:
        with working(f"branch by {args.method}", enabled=not args.json):
            branch = api.full_branch(ctx.model, v1, v2, method=args.method, speed_limits=(v1 / 10, 10 * v2))
    else:
        with working(f"branch by {args.method}", enabled=not args.json):
            branch = api.branch(ctx.model, v1, v2, method=args.method)
    points = [_annotate(ctx, p, args.method) for p in branch.points]
    turning = []
    for t in branch.turning_points:
        d = {"speed_m_s": t.speed, "speed_ratio": ctx.ratio(t.speed), "amplitude_rad": t.amplitude,
             "in_model_range": api.in_model_range(t.amplitude)}
        if args.method == "perturbation" and ctx.critical is not None:
            from .multiple_scales import multiple_scales

            omega = multiple_scales(ctx.model).frequency(t.amplitude / 2, t.speed)  # Eq. (41) at the fold
            d["validity"] = api.perturbation_validity(SimpleNamespace(speed=t.speed, omega=omega), ctx.critical)
        turning.append(d)
    v_ref = ctx.v0 if ctx.v0 is not None else float("nan")
    events = [e.as_dict(v_ref) for e in getattr(branch, "events", [])]  # issue 9: grazing / sticking, located
    continued = [{"points": [_annotate(ctx, p, args.method) for p in b.points], "end_reason": b.end_reason,
                  "events": [e.as_dict(v_ref) for e in b.events]} for b in getattr(branch, "continued", [])]
    if args.json:
        json.dump({"points": points, "turning_points": turning, "end_reason": branch.end_reason,
                   "events": events, "continued": continued, "method": args.method, **ctx.as_dict()}, out, indent=2)
        out.write("\n")
        return
    out.write(ctx.header())
    out.write(f"{len(points)} points, method: {args.method}; {branch.end_reason}\n")
    if ctx.v0 is not None:
        out.write(f"V0 = {ctx.v0:.6g} m/s\n")
    out.write(f"{'V (m/s)':>10} {'V/V0':>9} {'theta peak (rad)':>17} {'f (Hz)':>9}  stability\n")
    for p in points:
        r = "" if p["speed_ratio"] is None else f"{p['speed_ratio']:.5f}"
        out.write(f"{p['speed_m_s']:10.5g} {r:>9} {p['amplitude_rad']:17.6g} {p['frequency_hz']:9.5g}  "
                  f"{'stable' if p['stable'] else 'unstable'}{_flags(p)}\n")
    for t in turning:
        r = "" if t["speed_ratio"] is None else f"V/V0 = {t['speed_ratio']:.5f}, "
        out.write(f"turning point: {r}V = {t['speed_m_s']:.6g} m/s, theta peak = {t['amplitude_rad']:.6g} rad"
                  f"{_flags(t)}\n")
    for e in events + [e for c in continued for e in c["events"]]:
        out.write(f"{e['kind']}: V = {e['speed_m_s']:.8g} m/s, theta peak = {e['amplitude_rad']:.6g} rad"
                  f"{'' if e['exact'] else ' (not located: ' + e['how'] + ')'}\n")
    for c in continued:
        ends = [p["speed_m_s"] for p in (c["points"][0], c["points"][-1])]
        out.write(f"continued past it: {len(c['points'])} points, V = {ends[0]:.6g} to {ends[1]:.6g} m/s; "
                  f"{c['end_reason']}\n")
    _legend(points + turning, args.method, out)


#: The methods that integrate nothing in time, so are not bounded by shimmylib.budget.check_exact
#: (any other, a registered one too, is).
_NO_FLOW_METHODS = ("perturbation", "harmonic-balance")


def _budget_and_notes(model, speed, name, V0, method):
    """Refuse a speed the exact methods cannot do within budget (shimmylib.budget, one line naming
    ``name``); return the notes on the speed regime (past the stabilizing critical speed)."""
    from . import budget

    if method not in _NO_FLOW_METHODS:  # harmonic balance, like perturbation, integrates nothing
        budget.check_exact(model, speed, name, V0, method)
    return budget.speed_notes(model, speed, V0)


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
    from .maps import parameter_to_si

    ctx = _Context(args)
    lo = parameter_to_si(args.vary, args.value_from, ctx.model)
    hi = parameter_to_si(args.vary, args.value_to, ctx.model)
    unit = _unit_of(args.value_from, "from")
    if ctx.v0 is None:
        raise ShimmyInputError(f"params: {ctx.no_v0()}; a map is drawn against V/V0")
    with working(f"map of {args.vary} by {args.method}", enabled=not args.json):
        result = api.stability_map(ctx.model, args.vary, lo, hi, method=args.method)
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
    from .units import to_si

    ctx = _Context(args)
    if ctx.v0 is None:
        raise ShimmyInputError(f"params: {ctx.no_v0()}; the design answers need one")
    model, V0 = ctx.model, ctx.v0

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
    vary = {}
    if args.vary is not None:
        if vmax is None or args.value_from is None or args.value_to is None:
            raise ShimmyInputError(f"vary: {args.vary} needs --max-speed-ratio/--max-speed, --from and --to")
        vary = {"vary": args.vary, "value_from": args.value_from, "value_to": args.value_to,
                "unit": _unit_of(args.value_from, "from")}
    with working(f"design by {args.method}", enabled=not args.json):
        data = api.design(model, speed, vmax, method=args.method, **vary)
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


def _sweep(args, out):
    from .sweep import command

    command(args, out)


_COMMANDS = {"critical": _critical, "limit-cycles": _limit_cycles, "branch": _branch, "map": _map,
             "design": _design, "sweep": _sweep, "report": _report}
#: Commands with no wall-clock budget unless --time-limit is given (long by design, resumable or atomic).
_UNTIMED = ("sweep", "report")


class _TimeBudget(BaseException):
    """The wall-clock budget ran out (a BaseException, like KeyboardInterrupt, so that no
    ``except Exception`` of a solver loop swallows it)."""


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

    done, rang = [], []
    message = f"time-limit: stopped after {seconds:g} s without an answer (raise it with --time-limit S)"

    def on_alarm(signum, frame):
        if done:
            return
        # Python ignores an exception raised in a gc callback or a __del__ ("Exception ignored in
        # ..."), and the command would run on past its budget (tests/test_budget.py): the ring is
        # remembered, so a command that then ends still ends with this error, and the alarm rings
        # again 1 s later until the command stops (a second for the clean-up on the way out)
        rang.append(True)
        signal.setitimer(signal.ITIMER_REAL, 1.0)
        raise _TimeBudget(message)

    late = (f"time-limit: the answer above came after the {seconds:g} s limit, which rang while Python "
            f"ignored it (raise it with --time-limit S)")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, min(seconds, 1e9))
    try:
        yield
        if rang:  # the ring was swallowed on the way: the answer came after the budget (and is printed)
            raise _TimeBudget(late)
    finally:
        while True:  # the alarm off, even if it rings while it is being turned off
            try:
                done.append(True)
                signal.setitimer(signal.ITIMER_REAL, 0)
                signal.signal(signal.SIGALRM, old)
                break
            except _TimeBudget:
                continue


def main(argv=None, out=None):
    """Run ``shimmy``; returns the exit status (0 ok, 2 bad input, 1 a failed computation)."""
    out = out or sys.stdout
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(out)
            return 2
        with _time_budget(getattr(args, "time_limit", None), untimed=args.command in _UNTIMED), \
                warnings.catch_warnings():
            if not os.environ.get("SHIMMY_DEBUG"):
                # numpy's overflow and invalid-value warnings at extreme inputs (C_cf = 1e300 N*m: the
                # equivalent damping is inf) are not the command's answer, which judges its own numbers;
                # stderr holds one line at most (SHIMMY_DEBUG=1 shows them)
                warnings.simplefilter("ignore", RuntimeWarning)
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
