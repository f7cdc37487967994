r"""The compiled step shared by the single and the vector Gymnasium environments.

One hull-step (``hull_step``) is one control period h of the very plant ``sim.run`` drives:
``plant.plant_pre_step`` (τ into ``ctrl``, the wind of t_k held over the period, the plant's
signals at t_k), ``native.step_function()`` called through its address (``call_step``):
``n_sub`` MuJoCo RK4 steps with the per-stage callback (damping, current, Coriolis terms),
then ``sim.step_post`` (the gust for t_{k+1}, state checks). Only the controller is replaced
by the agent's action. The single env calls ``hull_step`` once per ``env.step``; the vector
env calls ``step_many``, a numba ``prange`` over N hulls (one MjData each, as
``batch._many_impl``), so a row of the vector env is the same machine code on the same
numbers as a single env: bit-identical.

Layouts (float64, public through ``OBS_NAMES`` / ``INFO_SLICES``):

* observation (18,): e = η − y_d (ψ wrapped to [−π, π)), ė = η̇ − ẏ_d, ν, y_d, ẏ_d, ÿ_d, all
  at t_{k+1} (NED but ν, body);
* info row (``I_SIZE``): t_{k+1}, η, η̇, ν, y_d, ẏ_d, ÿ_d (at t_{k+1}); the clipped action,
  τ_cmd = a ⊙ scale, and the plant's signals over [t_k, t_{k+1}) (ν, η̇ at t_k, τ applied,
  w_env, wind, D of eq. 8); the gust speed over the step; the reward.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.extending import intrinsic

from .. import hydro, sim
from ..plant import plant_pre_step

N_OBS = 18
OBS_NAMES = ("e", "e_dot", "nu", "y_d", "y_d_dot", "y_d_ddot")  # 3 entries each, in order

I_T, I_ETA, I_ETA_DOT, I_NU, I_YD, I_YD1, I_YD2 = 0, 1, 4, 7, 10, 13, 16
I_ACTION, I_TAU_CMD, I_SIG = 19, 22, 25          # I_SIG: the 18 signals of plant_pre_step
I_GUST, I_REWARD, I_ZERO = 43, 44, 45            # I_ZERO: 3 entries that stay zero (w_exo)
I_SIZE = 48

#: info key -> (start, length) in the info row
INFO_SLICES = {
    "t": (I_T, 1), "eta": (I_ETA, 3), "eta_dot": (I_ETA_DOT, 3), "nu": (I_NU, 3),
    "y_d": (I_YD, 3), "y_d_dot": (I_YD1, 3), "y_d_ddot": (I_YD2, 3),
    "action": (I_ACTION, 3), "tau_cmd": (I_TAU_CMD, 3), "tau": (I_SIG + 6, 3),
    "w_env": (I_SIG + 9, 3), "wind": (I_SIG + 12, 3), "D_true": (I_SIG + 15, 3),
    "gust": (I_GUST, 1),
}


def step_address() -> int:
    """Address of ``native.step_function()`` (``ftsmc_step``), for ``call_step``."""
    from .. import native
    return int(ctypes.cast(native.step_function(), ctypes.c_void_p).value)


@intrinsic
def call_step(typingctx, addr, mptr, dptr, nsub):
    """``ftsmc_step(mptr, dptr, nsub)`` through its address (an int64 argument).

    Why not the ctypes function as an argument, as ``sim._run_chunk`` takes it: numba
    unboxes a ctypes function argument in ~10 µs on every call from Python (measured here:
    12.3 against 2.3 µs for a call with 12 arrays), which is once per chunk there but would
    be once per ``env.step`` here. An address stays a plain integer, so the kernels cache."""
    sig = types.int64(types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        fnty = ir.FunctionType(i64, [i64, i64, i64])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(fn, [args[1], args[2], args[3]])

    return sig, codegen


@njit(cache=True, nogil=True)
def reference(RP: np.ndarray, t: float, yd: np.ndarray, yd_dot: np.ndarray,
              yd_ddot: np.ndarray) -> None:
    """y_d(t), ẏ_d(t), ÿ_d(t) (NED) of the packed reference ``RP``.

    The one place the environments evaluate the reference: today the circle of eq. 34
    (``sim.reference`` on ``cfg.reference.packed()``); switch here when references become
    data (``ftsmc_mj.reference.evaluate``)."""
    sim.reference(RP, t, yd, yd_dot, yd_ddot)


def packed_reference(cfg) -> np.ndarray:
    """The packed reference handed to ``reference`` (pair of this module's one wrapper)."""
    return np.ascontiguousarray(cfg.reference.packed(), dtype=np.float64)


@njit(cache=True, nogil=True)
def observe(qpos, qvel, RP, t, cost, obs, info) -> None:
    """Observation and info (state part) at time t, and the reward of eq. (R) of docs/gym.md:

    r = −(w_n e_n² + w_e e_e² + w_ψ e_ψ² + λ Σ a_i²), ``cost`` = [w_n, w_e, w_ψ, λ], with
    e = η − y_d (ψ wrapped) at t and a the (clipped) action in ``info``."""
    yd = info[I_YD:I_YD + 3]
    yd1 = info[I_YD1:I_YD1 + 3]
    yd2 = info[I_YD2:I_YD2 + 3]
    reference(RP, t, yd, yd1, yd2)
    psi = qpos[2]
    c, s = math.cos(psi), math.sin(psi)
    u, v, r = hydro.n2b3(c, s, qvel[0], qvel[1], qvel[2])
    info[I_T] = t
    info[I_NU], info[I_NU + 1], info[I_NU + 2] = u, v, r
    rew = 0.0
    for i in range(3):
        info[I_ETA + i] = qpos[i]
        info[I_ETA_DOT + i] = qvel[i]
        e = qpos[i] - yd[i]
        if i == 2:
            e = hydro.wrap_angle(e)
        obs[i] = e
        obs[3 + i] = qvel[i] - yd1[i]
        obs[6 + i] = info[I_NU + i]
        obs[9 + i] = yd[i]
        obs[12 + i] = yd1[i]
        obs[15 + i] = yd2[i]
        a = info[I_ACTION + i]
        rew += cost[i] * e * e + cost[3] * a * a
    info[I_REWARD] = -rew


@njit(cache=True, nogil=True)
def hull_step(stepaddr, mptr, dptr, nsub, qpos, qvel, ctrl, udata, P, env, seed, k, RP, h,
              action, scale, cost, obs, info) -> int:
    """Control period k of one hull under the action a (body frame, [−1, 1]³).

    τ_cmd = clip(a, −1, 1) ⊙ scale (N, N, N·m), then the plant as in ``sim.run``: saturation
    by the motors when enabled, wind of t_k held, per-stage physics, gust update
    (``env[0]``). Writes ``obs``/``info`` at t_{k+1}; returns a ``sim.STATUS_*`` (obs and
    info are left at t_k for STATUS_BAD_CMD, STATUS_WARNING and STATUS_NONFINITE)."""
    for i in range(3):
        a = action[i]
        if not math.isfinite(a):
            return sim.STATUS_BAD_CMD
        a = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
        info[I_ACTION + i] = a
        info[I_TAU_CMD + i] = a * scale[i]
    info[I_GUST] = env[0]
    if plant_pre_step(P, env[0], qpos, qvel, ctrl, udata, info[I_TAU_CMD:I_TAU_CMD + 3],
                      info[I_ZERO:I_ZERO + 3], info[I_SIG:I_SIG + 18]) != 0:
        return sim.STATUS_BAD_CMD
    if call_step(stepaddr, mptr, dptr, nsub) != 0:
        return sim.STATUS_WARNING
    st = sim.step_post(k, P, env, seed, qpos, qvel)
    if st != sim.STATUS_NONFINITE:
        observe(qpos, qvel, RP, (k + 1) * h, cost, obs, info)
    return st


def _many_impl(stepaddr, mptr, dptr, nsub, qpos, qvel, ctrl, udata, P, env, seeds, k, RP, h,
               actions, scale, cost, active, obs, info, status):
    for j in prange(mptr.shape[0]):
        i = np.int64(j)  # typed-List indices are signed
        if not active[i]:
            continue
        status[i] = hull_step(stepaddr, mptr[i], dptr[i], nsub, qpos[i], qvel[i], ctrl[i],
                              udata[i], P[i], env[i], seeds[i], k[i], RP[i], h[i], actions[i],
                              scale[i], cost[i], obs[i], info[i])


#: N hulls, one control period each, in one compiled call (``prange``; threads set by
#: ``numba.set_num_threads``). Rows equal ``hull_step`` of each hull alone.
step_many = njit(cache=True, nogil=True, parallel=True)(_many_impl)
