"""Rerun recordings of a run: observer and sliding-surface signals, control, environment, 3D.

Everything is sent in columns (``send_columns``), one call per entity for the whole run, never
one call per value; static metadata (series names and colours, the hull, the reference path)
is logged once. Timelines: ``sim_time`` (duration, s) and ``step`` (sequence, control step k).

Entities (each a vector of 3 named series, NED or body frame as in ``sim``):
``observer/D_hat``, ``observer/D_true``, ``observer/D_tilde`` (m/s², rad/s²),
``observer/S`` (m/s, rad/s); ``surface/S1`` (m, rad), ``surface/S2`` (m/s, rad/s);
``control/tau_cmd``, ``control/tau`` and, when saturated, the limits ``control/tau_max`` and
``control/tau_min`` as constant series (N, N, N·m); ``env/w`` (N, N, N·m); ``tracking/eta``,
``tracking/eta_d``. 3D (NED, z down): ``world/vessel`` (pose) with ``world/vessel/hull``,
``world/path`` (travelled), ``world/reference/path`` and ``world/reference/pose``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .hydro import wrap_angle

AXES_NED = ("n", "e", "ψ")
AXES_BODY = ("X", "Y", "N")
COLORS = ([230, 80, 60], [60, 160, 80], [60, 110, 230])

#: entity path → (result channel or derived name, axis names)
SERIES = {
    "observer/D_hat": ("D_hat", AXES_NED),
    "observer/D_true": ("D_true", AXES_NED),
    "observer/D_tilde": ("D_tilde", AXES_NED),
    "observer/S": ("S", AXES_NED),
    "surface/S1": ("S1", AXES_NED),
    "surface/S2": ("S2", AXES_NED),
    "control/tau_cmd": ("tau_cmd", AXES_BODY),
    "control/tau": ("tau", AXES_BODY),
    "env/w": ("w_env", AXES_BODY),
    "tracking/eta": ("eta", AXES_NED),
    "tracking/eta_d": ("eta_d", AXES_NED),
}
MAX_PATH_POINTS = 5000
MAX_RATE_HZ = 100.0


def channel(result, name: str) -> np.ndarray:
    """A logged channel's (N, 3) values: a result array, or D̃ = D̂ − D."""
    if name == "D_tilde":
        return result.D_hat - result.D_true
    return getattr(result, name)


def quat_xyzw(psi: np.ndarray) -> np.ndarray:
    """Rotation about +z (down) by ψ, as rerun's x, y, z, w quaternions."""
    q = np.zeros((len(psi), 4))
    q[:, 2] = np.sin(psi / 2)
    q[:, 3] = np.cos(psi / 2)
    return q


def hull_outline(length: float, beam: float) -> np.ndarray:
    """A ship-shaped waterline polygon (body frame, m): pointed bow at +x, closed."""
    L2, B2 = length / 2, beam / 2
    pts = [(-L2, -B2), (0.3 * L2, -B2), (0.75 * L2, -0.7 * B2), (L2, 0.0),
           (0.75 * L2, 0.7 * B2), (0.3 * L2, B2), (-L2, B2), (-L2, -B2)]
    return np.array([[x, y, 0.0] for x, y in pts])


def blueprint() -> rrb.Blueprint:
    """A 3D view beside the time series."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="vessel (NED)"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/surface", name="sliding surfaces"),
                rrb.TimeSeriesView(origin="/observer", name="observer"),
                rrb.TimeSeriesView(origin="/control", name="control"),
                rrb.TimeSeriesView(origin="/env", name="environment"),
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


def rrd_stride(result, max_rate: float = MAX_RATE_HZ) -> int:
    """Keep every ``stride``-th recorded row so the file holds at most ``max_rate`` rows/s.

    The stride is odd (1, 3, 5, … 11 for a 1 kHz run): the sgn terms switch every control
    step once the observer has converged, and an even stride would always sample the same
    sign, showing a steady force that does not exist. With an odd stride the switching shows
    as switching (aliased to the file's rate). ``results.npz`` has every recorded row."""
    dt = result.config.control_period * result.config.record_stride
    k = max(1, int(round(1.0 / (dt * max_rate))))
    return k if k % 2 == 1 else k + 1


def log_result(rec: rr.RecordingStream, result, max_rate: float = MAX_RATE_HZ) -> None:
    """Send a whole ``sim.Result`` to ``rec`` in columns, at most ``max_rate`` rows per
    simulated second (default 100 Hz: a 1 kHz run logs every 11th step, ``rrd_stride``), the
    same values as ``results.npz`` at those times. ``max_rate=inf`` logs every row."""
    stride = 1 if max_rate == float("inf") else rrd_stride(result, max_rate)
    sl = slice(None, None, stride)
    rec.log("info", rr.TextDocument(
        f"{result.config.scenario} / {result.controller}: every {stride}-th recorded row of "
        f"{len(result.t)} (control period {result.config.control_period:g} s, record stride "
        f"{result.config.record_stride}); results.npz holds every recorded row."),
        static=True)
    t = result.t[sl]
    n = len(t)
    if n == 0:
        return
    steps = np.rint(t / result.config.control_period).astype(np.int64)
    idx = [rr.TimeColumn("sim_time", duration=t), rr.TimeColumn("step", sequence=steps)]
    for path, (name, axes) in SERIES.items():
        rec.log(path, rr.SeriesLines(names=[f"{name}[{a}]" for a in axes], colors=COLORS),
                static=True)
        rec.send_columns(path, indexes=idx,
                         columns=rr.Scalars.columns(scalars=channel(result, name)[sl]))
    sat = result.config.saturation
    if sat.enabled:
        for path, lim in (("control/tau_max", sat.tau_max), ("control/tau_min", sat.tau_min)):
            rec.log(path, rr.SeriesLines(names=[f"{path.split('/')[1]}[{a}]" for a in AXES_BODY],
                                         colors=COLORS, widths=[0.5] * 3), static=True)
            rec.send_columns(path, indexes=idx,
                             columns=rr.Scalars.columns(scalars=np.tile(lim, (n, 1))))
    _log_3d(rec, result, idx, sl)


def _log_3d(rec: rr.RecordingStream, result, idx, sl: slice) -> None:
    cfg = result.config
    eta, eta_d = result.eta[sl], result.eta_d[sl]
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
    outline = hull_outline(cfg.vessel.length, cfg.vessel.beam)
    rec.log("world/vessel/hull", rr.LineStrips3D([outline], colors=[[200, 60, 40]]),
            static=True)
    rec.log("world/reference/pose/hull", rr.LineStrips3D([outline], colors=[[120, 120, 120]]),
            static=True)
    ref = cfg.reference
    a = np.linspace(0, 2 * np.pi, 361)
    circle = np.c_[ref.center_n + ref.radius * np.sin(a), ref.center_e + ref.radius * np.cos(a),
                   np.zeros_like(a)]
    rec.log("world/reference/path", rr.LineStrips3D([circle], colors=[[90, 90, 200]]),
            static=True)
    psi = np.asarray(wrap_angle(eta[:, 2]))
    rec.send_columns("world/vessel", indexes=idx, columns=rr.Transform3D.columns(
        translation=np.c_[eta[:, :2], np.zeros(len(eta))], quaternion=quat_xyzw(psi)))
    rec.send_columns("world/reference/pose", indexes=idx, columns=rr.Transform3D.columns(
        translation=np.c_[eta_d[:, :2], np.zeros(len(eta_d))],
        quaternion=quat_xyzw(eta_d[:, 2])))
    stride = max(1, len(eta) // MAX_PATH_POINTS)
    path = np.c_[eta[::stride, :2], np.zeros(len(eta[::stride]))]
    rec.log("world/path", rr.LineStrips3D([path], colors=[[220, 160, 40]]), static=True)


def write_rrd(result, path: Path | str, app_id: str = "ftsmc_mj",
              recording_id: str | None = None) -> None:
    """Write ``result`` to an ``.rrd`` file (no viewer). Reproducible: no wall-clock timeline."""
    rid = recording_id or f"{result.config.scenario}-{result.controller}-seed{result.config.seed}"
    with rr.RecordingStream(app_id, recording_id=rid, send_properties=False) as rec:
        rec.save(str(path), default_blueprint=blueprint())
        log_result(rec, result)
