"""The Appendix A gear as a :class:`~shimmylib.system.ShimmySystem`: the one place of its equations.

A wheel on a pivoted arm with a stretched-string tyre; state (Eq. A14)::

    q = (theta_dot, theta, y)

    M q' + (K0 + V K1) q = -C_cf sgn(theta_dot) [gated by the freeplay, Eq. 99]
                           - k_theta deadzone(theta, theta_fp)        (Eqs. A19-A30)

With the freeplay spring engaged (as the linear analysis takes it) the torque row holds
k1 = k2 + k_theta (Eq. A26); without freeplay the torsional spring is linear and K0 holds k1.
"""

from dataclasses import dataclass, fields, replace

import numpy as np

from ..errors import ShimmyInputError
from ..parameters import _SI_UNITS, GearParameters, Nonlinearities
from ..units import to_si
from .nonlinearities import CoulombFriction, FreeplaySpring
from .system import ShimmySystem

__all__ = ["AppendixA", "appendix_a_system", "STATES", "STATE_UNITS", "ROW_UNITS",
           "FRICTION_ENTRY", "FREEPLAY_ENTRY"]

#: State names and SI units of the Appendix A gear (Eq. A14).
STATES = ("theta_dot", "theta", "y")
STATE_UNITS = ("rad/s", "rad", "m")
#: SI unit of every term of each row: torque (Eq. A1), tyre kinematics (Eq. A8), theta' = theta_dot.
ROW_UNITS = ("N*m", "m**2/s", "rad/s")
#: Names of the two nonlinear entries.
FRICTION_ENTRY = "strut_friction"
FREEPLAY_ENTRY = "torque_link"


@dataclass(frozen=True)
class AppendixA:
    """The coefficients of Appendix A from the gear parameters (Table B2), SI floats."""

    gear: GearParameters

    @property
    def effective_trail(self):
        """L_bar = L_m + L_p, Eq. (A11)."""
        return self.gear.mechanical_trail + self.gear.pneumatic_trail

    @property
    def _tyre_factor(self):
        return 1.0 + self.gear.contact_half_length / self.gear.relaxation_length

    @property
    def k2(self):
        """k2 = k_y L_bar (1 + h/lambda)(L_m - h), Eq. (A23)."""
        g = self.gear
        return g.lateral_stiffness * self.effective_trail * self._tyre_factor * (
            g.mechanical_trail - g.contact_half_length
        )

    @property
    def k3(self):
        """k3 = -k_y L_bar (1 + h/lambda), Eq. (A24)."""
        return -self.gear.lateral_stiffness * self.effective_trail * self._tyre_factor

    @property
    def k4(self):
        """k4 = -L_m + lambda + h, Eq. (A25)."""
        g = self.gear
        return -g.mechanical_trail + g.relaxation_length + g.contact_half_length

    @property
    def k1(self):
        """k1 = k2 + k_theta, Eq. (A26)."""
        return self.k2 + self.gear.torsional_stiffness

    def mass_matrix(self):
        """M, Eq. (A19) (= Eqs. 54, 74, 97)."""
        g = self.gear
        return np.array(
            [
                [g.moment_of_inertia, g.torsional_damping, 0.0],
                [0.0, 0.0, g.relaxation_length],
                [0.0, 1.0, 0.0],
            ]
        )

    def stiffness_parts(self, engaged_torsion):
        """(K0, K1) with K(V) = K0 + V K1, Eq. (A29) (= Eqs. 55, 75, 98).

        ``engaged_torsion``: the torque row holds k1 (a linear torsional spring); False: k2,
        the torsional spring being the freeplay term (Eqs. A12, A22).
        """
        K0 = np.array([[0.0, self.k1 if engaged_torsion else self.k2, self.k3], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
        K1 = np.array([[0.0, 0.0, 0.0], [0.0, self.k4, 1.0], [0.0, 0.0, 0.0]])
        return K0, K1


@dataclass(frozen=True)
class _AppendixASource:
    """Named parameters of an Appendix A system (gear fields, coulomb_friction, freeplay)."""

    gear: GearParameters
    friction_gated_by_freeplay: bool = True

    def units(self):
        return _SI_UNITS

    def reference_stiffness(self):
        """k_theta: the stiffness that sets the amplitude scale C_cf / k_theta of the friction."""
        return self.gear.torsional_stiffness

    def parameters(self):
        return {f.name: float(getattr(self.gear, f.name)) for f in fields(self.gear)}

    def rebuild(self, system, name, value, validate=True):
        """The system with gear field or level ``name`` set to the SI float ``value``; ``validate=False``
        skips the gear's range checks (the field replaced as it is) and clips a level at 0."""
        cf = system.terms_of(CoulombFriction)
        fp = system.terms_of(FreeplaySpring)
        levels = {"coulomb_friction": cf[0].level if cf else 0.0, "freeplay": fp[0].half_width if fp else 0.0}
        gear = self.gear
        if name in levels:
            if not validate:
                value = max(value, 0.0)
            if value < 0:
                from ..errors import ShimmyInputError

                raise ShimmyInputError(f"{name}: got {value!r}; expected a value of at least 0")
            levels[name] = value
        elif not validate:
            gear = replace(gear, **{name: value})
        else:
            gear = gear.with_values(**{name: f"{value!r} {_SI_UNITS[name]}"})
        rebuilt = appendix_a_system(gear, levels["coulomb_friction"], levels["freeplay"],
                                    friction_gated_by_freeplay=self.friction_gated_by_freeplay)
        # terms added to the Appendix A gear (e.g. an orifice damper) are kept as they are
        extra = tuple(t for t in system.nonlinearities if not isinstance(t, CoulombFriction | FreeplaySpring))
        return rebuilt.with_nonlinearities(rebuilt.nonlinearities + extra) if extra else rebuilt


def _overflowing(gear):
    """The gear field whose value makes the matrices overflow: the first that, set to Appendix B's
    value, makes them finite (else the largest in size)."""
    from ..parameters import appendix_b

    paper = appendix_b()
    for f in fields(gear):
        a = AppendixA(replace(gear, **{f.name: getattr(paper, f.name)}))
        if all(np.all(np.isfinite(m)) for m in (a.mass_matrix(), *a.stiffness_parts(engaged_torsion=True))):
            return f"{f.name} = {getattr(gear, f.name):.6g} {_SI_UNITS[f.name]}"
    f = max(fields(gear), key=lambda f: abs(getattr(gear, f.name)))
    return f"{f.name} = {getattr(gear, f.name):.6g} {_SI_UNITS[f.name]}"


def appendix_a_system(gear, coulomb_friction=0.0, freeplay=0.0, *, friction_gated_by_freeplay=True):
    """The Appendix A gear with Coulomb friction and freeplay as one :class:`ShimmySystem`.

    Parameters
    ----------
    gear : GearParameters
    coulomb_friction : float, str or pint.Quantity
        C_cf (SI float N*m, or a torque with units); zero: no friction term.
    freeplay : float, str or pint.Quantity
        theta_fp (rad); zero: no freeplay term (the torsional spring is linear).
    friction_gated_by_freeplay : bool
        Eq. (99): the friction is off inside the freeplay band.
    """
    if not isinstance(coulomb_friction, float | int):
        coulomb_friction = to_si(coulomb_friction, "torque", "coulomb_friction", minimum=0.0)
    if not isinstance(freeplay, float | int):
        freeplay = to_si(freeplay, "angle", "freeplay", minimum=0.0)
    Nonlinearities(float(coulomb_friction), float(freeplay))  # validates the values
    a = AppendixA(gear)
    terms = []
    if coulomb_friction > 0:
        gate = FREEPLAY_ENTRY if (friction_gated_by_freeplay and freeplay > 0) else None
        terms.append(CoulombFriction(FRICTION_ENTRY, 0, 0, level=float(coulomb_friction), gated_by=gate))
    if freeplay > 0:
        terms.append(FreeplaySpring(FREEPLAY_ENTRY, 1, 0, stiffness=gear.torsional_stiffness,
                                    half_width=float(freeplay)))
    K0, K1 = a.stiffness_parts(engaged_torsion=not freeplay > 0)
    M = a.mass_matrix()
    if not all(np.all(np.isfinite(m)) for m in (M, K0, K1)):
        raise ShimmyInputError(f"{_overflowing(gear)}: the equations of motion (Eqs. A19, A29) overflow with "
                               f"this value; expected the size of a real gear")
    return ShimmySystem(
        states=STATES,
        state_units=STATE_UNITS,
        mass=M,
        stiffness=K0,
        stiffness_per_speed=K1,
        nonlinearities=tuple(terms),
        output=1,
        row_units=ROW_UNITS,
        source=_AppendixASource(gear, bool(friction_gated_by_freeplay)),
        name="Appendix A",
    )
