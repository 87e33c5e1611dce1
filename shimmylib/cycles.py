"""Result types shared by every method: a limit cycle, a turning point, a branch.

All fields are SI floats: speeds in m/s, amplitudes in rad (the peak torsional angle
theta of the cycle, 2A in the paper's notation), frequencies in rad/s.
"""

from dataclasses import dataclass, field

import numpy as np

__all__ = ["LimitCycle", "TurningPoint", "Branch", "METHODS"]

METHODS = ("perturbation", "shooting", "integration")


@dataclass(frozen=True)
class LimitCycle:
    """One limit cycle at one ground speed.

    Attributes
    ----------
    speed : float
        Ground speed V, m/s.
    amplitude : float
        Peak torsional angle theta over the cycle, rad (2 A_LC of Eq. 40).
    omega : float
        Angular frequency of the cycle, rad/s (Eq. 41 for the perturbation method).
    stable : bool
        Orbital stability (sign of G'(A) for the perturbation method, Floquet
        multipliers for shooting).
    method : str
        One of :data:`METHODS`.
    multipliers : tuple of complex
        Floquet multipliers (shooting only; the trivial one included).
    state : tuple of float
        A point (theta_dot, theta, y) on the cycle (exact methods only).
    """

    speed: float
    amplitude: float
    omega: float
    stable: bool
    method: str
    multipliers: tuple = ()
    state: tuple = ()

    @property
    def frequency_hz(self):
        return self.omega / (2 * np.pi)

    @property
    def period(self):
        return 2 * np.pi / self.omega

    def as_dict(self):
        """The JSON form of the command-line contract."""
        return {"amplitude_rad": self.amplitude, "frequency_hz": self.frequency_hz, "stable": bool(self.stable)}


@dataclass(frozen=True)
class TurningPoint:
    """A fold of a branch in ground speed: speed (m/s) and amplitude (rad)."""

    speed: float
    amplitude: float


@dataclass
class Branch:
    """A branch of limit cycles against ground speed.

    Attributes
    ----------
    points : list of LimitCycle
        In the order of the branch (not necessarily of speed: a branch folds back).
    turning_points : list of TurningPoint
    end_reason : str
        Why the branch ends (range asked for, amplitude to zero or without bound,
        grazing of the freeplay band, ...).
    reference_speed : float
        V0 (m/s) used to express speed ratios.
    parameter : str
        The continued parameter: ``"speed"``, or a named parameter of the system.
    values : list of float
        Its value at each point (a named parameter only; the speed is each point's own).
    events : list
        The grazing and sticking events the branch ends at, located exactly
        (:class:`shimmylib.exact.grazing.BranchEvent`; :func:`shimmylib.api.full_branch`).
    continued : list of Branch
        The branches continued past those events (stick-slip branches beyond a grazing).
    """

    points: list
    turning_points: list = field(default_factory=list)
    end_reason: str = ""
    reference_speed: float = float("nan")
    parameter: str = "speed"
    values: list = field(default_factory=list)
    events: list = field(default_factory=list)
    continued: list = field(default_factory=list)

    def as_dict(self):
        """The JSON form of the command-line contract (speeds as V/V0)."""
        v0 = self.reference_speed
        return {
            "points": [
                {"speed_ratio": p.speed / v0, **p.as_dict()} for p in self.points
            ],
            "turning_points": [
                {"speed_ratio": t.speed / v0, "amplitude_rad": t.amplitude} for t in self.turning_points
            ],
            "end_reason": self.end_reason,
        }
