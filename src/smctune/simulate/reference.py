"""Reference closed-loop simulator: fixed-step RK4 in plain numpy, batched over
candidates x scenarios.

The closed-loop state of an element is z = [x (2n), controller states].  Per
RK4 stage (:meth:`Loop.rhs`): the true plant's f and b (generated equations,
Gaussian elimination) and, under model mismatch or measurement noise, the
nominal model's at the measured state; the law's u from the nominal model; the
true accelerations under the actuator's sat(u); the seen x' (the measured one,
or the nominal model's without the disturbance, ``options.measurement``); the
projections of the nominal f' and b' when the law asks for them (exact, by
forward-mode dual numbers); and the law's rates, u' within the rate limit.  The
law never sees the true plant's parameters: a scenario whose parameters are
perturbed (``[scenario.perturbation]``) is a plant the controller does not know.
A sampled-data law (``options.period_steps``) is evaluated at its sampling
instants only; between them the plant is integrated under the held u.

Metrics are accumulated while integrating (:mod:`smctune.objectives`), so
nothing of size N is kept unless a trajectory is asked for.  An element
that fails is frozen at its last valid state, gets a status and ``t_fail``,
and is dropped from the arrays that are integrated, so it never affects the
rest of the batch.  This module is the readable definition that the compiled
engine is checked against.
"""

from __future__ import annotations

import numpy as np

from smctune import objectives as obj
from smctune import status as st
from smctune.controllers import Controller
from smctune.plants import Plant
from smctune.plants.linear import linearise
from smctune.scenarios import Scenarios, stack_params
from smctune.simulate.types import ControllerOptions, Limits, SimResult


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
    sample (None: the law is evaluated).
    """

    def __init__(
        self, plant: Plant, controller: Controller, gains, params, options, derived=None,
        mismatch=False,
    ):  # fmt: skip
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

    def take(self, index) -> Loop:
        """The loop of the elements at ``index``."""
        other = object.__new__(Loop)
        other.__dict__ = dict(self.__dict__)
        other.gains = tuple(g[index] for g in self.gains)
        other.params = _take_params(self.params, index)
        other.init = tuple(v[index] for v in self.init)
        other.nu = None if self.nu is None else self.nu[index]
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
        ua = saturate(u, self.options.saturation)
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
        if self.u_state is not None:
            return zs[self.u_state]
        if self.hold is not None:
            return self.hold[0]
        x = z[:, : 2 * n]
        y, _ = self._measured(x)
        f, b = self.plant.f_b_lists(y)  # the nominal model
        return self.control(tuple(y[:, j] for j in range(2 * n)), f, b, zs, t)


def has_mismatch(plant: Plant, scenarios: Scenarios) -> bool:
    """Whether the law's nominal model and the true plants are evaluated apart.

    So when the scenarios were drawn with a mismatch (even if this subset of
    them holds none), or when some scenario's true plant differs from the
    nominal one.
    """
    return scenarios.mismatch or any(p != plant.params for p in scenarios.params)


def _take_params(params, index):
    import dataclasses

    changes = {
        f.name: np.asarray(getattr(params, f.name))[index]
        for f in dataclasses.fields(params)
        if isinstance(getattr(params, f.name), np.ndarray)
    }
    return dataclasses.replace(params, **changes)


def check_state(z, u, b_ratio_min, n, is_angle, is_rail, limits: Limits, singular_tol):
    """Status code (E,) of new states z (E, 2n + states) with u, given the step's smallest ratio."""
    code = np.zeros(z.shape[0], dtype=np.int8)
    q = np.abs(z[:, 0 : 2 * n : 2])
    lim = np.asarray(limits.coordinate, dtype=float)
    code[((q > lim) & is_rail).any(axis=1)] = st.RAIL
    code[((q > lim) & is_angle).any(axis=1)] = st.ANGLE
    watched = np.column_stack([z[:, : 2 * n], u])
    bad = ~np.isfinite(watched).all(axis=1) | (np.abs(watched) > limits.diverge_limit).any(axis=1)
    code[bad] = st.DIVERGED
    # A singular law is the cause of whatever else went wrong in that step.
    code[~(b_ratio_min >= singular_tol)] = st.SINGULAR  # NaN ratio is singular too
    return code


def simulate(
    plant: Plant,
    controller: Controller,
    gains: np.ndarray,
    scenarios: Scenarios,
    options: ControllerOptions | None = None,
    limits: Limits | None = None,
    record: bool = False,
    **_,
) -> SimResult:
    """Simulate every candidate under every scenario.

    Parameters
    ----------
    gains : ndarray (P, n_var)
        Decision variables in ``controller.variables(plant.n)`` order.
    record : bool
        Keep full trajectories (memory grows as P S N; use for a few candidates).
    """
    options = options or ControllerOptions()
    limits = limits or Limits.of(plant)
    n, dt, N = plant.n, scenarios.dt, scenarios.n_steps
    gains = np.atleast_2d(np.asarray(gains, dtype=float))
    n_var = len(controller.variables(n))
    if gains.shape[1] != n_var:
        raise ValueError(f"gains must have shape (P, {n_var}), got {gains.shape}")
    P, S = gains.shape[0], scenarios.count
    E = P * S
    cand = np.repeat(np.arange(P), S)
    scen = np.tile(np.arange(S), P)
    units = np.asarray(plant.units)
    is_angle, is_rail = units == "rad", units == "m"
    D = scenarios.disturbance  # (S, 2N+1, n)
    n_states = len(controller.states)
    nz = 2 * n + n_states

    derived = None
    if controller.derived_names(n):  # once per candidate, not per (candidate, scenario)
        derived = {k: np.asarray(v, float)[cand]
                   for k, v in controller.derive(gains, *linearise(plant)).items()}  # fmt: skip
    params = stack_params(scenarios.params, scen)
    loop = Loop(
        plant, controller, gains[cand], params, options, derived, has_mismatch(plant, scenarios)
    )
    z = np.zeros((E, nz))
    z[:, : 2 * n] = scenarios.initial_states[scen]
    noise = scenarios.noise  # (S, N + 1, 3n) or None
    loop.nu = None if noise is None else noise[scen, 0]
    loop.start(z, D[scen, 0])
    with np.errstate(all="ignore"):  # as in start()
        u = loop.output(z, 0.0)
    m = options.period_steps  # a sampled-data law: evaluated every m steps, else continuous
    n_rates = 2 * n + n_states

    names = obj.metric_names(plant.coordinate_names)
    itae = np.zeros((E, n))
    effort = [np.zeros(E) for _ in range(6)]  # itau, umax, tv, energy, late tv, max |u'|
    late0 = obj.late_start(N, dt)
    err0 = np.abs(z[:, 0 : 2 * n : 2])
    last_out = np.where((err0 > limits.settle_band).any(axis=1), 0.0, -1.0)
    settle_after = obj.settle_deadline(limits.settle_after, N, dt)
    late_peak = np.zeros(E)
    code = np.zeros(E, dtype=np.int8)
    t_fail = np.full(E, np.nan)
    u_all = np.asarray(u, dtype=float).copy()

    if record:
        signal_names = loop.law.SIGNALS
        traj_z = np.full((E, N + 1, nz), np.nan)
        traj_u = np.full((E, N + 1), np.nan)
        traj_sig = {k: np.full((E, N + 1), np.nan) for k in signal_names}
        traj_z[:, 0] = z
        traj_u[:, 0] = u_all

    active = np.arange(E)
    la = loop
    hdt = 0.5 * dt
    for k in range(N):
        t = k * dt
        if noise is not None:  # the sensors' sample of this step, held over its stages
            la.nu = noise[scen[active], k]
        ratio_s = np.inf
        if m and k % m == 0:  # a sampling instant
            if k:  # the law's own states, forward Euler over the period
                z[active, 2 * n : n_rates] += (m * dt) * la.hold[3]
            with np.errstate(all="ignore"):
                ratio_s = la.sample(z[active], t, D[scen[active], 2 * k])
            u_all[active] = la.hold[0]  # the new u holds from t on
        za = z[active]
        d_a = D[scen[active]]
        with np.errstate(all="ignore"):  # failing elements are caught by check_state
            k1, _, r1, sig, udot = la.rhs(za, t, d_a[:, 2 * k])
            k2, _, r2, _, _ = la.rhs(za + 0.5 * dt * k1, t + 0.5 * dt, d_a[:, 2 * k + 1])
            k3, _, r3, _, _ = la.rhs(za + 0.5 * dt * k2, t + 0.5 * dt, d_a[:, 2 * k + 1])
            k4, _, r4, _, _ = la.rhs(za + dt * k3, t + dt, d_a[:, 2 * k + 2])
            z_new = za + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            ratio = np.fmin(np.fmin(np.fmin(r1, r2), np.fmin(r3, r4)), ratio_s)
            ratio = np.where(np.isnan(r1 + r2 + r3 + r4 + ratio_s), np.nan, ratio)
            if noise is not None and not m:  # u at t + dt, as the next step's first stage sees it
                la.nu = noise[scen[active], k + 1]
            u_new = np.asarray(la.output(z_new, t + dt), dtype=float)
        if record:
            for name, values in zip(loop.law.SIGNALS, sig, strict=True):
                traj_sig[name][active, k] = values
        new_code = check_state(
            z_new, u_new, ratio, n, is_angle, is_rail, limits, options.singular_tol
        )
        good = new_code == st.OK
        t1 = (k + 1) * dt
        if not good.all():
            failed = active[~good]
            code[failed] = new_code[~good]
            t_fail[failed] = t1
        ia, zn, zo = active[good], z_new[good], za[good]
        e_old, e_new = np.abs(zo[:, 0 : 2 * n : 2]), np.abs(zn[:, 0 : 2 * n : 2])
        u_old, u_n = u_all[ia], u_new[good]
        itae[ia] = obj.trapezoid(itae[ia], hdt, t, t1, e_old, e_new)
        late = 1.0 if t >= late0 else 0.0
        ud = udot[good] if la.law.HAS_UDOT else 0.0
        sat = options.saturation  # the effort metrics are of the u the actuator delivers
        ua_old, ua_new = saturate(u_old, sat), saturate(u_n, sat)
        new = obj.effort_step(*(e[ia] for e in effort), hdt, t, t1, ua_old, ua_new, late, ud)
        for e, v in zip(effort, new, strict=True):
            e[ia] = v
        last_out[ia] = np.where((e_new > limits.settle_band).any(axis=1), t1, last_out[ia])
        if t1 > settle_after:
            late_peak[ia] = np.maximum(late_peak[ia], e_new.max(axis=1))
        z[ia] = zn
        u_all[ia] = u_n
        if record:
            traj_z[ia, k + 1] = zn
            traj_u[ia, k + 1] = u_n
        if not good.all():
            active = ia
            la = la.take(np.flatnonzero(good))  # keeps what the time loop set on it
        if active.size == 0:
            break

    if record and active.size:
        with np.errstate(all="ignore"):
            _, _, _, sig, _ = la.rhs(z[active], N * dt, D[scen[active], 2 * N])
        for name, values in zip(loop.law.SIGNALS, sig, strict=True):
            traj_sig[name][active, N] = values

    settling = obj.settling_times(last_out, N, dt, code)
    final_error = obj.final_errors(z[:, 0 : 2 * n : 2])
    itau, umax, tv_u, energy, late_tv, udot_max = effort
    if not loop.law.HAS_UDOT:
        udot_max = np.full(E, np.nan)
    columns = [itae[:, i] for i in range(n)]
    columns += [itau, umax, tv_u, energy, obj.chatter(late_tv, N, dt), udot_max]
    columns += [settling, final_error, late_peak]
    metrics = {name: col.reshape(P, S) for name, col in zip(names, columns, strict=True)}
    result = SimResult(metrics=metrics, status=code.reshape(P, S), t_fail=t_fail.reshape(P, S))
    if record:
        result.trajectory = {
            "t": np.arange(N + 1) * dt,
            "x": traj_z[:, :, : 2 * n].reshape(P, S, N + 1, 2 * n),
            "u": traj_u.reshape(P, S, N + 1),
            "d": D[:, 0::2],
        }
        for j, name in enumerate(controller.states):
            if name != controller.control_state:
                result.trajectory[name] = traj_z[:, :, 2 * n + j].reshape(P, S, N + 1)
        for name in loop.law.SIGNALS:
            result.trajectory[name] = traj_sig[name].reshape(P, S, N + 1)
    return result
