"""Classical first-order sliding-mode control on a linear surface (Utkin; Slotine & Li, ch. 7).

Gains: c1..c_{2n}, eta, xi.  No states: u is computed from the state.

    s    = Σ c_j x_j
    B    = Σ c_{2i} b_i
    u_eq = -(Σ c_{2i} f_i + Σ c_{2i-1} x_{2i}) / B       (keeps s' = 0, nominal model)
    u    = u_eq - (eta sat(s / phi) + xi s) / B

so that s' = -eta sat(s / phi) - xi s on the nominal model: a boundary layer of
width ``phi`` (an option) trades chattering for accuracy.
"""

from __future__ import annotations

from smctune.controllers.base import Controller, Law, Signals
from smctune.controllers.surfaces import linear_designs, state_surface_max_re


def surface(s: Signals):
    """S = Σ c_j x_j, B = Σ c_{2i} b_i, the equivalent control u_eq and the test's scale."""
    import sympy as sp

    n, g = s.n, s.gains
    c = [g[f"c{j + 1}"] for j in range(2 * n)]
    c_pos, c_vel = c[0::2], c[1::2]
    sigma = sum(c[j] * s.x[j] for j in range(2 * n))
    B = sum(c_vel[i] * s.b[i] for i in range(n))
    drift = sum(c_vel[i] * s.f[i] for i in range(n))  # sigma' from the drift f
    motion = sum(c_pos[i] * s.x[2 * i + 1] for i in range(n))  # sigma' from the velocities
    u_eq = -(drift + motion) / B
    scale = sum(sp.Abs(c_vel[i]) * sp.Abs(s.b[i]) for i in range(n))
    return sigma, B, u_eq, scale


def surface_variables(n: int, rest: list[str]) -> list[str]:
    """The surface weights c1..c_{2n}, then the law's other variables ``rest``."""
    return [f"c{i + 1}" for i in range(2 * n)] + rest


def surface_bounds(n: int, rest: dict) -> dict:
    """Default bounds: [-20, 20] for every surface weight, then ``rest``."""
    return {f"c{i + 1}": (-20.0, 20.0) for i in range(2 * n)} | rest


def surface_designs(plant, lo, hi, count, rng, n_rest):
    """Decision vectors [c, rest] whose surface c.x comes from linear designs.

    The ASMC's designs give c with a closed-loop pole at -lam; on s = c.x that
    pole is the reaching mode, and the other 2n - 1 are the sliding dynamics.
    The remaining ``n_rest`` variables are drawn uniformly in their bounds.
    """
    import numpy as np

    n2 = 2 * plant.n
    lo_a = np.r_[lo[:n2], 0.01, 0.01, 0.1, 0.1]
    hi_a = np.r_[hi[:n2], 10.0, 10.0, 50.0, 10.0]
    out = []
    for g in linear_designs(plant, lo_a, hi_a, count, rng):
        out.append(np.r_[g[:n2], rng.uniform(lo[n2:], hi[n2:])][: n2 + n_rest])
    return out


class SlidingModeControl(Controller):
    """Classical SMC with equivalent control and a boundary layer."""

    name = "smc"
    title = "classical sliding-mode control: equivalent control + eta sat(s/phi) + xi s"
    reference = "Utkin (1977); Slotine & Li, Applied Nonlinear Control (1991), ch. 7"
    law_text = """
s = sum c_j x_j,  B = sum c_2i b_i
u = u_eq - (eta sat(s / phi) + xi s) / B,  u_eq = -(sum c_2i f_i + sum c_2i-1 x_2i) / B
"""
    option_defaults = {"phi": 0.05}

    def variables(self, n):
        return surface_variables(n, ["eta", "xi"])

    def default_bounds(self, n):
        return surface_bounds(n, {"eta": (0.01, 50.0), "xi": (0.1, 50.0)})

    def law(self, s: Signals) -> Law:
        import sympy as sp

        sigma, B, u_eq, scale = surface(s)
        eta, xi = s.gains["eta"], s.gains["xi"]
        sat = sp.Max(-1, sp.Min(1, sigma / self.phi))
        u = u_eq - (eta * sat + xi * sigma) / B
        return Law(u=u, singular=(B, scale), signals={"s": sigma})

    def zero_dynamics(self, A, b, gains):
        """The sliding dynamics and the linear reaching mode -(xi + eta / phi)."""
        return self.true_zero_dynamics((A, b), (A, b), gains)

    def true_zero_dynamics(self, nominal, true, gains):
        """The loop with the nominal model's equivalent control on a true plant."""
        n2 = nominal[0].shape[0]
        rate = gains[:, n2 + 1] + gains[:, n2] / self.phi
        return state_surface_max_re(*nominal, gains[:, :n2], rate, true=true)

    def linear_designs(self, plant, lo, hi, count, rng):
        return surface_designs(plant, lo, hi, count, rng, 2)
