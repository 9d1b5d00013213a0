"""The paper's adaptive sliding-mode controller (eqs. 9-21, corrected in docs/model.md).

Gains, in the paper's order: c1..c_{2n}, lam, k, xi, beta.  States: u (the
control is integrated) and vhat (the adapted switching gain).

    r     = x' + lam x
    s     = c.r - c.r(0) exp(-beta t)
    u'    = -(Psi u + F + G + vhat sgn(s) + xi s) / B
    vhat' = |s| / k

with B = Σ c_{2i} b_i, Psi = Σ (c_{2i-1} + lam c_{2i}) b_i + c_{2i} b_i',
F = Σ (c_{2i-1} + lam c_{2i}) f_i + c_{2i} f_i' + lam c_{2i-1} x_{2i} and
G = beta c.r(0) exp(-beta t).  The terms in f' and b' are the projections
pf, pb on the weights c_{2i}.

Option ``switch``: ``sign`` (the paper's sgn(s)) or ``tanh``, which replaces
sgn(s) by tanh(s / phi), a boundary layer of width ``phi``, to compare the
chattering with and without one.

vhat' = |s| / k never decreases: while s chatters under a persistent
disturbance, vhat (and with it the switching) grows for as long as the law
runs.  Two standard remedies of robust adaptive control (Ioannou & Sun,
Robust Adaptive Control, 1996, ch. 8), off (0) by default so that the
paper's law, and its generated code, stay as they are:

- ``dead_zone`` = delta > 0: vhat' = 0 while |s| < delta, else |s| / k;
- ``leakage`` = sigma > 0: sigma-modification, vhat' = |s| / k - sigma vhat,
  so vhat settles where |s| / k = sigma vhat.

Both may be on together: vhat' = (0 if |s| < delta else |s| / k) - sigma vhat.
"""

from __future__ import annotations

import math

from smctune.controllers.base import Controller, Law, Signals
from smctune.controllers.surfaces import linear_designs, zero_dynamics_max_re


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def gain_names(n: int) -> list[str]:
    """Decision variables of the ASMC for a plant with n coordinates."""
    return [f"c{i + 1}" for i in range(2 * n)] + ["lam", "k", "xi", "beta"]


class AdaptiveSMC(Controller):
    """The paper's ASMC; u is a state (its law sets u')."""

    name = "asmc"
    title = "adaptive sliding-mode control of the paper (eqs. 9-21)"
    reference = "Moeinkhah & Ahmadi Balootaki, eqs. 9-21, corrected as in docs/model.md"
    law_text = """
r = x' + lam x,  s = c.r - c.r(0) exp(-beta t)
u' = -(Psi u + F + G + vhat sw(s) + xi s) / B,  vhat' = |s| / k
B = sum c_2i b_i,  Psi = sum (c_2i-1 + lam c_2i) b_i + c_2i b_i'
F = sum (c_2i-1 + lam c_2i) f_i + c_2i f_i' + lam c_2i-1 x_2i,  G = beta c.r(0) exp(-beta t)
sw(s) = sgn(s), or tanh(s / phi) with switch = "tanh"
remedies for an ever-growing vhat (off: 0): vhat' = 0 while |s| < dead_zone;
vhat' = |s| / k - leakage vhat
"""
    states = ("u", "vhat")
    control_state = "u"
    option_defaults = {"switch": "sign", "phi": 0.05, "dead_zone": 0.0, "leakage": 0.0}
    remedies = ("dead_zone", "leakage")  # options that are off at 0

    def __init__(self, **options):
        super().__init__(**options)
        if self.switch not in ("sign", "tanh"):
            raise ValueError(f"asmc: switch must be 'sign' or 'tanh' (got {self.switch!r})")
        if not (isinstance(self.phi, int | float) and self.phi > 0):
            raise ValueError(f"asmc: phi must be > 0 (got {self.phi!r})")
        for key in self.remedies:
            value = getattr(self, key)
            if not (_is_number(value) and math.isfinite(value) and value >= 0):
                raise ValueError(f"asmc: {key} must be a finite number >= 0 (got {value!r})")

    def options(self):
        """The options, without a remedy that is off: the paper's law keeps the key (and the
        listing, the export's options) it had before the remedies existed.
        """
        return {k: v for k, v in super().options().items() if k not in self.remedies or v}

    def variables(self, n):
        return gain_names(n)

    def default_bounds(self, n):
        bounds = {f"c{i + 1}": (-20.0, 20.0) for i in range(2 * n)}
        return bounds | {
            "lam": (0.01, 10.0),
            "k": (0.01, 10.0),
            "xi": (0.1, 50.0),
            "beta": (0.1, 10.0),
        }

    def zero_dynamics(self, A, b, gains):
        """Largest real part of the linearised sliding dynamics on s = 0 (docs/model.md)."""
        return zero_dynamics_max_re(A, b, gains)

    def true_zero_dynamics(self, nominal, true, gains):
        """The loop the law enforces on a true plant: its equivalent control from the nominal
        model, A_true - b_true K_nominal (docs/model.md).
        """
        return zero_dynamics_max_re(*nominal, gains, true=true)

    def linear_designs(self, plant, lo, hi, count, rng):
        """Sliding surfaces from pole placement and LQR designs, rescaled into the c bounds."""
        return linear_designs(plant, lo, hi, count, rng)

    def law(self, s: Signals) -> Law:
        import sympy as sp

        n, g = s.n, s.gains
        c = [g[f"c{j + 1}"] for j in range(2 * n)]
        lam, k, xi, beta = g["lam"], g["k"], g["xi"], g["beta"]
        c_pos, c_vel = c[0::2], c[1::2]
        u, vhat = s.states["u"], s.states["vhat"]

        cr = sum(c[j] * (s.xdot[j] + lam * s.x[j]) for j in range(2 * n))
        decay = s.init["cr0"] * sp.exp(-beta * s.t)
        sigma = cr - decay
        w = [c_pos[i] + lam * c_vel[i] for i in range(n)]
        B = sum(c_vel[i] * s.b[i] for i in range(n))
        Psi = sum(w[i] * s.b[i] for i in range(n)) + s.pb
        F = sum(w[i] * s.f[i] for i in range(n)) + s.pf
        F += lam * sum(c_pos[i] * s.x[2 * i + 1] for i in range(n))
        G = beta * decay
        switch = sp.sign(sigma) if self.switch == "sign" else sp.tanh(sigma / self.phi)
        udot = -(Psi * u + F + G + vhat * switch + xi * sigma) / B
        return Law(
            u=u,
            rates={"u": udot, "vhat": self.adaptation(sigma, vhat, k)},
            init={"cr0": cr},
            weights=tuple(c_vel),
            singular=(B, sum(sp.Abs(c_vel[i]) * sp.Abs(s.b[i]) for i in range(n))),
            signals={"s": sigma},
        )

    def adaptation(self, sigma, vhat, k):
        """The rate of vhat (sympy): the paper's |s| / k, with the remedies that are on."""
        import sympy as sp

        rate = sp.Abs(sigma) / k
        if self.dead_zone:
            rate = sp.Piecewise((sp.S.Zero, sp.Abs(sigma) < float(self.dead_zone)), (rate, True))
        if self.leakage:
            rate = rate - float(self.leakage) * vhat
        return rate
