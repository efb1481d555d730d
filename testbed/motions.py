"""Motion laws of scenarios: how the body moves, one registry entry per law.

A scenario names its law in ``<text name="gradnav/motion">``; the name is looked up in
:data:`MOTIONS`, the entry-point group ``testbed.motions``. The built-ins are declared in
gradnav's ``pyproject.toml``:

=================  ==============================================================
name               motion
=================  ==============================================================
``sine``           prescribed omega_i = alpha_i sin(nu_i t) (paper §7): :class:`Sine`
``earth_fixed``    prescribed: the body held fixed on the Earth: :class:`EarthFixed`
``dynamics``       MuJoCo integrates the body (``mj_step``): :class:`Dynamics`
=================  ==============================================================

Writing a law
-------------
A law is a class built from the scenario's parameters, ``Law(params)``, with one method,
``simulate(world) -> (readings, trajectory)``. Most laws are prescribed: subclass
:class:`Prescribed` and return the absolute rate law from :meth:`Prescribed.rate` (a
:class:`testbed.truth.Motion`: ``omega(t)`` and ``omega_dot(t)``, body axes); the
attitude is integrated to ~1e-13 and the sensors are read through ``mj_inverse``. A law
declares the extra scenario parameters it reads in :attr:`MotionLaw.PARAMS`, in the form
of :mod:`testbed.scenario`'s table, ``name: (kind, count, default)`` (kind ``"num"`` or
``"text"``, count the number of values or None for any, default None for required).
They are validated like the others and handed over in ``params``::

    class ConstantRate(Prescribed):
        PARAMS = {"rate": ("num", 3, None)}  # <numeric name="gradnav/rate" data="...">

        def rate(self, mat_je0, earth_rate):
            return truth.ConstantMotion(np.asarray(self.params["rate"]))

and in the package's ``pyproject.toml``::

    [project.entry-points."testbed.motions"]
    constant_rate = "my_package.laws:ConstantRate"
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gradnav.exceptions import ScenarioError
from gradnav.registry import Registry
from testbed import truth

#: One scenario parameter: (kind ``"num"``/``"text"``, count or None, default or None).
ParamSpec = tuple[str, int | None, Any]


@dataclass
class World:
    """What a law moves and reads: the compiled model and the run's grid.

    Attributes
    ----------
    path : Path
        The scenario file, for messages (:meth:`fail`).
    model, data : mujoco.MjModel, mujoco.MjData
        The compiled scenario (gradfield sensors configured) and its state.
    earth_rate : ndarray, shape (3,)
        u_J (= u_I), rad/s.
    mat_je0 : ndarray, shape (3, 3)
        C at ``t[0]``, body to ENU (the scenario's ``initial_euler_*``).
    t : ndarray, shape (n,)
        Sample times, equally spaced, s.
    sensor_names : tuple of str
        The four newtonmeter sensors, nm0..nm3.
    progress : callable or None
        Called with ``(done, total)`` samples now and then.
    """

    path: Path
    model: Any
    data: Any
    earth_rate: NDArray[np.float64]
    mat_je0: NDArray[np.float64]
    t: NDArray[np.float64]
    sensor_names: tuple[str, ...]
    progress: Callable[[int, int], None] | None = None

    def read(self) -> NDArray[np.float64]:
        """The four sensors' outputs at the current state, shape (4, 3), m/s^2."""
        return np.stack([self.data.sensor(s).data for s in self.sensor_names])

    def tick(self, i: int) -> None:
        """Report progress at sample ``i``."""
        if self.progress and i % 500 == 0:
            self.progress(i, len(self.t))

    def fail(self, element: str, why: str) -> ScenarioError:
        """A one-line error naming the scenario file and ``element``."""
        return ScenarioError(f"{self.path}: {element}: {why}")


class MotionLaw:
    """Base of motion laws: built from the scenario's parameters.

    Parameters
    ----------
    params : mapping
        Every scenario parameter (:mod:`testbed.scenario`'s and :attr:`PARAMS`),
        validated, defaults filled in.
    """

    #: The law's own scenario parameters, beyond testbed.scenario's.
    PARAMS: ClassVar[Mapping[str, ParamSpec]] = {}

    def __init__(self, params: Mapping[str, Any]) -> None:
        self.params = params

    def simulate(self, world: World) -> tuple[NDArray[np.float64], truth.Trajectory]:
        """Move the body over ``world.t`` and read the sensors at every sample.

        Returns
        -------
        readings : ndarray, shape (n, 4, 3)
            Ideal specific force of nm0..nm3 in their site axes, m/s^2.
        trajectory : testbed.truth.Trajectory
            The truth at the same samples.
        """
        raise NotImplementedError


class Prescribed(MotionLaw):
    """A law that prescribes the absolute rate omega(t); subclasses give :meth:`rate`.

    The attitude is integrated by :func:`testbed.truth.prescribed_trajectory` and
    replayed sample by sample through ``mj_inverse``, which computes the plugin sensors
    at the given position, velocity and acceleration.
    """

    def rate(self, mat_je0: NDArray[np.float64], earth_rate: NDArray[np.float64]
             ) -> truth.Motion:
        """The rate law, given C(t[0]) (3, 3) and u_J (3,), rad/s."""
        raise NotImplementedError

    def simulate(self, world: World) -> tuple[NDArray[np.float64], truth.Trajectory]:
        """Integrate the truth, then read the sensors at every sample (``mj_inverse``)."""
        import mujoco

        motion = self.rate(world.mat_je0, world.earth_rate)
        traj = truth.prescribed_trajectory(motion, world.mat_je0, world.earth_rate, world.t)
        model, data = world.model, world.data
        out = np.empty((len(world.t), 4, 3))
        for i in range(len(world.t)):
            data.time = world.t[i]
            data.qpos[:4] = traj.quat_ie[i]
            data.qvel[:3] = traj.omega[i]
            data.qacc[:3] = traj.omega_dot[i]
            mujoco.mj_inverse(model, data)
            out[i] = world.read()
            world.tick(i)
        return out, traj


class Sine(Prescribed):
    """omega_i = alpha_i sin(nu_i t), body axes (paper §7).

    Parameters: ``omega_amplitude`` alpha (3 values, s^-1) and ``omega_frequency`` nu
    (3 values, s^-1), both zero by default.
    """

    PARAMS: ClassVar[Mapping[str, ParamSpec]] = {
        "omega_amplitude": ("num", 3, [0.0] * 3),
        "omega_frequency": ("num", 3, [0.0] * 3),
    }

    def rate(self, mat_je0, earth_rate) -> truth.Motion:
        """The sine law of the parameters."""
        return truth.SineMotion(np.asarray(self.params["omega_amplitude"]),
                                np.asarray(self.params["omega_frequency"]))


class EarthFixed(Prescribed):
    """The body held fixed on the Earth: omega = C(0)' u_J keeps C constant."""

    def rate(self, mat_je0, earth_rate) -> truth.Motion:
        """The constant rate C(0)' u_J."""
        return truth.ConstantMotion(mat_je0.T @ earth_rate)


class Dynamics(MotionLaw):
    """Real dynamics: ``mj_step`` integrates the body, sampled every ``sample_step``.

    MuJoCo's gravity (``option/gravity``, constant: the 37' turn of the vertical over
    150 s is ignored by the dynamics but not by the sensors), joint damping and a wave
    torque act on the body. Parameters: ``initial_omega`` (3 values, joint rate at t = 0,
    s^-1), ``torque_amplitude`` (3 values, N m, body axes) and ``torque_frequency``
    (3 values, rad/s): torque_i = amplitude_i sin(frequency_i t); all zero by default.
    The scenario must use ``<option integrator="RK4">`` and a ``sample_step`` that is a
    whole multiple of ``option/timestep``.
    """

    PARAMS: ClassVar[Mapping[str, ParamSpec]] = {
        "initial_omega": ("num", 3, [0.0] * 3),
        "torque_amplitude": ("num", 3, [0.0] * 3),
        "torque_frequency": ("num", 3, [0.0] * 3),
    }

    def simulate(self, world: World) -> tuple[NDArray[np.float64], truth.Trajectory]:
        """Step the body under MuJoCo and read the sensors every ``sample_step``."""
        import mujoco

        model, data = world.model, world.data
        if model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4:
            # With Euler or implicit integrators MuJoCo treats damping implicitly, so the
            # trajectory is not the integral of the qacc the sensors see.
            raise world.fail("<option integrator>", 'must be "RK4" for motion "dynamics"')
        h = self.params["sample_step"]
        per = h / model.opt.timestep
        if abs(per - round(per)) > 1e-9 or round(per) < 1:
            raise world.fail('<numeric name="gradnav/sample_step">',
                             f"must be a whole multiple of option/timestep {model.opt.timestep}")
        per = round(per)
        # I = J at t = 0, so the initial world attitude is C(0).
        data.qpos[:4] = Rotation.from_matrix(world.mat_je0).as_quat(scalar_first=True)
        data.qvel[:3] = self.params["initial_omega"]
        amp = np.asarray(self.params["torque_amplitude"])
        freq = np.asarray(self.params["torque_frequency"])
        n = len(world.t)
        out = np.empty((n, 4, 3))
        omega = np.empty((n, 3))
        omega_dot = np.empty((n, 3))
        quat = np.empty((n, 4))

        def wave_torque(m, d) -> None:
            # Evaluated by MuJoCo at every RK4 stage's own time: a torque held over each
            # step would lag the one the readings see, and omega would drift from
            # int(omega_dot).
            d.qfrc_applied[:3] = amp * np.sin(freq * d.time)

        torqued = bool(np.any(amp))
        if torqued:
            mujoco.set_mjcb_control(wave_torque)
        try:
            for i in range(n):
                for _ in range(per if i else 0):
                    mujoco.mj_step(model, data)
                mujoco.mj_forward(model, data)
                out[i] = world.read()
                omega[i] = data.qvel[:3]
                omega_dot[i] = data.qacc[:3]
                quat[i] = data.qpos[:4]
                world.tick(i)
        finally:
            if torqued:
                mujoco.set_mjcb_control(None)
        t = world.t[0] + np.arange(n) * per * model.opt.timestep
        mat_ie = Rotation.from_quat(quat, scalar_first=True).as_matrix()
        mat_je = np.einsum("nji,njk->nik", truth.mat_ij(world.earth_rate, t), mat_ie)
        return out, truth.Trajectory(t, quat, omega, omega_dot, mat_je)


#: The motion laws, by the name a scenario gives in ``gradnav/motion``.
MOTIONS: Registry[type[MotionLaw]] = Registry("testbed.motions", "motion law")
