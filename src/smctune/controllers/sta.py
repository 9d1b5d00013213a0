"""Super-twisting sliding-mode control on a linear surface (Levant 1993; Moreno & Osorio 2012).

Gains: c1..c_{2n}, k1, k2.  State: w (the integral term), w(0) = 0.

    s  = Σ c_j x_j,   B = Σ c_{2i} b_i
    u  = u_eq + (-k1 |s|^(1/2) sgn(s) + w) / B,   w' = -k2 sgn(s)

with the equivalent control u_eq of the nominal model, so that on it
s' = -k1 |s|^(1/2) sgn(s) + w: second-order sliding, u continuous.  (The
paper's ASMC is not this algorithm: its sgn enters u', a first-order law
integrated once.)
"""

from __future__ import annotations

from smctune.controllers.base import Controller, Law, Signals
from smctune.controllers.smc import surface, surface_bounds, surface_designs, surface_variables
from smctune.controllers.surfaces import state_surface_max_re


class SuperTwisting(Controller):
    """The super-twisting algorithm with equivalent control."""

    name = "sta"
    title = "super-twisting sliding-mode control (second order, continuous u)"
    reference = "Levant (1993), Int. J. Control 58(6); Moreno & Osorio (2012), IEEE TAC 57(4)"
    law_text = """
s = sum c_j x_j,  B = sum c_2i b_i,  u_eq = -(sum c_2i f_i + sum c_2i-1 x_2i) / B
u = u_eq + (-k1 |s|^(1/2) sgn(s) + w) / B,  w' = -k2 sgn(s)
"""
    states = ("w",)

    def variables(self, n):
        return surface_variables(n, ["k1", "k2"])

    def default_bounds(self, n):
        return surface_bounds(n, {"k1": (0.01, 50.0), "k2": (0.01, 100.0)})

    def law(self, s: Signals) -> Law:
        import sympy as sp

        sigma, B, u_eq, scale = surface(s)
        k1, k2 = s.gains["k1"], s.gains["k2"]
        w = s.states["w"]
        u = u_eq + (-k1 * sp.sqrt(sp.Abs(sigma)) * sp.sign(sigma) + w) / B
        return Law(
            u=u, rates={"w": -k2 * sp.sign(sigma)}, singular=(B, scale), signals={"s": sigma}
        )

    def zero_dynamics(self, A, b, gains):
        """The sliding dynamics on s = c.x (its reaching is not linear near s = 0)."""
        return self.true_zero_dynamics((A, b), (A, b), gains)

    def true_zero_dynamics(self, nominal, true, gains):
        """The sliding dynamics with the nominal model's equivalent control on a true plant."""
        return state_surface_max_re(*nominal, gains[:, : nominal[0].shape[0]], None, true=true)

    def linear_designs(self, plant, lo, hi, count, rng):
        return surface_designs(plant, lo, hi, count, rng, 2)
