"""Double inverted pendulum on a cart (paper section 5, Table 3).

State x = [theta1, theta1', theta2, theta2', z, z'] (rad, rad/s, rad, rad/s,
m, m/s).  Angles are absolute, from the upright vertical, positive when the
link's top moves toward +z.  Link 1 is pinned to the cart, link 2 to the top
of link 1.  The force u (N) acts on the cart.
"""

from __future__ import annotations

from dataclasses import dataclass

from smctune.dual import cos, sin
from smctune.plants._base import Plant


@dataclass(frozen=True)
class DIPCParams:
    """Physical parameters; the defaults are Table 3 plus the choices in docs/model.md.

    ``L2``, ``I2`` and ``I3`` default to uniform rods (L = 2 l, I = m L^2 / 12)
    when left as None.
    """

    m1: float = 1.0  # cart mass, kg
    m2: float = 0.3  # link 1 mass, kg
    m3: float = 0.3  # link 2 mass, kg
    l2: float = 0.1  # pivot to centre of mass, link 1, m
    l3: float = 0.1  # pivot to centre of mass, link 2, m
    g: float = 9.81  # gravity, m/s^2
    L2: float | None = None  # length of link 1 (pivot to pivot), m
    I2: float | None = None  # inertia of link 1 about its centre of mass, kg m^2
    I3: float | None = None  # inertia of link 2 about its centre of mass, kg m^2

    @property
    def link1_length(self):
        """Pivot-to-pivot length of link 1 (m)."""
        return 2.0 * self.l2 if self.L2 is None else self.L2

    @property
    def link1_inertia(self):
        """Inertia of link 1 about its centre of mass (kg m^2)."""
        return self.m2 * (2.0 * self.l2) ** 2 / 12.0 if self.I2 is None else self.I2

    @property
    def link2_inertia(self):
        """Inertia of link 2 about its centre of mass (kg m^2)."""
        return self.m3 * (2.0 * self.l3) ** 2 / 12.0 if self.I3 is None else self.I3


class DoubleInvertedPendulum(Plant):
    """DIPC, n = 3: coordinates (theta1, theta2, z) in state order."""

    name = "dipc"
    n = 3
    coordinates = ("theta1", "theta2", "z")
    units = ("rad", "rad", "m")
    Params = DIPCParams
    disturbance_offset = (0.1, 0.1, 0.0)
    disturbance_amplitude = (0.5, 0.5, 0.5)

    def mass_matrix(self, q, p):
        th1, th2, _ = q
        L1 = p.link1_length
        a = p.m2 * p.l2 + p.m3 * L1  # first moment of link 1 + link 2 about pivot 1, kg m
        b = p.m3 * p.l3  # first moment of link 2 about pivot 2, kg m
        c = p.m3 * L1 * p.l3
        m11 = p.m2 * p.l2**2 + p.link1_inertia + p.m3 * L1**2
        m22 = p.m3 * p.l3**2 + p.link2_inertia
        m12 = c * cos(th1 - th2)
        m13 = a * cos(th1)
        m23 = b * cos(th2)
        m33 = p.m1 + p.m2 + p.m3
        return [[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]]

    def bias(self, q, qd, p):
        th1, th2, _ = q
        w1, w2, _ = qd
        L1 = p.link1_length
        a = p.m2 * p.l2 + p.m3 * L1
        b = p.m3 * p.l3
        c = p.m3 * L1 * p.l3
        s12 = sin(th1 - th2)
        h1 = c * s12 * w2 * w2 - a * p.g * sin(th1)
        h2 = -c * s12 * w1 * w1 - b * p.g * sin(th2)
        h3 = -a * sin(th1) * w1 * w1 - b * sin(th2) * w2 * w2
        return [h1, h2, h3]

    def input_map(self, q, p):
        return [0.0, 0.0, 1.0]

    def potential(self, q, p):
        th1, th2, _ = q
        a = p.m2 * p.l2 + p.m3 * p.link1_length
        return p.g * (a * cos(th1) + p.m3 * p.l3 * cos(th2))
