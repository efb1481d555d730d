"""A world that steps live: MuJoCo advanced sample by sample while the bus runs.

:func:`testbed.world.simulation.simulate` computes the whole record before the first frame is
sent. A :class:`LiveWorld` instead hands out one sample at a time: the streamer
(:func:`testbed.bus.streaming.stream`) pulls sample k, sends its frames, and whatever
listens to the bus between samples (the scorer of the device under test, a scenario's
controller, :mod:`testbed.world.controllers`) acts before sample k + 1 is stepped. The
readings are the same as the whole-record simulation's for the same seed, bit for bit
(the noise stream continues sample by sample), so a live run without a controller and
``testbed simulate`` give the same ``readings.npz``.

The truth is kept as it goes (the attitude at every sample so far: :meth:`LiveWorld.mat_je`)
and written whole at the end (:meth:`LiveWorld.record`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gradnav.record import RunRecord
from testbed.world import sensor_models, truth
from testbed.world.simulation import Prepared

__all__ = ["LiveWorld"]


class LiveWorld:
    """A scenario stepped one sample at a time.

    Parameters
    ----------
    scenario_path : str or Path
        MJCF scenario.
    duration : float, optional
        s; the scenario's if omitted.
    seed : int
        World seed (as :func:`testbed.world.simulation.simulate`).
    overrides : dict, optional
        Scenario parameters replacing the file's.
    control : callable, optional
        ``control(t) -> (3,)`` torque on the body, N m, body axes (only the
        ``dynamics`` law takes one); see :attr:`testbed.world.motions.World.control`.

    Iterating gives ``(k, readings (4, 3))``, the measured specific force of sample k
    (what :func:`testbed.bus.streaming.stream` takes); the saturation flags are in
    :meth:`record`.
    """

    def __init__(self, scenario_path: str | Path, duration: float | None = None, seed: int = 0,
                 overrides: dict[str, Any] | None = None,
                 control: Callable[[float], NDArray[np.float64]] | None = None) -> None:
        self.run = Prepared.of(scenario_path, duration, seed, overrides=overrides)
        self.run.world.control = control
        n = len(self.run.t)
        self._readings = np.empty((n, 4, 3))
        self._saturated = np.zeros((n, 4, 3), dtype=bool)
        self._mat_je = np.empty((n, 3, 3))
        self._done = 0
        self._traj: truth.Trajectory | None = None
        self._gen = None
        self._noise = None
        self._drift = None
        self._pending = False
        self._iterated = False
        self._nav: dict[str, Any] | None = None

    @property
    def t(self) -> NDArray[np.float64]:
        """Sample times, s (n,)."""
        return self.run.t

    @property
    def sample_step(self) -> float:
        """h, s."""
        return self.run.sample_step

    @property
    def params(self) -> dict[str, Any]:
        """The scenario's parameters, validated."""
        return self.run.sc.params

    @property
    def done(self) -> int:
        """Samples stepped so far."""
        return self._done

    def mat_je(self, k: int) -> NDArray[np.float64]:
        """The true attitude C (3, 3) at sample k (already stepped)."""
        if not 0 <= k < self._done:
            raise IndexError(f"sample {k} is not stepped yet ({self._done} are)")
        return self._mat_je[k]

    def start(self) -> None:
        """Step sample 0 (held until iteration hands it out): :meth:`nav` needs it."""
        if self._gen is not None:
            return
        run = self.run
        self._gen = run.law.samples(run.world)
        self._noise = sensor_models.rng(run.seed, sensor_models.STREAM_NOISE)
        self._drift = run.drift_state()
        self._pending = self._pull()

    def nav(self) -> dict[str, Any]:
        """What the navigator is told (``nav.toml`` as a dict), known once sample 0 is."""
        self.start()
        if self._nav is None:  # at sample 0, whenever asked
            w = self.run.world
            self._nav = self.run.nav(w.data.qvel[w.ball_dof:w.ball_dof + 3].copy(),
                                     self._mat_je[0])
        return self._nav

    def _pull(self) -> bool:
        """Step one sample into the buffers; False once the law has no more."""
        run, world, k = self.run, self.run.world, self._done
        try:
            ideal = next(self._gen)
        except StopIteration as stop:
            self._traj = stop.value
            return False
        f, sat = run.measure(ideal[None], self._noise, self._drift)
        self._readings[k], self._saturated[k] = f[0], sat[0]
        # The generator is suspended at sample k: data holds its state.
        qb = world.ball_qpos
        mat_ie = Rotation.from_quat(world.data.qpos[qb:qb + 4], scalar_first=True).as_matrix()
        self._mat_je[k] = truth.mat_ij(world.earth_rate, run.t[k:k + 1])[0].T @ mat_ie
        self._done = k + 1
        return True

    def stepped_mat_je(self) -> NDArray[np.float64]:
        """The true attitude at every sample stepped so far, (done, 3, 3)."""
        return self._mat_je[:self._done]

    def __iter__(self) -> Iterator[tuple[int, NDArray[np.float64]]]:
        if self._iterated:
            raise RuntimeError("a LiveWorld steps once")
        self._iterated = True
        self.start()
        more = self._pending
        while more:
            k = self._done - 1
            yield k, self._readings[k]
            more = self._pull()

    def record(self) -> RunRecord:
        """The whole run's record, once every sample is stepped."""
        if self._traj is None:
            raise RuntimeError(f"the live world stopped after {self._done} of "
                               f"{len(self.run.t)} samples")
        return self.run.record(self._readings, self._saturated, self._traj)

    def partial_record(self, n: int) -> RunRecord:
        """The first ``n`` samples of a run stopped early, marked incomplete.

        Readings, attitude and the truth's constants of samples ``0 .. n - 1`` (at most
        those stepped; :meth:`testbed.world.simulation.Prepared.partial_record`).
        """
        n = max(0, min(int(n), self._done))
        return self.run.partial_record(self._readings[:n], self._saturated[:n],
                                       self._mat_je[:n], self.nav())
