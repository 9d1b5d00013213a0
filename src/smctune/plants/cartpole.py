"""Single inverted pendulum on a cart (n = 2), to show the interface is general.

State x = [theta, theta', z, z'] (rad, rad/s, m, m/s); theta from the upright
vertical, positive toward +z.  The force u (N) acts on the cart.
"""

from __future__ import annotations

from dataclasses import dataclass

from smctune.dual import cos, sin
from smctune.plants._base import Plant


@dataclass(frozen=True)
class CartPoleParams:
    """Physical parameters; the pole is a uniform rod unless ``I`` is given."""

    m_cart: float = 1.0  # kg
    m_pole: float = 0.1  # kg
    l: float = 0.5  # pivot to centre of mass, m
    g: float = 9.81  # m/s^2
    I: float | None = None  # pole inertia about its centre of mass, kg m^2

    @property
    def pole_inertia(self):
        """Pole inertia about its centre of mass (kg m^2)."""
        return self.m_pole * (2.0 * self.l) ** 2 / 12.0 if self.I is None else self.I


class CartPole(Plant):
    """Cart-pole, n = 2: coordinates (theta, z) in state order."""

    name = "cartpole"
    n = 2
    coordinates = ("theta", "z")
    units = ("rad", "m")
    Params = CartPoleParams
    disturbance_offset = (0.1, 0.0)
    disturbance_amplitude = (0.5, 0.5)

    def mass_matrix(self, q, p):
        th, _ = q
        ml = p.m_pole * p.l
        m12 = ml * cos(th)
        return [[p.m_pole * p.l**2 + p.pole_inertia, m12], [m12, p.m_cart + p.m_pole]]

    def bias(self, q, qd, p):
        th, _ = q
        w, _ = qd
        ml = p.m_pole * p.l
        return [-ml * p.g * sin(th), -ml * sin(th) * w * w]

    def input_map(self, q, p):
        return [0.0, 1.0]

    def potential(self, q, p):
        return p.m_pole * p.g * p.l * cos(q[0])
