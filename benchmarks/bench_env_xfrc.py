"""What putting the held environment into ``xfrc_applied`` changes (issue 15).

Two ways to apply the same environment to the same hull:

* ``callback`` — everything in the per-RK4-stage callback (the plant before issue 15): the
  wind computed at t_k and held in the *body* frame, the current load D ν_c(ψ) of the
  design/paper models re-evaluated at every stage;
* ``xfrc`` (the default) — the wind and (design/paper) the current load D ν_c(ψ_k), both from
  the state at t_k, written once per control period into the hull's ``xfrc_applied`` (world
  frame, at the CoM), i.e. held in the *world* frame; D ν, Coriolis, the added-mass shaping
  and the physical model's relative-velocity current stay in the callback.

Printed, side by side in one run:

1. open loop, 60 s of random piecewise-constant τ (ψ turning > 1 rad), current on, wind off,
   h = 1 ms: the final position error of each against solve_ivp of the continuous ODE
   (DOP853, tol 1e-12) — what the hold costs against a current that follows ψ exactly;
2. closed loop, the paper-4.2 scenario (FTSMC, saturation, wind with gusts, current), 60 s,
   per plant model: max |η_xfrc − η_callback| over the run and the tracking error late in the
   run of each (the loop below is ``sim._run_chunk``'s order of calls, compiled here because
   ``sim`` still calls the legacy ``plant_pre_step``; its callback variant reproduces
   ``sim.run`` bit for bit, which the script checks).

Run: ``python benchmarks/bench_env_xfrc.py``.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from ftsmc_mj import config, hydro, sim  # noqa: E402
from ftsmc_mj.controller import N_OUT, controller_kernel  # noqa: E402
from ftsmc_mj.params import CurrentParams, PlantParams, WindParams  # noqa: E402
from ftsmc_mj.plant import (  # noqa: E402
    THR_MAX,
    Plant,
    plant_post_step,
    plant_pre_step,
    plant_pre_step_io,
)


@njit(cache=True)
def closed_loop(stepf, mptr, dptr, nsub, qpos, qvel, act, ctrl, udata, xfrc, P, seed, kind,
                CP, cst, RP, h, n, legacy, etas, thrust):
    """n control steps of reference → controller → plant (as sim._run_chunk); η_k → etas,
    the thruster signals → thrust (when it has rows). Returns the steps done."""
    cout = np.zeros(N_OUT)
    pout = np.zeros(18)
    thr = np.zeros(2 * THR_MAX)
    yd, yd1, yd2 = np.zeros(3), np.zeros(3), np.zeros(3)
    eta, ed, z3 = np.zeros(3), np.zeros(3), np.zeros(3)
    g = 0.0
    for k in range(n):
        for i in range(3):
            eta[i] = qpos[i]
            ed[i] = qvel[i]
            etas[k, i] = qpos[i]
        sim.reference(RP, k * h, yd, yd1, yd2)
        controller_kernel(kind, CP, cst, eta, ed, yd, yd1, yd2, h, cout)
        if legacy:
            st = plant_pre_step(P, g, qpos, qvel, ctrl, udata, cout[0:3], z3, pout)
        else:
            st = plant_pre_step_io(P, g, qpos, qvel, act, ctrl, udata, xfrc, cout[0:3], z3,
                                   pout, thr)
        if st != 0:
            return k
        if thrust.shape[0] > k:
            thrust[k] = thr
        if stepf(mptr, dptr, nsub) != 0:
            return k + 1
        g = plant_post_step(P, g, seed, k)
    return n


def run_closed(cfg, legacy: bool, env_input: str = "xfrc", actuators=None,
               thrust: np.ndarray | None = None):
    s = sim.Simulation(cfg)
    pl = Plant(vessel=cfg.vessel, wind=cfg.wind, current=cfg.current,
               saturation=cfg.saturation, plant=cfg.plant, control_period=cfg.control_period,
               seed=cfg.seed, env_input=env_input, actuators=actuators)
    pl.reset(cfg.eta0, cfg.eta_dot0)
    c = s.controller
    n = cfg.n_steps
    etas = np.zeros((n, 3))
    th = np.zeros((0, 2 * THR_MAX)) if thrust is None else thrust
    t0 = time.perf_counter()
    done = closed_loop(pl._step, pl.model._address, pl.data._address, pl.n_sub, pl.data.qpos,
                       pl.data.qvel, pl.data.act, pl.data.ctrl, pl.data.userdata,
                       pl.data.xfrc_applied, pl.P, np.uint64(cfg.seed), c.kind, c.P, c.state,
                       cfg.reference.packed(), pl.h, n, legacy, etas, th)
    wall = time.perf_counter() - t0
    assert done == n, done
    return etas, wall


def open_loop_errors() -> None:
    import test_plant as T  # the tests' random segments and continuous reference

    print("1. open loop, 60 s, current on, wind off, h = 1 ms; error against solve_ivp of "
          "the continuous ODE:")
    for model in ("design", "paper", "physical"):
        row = []
        eta0, nu0, tau_seg, w_seg = T._random_segments(model, True, 12)
        w_seg = np.zeros_like(w_seg)
        n_per = 5000
        taus = np.repeat(tau_seg, n_per, axis=0)
        x = T.reference_ivp(model, eta0, nu0, taus, np.zeros_like(taus), 0.001)
        for env in ("callback", "xfrc"):
            pl = Plant(plant=PlantParams(model=model), wind=WindParams(enabled=False),
                       current=CurrentParams(speed=0.771, direction=math.pi / 12),
                       env_input=env)
            pl.reset(eta0, hydro.body_to_ned(eta0[2], nu0))
            st, _ = pl.run_open_loop(taus)
            row.append(f"{env} {np.abs(st[-1, :2] - x[:2]).max():.2e} m, "
                       f"{abs(st[-1, 2] - x[2]):.1e} rad")
        print(f"   {model:9s} " + "   ".join(row))


def closed_loop_difference() -> None:
    print("2. closed loop paper-4.2 (FTSMC), 60 s, h = 1 ms:")
    for model in ("design", "paper", "physical"):
        cfg = config.scenario("paper-4.2", **{"plant.model": model, "record_every": 1})
        ref = sim.run(cfg)
        a, _ = run_closed(cfg, legacy=True)
        assert np.array_equal(a, ref.eta), "the loop here must reproduce sim.run"
        c, _ = run_closed(cfg, legacy=False, env_input="callback")
        assert np.array_equal(c, ref.eta), "env_input='callback' must equal the legacy path"
        b, _ = run_closed(cfg, legacy=False)
        late = ref.t >= 30.0
        ydl = ref.eta_d[late, :2]

        def err(e, late=late, ydl=ydl):
            return np.abs(e[late, :2] - ydl).max()

        d = np.abs(b - a)
        print(f"   {model:9s} max|Δn, Δe| {d[:, :2].max():.2e} m, max|Δψ| {d[:, 2].max():.1e} "
              f"rad; late max tracking error callback {err(a):.4e} m, xfrc {err(b):.4e} m")


if __name__ == "__main__":
    open_loop_errors()
    closed_loop_difference()
