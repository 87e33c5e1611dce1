"""The Appendix A shimmy model: a wheel on a pivoted arm with a stretched-string tyre.

State vector (Eq. A14, zero-based indices in code)::

    q = (q1, q2, q3) = (theta_dot, theta, y)      # index 0, 1, 2

Equation of motion (Eq. A30 with the gating of Eq. 99)::

    M q' + K(V) q = F_cf sgn(theta_dot) + F_fp(theta)

All values are SI floats.
"""

from dataclasses import dataclass, field

import numpy as np

from .parameters import GearParameters, Nonlinearities

__all__ = ["ShimmyModel", "RATE", "ANGLE", "TYRE"]

#: Zero-based positions of theta_dot (q1), theta (q2) and y (q3) in the state vector.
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

    # ---- Appendix A coefficients -------------------------------------------------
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

    # ---- matrices ------------------------------------------------------------------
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

    def stiffness_matrix(self, speed):
        """K(V), Eq. (A29) (= Eqs. 55, 75, 98), at ground speed ``speed`` (m/s)."""
        v = float(speed)
        return np.array([[0.0, self.k1, self.k3], [0.0, self.k4 * v, v], [-1.0, 0.0, 0.0]])

    def stiffness_derivative(self, speed=None):
        """dK/dV; K^(1) of Eq. (59) is this times V_1. K is linear in V, so ``speed`` is unused."""
        return np.array([[0.0, 0.0, 0.0], [0.0, self.k4, 1.0], [0.0, 0.0, 0.0]])

    def state_matrix(self, speed):
        """A(V) = -M^-1 K(V): the linear system q' = A q (Eq. 15)."""
        return -np.linalg.solve(self.mass_matrix(), self.stiffness_matrix(speed))

    # ---- nonlinear terms (Eq. A30) ----------------------------------------------------
    @property
    def coulomb_force_vector(self):
        """F_cf = -{C_cf, 0, 0}^T, Eqs. (57), (A28)."""
        return np.array([-self.nonlinear.coulomb_friction, 0.0, 0.0])

    def freeplay_moment(self, theta):
        """F_hat_fp(theta), Eqs. (3), (77), (A22): -k_theta * clip(theta, -theta_fp, theta_fp).

        Vectorised over ``theta``.
        """
        fp = self.nonlinear.freeplay
        return -self.gear.torsional_stiffness * np.clip(theta, -fp, fp)

    def friction_active(self, theta):
        """False inside the freeplay band when the Eq. (99) gating applies, else True.

        Vectorised over ``theta``.
        """
        nl = self.nonlinear
        if not (nl.friction_gated_by_freeplay and nl.has_freeplay):
            return np.ones_like(np.asarray(theta, dtype=float), dtype=bool)
        return np.abs(theta) >= nl.freeplay

    def friction_force(self, q):
        """The Coulomb friction term F_cf sgn(q1) of Eq. (A30), gated as in Eq. (99).

        Parameters
        ----------
        q : array_like, shape (..., 3)
            States (theta_dot, theta, y); vectorised over the leading axes.

        Returns
        -------
        numpy.ndarray, shape (..., 3)
            ``sgn(0) = 0`` as printed (Eq. A17); the time integration treats sticking at
            q1 = 0 by Filippov's convention (see :mod:`shimmylib.integration`).
        """
        q = np.asarray(q, dtype=float)
        s = np.sign(q[..., RATE]) * self.friction_active(q[..., ANGLE])
        return s[..., None] * self.coulomb_force_vector

    def freeplay_force(self, q):
        """The freeplay term F_fp = -{F_hat_fp(theta), 0, 0}^T of Eqs. (76), (A27), shape (..., 3)."""
        q = np.asarray(q, dtype=float)
        out = np.zeros(q.shape)
        out[..., RATE] = -self.freeplay_moment(q[..., ANGLE])
        return out

    def nonlinear_force(self, q):
        """Right-hand side of Eq. (A30)/(95): F_cf sgn(q1) + F_fp(q2), with the Eq. (99) gating."""
        return self.friction_force(q) + self.freeplay_force(q)

    def switching_surfaces(self):
        """The affine surfaces c.q = d across which the nonlinear force switches.

        Returns
        -------
        list of (numpy.ndarray, float)
            Friction: q1 = 0 (Eq. 56); freeplay band edges: q2 = +-theta_fp (Eq. 77).
        """
        surfaces = []
        if self.nonlinear.has_friction:
            surfaces.append((np.array([1.0, 0.0, 0.0]), 0.0))
        if self.nonlinear.has_freeplay:
            e = np.array([0.0, 1.0, 0.0])
            surfaces += [(e, self.nonlinear.freeplay), (e, -self.nonlinear.freeplay)]
        return surfaces

    def with_nonlinear(self, nonlinear):
        """The same gear with other nonlinear terms."""
        return ShimmyModel(self.gear, nonlinear)
