"""The Appendix A shimmy model as it was first written: a thin wrapper of the system object.

The equations live once, in :mod:`shimmylib.system.appendix_a`; :class:`ShimmyModel` keeps
the names (``gear``, ``nonlinear``, ``k1`` .. ``k4``, ``mass_matrix`` ...) that callers
use, and hands its :class:`~shimmylib.system.ShimmySystem` (:attr:`ShimmyModel.system`) to
every analysis. Its ``stiffness_matrix`` and ``nonlinear_force`` are the linear analysis'
pair (the freeplay spring engaged, F_fp = +k_theta clip(theta), Eqs. A27, A29).

State vector (Eq. A14, zero-based indices in code)::

    q = (q1, q2, q3) = (theta_dot, theta, y)      # index 0, 1, 2
"""

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .parameters import GearParameters, Nonlinearities
from .system.appendix_a import AppendixA, appendix_a_system
from .system.nonlinearities import CoulombFriction, FreeplaySpring

__all__ = ["ShimmyModel", "RATE", "ANGLE", "TYRE"]

#: Zero-based positions of theta_dot (q1), theta (q2) and y (q3) in the Appendix A state vector.
RATE, ANGLE, TYRE = 0, 1, 2


@dataclass(frozen=True)
class ShimmyModel:
    """The third-order shimmy model of Appendix A with its nonlinear terms.

    Parameters
    ----------
    gear : GearParameters
        The linear gear (Table B2).
    nonlinear : Nonlinearities
        Coulomb friction, freeplay, and the Eq. (99) gating switch.
    """

    gear: GearParameters
    nonlinear: Nonlinearities = field(default_factory=Nonlinearities)

    @cached_property
    def system(self):
        """The :class:`~shimmylib.system.ShimmySystem` of this gear (what every analysis reads)."""
        nl = self.nonlinear
        return appendix_a_system(self.gear, nl.coulomb_friction, nl.freeplay,
                                 friction_gated_by_freeplay=nl.friction_gated_by_freeplay)

    @cached_property
    def _a(self):
        return AppendixA(self.gear)

    effective_trail = property(lambda self: self._a.effective_trail, doc="L_bar, Eq. (A11).")
    k1 = property(lambda self: self._a.k1, doc="k1, Eq. (A26).")
    k2 = property(lambda self: self._a.k2, doc="k2, Eq. (A23).")
    k3 = property(lambda self: self._a.k3, doc="k3, Eq. (A24).")
    k4 = property(lambda self: self._a.k4, doc="k4, Eq. (A25).")

    def mass_matrix(self):
        """M, Eq. (A19)."""
        return self.system.mass_matrix()

    def stiffness_matrix(self, speed):
        """K(V), Eq. (A29), the torsional spring engaged (k1)."""
        return self.system.linear_stiffness_matrix(speed)

    def stiffness_derivative(self, speed=None):
        """dK/dV."""
        return self.system.stiffness_derivative(speed)

    def state_matrix(self, speed):
        """A(V) = -M^-1 K(V) (Eq. 15)."""
        return self.system.state_matrix(speed)

    @property
    def coulomb_force_vector(self):
        """F_cf = -{C_cf, 0, 0}^T, Eqs. (57), (A28): the friction term's force at theta_dot > 0 (outside any band)."""
        q = np.array([1.0, 1.0, 0.0])
        return self.friction_force(q) if self.nonlinear.has_friction else np.zeros(3)

    def freeplay_moment(self, theta):
        """F_hat_fp(theta) = -k_theta clip(theta, -theta_fp, theta_fp), Eqs. (3), (77), (A22) (the freeplay term's)."""
        theta = np.asarray(theta, dtype=float)
        q = np.zeros(theta.shape + (3,))
        q[..., ANGLE] = theta
        return -self.freeplay_force(q)[..., RATE]

    def _terms(self, cls, Q):
        Q = np.asarray(Q, dtype=float)
        out = np.zeros(Q.shape)
        for t in self.system.terms_of(cls):
            out = out + t.linear_residual_force(Q)
        return out

    def friction_active(self, theta):
        """False inside the freeplay band when the Eq. (99) gating applies, else True."""
        theta = np.asarray(theta, dtype=float)
        cf = self.system.terms_of(CoulombFriction)
        if not cf:
            return np.ones_like(theta, dtype=bool)
        q = np.zeros(theta.shape + (3,))
        q[..., ANGLE] = theta
        return cf[0].active(q)

    def friction_force(self, q):
        """The Coulomb friction term F_cf sgn(q1) of Eq. (A30), gated as in Eq. (99), shape (..., 3)."""
        return self._terms(CoulombFriction, q)

    def freeplay_force(self, q):
        """The freeplay term F_fp = {k_theta clip(theta), 0, 0}^T of Eqs. (76), (A27), shape (..., 3)."""
        return self._terms(FreeplaySpring, q)

    def nonlinear_force(self, q):
        """Right-hand side of Eq. (A30)/(95) about K(V): F_cf sgn(q1) + F_fp(q2), Eq. (99) gating."""
        return self.system.linear_residual_force(q)

    def switching_surfaces(self):
        """The affine surfaces c.q = d across which the nonlinear force switches."""
        return self.system.switching_surfaces()

    def with_nonlinear(self, nonlinear):
        """The same gear with other nonlinear terms."""
        return ShimmyModel(self.gear, nonlinear)

    def with_parameter(self, name, value, *, validate=True):
        """The same model with one named parameter changed, as a ShimmyModel.

        The change is made by :meth:`ShimmySystem.with_parameter <shimmylib.system.ShimmySystem.with_parameter>`
        (the one path: same names, units, checks); the gear and levels are read back from it.
        """
        s = self.system.with_parameter(name, value, validate=validate)
        nl = s.nonlinear
        return ShimmyModel(s.source.gear, Nonlinearities(nl.coulomb_friction, nl.freeplay,
                                                         self.nonlinear.friction_gated_by_freeplay))
