"""Closed-loop cost of thrusters and sensors against bare ``mj_step`` of the same model
(issue 15; target ≤ 1.5×).

Side by side in one run, median of REPS runs of N control steps (h = 1 ms, one RK4 step
each), paper-4.2 (FTSMC, wind with gusts, current):

* ``mj_step`` alone of the thruster model: ``mujoco.mj_step(m, d, nstep=N)`` with the
  callback on (the same physics) and off (MuJoCo alone); and of the generalised-motor model;
* the closed loop with the generalised motors, sensors off (the default plant);
* the closed loop with the tanker's thrusters and the sensors on (GNSS, gyrocompass, velocity
  noise at their default rates).

The closed loop is compiled here (reference → ``sensors.measure`` → controller →
``plant_pre_step_io`` → ``ftsmc_step`` → gust update), in ``sim._run_chunk``'s order,
because ``sim`` does not call ``measure`` yet: it omits the row recording and metric
accumulation of ``sim.step_pre`` (about 0.3 µs per step, ``bench_step.py``).

Run: ``python benchmarks/bench_thrusters_sensors.py``.
"""

from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np
from numba import njit

from ftsmc_mj import config, sensors, sim
from ftsmc_mj.controller import N_OUT, controller_kernel
from ftsmc_mj.params import ActuatorParams, SensorParams
from ftsmc_mj.plant import THR_MAX, Plant, plant_post_step, plant_pre_step_io
from ftsmc_mj.plant_layout import USERDATA

N, REPS = 20000, 9


@njit(cache=True)
def loop(stepf, mptr, dptr, nsub, qpos, qvel, act, ctrl, udata, xfrc, P, seed, SP, sstream,
         kind, CP, cst, RP, h, n):
    cout = np.zeros(N_OUT)
    pout = np.zeros(18)
    thr = np.zeros(2 * THR_MAX)
    sst = np.zeros(sensors.S_SIZE)
    yd, yd1, yd2 = np.zeros(3), np.zeros(3), np.zeros(3)
    eta, ed, z3 = np.zeros(3), np.zeros(3), np.zeros(3)
    g = 0.0
    for k in range(n):
        sim.reference(RP, k * h, yd, yd1, yd2)
        sensors.measure(SP, sstream, k, qpos, qvel, sst, eta, ed)
        controller_kernel(kind, CP, cst, eta, ed, yd, yd1, yd2, h, cout)
        if plant_pre_step_io(P, g, qpos, qvel, act, ctrl, udata, xfrc, cout[0:3], z3, pout,
                             thr) != 0:
            return k
        if stepf(mptr, dptr, nsub) != 0:
            return k + 1
        g = plant_post_step(P, g, seed, k)
    return n


def make(cfg, actuators, sens):
    pl = Plant(vessel=cfg.vessel, wind=cfg.wind, current=cfg.current,
               saturation=cfg.saturation, plant=cfg.plant, control_period=cfg.control_period,
               seed=cfg.seed, actuators=actuators)
    ctl = sim.Simulation(cfg).controller
    SP = sensors.pack(sens, pl.h)
    st = sensors.stream_seed(cfg.seed, sens)

    def run(n):
        pl.reset(cfg.eta0, cfg.eta_dot0)
        ctl.reset(cfg.eta_dot0)
        d = pl.data
        done = loop(pl._step, pl.model._address, d._address, pl.n_sub, d.qpos, d.qvel, d.act,
                    d.ctrl, d.userdata, d.xfrc_applied, pl.P, np.uint64(cfg.seed), SP, st,
                    ctl.kind, ctl.P, ctl.state, cfg.reference.packed(), pl.h, n)
        assert done == n, done
    return pl, run


def medians_us(fns) -> list[float]:
    """Median µs per step of each fn, the reps interleaved (fn 1, fn 2, …, fn 1, …) so that
    the load of this shared machine hits them alike."""
    for fn in fns:
        fn(100)  # compile / warm up
    ts: list[list[float]] = [[] for _ in fns]
    for _ in range(REPS):
        for i, fn in enumerate(fns):
            t = time.perf_counter()
            fn(N)
            ts[i].append((time.perf_counter() - t) / N * 1e6)
    return [statistics.median(t) for t in ts]


def main() -> None:
    cfg = config.scenario("paper-4.2")
    thr = ActuatorParams(kind="thrusters", layout="tanker")
    pl_t, run_t = make(cfg, thr, SensorParams(enabled=True))
    pl_g, run_g = make(cfg, None, SensorParams())
    m, d = pl_t.model, pl_t.data
    mg, dg = pl_g.model, pl_g.data
    on = USERDATA["enabled"]

    def bare_cb(n):
        mujoco.mj_step(m, d, nstep=n)

    def bare(n):
        d.userdata[on] = 0.0
        mujoco.mj_step(m, d, nstep=n)
        d.userdata[on] = 1.0

    def bare_g(n):
        mujoco.mj_step(mg, dg, nstep=n)

    names = ["mj_step, thruster model, callback on", "mj_step, thruster model, callback off",
             "closed loop, generalised motors, sensors off",
             "closed loop, tanker thrusters + sensors", "mj_step, generalised model, callback on"]
    rows = list(zip(names, medians_us([bare_cb, bare, run_g, run_t, bare_g]), strict=True))
    base = rows[0][1]
    print(f"µs per control step (median of {REPS} interleaved × {N} steps, h = 1 ms, RK4):")
    for name, us in rows:
        print(f"  {name:46s} {us:6.2f}  ({us / base:.2f}× mj_step with callback)")
    print(f"  thrusters + sensors / bare mj_step (callback off): {rows[3][1] / rows[1][1]:.2f}×")


if __name__ == "__main__":
    main()
