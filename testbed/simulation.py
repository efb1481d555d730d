"""Run a scenario: MuJoCo motion, gradfield readings, error models, truth and nav files.

Two ways to move the body, both read by the same plugin sensors:

* prescribed motion (``sine``, ``earth_fixed``): the truth attitude is integrated to
  ~1e-13 (:mod:`testbed.truth`) and replayed sample by sample through ``mj_inverse``,
  which computes the plugin sensors at the given position, velocity and acceleration;
* real dynamics (``dynamics``): ``mj_step`` integrates the body under MuJoCo's gravity
  (``option/gravity``, constant: the 37' turn of the vertical over 150 s is ignored by
  the dynamics but not by the sensors), joint damping and a wave torque, and the state
  is sampled every ``sample_step``.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gradnav import frames
from gradnav.navconfig import NavConfig, phases_for
from testbed import errors, scenario
from testbed.field import Field, make_field, random_anomaly
from testbed.truth import EarthFixedMotion, SineMotion, mat_ij, prescribed_trajectory

ARCSEC = np.pi / (180 * 3600)
#: Samples one run may hold (readings and truth are ~250 bytes a sample): ~5 GB.
MAX_SAMPLES = 20_000_000


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def plugin_config(fld: Field, origin=(0.0, 0.0, 0.0)) -> dict[str, str]:
    """The gradfield plugin's configuration strings for ``fld``."""
    t = fld.T_J
    return {
        "tensor": _fmt([t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]]),
        "gravity": _fmt(fld.gravity),
        "earth_rate": _fmt(fld.earth_rate),
        "origin": _fmt(origin),
    }


def scenario_field(sc: scenario.Scenario, seed: int) -> Field:
    """The world's field for a scenario and seed (U drawn when ``anomaly_max`` > 0)."""
    p = sc.params
    if p["anomaly_max"] > 0:
        anomaly = random_anomaly(p["anomaly_max"], errors.rng(seed, errors.STREAM_ANOMALY))
    else:
        anomaly = p["anomaly"]
    try:
        return make_field(
            np.radians(p["latitude_deg"]),
            p["height_m"],
            p["field_model"],
            p["ellipsoid"],
            anomaly=anomaly,
            deflection=tuple(np.asarray(p["deflection_arcsec"]) * ARCSEC),
            gravity_disturbance=p["gravity_disturbance"],
        )
    except ValueError as exc:
        raise scenario.ScenarioError(f"{sc.path}: {exc}") from None


def compile_model(sc: scenario.Scenario, fld: Field):
    """Fill the plugin configuration from ``fld`` and compile; returns (model, data)."""
    import mujoco

    (inst,) = [p for p in sc.spec.plugins if p.plugin_name == "gradnav.gradfield"]
    # `config` is handed out as a copy: assign the whole dictionary.
    inst.config = {**inst.config, **plugin_config(fld)}
    model = sc.spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    _check_geometry(sc, model)
    origin = data.xanchor[0].copy()
    if np.any(origin != 0):
        inst.config = {**inst.config, **plugin_config(fld, origin)}
        model = sc.spec.compile()
        data = mujoco.MjData(model)
    return model, data


def _check_geometry(sc: scenario.Scenario, model) -> None:
    """Refuse geometry the truth does not describe.

    The truth takes the body frame as E (so the body may not be turned in its parent),
    the site axes as the newtonmeter axes (misalignment is an error model, not a site
    rotation) and the arms along the body axes, M_i = M0 + rho_i e_i.
    """
    import mujoco

    def fail(elem: str, why: str) -> scenario.ScenarioError:
        return scenario.ScenarioError(f"{sc.path}: {elem}: {why}")

    body = model.jnt_bodyid[0]
    if not np.allclose(model.body_quat[body], [1, 0, 0, 0], atol=1e-12):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body)
        raise fail(f'<body name="{name}">', "must not be rotated (quat/euler/axisangle): "
                   "its frame is the body frame E; set the initial attitude with "
                   "gradnav/initial_euler_seq")
    ids = _sites(model)
    for site, i in zip(scenario.SITES, ids, strict=True):
        if model.site_bodyid[i] != body:
            raise fail(f'<site name="{site}">', "must sit on the body with the ball joint")
        if not np.allclose(model.site_quat[i], [1, 0, 0, 0], atol=1e-12):
            raise fail(f'<site name="{site}">', "must not be rotated: its axes are the "
                       "body axes (use gradnav/misalignment_std_rad for misalignment)")
    pos = model.site_pos[ids]
    for k in (1, 2, 3):
        arm = pos[k] - pos[0]
        off = np.delete(arm, k - 1)
        if arm[k - 1] <= 0 or np.abs(off).max() > 1e-9 * abs(arm[k - 1]):
            raise fail(f'<site name="nm{k}">', f"must sit on the body's {'xyz'[k - 1]} axis "
                       f"through nm0, in its positive direction (arm {arm.tolist()})")
    if sc["motion"] == "dynamics" and model.opt.integrator != mujoco.mjtIntegrator.mjINT_RK4:
        # With Euler or implicit integrators MuJoCo treats damping implicitly, so the
        # trajectory is not the integral of the qacc the sensors see.
        raise fail("<option integrator>", 'must be "RK4" for motion "dynamics"')


def initial_attitude(sc: scenario.Scenario) -> NDArray[np.float64]:
    """C(0) = mat_je at t = 0 from ``initial_euler_seq``/``initial_euler_deg``."""
    seq = sc["initial_euler_seq"]
    if not seq:
        return np.eye(3)
    return Rotation.from_euler(seq, sc["initial_euler_deg"], degrees=True).as_matrix()


@dataclass
class Run:
    """The outcome of one simulated run.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times, s.
    specific_force : ndarray, shape (n, 4, 3)
        Readings after the error models, m/s^2, each in its newtonmeter's axes, on the
        bus word's grid (``raw * lsb``, LSB 1e-12 m/s^2) unless ideal.
    saturated : ndarray of bool, shape (n, 4, 3)
        Components clipped by the range.
    sample_step : float
        s.
    truth : dict
        The contents of ``truth.npz``.
    nav : dict
        The contents of ``nav.toml``: what the navigator is told.
    meta : dict
        Scenario path and hash, seed, versions.
    """

    t: NDArray[np.float64]
    specific_force: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    sample_step: float
    truth: dict[str, Any]
    nav: dict[str, Any]
    meta: dict[str, Any]

    def save(self, out_dir: str | Path) -> Path:
        """Write ``readings.npz``, ``truth.npz`` and ``nav.toml`` into ``out_dir``."""
        import tomli_w

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        np.savez(
            out / "readings.npz",
            t=self.t,
            specific_force=self.specific_force,
            saturated=self.saturated,
        )
        np.savez(out / "truth.npz", **self.truth)
        (out / "nav.toml").write_text(
            "# What the navigator is told (never the truth): written by testbed simulate\n"
            f"# scenario {self.meta['scenario']} sha256 {self.meta['scenario_sha256'][:16]}"
            f" seed {self.meta['seed']}\n" + tomli_w.dumps(self.nav)
        )
        (out / "run.json").write_text(json.dumps(self.meta, indent=2) + "\n")
        return out


def _sites(model) -> list[int]:
    import mujoco

    return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in scenario.SITES]


def _sensor_rows(model, data) -> NDArray[np.float64]:
    return np.stack([data.sensor(s).data for s in scenario.SITES])


def _prescribed(sc, model, data, fld, t, progress):
    import mujoco

    p = sc.params
    c0 = initial_attitude(sc)
    if p["motion"] == "sine":
        motion = SineMotion(np.asarray(p["omega_amplitude"]), np.asarray(p["omega_frequency"]))
    else:  # earth_fixed: omega = C' u_J keeps C constant
        motion = EarthFixedMotion(c0.T @ fld.earth_rate)
    traj = prescribed_trajectory(motion, c0, fld.earth_rate, t)
    out = np.empty((len(t), 4, 3))
    for i in range(len(t)):
        data.time = t[i]
        data.qpos[:4] = traj.quat_ie[i]
        data.qvel[:3] = traj.omega[i]
        data.qacc[:3] = traj.omega_dot[i]
        mujoco.mj_inverse(model, data)
        out[i] = _sensor_rows(model, data)
        if progress and i % 500 == 0:
            progress(i, len(t))
    return out, traj.omega, traj.omega_dot, traj.mat_je


def _dynamics(sc, model, data, fld, t, progress):
    import mujoco

    p = sc.params
    h = p["sample_step"]
    per = h / model.opt.timestep
    if abs(per - round(per)) > 1e-9 or round(per) < 1:
        raise scenario.ScenarioError(
            f"{sc.path}: <numeric name=\"gradnav/sample_step\">: must be a whole multiple "
            f"of option/timestep {model.opt.timestep}"
        )
    per = round(per)
    c0 = initial_attitude(sc)
    # I = J at t = 0, so the initial world attitude is C(0).
    data.qpos[:4] = Rotation.from_matrix(c0).as_quat(scalar_first=True)
    data.qvel[:3] = p["initial_omega"]
    amp, freq = np.asarray(p["torque_amplitude"]), np.asarray(p["torque_frequency"])
    n = len(t)
    out = np.empty((n, 4, 3))
    omega = np.empty((n, 3))
    omega_dot = np.empty((n, 3))
    quat = np.empty((n, 4))
    def wave_torque(m, d) -> None:
        # Evaluated by MuJoCo at every RK4 stage's own time: a torque held over each step
        # would lag the one the readings see, and omega would drift from int(omega_dot).
        d.qfrc_applied[:3] = amp * np.sin(freq * d.time)

    torqued = bool(np.any(amp))
    if torqued:
        mujoco.set_mjcb_control(wave_torque)
    try:
        for i in range(n):
            for _ in range(per if i else 0):
                mujoco.mj_step(model, data)
            mujoco.mj_forward(model, data)
            out[i] = _sensor_rows(model, data)
            omega[i] = data.qvel[:3]
            omega_dot[i] = data.qacc[:3]
            quat[i] = data.qpos[:4]
            if progress and i % 500 == 0:
                progress(i, n)
    finally:
        if torqued:
            mujoco.set_mjcb_control(None)
    mat_ie = Rotation.from_quat(quat, scalar_first=True).as_matrix()
    t_actual = t[0] + np.arange(n) * per * model.opt.timestep
    mat_je = np.einsum("nji,njk->nik", mat_ij(fld.earth_rate, t_actual), mat_ie)
    return out, omega, omega_dot, mat_je


def simulate(
    scenario_path: str | Path,
    duration: float | None = None,
    seed: int = 0,
    ideal: bool = False,
    progress: bool | Callable[[int, int], None] = False,
    overrides: dict[str, Any] | None = None,
) -> Run:
    """Simulate a scenario and return readings, truth and what the navigator is told.

    Parameters
    ----------
    scenario_path : str or Path
        MJCF scenario file.
    duration : float, optional
        s; the scenario's ``duration`` if omitted.
    seed : int
        Seeds every random draw (anomaly, sensor errors, noise, prior error).
    ideal : bool
        Turn every error off: no readout errors or noise, rho* = rho, exact prior, and
        no rounding to the bus LSB (the exact float64 physics).
    progress : bool or callable
        True shows a progress bar; a callable gets ``(done, total)`` samples.
    overrides : dict, optional
        Scenario parameters replacing the file's (see :mod:`testbed.scenario`).

    Returns
    -------
    Run
    """
    import mujoco

    path = Path(scenario_path)
    sc = scenario.load(path, overrides)
    p = sc.params
    duration = p["duration"] if duration is None else duration
    if duration is None or not np.isfinite(duration) or duration <= 0:
        raise scenario.ScenarioError(
            f"{path}: <numeric name=\"gradnav/duration\">: missing or not positive "
            "(give --duration)"
        )
    h = p["sample_step"]
    n = int(round(duration / h)) + 1
    if n > MAX_SAMPLES:
        raise scenario.ScenarioError(
            f"{path}: duration {duration:g} s is {n} samples at {h} s, more than the "
            f"{MAX_SAMPLES} one run holds in memory")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    t = np.arange(n) * h
    fld = scenario_field(sc, seed)
    model, data = compile_model(sc, fld)

    bar = None
    if progress is True:
        from rich.progress import Progress

        bar = Progress(transient=True)
        task = bar.add_task(f"simulating {path.name}", total=n)
        bar.start()

        def progress(i, total):  # noqa: F811
            bar.update(task, completed=i)

    try:
        if p["motion"] == "dynamics":
            ideal_f, omega, omega_dot, mat_je = _dynamics(sc, model, data, fld, t, progress)
        else:
            ideal_f, omega, omega_dot, mat_je = _prescribed(sc, model, data, fld, t, progress)
    finally:
        if bar is not None:
            bar.stop()

    if ideal:
        errs = errors.SensorErrors.none()
        arm_error = np.zeros(3)
        d_omega0 = np.zeros(3)
    else:
        errs = errors.SensorErrors.draw(
            seed,
            bias_max=p["bias_max"],
            scale_factor_std=p["scale_factor_std"],
            misalignment_std=p["misalignment_std_rad"],
            noise_std=p["noise_std"],
            quantization=p["quantization"],
            saturation=p["saturation"],
        )
        arm_error = np.asarray(p["arm_error_m"], float)
        lo, hi = p["omega0_error_range"]
        g = errors.rng(seed, errors.STREAM_OMEGA0)
        d_omega0 = g.uniform(lo, hi, 3) * g.choice([-1.0, 1.0], 3)
    readings, saturated = errs.apply(ideal_f, seed)
    if not ideal:
        # The newtonmeters' digital output is the bus word (48 bits, LSB from the DBC),
        # so readings.npz holds exactly what a receiver decodes.
        readings, _, clipped = frames.quantize(readings)
        saturated |= clipped

    sites = _sites(model)
    mujoco.mj_kinematics(model, data)
    # Arms from the compiled body-frame site positions, so the truth is MuJoCo's own.
    pos = model.site_pos[sites]
    rho = np.array([np.linalg.norm(pos[i] - pos[0]) for i in (1, 2, 3)])
    m0_from_o = pos[0] - model.jnt_pos[0]

    truth = {
        "t": t,
        "omega": omega,
        "omega_dot": omega_dot,
        "mat_je": mat_je,
        "T_J": fld.T_J,
        "T_normal": fld.T_normal,
        "U": fld.U,
        "rho": rho,
        "m0_from_o": m0_from_o,
        "bias": errs.bias,
        "scale": errs.scale,
        "misalignment": errs.misalignment,
        "delta_omega0": d_omega0,
        "gravity": fld.gravity,
        "latitude_deg": np.float64(p["latitude_deg"]),
        "height_m": np.float64(p["height_m"]),
        "earth_rate": np.float64(np.linalg.norm(fld.earth_rate)),
        "noise_std": np.float64(errs.noise_std),
    }
    nav = NavConfig(
        latitude_deg=float(p["latitude_deg"]), height_m=float(p["height_m"]),
        ellipsoid=p["ellipsoid"], U=fld.U if p["anomaly_known"] == "yes" else None,
        arms_m=rho + arm_error, sample_step_s=float(h), t0_s=float(t[0]),
        omega0=omega[0] + d_omega0, error_model=p["error_model"],
        **phases_for(float(t[-1] - t[0])),
    ).to_dict()
    from gradnav import __version__

    meta = {
        "scenario": str(path),
        "scenario_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "seed": seed,
        "ideal": ideal,
        "duration_s": float(t[-1]),
        "overrides": {k: np.asarray(v).tolist() for k, v in (overrides or {}).items()},
        "versions": {"gradnav": __version__, "mujoco": mujoco.__version__},
    }
    return Run(t, readings, saturated, h, truth, nav, meta)
