"""Motion laws of scenarios: how the body moves, one registry entry per law.

A scenario names its law in ``<text name="gradnav/motion">``; the name is looked up in
:data:`MOTIONS`, the entry-point group ``testbed.motions``. The built-ins are declared in
gradnav's ``pyproject.toml``:

=================  ==============================================================
name               motion
=================  ==============================================================
``sine``           prescribed omega_i = alpha_i sin(nu_i t) (paper §7): :class:`Sine`
``earth_fixed``    prescribed: the body held fixed on the Earth: :class:`EarthFixed`
``positions``      prescribed: a multi-position calibration table: :class:`Positions`
``dynamics``       MuJoCo integrates the body (``mj_step``): :class:`Dynamics`
=================  ==============================================================

Writing a law
-------------
A law is a class built from the scenario's parameters, ``Law(params)``, with one method,
``samples(world)``: a generator that steps the body, yields each sample's readings and
returns the trajectory (``simulate(world) -> (readings, trajectory)`` collects it; a law
that cannot step may override ``simulate`` instead). Most laws are prescribed: subclass
:class:`Prescribed` and return the absolute rate law from :meth:`Prescribed.rate` (a
:class:`testbed.world.truth.Motion`: ``omega(t)`` and ``omega_dot(t)``, body axes); the
attitude is integrated to ~1e-13 and the sensors are read through ``mj_inverse``. A law
declares the extra scenario parameters it reads in :attr:`MotionLaw.PARAMS`, in the form
of :mod:`testbed.world.scenario`'s table, ``name: (kind, count, default)`` (kind ``"num"`` or
``"text"``, count the number of values or None for any, default None for required).
They are validated like the others and handed over in ``params``::

    class ConstantRate(Prescribed):
        PARAMS = {"rate": ("num", 3, None)}  # <numeric name="gradnav/rate" data="...">

        def rate(self, mat_je0, earth_rate):
            return truth.ConstantMotion(np.asarray(self.params["rate"]))

and in the package's ``pyproject.toml``::

    [project.entry-points."testbed.motions"]
    constant_rate = "my_package.laws:ConstantRate"

A moving pivot
--------------
The rotation law turns the body about its ball joint; a *carriage law* translates the
ball joint. A scenario names one in ``<text name="gradnav/carriage">`` (default
``none``), looked up in :data:`CARRIAGES`, the entry-point group ``testbed.carriages``:

=================  ==============================================================
name               translation of the pivot relative to the Earth (ENU)
=================  ==============================================================
``none``           the pivot O stays at its rest point O_0: :class:`Still`
``waves``          a ship's heave, surge and sway: :class:`Waves`
``manoeuvre``      a vehicle's manoeuvre from rest: :class:`Manoeuvre`
=================  ==============================================================

A carriage law has the same shape as a rotation law: :attr:`Carriage.PARAMS` and
``Law(params)``; its one method :meth:`Carriage.translation` gives the pivot's
displacement, velocity and acceleration relative to the Earth, in J (ENU), analytically.
Any rotation law rides any carriage: the model's ball-jointed body then hangs from a
carriage body with three slide joints along the world axes (``testbed.world.scenario`` checks
the shape), whose motion in the inertial world frame is :func:`pivot_track` (the Earth's
rotation carries the carriage: Coriolis and centripetal terms included). Prescribed laws
set the slides through ``mj_inverse`` with the ball; :class:`Dynamics` applies, at every
RK4 stage, the slide forces that give the slides exactly the prescribed acceleration
(:class:`CarriageForces`), so the body swings under the carriage's real inertial load.

The field is the linear one about O_0 (the pivot's rest point, the plugin's
``origin``): a site at r reads ``a(r) - g_O - T_I (r - O_0)``, so the gradient acts over
the carriage's displacement too (~3e-6 m/s^2 per metre). The tensor's own change over
the travel (~1.5e-12 s^-2 per metre) is not modelled: keep the travel to metres.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gradnav.exceptions import ScenarioError
from gradnav.registry import Registry
from testbed.world import truth
from testbed.world.truth import PivotTrack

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
    carriage : Carriage or None
        The pivot's translation law (None: :class:`Still`).
    control : callable or None
        A controller's torque on the body, ``control(t) -> (3,)`` N m in body axes, at
        any time t of the current sample interval (:mod:`testbed.world.controllers`); only
        laws that integrate dynamics take it.
    ball_qpos, ball_dof : int
        Addresses of the ball joint's quaternion in qpos and its rate in qvel (set
        from the model).
    slide_qpos, slide_dof : ndarray of int, shape (3,) or (0,)
        The carriage slides' addresses (empty without a carriage).
    """

    path: Path
    model: Any
    data: Any
    earth_rate: NDArray[np.float64]
    mat_je0: NDArray[np.float64]
    t: NDArray[np.float64]
    sensor_names: tuple[str, ...]
    progress: Callable[[int, int], None] | None = None
    carriage: Carriage | None = None
    control: Callable[[float], NDArray[np.float64]] | None = None

    def __post_init__(self) -> None:
        # start-up: mujoco is heavy, imported only where it is used
        import mujoco

        model = self.model
        ball = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL]
        slides = [j for j in range(model.njnt)
                  if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE]
        self.ball_qpos = int(model.jnt_qposadr[ball[0]])
        self.ball_dof = int(model.jnt_dofadr[ball[0]])
        # The slides are the carriage's x, y, z (checked by testbed.world.simulation).
        self.slide_qpos = np.array([model.jnt_qposadr[j] for j in slides], dtype=int)
        self.slide_dof = np.array([model.jnt_dofadr[j] for j in slides], dtype=int)
        if self.carriage is None:
            self.carriage = Still({})

    @property
    def moving(self) -> bool:
        """Whether the model has a carriage (three slide joints)."""
        return len(self.slide_dof) == 3

    def pivot(self, t: NDArray) -> PivotTrack:
        """The pivot's track in the world frame at times ``t`` (zeros without a carriage)."""
        return pivot_track(self.carriage, np.asarray(t, float), self.earth_rate)

    def set_pivot(self, track: PivotTrack, i: int) -> None:
        """Put the carriage's slides at sample ``i`` of ``track`` (qpos, qvel, qacc)."""
        if self.moving:
            self.data.qpos[self.slide_qpos] = track.pos[i]
            self.data.qvel[self.slide_dof] = track.vel[i]
            self.data.qacc[self.slide_dof] = track.acc[i]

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
        Every scenario parameter (:mod:`testbed.world.scenario`'s and :attr:`PARAMS`),
        validated, defaults filled in.
    """

    #: The law's own scenario parameters, beyond testbed.world.scenario's.
    PARAMS: ClassVar[Mapping[str, ParamSpec]] = {}

    def __init__(self, params: Mapping[str, Any]) -> None:
        self.params = params

    def simulate(self, world: World) -> tuple[NDArray[np.float64], truth.Trajectory]:
        """Move the body over ``world.t`` and read the sensors at every sample.

        Collects :meth:`samples`; a law may override this instead when it cannot step
        (then it runs whole before its first sample is handed out, and no controller
        can act on it).

        Returns
        -------
        readings : ndarray, shape (n, 4, 3)
            Ideal specific force of nm0..nm3 in their site axes, m/s^2.
        trajectory : testbed.world.truth.Trajectory
            The truth at the same samples.
        """
        out = np.empty((len(world.t), 4, 3))
        gen = self.samples(world)
        i = 0
        while True:
            try:
                out[i] = next(gen)
            except StopIteration as stop:
                return out, stop.value
            i += 1

    def samples(self, world: World) -> Generator[NDArray[np.float64], None, truth.Trajectory]:
        """Step the body sample by sample: yield each sample's readings, return the truth.

        The live testbed (:mod:`testbed.world.live`) pulls one sample at a time and streams it
        before asking for the next, so whatever acts between samples
        (:attr:`World.control`) acts on the steps that follow.

        Yields
        ------
        ndarray, shape (4, 3)
            Ideal specific force of nm0..nm3 at ``world.t[i]``, m/s^2.

        Returns
        -------
        testbed.world.truth.Trajectory
            The truth at every sample, once the last one is out.
        """
        if type(self).simulate is MotionLaw.simulate:
            raise NotImplementedError(f"{type(self).__name__} defines neither samples() nor "
                                      "simulate()")
        if world.control is not None:
            raise world.fail('<text name="gradnav/controller">', f"motion law "
                             f"{type(self).__name__} cannot step live (it only simulates "
                             "whole), so no controller can act on it")
        readings, traj = self.simulate(world)
        yield from readings
        return traj


class Prescribed(MotionLaw):
    """A law that prescribes the absolute rate omega(t); subclasses give :meth:`rate`.

    The attitude is integrated by :func:`testbed.world.truth.prescribed_trajectory` and
    replayed sample by sample through ``mj_inverse``, which computes the plugin sensors
    at the given position, velocity and acceleration.
    """

    def rate(self, mat_je0: NDArray[np.float64], earth_rate: NDArray[np.float64]
             ) -> truth.Motion:
        """The rate law, given C(t[0]) (3, 3) and u_J (3,), rad/s."""
        raise NotImplementedError

    def samples(self, world: World) -> Generator[NDArray[np.float64], None, truth.Trajectory]:
        """Integrate the truth, then read the sensors sample by sample (``mj_inverse``)."""
        # start-up: mujoco is heavy, imported only where it is used
        import mujoco

        if world.control is not None:
            raise world.fail('<text name="gradnav/controller">', "a prescribed motion "
                             "does not respond to torques: use motion \"dynamics\"")
        motion = self.rate(world.mat_je0, world.earth_rate)
        traj = truth.prescribed_trajectory(motion, world.mat_je0, world.earth_rate, world.t)
        track = world.pivot(world.t)
        model, data = world.model, world.data
        qb, vb = world.ball_qpos, world.ball_dof
        for i in range(len(world.t)):
            data.time = world.t[i]
            data.qpos[qb:qb + 4] = traj.quat_ie[i]
            data.qvel[vb:vb + 3] = traj.omega[i]
            data.qacc[vb:vb + 3] = traj.omega_dot[i]
            world.set_pivot(track, i)
            mujoco.mj_inverse(model, data)
            world.tick(i)
            yield world.read()
        return replace(traj, pivot=track)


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


class Positions(Prescribed):
    """A multi-position calibration table (IEEE Std 1293): the 24 positions of a cube.

    Held on the Earth at each for ``dwell_s``, turned to the next in ``move_s``
    (:class:`testbed.world.truth.PositionsMotion`), the positions cycled for as long as
    the record lasts, from C(0) (``initial_euler_*``). Parameters: ``dwell_s`` (20 s)
    and ``move_s`` (5 s), whole numbers of samples.
    """

    PARAMS: ClassVar[Mapping[str, ParamSpec]] = {
        "dwell_s": ("num", 1, 20.0),
        "move_s": ("num", 1, 5.0),
    }

    def rate(self, mat_je0, earth_rate) -> truth.Motion:
        """The table's law from C(0)."""
        dwell, move = float(self.params["dwell_s"]), float(self.params["move_s"])
        if not (dwell > 0 and move > 0):
            raise ScenarioError(f"gradnav/dwell_s and gradnav/move_s must be positive, got "
                                f"{dwell:g} and {move:g}")
        return truth.PositionsMotion(np.asarray(mat_je0, dtype=float),
                                     np.asarray(earth_rate, dtype=float),
                                     truth.cube_positions(), dwell, move)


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

    def samples(self, world: World) -> Generator[NDArray[np.float64], None, truth.Trajectory]:
        """Step the body under MuJoCo and read the sensors every ``sample_step``.

        A :attr:`World.control` torque (body axes, N m) adds to the wave torque at every
        RK4 stage, at the stage's own time.
        """
        # start-up: mujoco is heavy, imported only where it is used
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
        qb, vb = world.ball_qpos, world.ball_dof
        # I = J at t = 0, so the initial world attitude is C(0).
        data.qpos[qb:qb + 4] = Rotation.from_matrix(world.mat_je0).as_quat(scalar_first=True)
        data.qvel[vb:vb + 3] = self.params["initial_omega"]
        start = world.pivot(world.t[:1])
        world.set_pivot(start, 0)
        amp = np.asarray(self.params["torque_amplitude"])
        freq = np.asarray(self.params["torque_frequency"])
        n = len(world.t)
        omega = np.empty((n, 3))
        omega_dot = np.empty((n, 3))
        quat = np.empty((n, 4))
        pos, vel, acc = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))

        # RK4 evaluates at whole and half steps: the carriage's acceleration there, once.
        half = 0.5 * model.opt.timestep
        stages = world.pivot(world.t[0] + half * np.arange(2 * per * (n - 1) + 3)).acc
        forces = CarriageForces(model, world.slide_dof) if world.moving else None

        def drive(m, d) -> None:
            # Evaluated by MuJoCo at every RK4 stage's own time: a torque held over each
            # step would lag the one the readings see, and omega would drift from
            # int(omega_dot).
            d.qfrc_applied[vb:vb + 3] = amp * np.sin(freq * d.time)
            if control is not None:
                d.qfrc_applied[vb:vb + 3] += control(d.time)
            if forces is not None:
                d.qfrc_applied[forces.s] = forces(d, stages[round((d.time - world.t[0]) / half)])

        control = world.control
        torqued = bool(np.any(amp)) or world.moving or control is not None
        if torqued:
            mujoco.set_mjcb_control(drive)
        try:
            for i in range(n):
                for _ in range(per if i else 0):
                    mujoco.mj_step(model, data)
                mujoco.mj_forward(model, data)
                reading = world.read()
                omega[i] = data.qvel[vb:vb + 3]
                omega_dot[i] = data.qacc[vb:vb + 3]
                quat[i] = data.qpos[qb:qb + 4]
                if world.moving:
                    pos[i] = data.qpos[world.slide_qpos]
                    vel[i] = data.qvel[world.slide_dof]
                    acc[i] = data.qacc[world.slide_dof]
                world.tick(i)
                yield reading
        finally:
            if torqued:
                mujoco.set_mjcb_control(None)
        t = world.t[0] + np.arange(n) * per * model.opt.timestep
        mat_ie = Rotation.from_quat(quat, scalar_first=True).as_matrix()
        mat_je = np.einsum("nji,njk->nik", truth.mat_ij(world.earth_rate, t), mat_ie)
        return truth.Trajectory(t, quat, omega, omega_dot, mat_je,
                                truth.PivotTrack(pos, vel, acc))


class Carriage:
    """Base of carriage laws: the pivot's translation relative to the Earth.

    Parameters
    ----------
    params : mapping
        Every scenario parameter, validated, defaults filled in.
    """

    #: The law's own scenario parameters, beyond testbed.world.scenario's.
    PARAMS: ClassVar[Mapping[str, ParamSpec]] = {}
    #: Whether the pivot moves (the model then needs the carriage's three slides).
    moves: ClassVar[bool] = True

    def __init__(self, params: Mapping[str, Any]) -> None:
        self.params = params

    def translation(self, t: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """Displacement of O from O_0 and its first two derivatives relative to J.

        Parameters
        ----------
        t : ndarray, shape (n,)
            s.

        Returns
        -------
        (ndarray, ndarray, ndarray), each shape (n, 3)
            p (m), dp/dt (m/s), d2p/dt2 (m/s^2), ENU, differentiated in J.
        """
        raise NotImplementedError


class Still(Carriage):
    """The pivot at rest on the Earth (a rig, a vehicle standing)."""

    moves = False

    def translation(self, t):
        """Zero displacement."""
        z = np.zeros((len(np.atleast_1d(t)), 3))
        return z, z.copy(), z.copy()


def _sines(t: NDArray, amplitude: NDArray, omega: NDArray, phase: NDArray
           ) -> tuple[NDArray, NDArray, NDArray]:
    """A_k sin(w_k t + phi_k) per axis and its two derivatives, each (n, 3)."""
    arg = np.outer(np.atleast_1d(t), omega) + phase
    return (amplitude * np.sin(arg), amplitude * omega * np.cos(arg),
            -amplitude * omega**2 * np.sin(arg))


class Waves(Carriage):
    """A ship's heave, surge and sway: p_k = A_k sin(2 pi t / P_k + phi_k), ENU.

    Parameters: ``wave_amplitude_m`` A (3 values east north up, m), ``wave_period_s`` P
    (3 values, s, positive) and ``wave_phase_rad`` phi (3 values, zero by default). The
    horizontal pair is surge and sway for a ship heading north.
    """

    PARAMS: ClassVar[Mapping[str, ParamSpec]] = {
        "wave_amplitude_m": ("num", 3, None),
        "wave_period_s": ("num", 3, None),
        "wave_phase_rad": ("num", 3, [0.0] * 3),
    }

    def translation(self, t):
        """The three sines."""
        period = np.asarray(self.params["wave_period_s"], float)
        return _sines(t, np.asarray(self.params["wave_amplitude_m"], float), 2 * np.pi / period,
                      np.asarray(self.params["wave_phase_rad"], float))


class Manoeuvre(Carriage):
    """A vehicle's manoeuvre from rest at O_0: a_k = A_k cos(2 pi t / P_k), ENU.

    Starting at rest, each axis accelerates at A_k, brakes, and comes back to a stop
    at O_0 every P_k: p_k = A_k (P_k / 2 pi)^2 (1 - cos(2 pi t / P_k)), at most
    2 A_k (P_k / 2 pi)^2 away. Parameters: ``manoeuvre_acceleration`` A (3 values east
    north up, m/s^2) and ``manoeuvre_period_s`` P (3 values, s, positive).
    """

    PARAMS: ClassVar[Mapping[str, ParamSpec]] = {
        "manoeuvre_acceleration": ("num", 3, None),
        "manoeuvre_period_s": ("num", 3, None),
    }

    def translation(self, t):
        """The acceleration law, integrated analytically from rest."""
        w = 2 * np.pi / np.asarray(self.params["manoeuvre_period_s"], float)
        amp = np.asarray(self.params["manoeuvre_acceleration"], float)
        p, v, a = _sines(t, -amp / w**2, w, np.full(3, np.pi / 2))  # -A/w^2 cos(w t)
        return p + amp / w**2, v, a


def pivot_track(carriage: Carriage, t: NDArray, earth_rate: NDArray) -> PivotTrack:
    """The pivot's position, velocity and acceleration in the inertial world frame I.

    The carriage law gives p_J(t) relative to the Earth; J turns in I at u
    (``mat_ij``), so p_I = R p_J, v_I = R (p_J' + u x p_J) and
    a_I = R (p_J'' + 2 u x p_J' + u x (u x p_J)), u constant.

    Parameters
    ----------
    carriage : Carriage
        The law.
    t : ndarray, shape (n,)
        s.
    earth_rate : ndarray, shape (3,)
        u_J, rad/s.
    """
    p, v, a = carriage.translation(t)
    u = np.asarray(earth_rate, float)
    r = truth.mat_ij(u, t)
    vel = v + np.cross(u, p)
    acc = a + 2 * np.cross(u, v) + np.cross(u, np.cross(u, p))
    turn = lambda x: np.einsum("nij,nj->ni", r, x)  # noqa: E731
    return PivotTrack(turn(p), turn(vel), turn(acc))


class CarriageForces:
    """Slide forces that give the carriage a prescribed acceleration.

    With M qacc = b + tau (b: every force MuJoCo has at this stage, the applied torques
    on the other dofs included), fixing the slides' acceleration a_s leaves the other
    dofs a_o = M_oo^-1 (b_o - M_os a_s) and needs tau_s = M_ss a_s + M_so a_o - b_s.

    Parameters
    ----------
    model : mujoco.MjModel
    slide_dof : ndarray of int, shape (3,)
        The slides' dof addresses.
    """

    def __init__(self, model, slide_dof: NDArray) -> None:
        self.model = model
        self.s = np.asarray(slide_dof, dtype=int)
        self.o = np.setdiff1d(np.arange(model.nv), self.s)
        self.full = np.zeros((model.nv, model.nv))

    def __call__(self, data, acc: NDArray) -> NDArray[np.float64]:
        """Tau_s (3,), N, for the acceleration ``acc`` (3,), m/s^2, at ``data``'s stage.

        Called from the control callback, where M, qfrc_bias and qfrc_passive are
        current (actuator and constraint forces are not: scenarios have neither).
        """
        # start-up: mujoco is heavy, imported only where it is used
        import mujoco

        mujoco.mj_fullM(self.model, data, self.full)
        m, s, o = self.full, self.s, self.o
        b = data.qfrc_passive - data.qfrc_bias
        b[o] += data.qfrc_applied[o]
        a_o = np.linalg.solve(m[o][:, o], b[o] - m[o][:, s] @ acc)
        return m[s][:, s] @ acc + m[s][:, o] @ a_o - b[s]


#: The carriage laws, by the name a scenario gives in ``gradnav/carriage``.
CARRIAGES: Registry[type[Carriage]] = Registry("testbed.carriages", "carriage law")

#: The motion laws, by the name a scenario gives in ``gradnav/motion``.
MOTIONS: Registry[type[MotionLaw]] = Registry("testbed.motions", "motion law")
