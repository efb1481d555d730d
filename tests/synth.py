"""Synthetic readings for tests: the paper's §7 scenario from an exact truth trajectory.

Independent of gradnav's estimator: readings at body point p_k (relative to the swing
point O) are the world's formula f = a_rel - g_O - T (p_k), in body axes
``(Phi(w_dot) + Phi(w)^2) p_k - C' T_J C p_k + gamma C' zeta``, with the truth from
``testbed.world.truth.prescribed_trajectory``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from gradnav.earth import earth_rate_j, normal_gravity, normal_tensor_71
from gradnav.estimation.navconfig import NavConfig
from testbed.world.truth import SineMotion, prescribed_trajectory

LAT = 0.825
HEIGHT = 5.0


def skew(v):
    v = np.asarray(v, float)
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def initial_attitude():
    """60 deg about the vertical, then 5 deg about the body y axis."""
    return (Rotation.from_euler("z", 60, degrees=True)
            * Rotation.from_euler("y", 5, degrees=True)).as_matrix()


@dataclass
class Record:
    t: np.ndarray
    specific_force: np.ndarray
    truth: dict
    config: NavConfig


def paper_record(duration=150.0, seed=0, h=0.01, noise=1e-10, arm_error=1e-3, anomaly=None,
                 bias=None, amplitude=(0.3, 0.03, 0.015), frequency=(1.0, 0.31, 0.31),
                 r0=(0.05, -0.1, -0.8), **estimate) -> Record:
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration / h)) + 1) * h
    u_j = earth_rate_j(LAT)
    traj = prescribed_trajectory(SineMotion(np.array(amplitude), np.array(frequency)),
                                 initial_attitude(), u_j, t)
    t_j = normal_tensor_71(LAT, HEIGHT) + (0 if anomaly is None else anomaly)
    c = traj.mat_je
    t_e = np.swapaxes(c, 1, 2) @ t_j @ c
    k = skew(traj.omega_dot) + skew(traj.omega) @ skew(traj.omega) - t_e
    rho = np.ones(3)
    p = np.array(r0)[None] + np.vstack([np.zeros(3), np.diag(rho)])  # (4, 3)
    gamma = normal_gravity(LAT, HEIGHT)
    f = np.einsum("nij,kj->nki", k, p) + gamma * c[:, 2, :][:, None, :]
    b = np.zeros((4, 3)) if bias is None else np.asarray(bias)
    f = f + b + noise * rng.standard_normal(f.shape)
    dw0 = rng.uniform(5e-8, 5e-7, 3) * rng.choice([-1, 1], 3)
    truth = {"omega": traj.omega, "omega_dot": traj.omega_dot, "mat_je": c, "T_J": t_j,
             "U": np.zeros((3, 3)) if anomaly is None else anomaly, "rho": rho, "bias": b,
             "delta_omega0": dw0, "latitude_deg": np.degrees(LAT), "height_m": HEIGHT}
    cfg = NavConfig(latitude_deg=float(np.degrees(LAT)), height_m=HEIGHT,
                    arms_m=rho + arm_error, sample_step_s=h, omega0=traj.omega[0] + dw0,
                    **estimate)
    return Record(t, f, truth, cfg)
