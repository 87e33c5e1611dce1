"""Documented reconstructions of the paper's own procedures (the verdict ``explained``).

A claim the rules do not reproduce against our exact or perturbation value is ``explained``
when the same rule holds against one of these reconstructions. Each names what it
reconstructs, what it replaces (our exact value or our perturbation value) and its numbers.

``release_threshold`` (replaces the exact value; Fig. 1 unstable-cycle amplitudes)
    Sec. V says only that the perturbation solutions "are compared with ones obtained by
    numerical integration". An integration run settles on a stable cycle or grows or
    decays, so an unstable cycle's amplitude must be bracketed by runs released on either
    side of it. Reconstructed as: released from rest with an undeflected tyre,
    q0 = (0, a0, 0), the threshold a0* between growth and decay
    (:func:`shimmylib.paper_procedure.trial_amplitude`, bisection on exact runs).
``eq41_over_2a_ungated`` (replaces the perturbation value; Fig. 3 perturbation frequencies)
    Lead (b) of :mod:`shimmylib.replication.hypotheses`: Eq. (41) with the amplitude terms
    over 2A (the peak theta of Eq. 40) instead of A, and gamma_I of Eq. (115) without its
    gating factor [1 - theta_fp/(2A)]. One of
    :data:`shimmylib.replication.hypotheses.VARIANT_COUNT` variants tried; it does not give
    the paper's Fig. 2 value at V/V0 = 0.2 (see the hypotheses table).
"""

from dataclasses import dataclass

__all__ = ["Procedure", "PROCEDURES"]


@dataclass(frozen=True)
class Procedure:
    """A reconstruction: ``value(study, claim, speed_ratio) -> float`` replacing our ``replaces`` value."""

    name: str
    replaces: str
    description: str
    value: object


def _release_threshold(study, claim, speed_ratio):
    from ..paper_procedure import trial_amplitude

    p = study.cycle(speed_ratio, "perturbation", claim.cycle)
    key = ("release_threshold", round(float(speed_ratio), 12))
    cache = study.extra
    if key not in cache:
        cache[key] = trial_amplitude(study.model, study.speed(speed_ratio), (p.amplitude / 3, 3 * p.amplitude))
    return cache[key]


def _eq41_over_2a_ungated(study, claim, speed_ratio):
    from .hypotheses import frequency_variant

    p = study.cycle(speed_ratio, "perturbation", claim.cycle)
    return frequency_variant(study.model, p.amplitude, study.speed(speed_ratio), over_2a=True, ungated_friction=True,
                             critical=study.critical)


PROCEDURES = {
    "release_threshold": Procedure(
        "release_threshold", "exact",
        "threshold release amplitude a0* from rest with an undeflected tyre, q0 = (0, a0, 0) (shimmylib.paper_procedure)",
        _release_threshold),
    "eq41_over_2a_ungated": Procedure(
        "eq41_over_2a_ungated", "perturbation",
        "Eq. (41) with the amplitude terms over 2A and gamma_I without the gating factor (hypothesis lead b)",
        _eq41_over_2a_ungated),
}
