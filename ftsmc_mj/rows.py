"""The one declaration of the data layouts the compiled loop shares with Python.

* **Rows** of a result (``CHANNELS``): column 0 is t, then 3 columns per channel in this
  order; ``COL[name]`` is a channel's first column. The compiled loop writes rows through
  the ``C_*`` offsets below, which are derived from ``CHANNELS`` (numba reads module-level
  integers as compile-time constants), so adding a channel here moves every writer with it.
* **Accumulators** of the every-step metrics (``ACC``), read by ``metrics.from_accumulators``.
* **Scratch** of one control step (``WORK``).
"""

from __future__ import annotations

import numpy as np

CHANNELS = ("eta", "nu", "eta_dot", "eta_d", "eta_d_dot", "eta_d_ddot", "z", "S", "S1", "S2",
            "D_hat", "D_true", "tau_cmd", "tau", "w_env")
COL = {name: 1 + 3 * i for i, name in enumerate(CHANNELS)}
N_COLS = 1 + 3 * len(CHANNELS)

#: most thrusters a layout may have (fixed sizes in the plant's P and the extra rows)
THR_MAX = 8

#: **Extra rows**, recorded only when sensors or thrusters are on (``rec_extra``, one row per
#: row of ``rec``; otherwise they have no rows and cost nothing): the measured η and η̇ the
#: controller was given, and per thruster its clipped command and delivered thrust (N; NaN
#: past the layout's thrusters). (name, width) in order.
XCHANNELS = (("eta_meas", 3), ("eta_dot_meas", 3), ("thrust_cmd", THR_MAX),
             ("thrust", THR_MAX))
XCOL: dict[str, tuple[int, int]] = {}
_off = 0
for _name, _w in XCHANNELS:
    XCOL[_name] = (_off, _w)
    _off += _w
N_XCOLS = _off
X_ETA_M, X_ETA_DOT_M, X_THR = XCOL["eta_meas"][0], XCOL["eta_dot_meas"][0], \
    XCOL["thrust_cmd"][0]

C_ETA, C_NU, C_ETA_DOT = COL["eta"], COL["nu"], COL["eta_dot"]
C_YD, C_YD1, C_YD2 = COL["eta_d"], COL["eta_d_dot"], COL["eta_d_ddot"]
C_Z, C_S, C_S1, C_S2 = COL["z"], COL["S"], COL["S1"], COL["S2"]
C_DHAT, C_DTRUE = COL["D_hat"], COL["D_true"]
C_TAU_CMD, C_TAU, C_W_ENV = COL["tau_cmd"], COL["tau"], COL["w_env"]


def _layout(spec: tuple[tuple[str, int], ...]) -> tuple[dict[str, int], int]:
    off, out = 0, {}
    for name, n in spec:
        out[name] = off
        off += n
    return out, off


class Layout:
    """A packed float64 vector declared once as ``(name, size)`` pairs: ``offset[name]`` for
    the kernels (bind them to module-level ints, which numba treats as constants) and
    ``pack(**values)`` for Python, which refuses a missing, unknown or wrongly sized entry."""

    def __init__(self, *spec: tuple[str, int]) -> None:
        self.spec = spec
        self.offset, self.size = _layout(spec)

    def pack(self, **values) -> np.ndarray:
        names = [n for n, _ in self.spec]
        if set(values) != set(names):
            raise KeyError(f"layout needs exactly {names}; got {sorted(values)}")
        out = np.zeros(self.size)
        for name, n in self.spec:
            a = np.ravel(np.asarray(values[name], dtype=float))
            if a.size != n:
                raise ValueError(f"layout entry {name} needs {n} numbers, got {a.size}")
            out[self.offset[name]:self.offset[name] + n] = a
        return out


#: every-step metric accumulators: (name, size)
ACC, A_SIZE = _layout((("sum_S1", 3), ("max_S1", 3), ("sum_Dt_late", 3), ("sum_Dt", 3),
                       ("tv_tau", 3), ("prev_tau", 3), ("sat", 3), ("last_bad", 3),
                       ("n_late", 1), ("n", 1), ("max_S2", 3), ("tol", 3), ("t_late", 1)))
A_SUM_S1, A_MAX_S1, A_SUM_DT_LATE, A_SUM_DT = (ACC[k] for k in
                                                ("sum_S1", "max_S1", "sum_Dt_late", "sum_Dt"))
A_TV_TAU, A_PREV_TAU, A_SAT, A_LAST_BAD = (ACC[k] for k in
                                           ("tv_tau", "prev_tau", "sat", "last_bad"))
A_N_LATE, A_N, A_MAX_S2, A_TOL, A_T_LATE = (ACC[k] for k in
                                            ("n_late", "n", "max_S2", "tol", "t_late"))

N_OUT = 15  # a controller's output: tau_cmd, D_hat, S, S1, S2 (3 each)

#: scratch of one control step: y_d, ẏ_d, ÿ_d, controller output, plant output, η, η̇, ν
WORK, W_SIZE = _layout((("yd", 9), ("cout", N_OUT), ("pout", 18), ("eta", 3), ("eta_dot", 3),
                        ("zero", 3), ("nu", 3), ("thr", 2 * THR_MAX)))
W_YD, W_COUT, W_POUT, W_ETA = WORK["yd"], WORK["cout"], WORK["pout"], WORK["eta"]
W_ETA_DOT, W_ZERO, W_NU, W_THR = WORK["eta_dot"], WORK["zero"], WORK["nu"], WORK["thr"]


def new_accumulators(t_late: float, tol) -> np.ndarray:
    """Fresh accumulators: ``t_late`` starts "after the transient", ``tol`` the settling
    tolerance per axis (see ``metrics``)."""
    acc = np.zeros(A_SIZE)
    acc[A_LAST_BAD:A_LAST_BAD + 3] = -1.0
    acc[A_TOL:A_TOL + 3] = tol
    acc[A_T_LATE] = t_late
    acc[A_PREV_TAU:A_PREV_TAU + 3] = np.nan
    return acc


# Status of a run (returned by the compiled loop; ``sim.STATUS_TEXT`` says what each means).
STATUS_OK, STATUS_BAD_CMD, STATUS_WARNING, STATUS_NONFINITE, STATUS_BOUND = 0, 1, 2, 3, 4
STATUS_BAD_OUTPUT = 5      # a Python controller's compute() returned a bad ControlOutput
STATUS_INTERRUPTED = -1    # cut short by Ctrl-C / SIGTERM (not a numerical failure)
