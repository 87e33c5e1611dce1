"""The friction-freeplay similarity law of the piecewise-linear gear, and its use in maps.

Eq. (95) is linear in q between switchings, its switching surfaces are q1 = 0 and
q2 = +-theta_fp, and its forcing is C_cf and k_theta theta_fp. Under q -> k q,
C_cf -> k C_cf, theta_fp -> k theta_fp every term scales by k (the gate |theta| < theta_fp
too), so every orbit maps onto an orbit with the same period: every amplitude scales by k,
frequencies, Floquet multipliers and turning-point speeds are unchanged. The perturbation
solution inherits the law (G(kA; kC, k theta_fp) = k G(A; C, theta_fp) in Eq. 39). Hence a
map depends on C_cf and theta_fp only through the ratio

    r = C_cf / (k_theta theta_fp),

and a fold curve computed in (V, C_cf) at one freeplay gives the curve at every freeplay.
"""

from __future__ import annotations

import dataclasses

from .curves import MapCurve, MapPoint

__all__ = ["scale_nonlinearities", "friction_freeplay_ratio", "curve_at_freeplay", "ratio_points"]


def scale_nonlinearities(model, k):
    """``model`` with C_cf and theta_fp both multiplied by k (> 0)."""
    nl = model.nonlinear
    return model.with_nonlinear(dataclasses.replace(nl, coulomb_friction=k * nl.coulomb_friction,
                                                    freeplay=k * nl.freeplay))


def friction_freeplay_ratio(model, coulomb_friction=None, freeplay=None):
    """r = C_cf / (k_theta theta_fp), dimensionless (inf without freeplay)."""
    C = model.nonlinear.coulomb_friction if coulomb_friction is None else coulomb_friction
    fp = model.nonlinear.freeplay if freeplay is None else freeplay
    return C / (model.gear.torsional_stiffness * fp) if fp > 0 else float("inf")


def curve_at_freeplay(curve, freeplay_from, freeplay_to):
    """A curve in (V, C_cf) computed at theta_fp = ``freeplay_from``, moved to ``freeplay_to``.

    By the similarity law with k = freeplay_to / freeplay_from: C_cf and every amplitude
    scale by k, speeds and frequencies are unchanged.
    """
    if curve.parameter != "coulomb_friction":
        raise ValueError("curve_at_freeplay: the curve must be in (V, coulomb_friction)")
    k = freeplay_to / freeplay_from
    pts = [MapPoint(p.speed, p.value * k, p.amplitude * k, p.omega) for p in curve.points]
    return MapCurve(curve.kind, curve.parameter, curve.method, pts, curve.end_reason)


def ratio_points(curve, model):
    """The curve as (V, r, amplitude / theta_fp) triples, r = C_cf / (k_theta theta_fp).

    ``curve`` varies ``coulomb_friction`` (at the model's theta_fp) or ``freeplay`` (at its
    C_cf); the result is the same for every curve of one gear (the similarity law).
    """
    kt = model.gear.torsional_stiffness
    out = []
    for p in curve.points:
        if curve.parameter == "coulomb_friction":
            C, fp = p.value, model.nonlinear.freeplay
        elif curve.parameter == "freeplay":
            C, fp = model.nonlinear.coulomb_friction, p.value
        else:
            raise ValueError("ratio_points: the curve must vary coulomb_friction or freeplay")
        out.append((p.speed, C / (kt * fp), p.amplitude / fp))
    return out
