"""Run a scenario: MuJoCo motion, gradfield readings, error models, truth and nav files.

The scenario's motion law (:mod:`testbed.world.motions`, by its ``gradnav/motion`` name) moves
the body and reads the plugin sensors: a prescribed law replays its integrated truth
through ``mj_inverse``, ``dynamics`` steps the body with ``mj_step``. This module then
applies the sensor error models and writes what the navigator is told.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rich.progress import Progress
from scipy.spatial.transform import Rotation

from gradnav import __version__
from gradnav.attitude import ARCSEC
from gradnav.bus import frames
from gradnav.estimation.navconfig import NavConfig, phases_for
from gradnav.exceptions import InputError
from gradnav.model.errormodels import Calibration
from gradnav.record import RunRecord
from testbed.world import instrument, motions, scenario, sensor_models
from testbed.world.field import Field, make_field, random_anomaly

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
        draws = sensor_models.rng(seed, sensor_models.STREAM_ANOMALY)
        anomaly = random_anomaly(p["anomaly_max"], draws)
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
    # start-up: mujoco is heavy, imported only where it is used
    import mujoco

    (inst,) = [p for p in sc.spec.plugins if p.plugin_name == "gradnav.gradfield"]
    # `config` is handed out as a copy: assign the whole dictionary.
    inst.config = {**inst.config, **plugin_config(fld)}
    model = sc.spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    _check_geometry(sc, model)
    # O_0, the field's fixed point: the pivot at rest (carriage slides at zero). It stays
    # put when the carriage moves: sites read g_O + T_I (r - O_0) at their true r.
    origin = data.xanchor[_ball(model)].copy()
    if np.any(origin != 0):
        inst.config = {**inst.config, **plugin_config(fld, origin)}
        model = sc.spec.compile()
        data = mujoco.MjData(model)
    return model, data


def _ball(model) -> int:
    """The id of the model's one ball joint (the pivot)."""
    # start-up: mujoco is heavy, imported only where it is used
    import mujoco

    return int(np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_BALL)[0])


def _check_geometry(sc: scenario.Scenario, model) -> None:
    """Refuse geometry the truth does not describe.

    The truth takes the body frame as E (so the body may not be turned in its parent),
    the site axes as the newtonmeter axes (misalignment is an error model, not a site
    rotation) and the arms along the body axes, M_i = M0 + rho_i e_i. A carriage is one
    unrotated body in the world whose three slides run along x, y, z (the pivot's
    world displacement), and it carries the ball-jointed body.
    """
    # start-up: mujoco is heavy, imported only where it is used
    import mujoco

    def fail(elem: str, why: str) -> scenario.ScenarioError:
        return scenario.ScenarioError(f"{sc.path}: {elem}: {why}")

    body = model.jnt_bodyid[_ball(model)]
    slides = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_SLIDE)
    if len(slides):
        cart = model.jnt_bodyid[slides]
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(cart[0]))
        if np.any(cart != cart[0]) or model.body_parentid[cart[0]] != 0 \
                or model.body_parentid[body] != cart[0]:
            raise fail("<joint type=\"slide\">", "the three slides must sit on one body in "
                       "the world (the carriage), the parent of the ball-jointed body")
        if not np.allclose(model.body_quat[cart[0]], [1, 0, 0, 0], atol=1e-12) or \
                not np.allclose(model.jnt_axis[slides], np.eye(3), atol=1e-12):
            raise fail(f'<body name="{name}">', "the carriage must not be rotated and its "
                       "slides must run along x, y and z, in that order")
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


def _compass_hint(p: dict[str, Any], mat_je0: NDArray) -> NDArray[np.float64] | None:
    """The branch hint a compass gives: C(0) turned about the vertical, or None."""
    if not len(p["hint_heading_error_deg"]):
        return None
    turn = Rotation.from_euler("z", p["hint_heading_error_deg"][0], degrees=True)
    return turn.as_matrix() @ mat_je0


def priors(p: dict[str, Any], fld: Field) -> dict[str, Any]:
    """What a user knows of what the world hides: nav.toml's priors (issue 19).

    A user without a gradient map knows the size of the anomalies of the region, not
    their values; one who reads a datasheet knows the size of the sensor errors, not
    the draws. So for what the world draws, the prior is the distribution's 1 sigma;
    for what it fixes, the size of the fixed value:

    - the field: the world's normal field model (both are in :data:`gradnav.earth.MODELS`);
    - a hidden anomaly (``anomaly_known = no``): ``anomaly_sigma`` is the sigma of an
      entry drawn uniformly in ``±anomaly_max`` (``anomaly_max / sqrt 3``), or for a
      fixed U the sigma of the isotropic model of its size (``|U|_F / sqrt 10``: an
      isotropic trace-0 U has ``E |U|_F^2 = 10 sigma^2``,
      :func:`gradnav.estimation.sigma.anomaly_triu_cov`), and the two extra unknowns
      that absorb its constant share of the invariants (the paper's remedy);
    - the deflection of the vertical: ``deflection_sigma_arcsec``, the RMS of the
      scenario's two components;
    - the ``calibration`` error model's budget: ``budget_scale``, the largest ratio of
      the world's sensor errors to the model's own budget
      (:attr:`gradnav.model.errormodels.Calibration.BUDGET`), per coefficient block.

    Returns
    -------
    dict
        NavConfig fields.
    """
    out: dict[str, Any] = {"field_model": p["field_model"]}
    if p["anomaly_known"] != "yes":
        if p["anomaly_max"] > 0:
            sigma = p["anomaly_max"] / np.sqrt(3.0)
        else:
            sigma = float(np.linalg.norm(fld.U)) / np.sqrt(10.0)
        if sigma > 0:
            out.update(anomaly_sigma=float(sigma), extra_unknowns=True)
    defl = np.asarray(p["deflection_arcsec"], dtype=float)
    if np.any(defl != 0):
        out["deflection_sigma_arcsec"] = float(np.sqrt(np.mean(defl**2)))
    if p["error_model"] == "calibration":
        scale = calibration_budget_scale(p)
        if scale > 0:
            out["budget_scale"] = scale
    return out


def calibration_budget_scale(p: dict[str, Any], arms: float = 1.0) -> float:
    """The ``calibration`` model's ``budget_scale`` that covers a scenario's sensor errors.

    Per block, the 1 sigma the world's draws give a coefficient at ``arms`` m: the bias
    difference of two uniform ``±bias_max`` biases (``bias_max sqrt(2/3)``), the
    difference of two newtonmeters' scale factors or misalignments (G: their std times
    sqrt 2) and one newtonmeter's own (H); the largest ratio to
    :attr:`~gradnav.model.errormodels.Calibration.BUDGET` (0: no such errors).
    """
    budget = Calibration.BUDGET
    own = max(p["scale_factor_std"], p["misalignment_std_rad"])
    ratios = (p["bias_max"] * np.sqrt(2.0 / 3.0) / arms / budget["beta"],
              own * np.sqrt(2.0) / arms / budget["G"], own / arms / budget["H"])
    return float(max(ratios))


def initial_attitude(sc: scenario.Scenario) -> NDArray[np.float64]:
    """C(0) = mat_je at t = 0 from ``initial_euler_seq``/``initial_euler_deg``."""
    seq = sc["initial_euler_seq"]
    if not seq:
        return np.eye(3)
    return Rotation.from_euler(seq, sc["initial_euler_deg"], degrees=True).as_matrix()


def _arms(model) -> NDArray[np.float64]:
    """The arms (3,), m, from the compiled body-frame site positions (MuJoCo's own)."""
    pos = model.site_pos[_sites(model)]
    return np.array([np.linalg.norm(pos[i] - pos[0]) for i in (1, 2, 3)])


def _sites(model) -> list[int]:
    # start-up: mujoco is heavy, imported only where it is used
    import mujoco

    return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in scenario.SITES]


def simulate(
    scenario_path: str | Path,
    duration: float | None = None,
    seed: int = 0,
    ideal: bool = False,
    progress: bool | Callable[[int, int], None] = False,
    overrides: dict[str, Any] | None = None,
) -> RunRecord:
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
        Scenario parameters replacing the file's (see :mod:`testbed.world.scenario`).

    Returns
    -------
    RunRecord
    """
    run = Prepared.of(scenario_path, duration, seed, ideal, overrides)
    bar = None
    if progress is True:
        bar = Progress(transient=True)
        task = bar.add_task(f"simulating {run.path.name}", total=len(run.t))
        bar.start()

        def progress(i, total):  # noqa: F811
            bar.update(task, completed=i)

    run.world.progress = progress or None
    try:
        ideal_f, traj = run.law.simulate(run.world)
    finally:
        if bar is not None:
            bar.stop()
    readings, saturated = run.measure(ideal_f)
    return run.record(readings, saturated, traj)


@dataclass
class Prepared:
    """A scenario compiled and its errors drawn, before the first sample.

    Both :func:`simulate` (the whole record at once) and the live testbed
    (:class:`testbed.world.live.LiveWorld`, sample by sample) start here and end in
    :meth:`record`, so the two give the same files for the same seed.

    Attributes
    ----------
    path : Path
    sc : testbed.world.scenario.Scenario
    seed : int
    ideal : bool
    t : ndarray, shape (n,)
        Sample times, s.
    fld : testbed.world.field.Field
    law : testbed.world.motions.MotionLaw
    world : testbed.world.motions.World
    errs : testbed.world.sensor_models.SensorErrors
    arm_error, d_omega0 : ndarray, shape (3,)
        What the navigator is told wrong: arm errors (m) and the initial-rate error (s^-1).
    overrides : dict or None
    """

    path: Path
    sc: scenario.Scenario
    seed: int
    ideal: bool
    t: NDArray[np.float64]
    fld: Field
    law: motions.MotionLaw
    world: motions.World
    errs: sensor_models.SensorErrors
    arm_error: NDArray[np.float64]
    d_omega0: NDArray[np.float64]
    overrides: dict[str, Any] | None = None
    inst: instrument.Instrument | None = None
    drift: sensor_models.DriftState | None = None

    @classmethod
    def of(cls, scenario_path: str | Path, duration: float | None = None, seed: int = 0,
           ideal: bool = False, overrides: dict[str, Any] | None = None) -> Prepared:
        """Load, check and compile the scenario; draw the sensor errors (see :func:`simulate`)."""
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
        if n < 2:  # a record is a time series: one sample has no rate and no phases
            raise scenario.ScenarioError(
                f"{path}: duration {duration:g} s is shorter than one sample step ({h:g} s)")
        if seed < 0:
            raise InputError(f"seed must be >= 0, got {seed}")
        t = np.arange(n) * h
        fld = scenario_field(sc, seed)
        model, data = compile_model(sc, fld)
        law = motions.MOTIONS.get(p["motion"])(p)
        carriage = motions.CARRIAGES.get(p["carriage"])(p)
        world = motions.World(path, model, data, fld.earth_rate, initial_attitude(sc), t,
                              scenario.SITES, None, carriage)
        inst = sc.instrument or instrument.drawn(p, seed, _arms(model))
        if ideal:
            errs = sensor_models.SensorErrors.none()
            arm_error = np.zeros(3)
            d_omega0 = np.zeros(3)
            inst = instrument.Instrument(errs, inst.arms, arm_error, "<ideal>")
        else:
            errs, arm_error = inst.errors, np.asarray(inst.arm_error, float)
            lo, hi = p["omega0_error_range"]
            g = sensor_models.rng(seed, sensor_models.STREAM_OMEGA0)
            d_omega0 = g.uniform(lo, hi, 3) * g.choice([-1.0, 1.0], 3)
        return cls(path, sc, seed, ideal, t, fld, law, world, errs, arm_error, d_omega0,
                   overrides, inst)

    @property
    def instrument(self) -> instrument.Instrument:
        """The newtonmeter set of the run (named by the scenario, or drawn)."""
        return self.inst

    def drift_state(self) -> sensor_models.DriftState | None:
        """The run's bias drift from sample 0, keeping its history (None: no drift)."""
        if not self.errs.drifts:
            return None
        self.drift = self.errs.drift_state(self.seed, self.sample_step, keep=True)
        return self.drift

    @property
    def sample_step(self) -> float:
        """h, s."""
        return float(self.sc.params["sample_step"])

    def measure(self, ideal_f: NDArray[np.float64], noise: np.random.Generator | None = None,
                drift: sensor_models.DriftState | None = None
                ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """The newtonmeters' outputs for ideal readings (..., 4, 3): readings, saturated.

        ``noise`` and ``drift`` continue a noise stream and a drift sample by sample (see
        :meth:`testbed.world.sensor_models.SensorErrors.apply`); without them the whole
        record is measured at once (the drift from :meth:`drift_state`).
        """
        if drift is None and noise is None:
            drift = self.drift_state()
        readings, saturated = self.errs.apply(ideal_f, self.seed, noise, drift)
        if not self.ideal:
            # The newtonmeters' digital output is the bus word (48 bits, LSB from the
            # DBC), so readings.npz holds exactly what a receiver decodes.
            readings, _, clipped = frames.quantize(readings)
            saturated |= clipped
        return readings, saturated

    def nav(self, omega0: NDArray[np.float64], mat_je0: NDArray[np.float64]) -> dict[str, Any]:
        """What the navigator is told (``nav.toml`` as a dict).

        Given the true rate (3,) and attitude (3, 3) at ``t[0]``: the prior rate is the
        true one plus its drawn error, the arms the true ones plus theirs.
        """
        p, t, fld = self.sc.params, self.t, self.fld
        return NavConfig(
            latitude_deg=float(p["latitude_deg"]), height_m=float(p["height_m"]),
            ellipsoid=p["ellipsoid"], U=fld.U if p["anomaly_known"] == "yes" else None,
            arms_m=_arms(self.world.model) + self.arm_error,
            sample_step_s=float(p["sample_step"]),
            t0_s=float(t[0]), omega0=np.asarray(omega0) + self.d_omega0,
            error_model=p["error_model"], hint_mat_je=_compass_hint(p, mat_je0),
            **phases_for(float(t[-1] - t[0])), **priors(p, fld),
        ).to_dict()

    def record(self, readings: NDArray[np.float64], saturated: NDArray[np.bool_],
               traj) -> RunRecord:
        """The run's record from the measured readings (n, 4, 3) and the trajectory."""
        # start-up: mujoco is heavy, imported only where it is used

        path, p, t, world = self.path, self.sc.params, self.t, self.world
        omega, omega_dot, mat_je = traj.omega, traj.omega_dot, traj.mat_je
        pivot = traj.pivot
        if pivot is None:
            if world.moving:
                raise scenario.ScenarioError(
                    f"{path}: <text name=\"gradnav/carriage\">: motion law {p['motion']!r} "
                    "returns no pivot track, so it cannot ride a carriage")
            pivot = motions.PivotTrack.still(len(t))
        truth = {"t": t, "omega": omega, "omega_dot": omega_dot, "mat_je": mat_je,
                 **self._truth_constants(),
                 "pivot_pos": pivot.pos, "pivot_vel": pivot.vel, "pivot_acc": pivot.acc}
        return RunRecord(t, readings, saturated, p["sample_step"], truth,
                         self.nav(omega[0], mat_je[0]), self._meta())

    def partial_record(self, readings: NDArray[np.float64], saturated: NDArray[np.bool_],
                       mat_je: NDArray[np.float64], nav: dict[str, Any]) -> RunRecord:
        """The record of a run stopped after ``n = len(readings)`` samples, marked so.

        What is known of the first n samples: readings, attitude (``mat_je``, (n, 3, 3))
        and the constants of the truth; the rates and the pivot's track come from the
        motion law when it ends, and are left out (``truth_omitted`` in the metadata).
        ``nav`` is what the navigator was told at the start.
        """
        n = len(readings)
        t = self.t[:n]
        truth = {"t": t, "mat_je": mat_je, **self._truth_constants()}
        meta = {**self._meta(), "complete": False, "samples_of_planned": [n, len(self.t)],
                "duration_s": float(t[-1]) if n else 0.0,
                "truth_omitted": ["omega", "omega_dot", "pivot_pos", "pivot_vel",
                                  "pivot_acc"]}
        return RunRecord(t, readings, saturated, self.sc.params["sample_step"], truth, nav,
                         meta)

    def _truth_constants(self) -> dict[str, Any]:
        """The truth's constants: field, arms, sensor errors, place (not time series)."""
        # start-up: mujoco is heavy, imported only where it is used
        import mujoco

        p, world, fld, errs = self.sc.params, self.world, self.fld, self.errs
        model, data = world.model, world.data
        mujoco.mj_kinematics(model, data)
        rho = _arms(model)
        m0_from_o = model.site_pos[_sites(model)[0]] - model.jnt_pos[_ball(model)]
        return {
            "T_J": fld.T_J,
            "T_normal": fld.T_normal,
            "U": fld.U,
            "rho": rho,
            "m0_from_o": m0_from_o,
            "bias": errs.bias,
            "scale": errs.scale,
            "misalignment": errs.misalignment,
            "delta_omega0": self.d_omega0,
            "gravity": fld.gravity,
            "latitude_deg": np.float64(p["latitude_deg"]),
            "height_m": np.float64(p["height_m"]),
            "earth_rate": np.float64(np.linalg.norm(fld.earth_rate)),
            "noise_std": np.float64(errs.noise_std),
            # the biases at sample k: bias + bias_drift[k] (as many rows as were measured)
            **({"bias_drift": self.drift.history} if self.drift is not None else {}),
        }

    def _meta(self) -> dict[str, Any]:
        """``run.json`` of the run."""
        # start-up: mujoco is heavy, imported only where it is used
        import mujoco

        path, p, t, world = self.path, self.sc.params, self.t, self.world
        return {
            "scenario": str(path),
            "scenario_sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            "seed": self.seed,
            "ideal": self.ideal,
            "duration_s": float(t[-1]),
            "overrides": {k: np.asarray(v).tolist() for k, v in (self.overrides or {}).items()},
            "faults": p["faults"],  # the scenario's gradnav/faults specs (testbed.bus.faults)
            # a controller acts only when the world steps live beside a navigator
            "controller": p["controller"],
            "closed_loop": world.control is not None,
            "versions": {"gradnav": __version__, "mujoco": mujoco.__version__},
            "instrument": self.inst.to_dict() if self.inst is not None else None,
        }
