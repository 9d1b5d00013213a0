"""The closed loop of a plant and a law at one RK4 stage, in plain numpy.

:class:`Loop` is the reference engine's arithmetic (:mod:`smctune.simulate.reference`),
and the compiled engine computes the law's t = 0 constants with it, so that both
start from the same numbers.
"""

from __future__ import annotations

import numpy as np

from smctune.controllers import Controller
from smctune.plants import Plant
from smctune.plants.linear import linearise


def interleave(x: np.ndarray, acc) -> np.ndarray:
    """X' (..., 2n) from states x (..., 2n) and accelerations (n entries of (...))."""
    xdot = np.empty(x.shape)
    xdot[..., 0::2] = x[..., 1::2]
    for i, a in enumerate(acc):
        xdot[..., 2 * i + 1] = a
    return xdot


def saturate(u, limit):
    """U clipped to [-limit, limit]; NaN stays NaN (so a failing element still fails)."""
    if limit == np.inf:
        return u
    return np.where(u > limit, limit, np.where(u < -limit, -limit, u))


def _dot(w, v):
    """Σ_i w_i v_i, summed left to right."""
    acc = w[0] * v[0]
    for i in range(1, len(w)):
        acc = acc + w[i] * v[i]
    return acc


class Loop:
    """The closed loop of one plant and one law, for a batch of elements.

    Parameters
    ----------
    plant, controller : the plant and the control family.
    gains : ndarray (E, n_var), per element.
    params : the true plant's Params with fields per element (:func:`stack_params`).
    options : ControllerOptions.
    mismatch : bool
        Whether some element's true parameters differ from the nominal
        ``plant.params``, which are the law's model; when False (and no
        noise) the law's f and b are the plant's own, computed once.
    derived : dict of ndarray (E,), optional
        The family's derived constants per element (an LQR's K), when the
        caller computed them already; else computed here.

    Attributes set by the time loop: ``nu`` (E, 3n), the measurement noise of
    the current step (None: exact); ``hold``, between the samples of a
    sampled-data law, the (u, u', signals, controller rates) of its last
    sample (None: the law is evaluated); ``applied``, under a computation delay
    (``options.delay``), the u the actuator receives from the current sample on
    (None: the law's own u).
    """

    def __init__(
        self,
        plant: Plant,
        controller: Controller,
        gains,
        params,
        options,
        derived=None,
        mismatch=False,
    ):
        self.plant, self.params, self.options = plant, params, options
        self.mismatch = bool(mismatch)
        self.n = plant.n
        self.law = controller.equations(plant.n)
        columns = [np.asarray(gains[:, j]) for j in range(gains.shape[1])]
        if controller.derived_names(plant.n):  # e.g. an LQR's K, from the nominal model
            if derived is None:  # else computed by the caller, one row per row of gains
                derived = controller.derive(gains, *linearise(plant))
            columns += [np.asarray(derived[k], float) for k in controller.derived_names(plant.n)]
        self.gains = tuple(columns)
        self.u_state = (
            None
            if controller.control_state is None
            else controller.states.index(controller.control_state)
        )
        self.init = ()
        self.nu = None
        self.hold = None
        self.applied = None

    def take(self, index) -> Loop:
        """The loop of the elements at ``index``."""
        other = object.__new__(Loop)
        other.__dict__ = dict(self.__dict__)
        other.gains = tuple(g[index] for g in self.gains)
        other.params = _take_params(self.params, index)
        other.init = tuple(v[index] for v in self.init)
        other.nu = None if self.nu is None else self.nu[index]
        other.applied = None if self.applied is None else self.applied[index]
        if self.hold is not None:
            u, udot, signals, rates = self.hold
            signals = tuple(np.broadcast_to(v, u.shape)[index] for v in signals)
            other.hold = (u[index], udot[index], signals, rates[index])
        return other

    def control(self, x, f, b, zs, t):
        """U of each element (N or N m) at states x, controller states zs."""
        if self.u_state is not None:
            return zs[self.u_state]
        return np.broadcast_to(self.law.control(x, f, b, zs, self.gains, self.init, t), x[0].shape)

    def _measured(self, x):
        """The states y (E, 2n) the law measures and the noise on its accelerations (or None)."""
        if self.nu is None:
            return x, None
        return x + self.nu[:, : 2 * self.n], self.nu[:, 2 * self.n :]

    def _models(self, x, y):
        """(f, b) of the true plant at x and (f, b) of the law's nominal model at y."""
        true = self.plant.f_b_lists(x, self.params)
        apart = self.mismatch or self.nu is not None
        return true, (self.plant.f_b_lists(y) if apart else true)

    def _inputs(self, z, d, t):
        """What one evaluation of the law sees, and the true accelerations.

        Returns (x, y, xs, zs, f, b, u, true, seen): states, measured states and
        their columns, controller states, the nominal f and b at y, the
        commanded u, the true x' (under sat(u)) and the seen x'.
        """
        n = self.n
        x, zs = z[:, : 2 * n], tuple(z[:, 2 * n + j] for j in range(z.shape[1] - 2 * n))
        y, nu_a = self._measured(x)
        xs = tuple(y[:, j] for j in range(2 * n))
        (ft, bt), (f, b) = self._models(x, y)
        u = self.control(xs, f, b, zs, t)
        # Under a delay the plant (and a sensor of its accelerations) is driven by the u
        # applied now; the law's model (measurement "model") assumes its own u.
        driven = self.applied is not None and self.options.measurement == "measured"
        ua = saturate(self.applied if driven else u, self.options.saturation)
        acc = self._accelerations(ft, bt, ua, d)
        true = interleave(x, acc)
        if self.options.measurement == "measured":  # the true x', through the sensors
            seen = true if nu_a is None else interleave(y, [acc[i] + nu_a[:, i] for i in range(n)])
        else:  # the nominal model's, without the disturbance
            seen = interleave(y, [f[i] + b[i] * ua for i in range(n)])
        return x, y, xs, zs, f, b, u, true, seen

    def _accelerations(self, ft, bt, ua, d):
        """The true plant's accelerations (n entries of (E,)) under the delivered ua and d."""
        return [ft[i] + bt[i] * ua + d[..., i] for i in range(self.n)]

    def start(self, z0, d0) -> None:
        """Fix the law's t = 0 constants (``init``) from the initial states z0 and d(0)."""
        with np.errstate(all="ignore"):  # a singular law (B = 0) fails at its first step
            x, _, xs, zs, f, b, _, _, seen = self._inputs(z0, d0, 0.0)
            xd = tuple(seen[:, j] for j in range(2 * self.n))
            values = self.law.initial(xs, xd, f, b, zs, self.gains, 0.0)
        self.init = tuple(np.broadcast_to(v, x.shape[:1]).astype(float) for v in values)

    def rhs(self, z, t, d):
        """Right-hand side of the closed loop.

        Parameters
        ----------
        z : ndarray (E, 2n + states)
        t : float, s
        d : ndarray (E, n), the disturbance at t

        Returns
        -------
        zdot : ndarray (E, 2n + states)
        u : ndarray (E,)
        b_ratio : ndarray (E,): abs(B) / scale of the law's singularity test (NaN if scale is 0)
        signals : tuple of the law's signals (E,)
        udot : ndarray (E,): u' where the law defines it, else NaN
        """
        if self.hold is not None:
            return self._held(z, d)
        n = self.n
        x, y, xs, zs, f, b, u, true, seen = self._inputs(z, d, t)
        pf = pb = 0.0
        if self.law.NEEDS_PROJECTIONS:  # of the nominal model at y, along the seen x'
            w = self.law.weights(xs, self.gains)
            _, _, fdot, bdot = self.plant.f_b_dot(y, seen)
            pf, pb = _dot(w, fdot.T), _dot(w, bdot.T)
        xd = tuple(seen[:, j] for j in range(2 * n))
        rates, B, scale, signals, udot = self.law.rates(
            xs, xd, f, b, pf, pb, zs, self.gains, self.init, t
        )
        if self.u_state is not None and self.options.rate_limit < np.inf:
            rates = list(rates)
            rates[self.u_state] = udot = saturate(rates[self.u_state], self.options.rate_limit)
        zdot = np.concatenate(
            [true, *(np.broadcast_to(r, u.shape)[:, None] for r in rates)], axis=1
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.broadcast_to(scale, u.shape)
            ratio = np.where(scale > 0, np.abs(B) / scale, np.nan)
        return zdot, u, ratio, signals, np.broadcast_to(udot, u.shape)

    def _held(self, z, d):
        """Rhs's outputs between the samples of a sampled-data law: the plant under the held u."""
        n = self.n
        u, udot, signals, _ = self.hold
        x = z[:, : 2 * n]
        ft, bt = self.plant.f_b_lists(x, self.params)
        true = interleave(x, self._accelerations(ft, bt, saturate(u, self.options.saturation), d))
        zdot = np.concatenate([true, np.zeros((z.shape[0], z.shape[1] - 2 * n))], axis=1)
        return zdot, u, np.full(u.shape, np.inf), signals, udot

    def sample(self, z, t, d) -> None:
        """Evaluate a sampled-data law at its sampling instant t: hold its u and rates.

        Returns the singularity ratio of that evaluation (E,).
        """
        self.hold = None
        zdot, u, ratio, signals, udot = self.rhs(z, t, d)
        self.hold = (u, udot, signals, zdot[:, 2 * self.n :])
        return ratio

    def output(self, z, t):
        """U at states z (E, 2n + states) and time t (for metrics at the grid points)."""
        n = self.n
        zs = tuple(z[:, 2 * n + j] for j in range(z.shape[1] - 2 * n))
        if self.u_state is not None and (self.hold is None or self.applied is None):
            return zs[self.u_state]
        if self.hold is not None:  # the held u (under a delay, the one the actuator has)
            return self.hold[0]
        x = z[:, : 2 * n]
        y, _ = self._measured(x)
        f, b = self.plant.f_b_lists(y)  # the nominal model
        return self.control(tuple(y[:, j] for j in range(2 * n)), f, b, zs, t)


def _take_params(params, index):
    import dataclasses

    changes = {
        f.name: np.asarray(getattr(params, f.name))[index]
        for f in dataclasses.fields(params)
        if isinstance(getattr(params, f.name), np.ndarray)
    }
    return dataclasses.replace(params, **changes)
