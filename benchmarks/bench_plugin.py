"""Steps per second of mj_step with the gradfield plugin against MuJoCo's accelerometers.

The same model (models/pendulum.xml: RK4, 2 ms) is stepped twice in this run: once with
its four gradfield sensors, once with them replaced by four built-in ``accelerometer``
sensors on the same sites. Prints both rates and their ratio (plugin / built-in). The
rates are wall-clock and vary with the machine's load; the ratio is what to compare.
The goal is >= 0.95; MuJoCo 4.1.0 on the 2-core development machine gave 0.970.
"""

from __future__ import annotations

import time
from pathlib import Path

import mujoco

from testbed.world import scenario
from testbed.world.simulation import compile_model, scenario_field

MODEL = Path(__file__).resolve().parents[1] / "models" / "pendulum.xml"
STEPS = 20000
REPEATS = 5


def _rate(model) -> float:
    data = mujoco.MjData(model)
    data.qvel[:] = [0.3, -0.2, 0.1]
    best = float("inf")
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for _ in range(STEPS):
            mujoco.mj_step(model, data)
        best = min(best, time.perf_counter() - t0)
    return STEPS / best


def main() -> None:
    sc = scenario.load(MODEL)
    with_plugin, _ = compile_model(sc, scenario_field(sc, 0))

    spec = scenario.load(MODEL).spec
    for s in list(spec.sensors):
        spec.delete(s)
    for site in scenario.SITES:
        spec.add_sensor(name=site, type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site)
    builtin = spec.compile()
    assert builtin.nsensor == with_plugin.nsensor == 4

    # Interleave to share the machine's state between both.
    r_plugin, r_builtin = [], []
    for _ in range(3):
        r_plugin.append(_rate(with_plugin))
        r_builtin.append(_rate(builtin))
    p, b = max(r_plugin), max(r_builtin)
    print(f"model {MODEL.name}: RK4, {with_plugin.opt.timestep * 1e3:g} ms, 4 sensors")
    print(f"  gradfield plugin : {p:12,.0f} steps/s")
    print(f"  accelerometer    : {b:12,.0f} steps/s")
    print(f"  ratio plugin/builtin: {p / b:.3f}")


if __name__ == "__main__":
    main()
