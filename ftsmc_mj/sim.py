r"""The closed loop: plant + controller + reference + recording, one compiled loop per chunk.

``Simulation`` is the stateful object (the viewer and scripts drive it with ``advance``);
``run(cfg)`` runs a whole configuration and returns a ``Result``. Row k of every array is the
state at t_k = k h and the control computed from it, held over [t_k, t_{k+1}).

Result arrays (names and units are public API; all (N, 3) but ``t`` (N,)):

========== ===================================================== ======================
name       meaning                                               frame, units
========== ===================================================== ======================
t          time t_k                                              s
eta        η = [n, e, ψ]                                         NED; m, m, rad
nu         ν = [u, v, r]                                         body; m/s, m/s, rad/s
eta_dot    η̇ = R(ψ)ν                                             NED; m/s, m/s, rad/s
eta_d      y_d (eq. 34), ``eta_d_dot``, ``eta_d_ddot``           NED; m, m/s, m/s² (rad…)
z          observer state z (FTSMC; ζ for the DOB-SMC)           NED; m/s (rad/s)
S          z − η̇ (eq. 9)                                        NED; m/s (rad/s)
S1, S2     tracking error (eq. 18), sliding surface (eq. 20)     NED; m (rad), m/s
D_hat      D̂ (eq. 12)                                           NED; m/s², rad/s²
D_true     the plant's augmented disturbance D (eq. 8)           NED; m/s², rad/s²
tau_cmd    ν̂, the command before saturation                      body; N, N, N·m
tau        τ applied by the motors                               body; N, N, N·m
w_env      environmental generalised force                       body; N, N, N·m
========== ===================================================== ======================
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from . import native
from .config import Config
from .controller import N_OUT, Controller, controller_kernel, make_controller, settling_bounds
from .hydro import wrap_angle
from .metrics import SETTLE_TOL
from .plant import Plant, plant_post_step, plant_pre_step
from .validation import SimulationError

CHANNELS = ("eta", "nu", "eta_dot", "eta_d", "eta_d_dot", "eta_d_ddot", "z", "S", "S1", "S2",
            "D_hat", "D_true", "tau_cmd", "tau", "w_env")
COL = {name: 1 + 3 * i for i, name in enumerate(CHANNELS)}
N_COLS = 1 + 3 * len(CHANNELS)
# _run_chunk writes these columns by number (numba cannot read a global dict)
assert COL["z"] == 19 and COL["w_env"] == 43 and N_COLS == 46

STATUS_OK, STATUS_BAD_CMD, STATUS_WARNING, STATUS_NONFINITE, STATUS_BOUND = 0, 1, 2, 3, 4
STATUS_INTERRUPTED = -1  # cut short by Ctrl-C / SIGTERM (not a numerical failure)
STATUS_TEXT = {
    STATUS_BAD_CMD: "the commanded τ is not finite, or (without saturation) beyond the "
                    "plant's control range |τ| ≤ 1.05e15",
    STATUS_WARNING: "MuJoCo raised a warning",
    STATUS_NONFINITE: "the state became NaN or inf",
    STATUS_BOUND: "the state left the physical bounds (|n|, |e| ≤ 1e7 m, "
                  "|u|, |v| ≤ 100 m/s, |r| ≤ 10 rad/s)",
}


@njit(cache=True)
def reference(R: np.ndarray, t: float, yd: np.ndarray, yd_dot: np.ndarray,
              yd_ddot: np.ndarray) -> None:
    """y_d(t) of eq. 34 and its derivatives: [c_n + A sin ωt, c_e + A cos ωt, ψ_d] (NED)."""
    A, w = R[0], R[1]
    s, c = math.sin(w * t), math.cos(w * t)
    yd[0] = R[3] + A * s
    yd[1] = R[4] + A * c
    yd[2] = R[2]
    yd_dot[0] = A * w * c
    yd_dot[1] = -A * w * s
    yd_dot[2] = 0.0
    yd_ddot[0] = -A * w * w * s
    yd_ddot[1] = -A * w * w * c
    yd_ddot[2] = 0.0


# Layout of the per-step metric accumulators (``acc``), updated on every control step.
A_SUM_S1, A_MAX_S1, A_SUM_DT_LATE, A_SUM_DT, A_TV_TAU, A_PREV_TAU = 0, 3, 6, 9, 12, 15
A_SAT, A_LAST_BAD, A_N_LATE, A_N, A_MAX_S2, A_TOL, A_T_LATE = 18, 21, 24, 25, 26, 29, 32
A_SIZE = 33


def new_accumulators(t_late: float, tol) -> np.ndarray:
    """Fresh accumulators: ``t_late`` starts "after the transient", ``tol`` the settling
    tolerance per axis (see ``metrics``)."""
    acc = np.zeros(A_SIZE)
    acc[A_LAST_BAD:A_LAST_BAD + 3] = -1.0
    acc[A_TOL:A_TOL + 3] = tol
    acc[A_T_LATE] = t_late
    acc[A_PREV_TAU:A_PREV_TAU + 3] = np.nan
    return acc


@njit(cache=True)
def _accumulate(acc, t, row):
    """Fold row ``row`` (layout ``COL``) at time t into the metric accumulators."""
    acc[A_N] += 1.0
    late = t >= acc[A_T_LATE]
    if late:
        acc[A_N_LATE] += 1.0
    for i in range(3):
        e = row[25 + i]
        dt = row[31 + i] - row[34 + i]
        acc[A_SUM_DT + i] += dt * dt
        if abs(e) > acc[A_TOL + i]:
            acc[A_LAST_BAD + i] = t
        tau = row[40 + i]
        if tau != row[37 + i]:
            acc[A_SAT + i] += 1.0
        if late:
            acc[A_SUM_S1 + i] += e * e
            if abs(e) > acc[A_MAX_S1 + i]:
                acc[A_MAX_S1 + i] = abs(e)
            if abs(row[28 + i]) > acc[A_MAX_S2 + i]:
                acc[A_MAX_S2 + i] = abs(row[28 + i])
            acc[A_SUM_DT_LATE + i] += dt * dt
            prev = acc[A_PREV_TAU + i]
            if prev == prev:  # not NaN: a previous late step exists
                acc[A_TV_TAU + i] += abs(tau - prev)
            acc[A_PREV_TAU + i] = tau


# scratch layout of ``step_pre`` (one per simulation): y_d, ẏ_d, ÿ_d, controller and plant
# outputs, η, η̇, and a zero 3-vector
W_YD, W_COUT = 0, 9
W_POUT = W_COUT + N_OUT
W_ETA = W_POUT + 18
W_ZERO = W_ETA + 6
W_SIZE = W_ZERO + 3


@njit(cache=True, nogil=True)
def step_pre(k, h, qpos, qvel, ctrl, udata, P, gust, kind, CP, cstate, RP, rec, rec_every,
             last, acc, wk) -> int:
    """Control step k up to MuJoCo's step: reference, controller, the plant's ctrl and wind,
    row ``last`` (recorded to ``rec`` when k % rec_every == 0), metric accumulators.

    Returns STATUS_OK, or STATUS_BAD_CMD (nothing recorded for step k). ``wk`` is scratch
    (``W_SIZE``, its zero part left zero). The one copy of the loop body: single runs
    (``_run_chunk``) and batched runs (``batch``) both call it.
    """
    yd = wk[W_YD:W_YD + 3]
    yd1 = wk[W_YD + 3:W_YD + 6]
    yd2 = wk[W_YD + 6:W_YD + 9]
    cout = wk[W_COUT:W_COUT + N_OUT]
    pout = wk[W_POUT:W_POUT + 18]
    eta = wk[W_ETA:W_ETA + 3]
    eta_dot = wk[W_ETA + 3:W_ETA + 6]
    zero3 = wk[W_ZERO:W_ZERO + 3]
    t = k * h
    for i in range(3):
        eta[i] = qpos[i]
        eta_dot[i] = qvel[i]
    reference(RP, t, yd, yd1, yd2)
    last[19:22] = cstate[:3]  # z at t_k, before the controller advances it
    controller_kernel(kind, CP, cstate, eta, eta_dot, yd, yd1, yd2, h, cout)
    if plant_pre_step(P, gust, qpos, qvel, ctrl, udata, cout[0:3], zero3, pout) != 0:
        return STATUS_BAD_CMD
    last[0] = t
    last[1:4] = eta
    last[4:7] = pout[0:3]
    last[7:10] = eta_dot
    last[10:13] = yd
    last[13:16] = yd1
    last[16:19] = yd2
    last[22:25] = cout[6:9]
    last[25:28] = cout[9:12]
    last[28:31] = cout[12:15]
    last[31:34] = cout[3:6]
    last[34:37] = pout[15:18]
    last[37:40] = cout[0:3]
    last[40:43] = pout[6:9]
    last[43:46] = pout[9:12]
    _accumulate(acc, t, last)
    if rec_every > 0 and k % rec_every == 0:
        r = k // rec_every
        if r < rec.shape[0]:  # numba does not bounds-check: never write past the end
            rec[r, :] = last
    return STATUS_OK


@njit(cache=True, nogil=True)
def step_post(k, P, env, seed, qpos, qvel) -> int:
    """After MuJoCo's step k: the gust for t_{k+1} (``env[0]``), then the state checks.

    Returns STATUS_OK, STATUS_NONFINITE or STATUS_BOUND (bounds: ``STATUS_TEXT``)."""
    env[0] = plant_post_step(P, env[0], seed, k)
    for i in range(3):
        if not (math.isfinite(qpos[i]) and math.isfinite(qvel[i])):
            return STATUS_NONFINITE
    if (abs(qpos[0]) > 1e7 or abs(qpos[1]) > 1e7 or abs(qvel[0]) > 100.0
            or abs(qvel[1]) > 100.0 or abs(qvel[2]) > 10.0):
        return STATUS_BOUND
    return STATUS_OK


@njit(cache=True, nogil=True)
def _run_chunk(stepf, mptr, dptr, nsub, qpos, qvel, ctrl, udata, P, env, seed, kind, CP, cstate,
               RP, h, k0, nsteps, rec, rec_every, last, acc):
    """Run ``nsteps`` control periods from step ``k0``; returns (steps done, status).

    ``env[0]`` is the gust speed (in/out). Rows with k % rec_every == 0 go to ``rec`` at row
    k // rec_every when that row exists (rec_every = 0: none); ``last`` always receives the
    newest row; every row is folded into the metric accumulators ``acc``.
    """
    wk = np.zeros(W_SIZE)
    for j in range(nsteps):
        k = k0 + j
        if step_pre(k, h, qpos, qvel, ctrl, udata, P, env[0], kind, CP, cstate, RP, rec,
                    rec_every, last, acc, wk) != STATUS_OK:
            return j, STATUS_BAD_CMD
        if stepf(mptr, dptr, nsub) != 0:
            return j + 1, STATUS_WARNING
        st = step_post(k, P, env, seed, qpos, qvel)
        if st != STATUS_OK:
            return j + 1, st
    return nsteps, STATUS_OK


@dataclass
class Result:
    """A closed-loop run: the arrays of the module table, the config, and metadata."""

    config: Config
    data: np.ndarray  # (N, N_COLS) rows as recorded
    controller: str
    status: int = STATUS_OK
    message: str = ""
    wall_time: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.data[:, 0]

    def __getattr__(self, name: str) -> np.ndarray:
        if name in COL:
            c = COL[name]
            return self.data[:, c:c + 3]
        raise AttributeError(name)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every array by its public name (views)."""
        out = {"t": self.t}
        out.update({name: getattr(self, name) for name in CHANNELS})
        return out

    @property
    def complete(self) -> bool:
        return self.status == STATUS_OK


class Simulation:
    """A plant, a controller and a reference, advanced together.

    Args:
        cfg: the configuration (``config.scenario(...)``).
        controller: a controller object; by default the one ``cfg.controller`` names, with
            ``cfg``'s gains and the paper's M and D.
    """

    def __init__(self, cfg: Config, controller: Controller | None = None) -> None:
        self.cfg = cfg
        self.plant = Plant(vessel=cfg.vessel, wind=cfg.wind, current=cfg.current,
                           saturation=cfg.saturation, plant=cfg.plant,
                           control_period=cfg.control_period, seed=cfg.seed)
        if controller is None:
            controller = make_controller(cfg.controller, _gains_dict(cfg), cfg.vessel)
        self.controller = controller
        self._step = native.step_function()
        self._RP = cfg.reference.packed()
        self.last = np.zeros(N_COLS)
        self.reset()

    def reset(self) -> None:
        """Back to t = 0 with the configuration's initial state."""
        self.plant.reset(self.cfg.eta0, self.cfg.eta_dot0)
        self.controller.reset(self.cfg.eta_dot0)
        self._env = np.zeros(1)
        self.k = 0
        self.status = STATUS_OK
        self.last[:] = 0.0
        self.acc = new_accumulators(0.5 * self.cfg.duration, SETTLE_TOL)

    @property
    def t(self) -> float:
        """Simulated time t_k = k h (s)."""
        return self.k * self.plant.h

    @property
    def h(self) -> float:
        """Control period (s)."""
        return self.plant.h

    @property
    def gust(self) -> float:
        """The current gust speed added to the mean wind (m/s)."""
        return float(self._env[0])

    def row(self, name: str) -> np.ndarray:
        """The newest recorded value of channel ``name`` (a copy)."""
        if name == "t":
            return self.last[:1].copy()
        c = COL[name]
        return self.last[c:c + 3].copy()

    def advance(self, nsteps: int, rec: np.ndarray | None = None, rec_every: int = 1) -> int:
        """Run ``nsteps`` control periods. Rows go to ``rec`` (indexed by k // rec_every).

        Raises ``SimulationError`` (with ``.step``) when the run goes numerically wrong; the
        rows before that step are in ``rec``.
        """
        if self.status != STATUS_OK:
            raise SimulationError("the simulation stopped earlier; reset() it", self.k, self.t)
        if rec is None:
            rec = np.empty((0, N_COLS))
            rec_every = 0
        elif rec.ndim != 2 or rec.shape[1] != N_COLS or rec.dtype != np.float64:
            raise ValueError(f"rec must be a float64 array of shape (rows, {N_COLS})")
        pl = self.plant
        done, status = _run_chunk(self._step, pl.model._address, pl.data._address, pl.n_sub,
                                  pl.data.qpos, pl.data.qvel, pl.data.ctrl, pl.data.userdata,
                                  pl.P, self._env,
                                  np.uint64(pl.seed), self.controller.kind, self.controller.P,
                                  self.controller.state, self._RP, pl.h, self.k, int(nsteps),
                                  rec, rec_every, self.last, self.acc)
        self.k += done
        pl.k = self.k
        pl.gust = float(self._env[0])
        if status != STATUS_OK:
            self.status = status
            detail = str(pl.warnings()) if status == STATUS_WARNING else ""
            raise SimulationError(stop_message(status, self.k, pl.h, detail), self.k, self.t)
        return done

    def get_state(self) -> dict:
        """A snapshot to continue bit for bit (``set_state``)."""
        return {"k": self.k, "plant": self.plant.get_state(), "ctl": self.controller.state.copy(),
                "env": self._env.copy(), "last": self.last.copy(), "acc": self.acc.copy()}

    def set_state(self, st: dict) -> None:
        self.k = st["k"]
        self.plant.set_state(st["plant"])
        self.controller.state[:] = st["ctl"]
        self._env[:] = st["env"]
        self.last[:] = st["last"]
        self.acc[:] = st["acc"]
        self.status = STATUS_OK


def _gains_dict(cfg: Config) -> dict:
    from .config import to_dict
    return to_dict(cfg.gains)


def run(cfg: Config, controller: Controller | None = None, *, chunk: int = 20000,
        progress: Callable[[int, int], None] | None = None,
        stream_to: str | Path | None = None) -> Result:
    """Run ``cfg`` to its duration and return the ``Result``.

    Rows are kept every ``cfg.record_stride`` steps, in memory, or with ``stream_to`` in a
    ``.npy`` file written as the run goes (``Result.data`` is then a memory map of it).
    Metrics are accumulated on every step whatever the stride.

    On a numerical failure the result holds the rows up to the failing step, with ``status``
    and ``message`` set (no exception): callers decide whether to raise
    (``Result.raise_for_status``). ``KeyboardInterrupt`` between chunks returns what was done.
    """
    sim = Simulation(cfg, controller)
    n = cfg.n_steps
    every = cfg.record_stride
    shape = ((n + every - 1) // every, N_COLS)
    if stream_to is not None:
        rec = np.lib.format.open_memmap(str(stream_to), mode="w+", dtype=np.float64,
                                        shape=shape)
    else:
        rec = np.zeros(shape)
    t0 = _time.perf_counter()
    status, message = STATUS_OK, ""
    try:
        while sim.k < n:
            sim.advance(min(chunk, n - sim.k), rec, every)
            if progress is not None:
                progress(sim.k, n)
    except SimulationError as exc:
        status, message = sim.status, str(exc)
    except KeyboardInterrupt:
        status, message = STATUS_INTERRUPTED, interrupted_message(sim.k, sim.h)
    rows = (sim.k + every - 1) // every
    return make_result(cfg, rec[:rows], sim.controller.name, status, message,
                       _time.perf_counter() - t0, sim.acc, sim.h)


def stop_message(status: int, k: int, h: float, detail: str = "") -> str:
    """What stopped a run at step k and when (one wording for single and batched runs)."""
    what = STATUS_TEXT[status] + (f" ({detail})" if detail else "")
    return f"run stopped at step {k} (t = {k * h:.6g} s): {what}"


def interrupted_message(k: int, h: float) -> str:
    return f"interrupted at step {k} (t = {k * h:.6g} s)"


def make_result(cfg: Config, data: np.ndarray, controller: str, status: int, message: str,
                wall_time: float, acc: np.ndarray, h: float) -> Result:
    """A ``Result`` with its extras: settling bounds, the every-step accumulators, h (s)."""
    res = Result(config=cfg, data=data, controller=controller, status=status, message=message,
                 wall_time=wall_time)
    res.extra["settling_bounds"] = bounds_for(cfg)
    res.extra["acc"] = acc.copy()
    res.extra["h"] = h
    return res


def bounds_for(cfg: Config) -> dict[str, float]:
    """t1 (eq. 17) and t2 (eq. 28) from the gains and the initial state, both constants."""
    from .controller import FTSMCGains
    g = cfg.ftsmc
    assert isinstance(g, FTSMCGains)
    e = np.array(cfg.eta0)
    ed = np.array(cfg.eta_dot0)
    R = cfg.reference.packed()
    yd, yd1, yd2 = np.empty(3), np.empty(3), np.empty(3)
    reference(R, 0.0, yd, yd1, yd2)
    S0 = np.zeros(3)  # z(0) = η̇(0), eq. 35
    S1 = e - yd
    S1[2] = wrap_angle(S1[2])
    sig = np.sign(S1) * np.abs(S1) ** (g.p1 / g.q1)
    S2 = (ed - yd1) + np.array(g.alpha1) * S1 + np.array(g.beta1) * sig + S0   # eq. 20
    t1p, t2p = settling_bounds(g, S0, S2, "paper")
    t1c, t2c = settling_bounds(g, S0, S2, "corrected")
    return {"t1": t1p, "t2": t2p, "t1_corrected": t1c, "t2_corrected": t2c,
            "S2_0": S2.tolist()}
