"""Controllers in the world: torques that respond to the navigator's answers on the bus.

A scenario names one in ``<text name="gradnav/controller">`` (default ``none``), looked
up in :data:`CONTROLLERS`, the entry-point group ``testbed.controllers``:

=================  ==============================================================
name               what it does
=================  ==============================================================
``none``           nothing: the world is open loop
``level``          holds a platform level from the navigator's roll and pitch:
                   :class:`Level`
=================  ==============================================================

A controller is built from the scenario's parameters (``Controller(params)``, its own in
:attr:`Controller.PARAMS`, as motion laws declare theirs). The live testbed
(:mod:`testbed.world.live`) calls :meth:`Controller.observe` with every navigator answer as it
arrives and :meth:`Controller.step` once per sample, after the sample went out; the
``dynamics`` motion law reads :meth:`Controller.torque` at every RK4 stage of the next
sample interval.

The actuator
------------
The command is a digital one, held between updates. Its torque reaches the body through
an actuator modelled as four equal first-order lags in cascade (time constant
``actuator_lag_s`` each), evaluated exactly at any instant: the torque and its first
three derivatives are continuous. That is what a real actuator's bandwidth gives, and
what the navigator needs: omega is the integral of the angular acceleration by a
high-order quadrature, which a torque step would spoil (an error of order h times the
step's angular acceleration, 1e-7 s^-1 for 1e-5 s^-2: a thousand times the noise).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from gradnav.earth import earth_rate_j
from gradnav.exceptions import InputError
from gradnav.registry import Registry
from gradnav.solution import NavSolution

__all__ = ["CONTROLLERS", "Controller", "Lag4", "Level", "NoController"]

ParamSpec = tuple[str, int | None, Any]


class Lag4:
    """Four equal first-order lags in cascade per axis, driven by a held command.

    Parameters
    ----------
    tau : float
        Each lag's time constant, s.
    t0 : float
        Start time, s (state zero, command zero).
    """

    STAGES = 4

    def __init__(self, tau: float, t0: float = 0.0) -> None:
        if not tau > 0:
            raise InputError(f"actuator_lag_s: must be positive, got {tau}")
        self.tau = float(tau)
        self.t0 = float(t0)
        self.x = np.zeros((self.STAGES, 3))  # stage outputs at t0
        self.u = np.zeros(3)

    def _states(self, t: float) -> NDArray[np.float64]:
        # x' = (shift(x) - x) / tau with input u: deviations e = x - u decay as a Jordan
        # block, e_i(s) = exp(-s/tau) sum_{j<=i} (s/tau)^(i-j)/(i-j)! e_j(0).
        s = (t - self.t0) / self.tau
        e0 = self.x - self.u
        decay = math.exp(-s)
        out = np.empty_like(e0)
        for i in range(self.STAGES):
            acc = np.zeros(3)
            for j in range(i + 1):
                acc += s ** (i - j) / math.factorial(i - j) * e0[j]
            out[i] = decay * acc + self.u
        return out

    def value(self, t: float) -> NDArray[np.float64]:
        """The actuator's output (3,) at time ``t`` >= the last :meth:`hold`."""
        return self._states(t)[-1]

    def hold(self, t: float, u: NDArray) -> None:
        """From time ``t`` on, the command is ``u`` (3,)."""
        self.x = self._states(t)
        self.t0 = float(t)
        self.u = np.asarray(u, dtype=float).copy()


class Controller:
    """Base of controllers (see the module docstring).

    Parameters
    ----------
    params : mapping
        Every scenario parameter, validated, defaults filled in.
    """

    #: The controller's own scenario parameters, beyond testbed.world.scenario's.
    PARAMS: ClassVar[Mapping[str, ParamSpec]] = {}
    #: Whether the world needs to step live for it (False: open loop).
    acts: ClassVar[bool] = True

    def __init__(self, params: Mapping[str, Any]) -> None:
        self.params = params
        self.log: list[tuple[float, float, float, float, int]] = []

    def observe(self, sol: NavSolution, now: float) -> None:
        """A navigator answer arrived while the sample of time ``now`` (s) was the newest."""

    def step(self, now: float) -> None:
        """The sample of time ``now`` went out; set the command for the next interval."""

    def torque(self, t: float) -> NDArray[np.float64]:
        """The torque on the body at time ``t`` (3,), N m, body axes."""
        return np.zeros(3)

    def history(self) -> dict[str, NDArray]:
        """What it did, for the report: arrays over its updates."""
        a = np.array(self.log, dtype=float).reshape(-1, 5)
        return {"t": a[:, 0], "command": a[:, 1:4], "engaged": a[:, 4].astype(bool)}


class NoController(Controller):
    """No controller: the world is open loop."""

    acts = False


class Level(Controller):
    """Holds a platform level: a PD law on the navigator's roll, pitch and rate.

    ``tau_x = -Kp roll - Kd w_x``, ``tau_y = Kp pitch - Kd w_y`` (pitch is the
    elevation of body x: a positive torque about y lowers it), nothing about z; w is the
    rate relative to the Earth, the answer's absolute rate less ``C' u_J`` (the Earth
    rate, 7.3e-5 s^-1, would otherwise hold the platform ~1' off level). The gains
    come from the wanted closed-loop natural frequency and damping and the platform's
    inertia about its pivot (``level_inertia``): Kp = I w^2, Kd = 2 zeta I w.

    Fallback: when the newest answer with an attitude names a sample older than
    ``level_timeout_s`` (the navigator stopped, lags, or only sends faults), the command goes
    to zero (passive: the platform then drifts with the waves), and it resumes on the
    next good answer.

    Parameters (scenario): ``level_inertia`` (3 values, kg m^2: the body's inertia about
    x, y, z), ``level_frequency`` (rad/s, default 0.3), ``level_damping`` (default 0.7),
    ``level_timeout_s`` (default 1.0), ``actuator_lag_s`` (default 0.15), and
    ``level_settle_s`` (default 30: from when on the report holds the tilt to its bound,
    the navigator's start-up and the loop's settling before it).
    """

    PARAMS: ClassVar[Mapping[str, ParamSpec]] = {
        "level_inertia": ("num", 3, None),
        "level_frequency": ("num", 1, 0.3),
        "level_damping": ("num", 1, 0.7),
        "level_timeout_s": ("num", 1, 1.0),
        "actuator_lag_s": ("num", 1, 0.15),
        "level_settle_s": ("num", 1, 30.0),
    }

    def __init__(self, params: Mapping[str, Any]) -> None:
        super().__init__(params)
        inertia = np.asarray(params["level_inertia"], dtype=float)
        w, zeta = float(params["level_frequency"]), float(params["level_damping"])
        self.kp = inertia * w * w
        self.kd = 2.0 * zeta * inertia * w
        self.timeout = float(params["level_timeout_s"])
        self.lag = Lag4(float(params["actuator_lag_s"]))
        self.earth_rate = earth_rate_j(math.radians(float(params["latitude_deg"])),
                                       params["ellipsoid"])
        self.last: NavSolution | None = None
        self.last_at = -math.inf  # time of the sample the newest answer names, s
        self.h = float(params["sample_step"])

    def observe(self, sol: NavSolution, now: float) -> None:
        """Keep the newest answer with an attitude."""
        if sol.has_attitude and (self.last is None or sol.sample >= self.last.sample):
            self.last = sol
            self.last_at = sol.sample * self.h

    def step(self, now: float) -> None:
        """PD on the newest answer, or zero when the attitude it names is too old.

        The age is that of the sample the answer names, not of its arrival: a navigator
        that keeps answering about ever older samples is as good as a silent one.
        """
        engaged = self.last is not None and now - self.last_at <= self.timeout
        u = np.zeros(3)
        if engaged:
            s = self.last
            roll, pitch = math.radians(s.roll_deg), math.radians(s.pitch_deg)
            rate = np.asarray(s.rate, dtype=float) - s.mat_je.T @ self.earth_rate
            u[0] = -self.kp[0] * roll - self.kd[0] * rate[0]
            u[1] = self.kp[1] * pitch - self.kd[1] * rate[1]
        if not np.array_equal(u, self.lag.u):
            self.lag.hold(now, u)
        self.log.append((now, *u, int(engaged)))

    def torque(self, t: float) -> NDArray[np.float64]:
        """The actuator's output at ``t``."""
        return self.lag.value(t)


#: The controllers, by the name a scenario gives in ``gradnav/controller``.
CONTROLLERS: Registry[type[Controller]] = Registry("testbed.controllers", "controller")
