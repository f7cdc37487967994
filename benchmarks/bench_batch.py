"""Batched stepping (issue 6, groundwork): many hulls with ``mujoco.batch.Batch``.

Each simulation is one hull with its own state row (qpos, qvel, ctrl and userdata, so the
per-stage C callback sees that hull's parameters); a numba loop runs the controller and
the plant's per-period step for every row, then ``Batch.step`` advances all of them on 2
threads. Prints, side by side for N = 1, 16, 256, 1024:

* bare batched stepping (``Batch.step`` alone), µs per hull-step;
* the batched closed loop, µs per hull-step, and its ratio to bare;
and checks that a batched hull's trajectory is bit-identical to the same run alone.
Run: ``python benchmarks/bench_batch.py``. Not yet a product feature (see issue 6).
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from mujoco.batch import Batch
from numba import njit

from ftsmc_mj import config, sim
from ftsmc_mj.controller import N_OUT, controller_kernel
from ftsmc_mj.plant import plant_post_step, plant_pre_step

H = 0.001


@njit(cache=True)
def pre(k, h, qpos, qvel, ctrl, udata, Ps, gust, kinds, CPs, cstates, RP):
    """Controller and plant pre-step of every hull for control step k (no recording)."""
    yd, yd1, yd2 = np.empty(3), np.empty(3), np.empty(3)
    cout, pout, z3 = np.empty(N_OUT), np.empty(18), np.zeros(3)
    sim.reference(RP, k * h, yd, yd1, yd2)
    for i in range(qpos.shape[0]):
        eta = qpos[i, :3].copy()
        ed = qvel[i, :3].copy()
        controller_kernel(kinds[i], CPs[i], cstates[i], eta, ed, yd, yd1, yd2, h, cout)
        plant_pre_step(Ps[i], gust[i], qpos[i], qvel[i], ctrl[i], udata[i], cout[0:3], z3,
                       pout)


@njit(cache=True)
def post(k, Ps, gust, seeds):
    for i in range(gust.shape[0]):
        gust[i] = plant_post_step(Ps[i], gust[i], np.uint64(seeds[i]), k)


class Batched:
    """N copies of a configuration (seeds 0…N−1) on one ``Batch``."""

    def __init__(self, cfg, n: int, nthread: int = 2) -> None:
        sims = [sim.Simulation(config.apply_overrides(cfg, {"seed": i})) for i in range(n)]
        self.b = Batch(sims[0].plant.model, nsim=n, nthread=nthread)
        self.qpos, self.qvel = self.b.bind("qpos"), self.b.bind("qvel")
        self.ctrl, self.ud = self.b.bind("ctrl"), self.b.bind("userdata")
        for i, s in enumerate(sims):
            self.qpos[i], self.qvel[i] = s.plant.data.qpos, s.plant.data.qvel
            self.ud[i] = s.plant.data.userdata
        self.b.forward()
        self.Ps = np.array([s.plant.P for s in sims])
        self.kinds = np.array([s.controller.kind for s in sims])
        self.CPs = np.array([s.controller.P for s in sims])
        self.cst = np.array([s.controller.state for s in sims])
        self.seeds = np.array([s.plant.seed for s in sims], dtype=np.uint64)
        self.gust = np.zeros(n)
        self.RP = cfg.reference.packed()
        self.k = 0

    def step(self) -> None:
        pre(self.k, H, self.qpos, self.qvel, self.ctrl, self.ud, self.Ps, self.gust,
            self.kinds, self.CPs, self.cst, self.RP)
        self.b.step()
        post(self.k, self.Ps, self.gust, self.seeds)
        self.k += 1


def main() -> None:
    cfg = config.scenario("paper-4.2", duration=2.0)
    # identity: hull 3 of a batch of 8 against the same configuration run alone
    bt = Batched(cfg, 8)
    traj = np.zeros((cfg.n_steps, 3))
    for k in range(cfg.n_steps):
        traj[k] = bt.qpos[3, :3]
        bt.step()
    alone = sim.run(config.apply_overrides(cfg, {"seed": 3}))
    same = np.array_equal(alone.eta, traj)
    print(f"batched hull 3 of 8 against the same run alone, {cfg.n_steps} steps: "
          f"{'bit-identical' if same else 'DIFFERENT'}")
    print("N      bare µs/hull-step   closed loop µs/hull-step   ratio")
    for n in (1, 16, 256, 1024):
        steps = max(20, 20000 // n)
        bt = Batched(cfg, n)
        bt.step()  # warm-up
        bare, closed = [], []
        for _ in range(3):  # interleaved
            t = time.perf_counter()
            for _ in range(steps):
                bt.b.step()
            bare.append((time.perf_counter() - t) / steps / n * 1e6)
            bt = Batched(cfg, n)
            t = time.perf_counter()
            for _ in range(steps):
                bt.step()
            closed.append((time.perf_counter() - t) / steps / n * 1e6)
        b, c = statistics.median(bare), statistics.median(closed)
        print(f"{n:<6d} {b:10.2f}          {c:10.2f}                {c / b:5.2f}")


if __name__ == "__main__":
    main()
