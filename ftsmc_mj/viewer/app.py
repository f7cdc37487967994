r"""Live 3-D viewer: the closed loop in a browser (viser), optionally recorded to rerun.

``python -m ftsmc_mj.viewer [--scenario paper-4.2] [--controller ftsmc] [--host 127.0.0.1]
[--port 8080] [--speed 20] [--rrd FILE] [--follow]`` runs the simulation and serves a page at
``http://HOST:PORT``; Ctrl-C stops it. The viewer only *reads* the simulation and drives it
through the public API a script uses (``sim.Simulation``: ``advance``, ``reset``, ``row``,
``get_state``/``set_state``, ``t``); it never touches MuJoCo or the physics.

Frames and units (as in ``sim``): the world is NED — x north, y east, z **down** (m); the
scene's up direction is −z. The hull frame ``/vessel`` sits at (n, e, 0) rotated by ψ about
+z (down), so body x is the bow, body y starboard. Forces τ = [X, Y, N] and the environment
force are drawn in the body frame: X and Y as one arrow from amidships, the yaw moment N as a
couple of two equal and opposite side forces N / (0.9 L) at bow and stern. Arrow lengths are
logarithmic, ``20 m × log10(1 + |F| / 10 kN)``, because the forces span 1e4–1e14 N.
The wind arrow points where the air goes (the config's direction is where it comes *from*),
4 m per m/s; the current arrow where the water goes, 60 m per m/s.

Timing. A background thread runs frames at ``frame_rate`` (30 Hz): it advances the simulation
towards ``speed`` × wall time, then sends one batched scene update (``server.atomic()``);
charts and tables go out every third frame. viser's outgoing buffer replaces stale updates,
so a slow or vanished browser never holds the simulation back, and any number of browsers
can watch (each may follow the ship with its own camera). The control period h is chosen
from the speed when a run starts (``control_period_for``): the paper's 1 ms up to 40×
(60–75× is the most a core reaches at 1 ms), 5 ms up to 100×, 10 ms beyond; above 1 ms the
MuJoCo step equals h (one RK4 step per control period). Changing it needs a reset.

Which settings apply when. Wind, gusts, current and saturation apply at once: the viewer
builds a new ``Simulation`` with the new configuration and continues from the old one's
exact state (``get_state``/``set_state``). Scenario and controller switches reset the run.
Gains and the control period are *pending* (shown as such) until Reset.
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures
import dataclasses
import ipaddress
import math
import queue
import signal
import sys
import threading
import time
import traceback
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import config, recording, sim
from .config import Config
from .validation import ConfigError, SimulationError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
DEFAULT_SPEED = 20.0
SPEED_MIN, SPEED_MAX = 0.1, 500.0
FRAME_RATE = 30.0          # Hz, scene updates sent to the browsers
SLOW_EVERY = 3             # charts and tables every 3rd frame (~10 Hz)
TRAIL_EVERY = 5            # the trail every 5th frame (~6 Hz)
TRAIL_POINTS = 2000        # cap on the travelled-path polyline
TRAIL_SPACING = 0.5        # m between trail points
CHART_POINTS = 300         # samples in a chart's rolling window
CHART_WINDOW = 30.0        # s of simulated time shown (at least; 2 × speed by default)
#: (up to this speed, use this control period h in s)
H_TIERS = ((40.0, 0.001), (100.0, 0.005), (math.inf, 0.01))
H_CHOICES = {"1 ms": 0.001, "2 ms": 0.002, "5 ms": 0.005, "10 ms": 0.01}

#: channels sampled for charts and the rerun file, in this order after ``t``
SAMPLED = ("eta", "eta_d", "S1", "S2", "D_hat", "D_true", "tau_cmd", "tau", "w_env")
_C = {name: 1 + 3 * i for i, name in enumerate(SAMPLED)}
N_SAMPLE = 1 + 3 * len(SAMPLED)

RED, ORANGE, GREY, CYAN = (220, 50, 50), (245, 150, 40), (235, 235, 235), (40, 200, 220)
SERIES_COLORS = ("#e6503c", "#3ca050", "#3c6ee6")


def control_period_for(speed: float) -> float:
    """The control period h (s) the viewer uses for a target speed (simulated s per wall s)."""
    for top, h in H_TIERS:
        if speed <= top:
            return h
    return H_TIERS[-1][1]  # pragma: no cover - the last tier is unbounded


def with_period(cfg: Config, h: float) -> Config:
    """``cfg`` with control period h (s); above 1 ms the MuJoCo step is h as well."""
    if abs(cfg.control_period - h) < 1e-12:
        return cfg
    step = h if h > 0.001 + 1e-12 else 0.001
    return config.apply_overrides(cfg, {"control_period": h, "plant.timestep": step})


def force_arrow_length(f: float | np.ndarray) -> np.ndarray:
    """Drawn arrow length (m) for a force magnitude |f| (N): 20 m × log10(1 + |f| / 10 kN)."""
    return 20.0 * np.log10(1.0 + np.abs(f) / 1e4)


def _wxyz(psi: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by ψ about +z (NED down): body → NED."""
    return np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])


# ------------------------------------------------------------------ geometry
def hull_mesh(length: float, beam: float, freeboard: float = 6.0, draft: float = 4.0,
              n_bow: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """A closed ship-shaped hull (body frame: x bow, y starboard, z down; m).

    Deck outline: square stern with rounded corners, parallel midbody, and a pointed bow
    y = ±B/2 (1 − s²) over the forward 30 % of the length; the deck is at z = −freeboard,
    the bottom (narrower by 20 %) at z = +draft. Returns vertices (V, 3) float32 and
    triangles (F, 3) uint32 wound outwards.
    """
    L2, B2 = length / 2.0, beam / 2.0
    x_bow0 = 0.2 * length
    starboard = [(-L2, 0.84 * B2), (-L2 + 0.03 * length, B2), (x_bow0, B2)]
    for s in np.linspace(0.0, 1.0, n_bow + 1)[1:-1]:
        starboard.append((x_bow0 + s * (L2 - x_bow0), B2 * (1.0 - s * s)))
    ring = starboard + [(L2, 0.0)] + [(x, -y) for x, y in reversed(starboard)]
    ring_xy = np.array(ring)
    n = len(ring_xy)
    top = np.column_stack([ring_xy, np.full(n, -freeboard)])
    bot = np.column_stack([ring_xy * [1.0, 0.8], np.full(n, draft)])
    centre_top = [ring_xy[:, 0].mean(), 0.0, -freeboard]
    centre_bot = [ring_xy[:, 0].mean(), 0.0, draft]
    verts = np.vstack([top, bot, [centre_top, centre_bot]])
    ct, cb = 2 * n, 2 * n + 1
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i), (ct, j, i), (cb, n + i, n + j)]
    return _orient_outwards(verts, np.array(faces))


def box_mesh(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float,
             ) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box [x0, x1] × [y0, y1] × [z0, z1] (m) as vertices and faces."""
    v = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = [(a, b, c) for a, b, c, _ in quads] + [(a, c, d) for a, _, c, d in quads]
    return _orient_outwards(v, np.array(faces))


def _orient_outwards(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flip triangles whose normal points towards the centroid (the shapes are convex)."""
    c = verts.mean(axis=0)
    a, b, d = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    normal = np.cross(b - a, d - a)
    inward = np.einsum("ij,ij->i", normal, (a + b + d) / 3.0 - c) < 0.0
    faces = faces.copy()
    faces[inward] = faces[inward][:, ::-1]
    return verts.astype(np.float32), faces.astype(np.uint32)


def circle_segments(cfg: Config, n: int = 360, z: float = -0.3) -> np.ndarray:
    """The reference circle of eq. 34 as (n, 2, 3) line segments (NED, m)."""
    r = cfg.reference
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    p = np.column_stack([r.center_n + r.radius * np.sin(a), r.center_e + r.radius * np.cos(a),
                         np.full(n + 1, z)])
    return np.stack([p[:-1], p[1:]], axis=1)


# ------------------------------------------------------------------ gain inputs
#: allowed ranges of the gain inputs (the dataclasses check the same, and more)
GAIN_RANGES: dict[str, tuple[float, float]] = {
    "s1_floor": (1e-12, 1.0), "boundary_layer": (0.0, 1e3),
}
DIAG_RANGE = (1e-6, 1e12)
INT_RANGE = (1, 999)
CHOICES = {"singular": ("paper", "floor")}
GAIN_LABELS = {"beta": "β", "eps": "ε", "alpha1": "α1", "beta1": "β1", "delta": "δ", "mu": "μ",
               "lam": "λ", "eta": "η (switching)", "s1_floor": "S1 floor",
               "boundary_layer": "boundary layer φ", "singular": "singular term"}


def gain_fields(gains: Any) -> list[tuple[str, str, Any]]:
    """(name, kind, value) of every gain: kind is ``diag``, ``int``, ``float`` or ``choice``."""
    hints = typing.get_type_hints(type(gains))
    out = []
    for f in dataclasses.fields(gains):
        t, v = hints[f.name], getattr(gains, f.name)
        if typing.get_origin(t) is tuple:
            out.append((f.name, "diag", tuple(float(x) for x in v)))
        elif t is int:
            out.append((f.name, "int", int(v)))
        elif t is float:
            out.append((f.name, "float", float(v)))
        elif f.name in CHOICES:
            out.append((f.name, "choice", str(v)))
    return out


# ------------------------------------------------------------------ rerun
class RerunRecorder:
    """Writes the session to an .rrd file in batches (``send_columns`` about once a second).

    Every reset starts a new run, logged under ``run<i>/`` with the entity names of
    ``recording`` (``surface/S1``, ``surface/S2``, ``observer/D_hat``, ``observer/D_true``,
    ``observer/D_tilde``, ``control/tau_cmd``, ``control/tau``, ``env/w``, ``tracking/eta``,
    ``tracking/eta_d``; 3 named series each, NED or body frame, SI) and a 3-D pose
    ``run<i>/world/vessel``. Timelines: ``sim_time`` (restarts at each run) and
    ``session_time`` (wall-clock s since the viewer started, monotonic).
    """

    #: ``recording.SERIES`` restricted to the channels the viewer samples
    ENTITIES = tuple((path, ch, axes) for path, (ch, axes) in recording.SERIES.items()
                     if ch in SAMPLED or ch == "D_tilde")

    def __init__(self, path: Path | str, t0: float) -> None:
        import rerun as rr

        self._rr = rr
        self.path = Path(path)
        self._t0 = t0
        self._rec = rr.RecordingStream("ftsmc_mj_viewer")
        self._rec.save(str(self.path))
        self._rec.set_log_time_enabled(False)
        self._rows: list[np.ndarray] = []
        self._wall: list[float] = []
        self.run = -1
        self.rows_written = 0

    def begin_run(self, cfg: Config, vessel_len: float, beam: float) -> None:
        """Flush the previous run and log the static metadata of a new one."""
        rr = self._rr
        self.flush()
        self.run += 1
        p = f"run{self.run}"
        for path, _, names in self.ENTITIES:
            self._rec.log(f"{p}/{path}", rr.SeriesLines(names=list(names),
                                                         colors=recording.COLORS), static=True)
        text = (f"scenario {cfg.scenario}, controller {cfg.controller}, h = "
                f"{cfg.control_period * 1e3:g} ms\n\n```toml\n"
                + _toml_text(cfg) + "\n```")
        self._rec.log(f"{p}/config", rr.TextDocument(text, media_type="text/markdown"),
                      static=True)
        self._rec.log(f"{p}/world/vessel/hull", rr.Boxes3D(half_sizes=[[vessel_len / 2,
                                                                         beam / 2, 5.0]],
                                                            colors=[[200, 60, 50]]),
                      static=True)
        seg = circle_segments(cfg, 180, 0.0)
        self._rec.log(f"{p}/world/reference/path",
                      rr.LineStrips3D([np.vstack([seg[:, 0], seg[-1:, 1]])],
                                      colors=[[60, 160, 80]]), static=True)

    def add(self, row: np.ndarray, wall: float) -> None:
        self._rows.append(row)
        self._wall.append(wall - self._t0)

    def flush(self) -> None:
        """Send the buffered samples, one ``send_columns`` per entity."""
        if not self._rows or self.run < 0:
            self._rows, self._wall = [], []
            return
        rr = self._rr
        a = np.array(self._rows)
        idx = [rr.TimeColumn("sim_time", duration=a[:, 0]),
               rr.TimeColumn("session_time", duration=np.array(self._wall))]
        p = f"run{self.run}"
        for path, ch, _ in self.ENTITIES:
            if ch == "D_tilde":
                v = _cols(a, "D_hat") - _cols(a, "D_true")
            else:
                v = _cols(a, ch)
            self._rec.send_columns(f"{p}/{path}", indexes=idx,
                                   columns=rr.Scalars.columns(scalars=v))
        eta = _cols(a, "eta")
        q = recording.quat_xyzw(eta[:, 2])
        self._rec.send_columns(f"{p}/world/vessel", indexes=idx, columns=rr.Transform3D.columns(
            translation=np.column_stack([eta[:, :2], np.zeros(len(a))]), quaternion=q))
        self.rows_written += len(a)
        self._rows, self._wall = [], []

    def close(self) -> None:
        self.flush()
        self._rec.flush()
        self._rec.disconnect()


def _cols(a: np.ndarray, name: str) -> np.ndarray:
    c = _C[name]
    return a[:, c:c + 3]


def _toml_text(cfg: Config) -> str:
    import tomli_w

    return tomli_w.dumps(config.to_dict(cfg))


# ------------------------------------------------------------------ the viewer
class Viewer:
    """A viser server showing one ``sim.Simulation`` live, with controls for it.

    Args:
        cfg: the starting configuration (default: scenario ``paper-4.2``). Its control period
            is replaced by ``control_period_for(speed)`` unless ``control_period`` is given.
        host: address to listen on; ``127.0.0.1`` (this machine only) by default.
        port: TCP port; 0 lets the system choose (see ``port``); a busy port makes viser
            try the next one.
        speed: simulated seconds per wall-clock second, in [0.1, 500].
        rrd: optional path of a rerun file recording the session.
        follow: start with the cameras following the ship.
        control_period: a fixed h (s) instead of the automatic choice.
        frame_rate: scene updates per second sent to the browsers (Hz).
        paused: start paused.
    """

    def __init__(self, cfg: Config | None = None, host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, speed: float = DEFAULT_SPEED, *,
                 rrd: Path | str | None = None, follow: bool = False,
                 control_period: float | None = None, frame_rate: float = FRAME_RATE,
                 paused: bool = False) -> None:
        if not (SPEED_MIN <= float(speed) <= SPEED_MAX):
            raise ConfigError("speed", f"must be in [{SPEED_MIN}, {SPEED_MAX}]", speed)
        if not (1.0 <= frame_rate <= 120.0):
            raise ConfigError("frame_rate", "must be in [1, 120] Hz", frame_rate)
        self._user_cfg = cfg if cfg is not None else config.scenario("paper-4.2")
        self._host, self._req_port = host, int(port)
        self._speed = float(speed)
        self._h_fixed = control_period
        self._frame_rate = float(frame_rate)
        self._follow = follow
        self._paused = paused
        self._rrd_path = rrd
        self._pending: dict[str, Any] = {}
        self._error: str | None = None
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._wake = threading.Event()
        self._stop_evt = threading.Event()
        self._thread: threading.Thread | None = None
        self._quiet = threading.local()
        self._server: Any = None
        self._gui: dict[str, Any] = {}
        self._scene: dict[str, Any] = {}
        self._gain_handles: dict[str, Any] = {}
        self._frames = 0
        #: wall seconds the frame thread spent simulating and publishing, and its frame count
        self.timing = {"simulate": 0.0, "publish": 0.0, "frames": 0}
        self._dirty = True
        self._note = ""
        self._rec_last = 0.0
        self._t_start = time.perf_counter()
        self._rec: RerunRecorder | None = None
        self._cost = collections.deque(maxlen=60)   # (steps, wall s) of recent advance calls
        self._rate = collections.deque(maxlen=2 * int(frame_rate))  # (wall, sim t)
        # the charts show ~2 wall seconds, and at least 30 simulated ones
        self._chart_window = min(3600.0, max(CHART_WINDOW, 2.0 * self._speed))
        self._samples: collections.deque = collections.deque(maxlen=CHART_POINTS)
        self._trail: list[np.ndarray] = []
        self._trail_dirty = False
        self._last_ship = np.zeros(3)
        self._cfg = with_period(self._user_cfg, self._period())
        self._sim = sim.Simulation(self._cfg)
        self._sample_every = 1
        self._new_run()

    # ----------------------------------------------------------------- properties
    @property
    def sim_time(self) -> float:
        """Simulated time t (s) of the current state."""
        return self._sim.t

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def frames_sent(self) -> int:
        """Batched scene updates sent so far (one per frame with something new)."""
        return self._frames

    @property
    def speed(self) -> float:
        """Target speed (simulated s per wall s)."""
        return self._speed

    @property
    def achieved_speed(self) -> float:
        """Measured simulated s per wall s over the last ~2 s of play (0 when paused)."""
        if len(self._rate) < 2 or self._paused:
            return 0.0
        (w0, t0), (w1, t1) = self._rate[0], self._rate[-1]
        return (t1 - t0) / (w1 - w0) if w1 > w0 and t1 >= t0 else 0.0

    @property
    def control_period(self) -> float:
        """h (s) of the running simulation."""
        return self._sim.h

    @property
    def cfg(self) -> Config:
        """The running configuration (with its control period)."""
        return self._cfg

    @property
    def scenario(self) -> str:
        return self._cfg.scenario

    @property
    def controller(self) -> str:
        return self._cfg.controller

    @property
    def pending_gains(self) -> dict[str, Any]:
        """Gain edits that take effect on the next reset."""
        return dict(self._pending)

    @property
    def error(self) -> str | None:
        """The message of the ``SimulationError`` that paused the run, if any."""
        return self._error

    @property
    def host(self) -> str:
        return self._host

    @property
    def port(self) -> int:
        """The port actually listened on (after ``start``)."""
        return self._server.get_port() if self._server is not None else self._req_port

    @property
    def url(self) -> str:
        return f"http://{self._host}:{self.port}"

    @property
    def n_clients(self) -> int:
        return len(self._server.get_clients()) if self._server is not None else 0

    @property
    def running(self) -> bool:
        """Whether the background frame thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def server(self) -> Any:
        """The ``viser.ViserServer`` (after ``start``)."""
        return self._server

    # ----------------------------------------------------------------- life cycle
    def start(self, background: bool = True) -> None:
        """Start the server, build scene and GUI, and (``background``) the frame thread.

        Without the thread, call ``step_frame`` to advance and publish.
        """
        import viser

        if self._server is not None:
            raise RuntimeError("the viewer is already started")
        if not _is_loopback(self._host):
            print(f"warning: listening on {self._host}: anyone who can reach this address can "
                  "watch and control the simulation", file=sys.stderr)
        self._server = viser.ViserServer(host=self._host, port=self._req_port,
                                         verbose=False)
        self._server.on_client_connect(lambda _c: self._post(self._client_count_changed))
        self._server.on_client_disconnect(lambda _c: self._post(self._client_count_changed))
        if self._rrd_path is not None:
            self._rec = RerunRecorder(self._rrd_path, self._t_start)
            self._rec.begin_run(self._cfg, self._cfg.vessel.length, self._cfg.vessel.beam)
        self._build_scene()
        self._build_gui()
        self._publish(force=True)
        if background:
            self._thread = threading.Thread(target=self._loop, name="ftsmc-viewer", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop the frame thread, close the rerun file and the server. Idempotent."""
        self._stop_evt.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)
            self._thread = None
        self._drain_commands()
        if self._rec is not None:
            self._rec.close()
            self._rec = None
        if self._server is not None:
            self._server.stop()
            self._server = None

    def __enter__(self) -> Viewer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ----------------------------------------------------------------- public controls
    def play(self) -> None:
        self._call(self._cmd_play)

    def pause(self) -> None:
        self._call(self._cmd_pause)

    def step(self, n: int | None = None) -> None:
        """Advance n control periods (default: the GUI's step count), then pause."""
        self._call(lambda: self._cmd_step(n))

    def reset(self) -> None:
        """Back to t = 0, applying pending gains and the control period for the speed."""
        self._call(self._cmd_reset)

    def set_speed(self, speed: float) -> None:
        self._call(lambda: self._cmd_speed(speed))

    def set_scenario(self, name: str) -> None:
        """Switch scenario (``config.SCENARIOS``); resets the run."""
        self._call(lambda: self._cmd_scenario(name))

    def set_controller(self, name: str) -> None:
        """Switch controller (``ftsmc``/``dobsmc``); resets the run."""
        self._call(lambda: self._cmd_controller(name))

    def set_option(self, key: str, value: Any) -> None:
        """Change a wind, current or saturation field now (dotted path, e.g. ``wind.speed``)."""
        self._call(lambda: self._cmd_option({key: value}, raise_errors=True))

    def set_gain(self, name: str, value: Any) -> None:
        """Stage a gain of the selected controller; it applies on the next reset."""
        self._call(lambda: self._cmd_gain(name, value, raise_errors=True))

    # ----------------------------------------------------------------- commands plumbing
    def _post(self, fn: Callable[[], Any]) -> None:
        """Run ``fn`` on the frame thread (from GUI callbacks; never blocks viser)."""
        if self._stop_evt.is_set():
            return   # shutting down: e.g. the disconnect callbacks of server.stop()
        if self.running:
            self._commands.put((fn, None))
            self._wake.set()
        else:
            self._guarded(fn)

    def _call(self, fn: Callable[[], Any], timeout: float = 10.0) -> Any:
        """Run ``fn`` on the frame thread and wait for it (public methods)."""
        if not self.running or threading.current_thread() is self._thread:
            return fn()
        fut: concurrent.futures.Future = concurrent.futures.Future()
        self._commands.put((fn, fut))
        self._wake.set()
        return fut.result(timeout=timeout)

    def _drain_commands(self) -> None:
        while True:
            try:
                fn, fut = self._commands.get_nowait()
            except queue.Empty:
                return
            if fut is None:
                self._guarded(fn)
                continue
            try:
                fut.set_result(fn())
            except BaseException as exc:  # noqa: BLE001 - handed to the waiting caller
                fut.set_exception(exc)

    def _guarded(self, fn: Callable[[], Any]) -> None:
        try:
            fn()
        except Exception as exc:  # noqa: BLE001 - a GUI action must never kill the viewer
            self._status_note(f"⚠ {exc}")
            traceback.print_exc()

    # ----------------------------------------------------------------- the frame loop
    def _loop(self) -> None:
        period = 1.0 / self._frame_rate
        next_t = time.perf_counter()
        while not self._stop_evt.is_set():
            try:
                w0 = time.perf_counter()
                self._drain_commands()
                frame_end = next_t + period
                if not self._paused and self._error is None:
                    self._advance_paced(frame_end, deadline=frame_end - 0.004)
                w1 = time.perf_counter()
                self._publish()
                if self._rec is not None:
                    self._rec_flush_if_due()
                w2 = time.perf_counter()
                self.timing["simulate"] += w1 - w0
                self.timing["publish"] += w2 - w1
                self.timing["frames"] += 1
            except Exception:  # noqa: BLE001 - keep serving; show what happened
                self._fail(f"viewer error: {traceback.format_exc(limit=3)}")
            next_t += period
            now = time.perf_counter()
            if now > next_t + period:   # more than a frame late: drop, do not burst
                next_t = now
            if next_t > now:
                self._wake.wait(next_t - now)
            self._wake.clear()

    def step_frame(self, sim_seconds: float | None = None) -> None:
        """One frame without the thread: commands, then (when playing) advance ``sim_seconds``
        (default speed / frame rate) of simulated time, then one scene update."""
        self._drain_commands()
        if not self._paused and self._error is None:
            dt = self._speed / self._frame_rate if sim_seconds is None else sim_seconds
            self._advance_steps(max(1, int(round(dt / self._sim.h))))
        self._publish()

    def _advance_paced(self, frame_end: float, deadline: float) -> None:
        """Advance towards anchor_t + speed (frame_end − anchor_wall), stopping at deadline."""
        aw, at = self._anchor
        target = at + self._speed * (frame_end - aw)
        h = self._sim.h
        n_left = int(math.floor((target - self._sim.t) / h + 1e-9))
        while n_left > 0 and time.perf_counter() < deadline:
            done = self._advance_steps(min(n_left, self._sample_every))
            if done == 0:
                break
            n_left -= done
        if target - self._sim.t > 0.5 * self._speed:  # > 0.5 s behind: stop trying to catch up
            self._anchor = (frame_end, self._sim.t)
        self._rate.append((frame_end, self._sim.t))

    def _advance_steps(self, n: int) -> int:
        """Advance n control periods in sample-aligned chunks; returns the steps done."""
        done = 0
        s = self._sim
        while done < n and self._error is None:
            m = min(n - done, self._sample_every - s.k % self._sample_every)
            t0 = time.perf_counter()
            try:
                s.advance(m)
            except SimulationError as exc:
                self._fail(str(exc))
                break
            self._cost.append((m, time.perf_counter() - t0))
            done += m
            if s.k % self._sample_every == 0:
                self._take_sample()
        self._dirty = True
        return done

    def _take_sample(self) -> None:
        s = self._sim
        row = np.empty(N_SAMPLE)
        row[0] = s.row("t")[0]
        for name in SAMPLED:
            c = _C[name]
            row[c:c + 3] = s.row(name)
        self._samples.append(row)
        if self._rec is not None:
            self._rec.add(row, time.perf_counter())
        p = row[_C["eta"]:_C["eta"] + 2]
        if not self._trail or np.hypot(*(p - self._trail[-1][:2])) >= TRAIL_SPACING:
            self._trail.append(np.array([p[0], p[1], -0.6]))
            if len(self._trail) > TRAIL_POINTS:
                del self._trail[: len(self._trail) - TRAIL_POINTS]
            self._trail_dirty = True

    def _rec_flush_if_due(self) -> None:
        now = time.perf_counter()
        if now - self._rec_last >= 1.0:
            self._rec_last = now
            assert self._rec is not None
            self._rec.flush()

    def _fail(self, message: str) -> None:
        """A numerical failure (or a viewer bug): pause, keep serving, say so."""
        self._error = message
        self._paused = True
        print(f"ftsmc_mj viewer: {message}", file=sys.stderr)
        if self._server is not None:
            try:
                self._server.add_notification("Simulation stopped", message + " — press Reset.",
                                              color="red", auto_close_seconds=20.0)
            except Exception:  # noqa: BLE001
                pass
        self._update_status()
        self._dirty = True

    # ----------------------------------------------------------------- command bodies
    def _cmd_play(self) -> None:
        if self._error is not None:
            self._status_note("stopped by an error: press Reset first")
            return
        self._paused = False
        self._anchor = (time.perf_counter(), self._sim.t)
        self._rate.clear()
        self._update_status()
        self._dirty = True

    def _cmd_pause(self) -> None:
        self._paused = True
        self._rate.clear()
        self._update_status()
        self._dirty = True

    def _cmd_step(self, n: int | None) -> None:
        self._paused = True
        if self._error is not None:
            return
        if n is None:
            n = int(self._gui["step_n"].value) if "step_n" in self._gui else 1
        self._advance_steps(max(1, int(n)))

    def _cmd_speed(self, speed: float) -> None:
        v = float(speed)
        if not (SPEED_MIN <= v <= SPEED_MAX):
            raise ConfigError("speed", f"must be in [{SPEED_MIN}, {SPEED_MAX}]", speed)
        self._speed = v
        self._anchor = (time.perf_counter(), self._sim.t)
        self._rate.clear()
        self._set_quiet("speed", v)
        self._dirty = True

    def _cmd_reset(self) -> None:
        if self._pending:
            over = {f"gains.{k}": v for k, v in self._pending.items()}
            self._user_cfg = config.apply_overrides(self._user_cfg, over)  # checked on entry
            self._pending.clear()
        cfg = with_period(self._user_cfg, self._period())
        new = sim.Simulation(cfg)
        # the simulation first: another thread that sees the new cfg sees the new run too
        self._sim = new
        self._cfg = cfg
        self._error = None
        self._new_run()
        if self._rec is not None:
            self._rec.begin_run(self._cfg, self._cfg.vessel.length, self._cfg.vessel.beam)
        self._sync_gui_from_cfg()

    def _cmd_scenario(self, name: str) -> None:
        new = config.scenario(name)
        self._user_cfg = config.apply_overrides(new, {"controller": self._user_cfg.controller})
        self._pending.clear()
        self._rebuild_gains()
        self._cmd_reset()

    def _cmd_controller(self, name: str) -> None:
        self._user_cfg = config.apply_overrides(self._user_cfg, {"controller": name})
        self._pending.clear()
        self._rebuild_gains()
        self._cmd_reset()

    def _cmd_option(self, overrides: dict[str, Any], raise_errors: bool = False) -> None:
        """Wind/current/saturation now: a new Simulation continuing from the same state."""
        for key in overrides:
            if key.split(".")[0] not in ("wind", "current", "saturation"):
                raise ConfigError(key, "only wind.*, current.* and saturation.* apply live")
        try:
            user = config.apply_overrides(self._user_cfg, overrides)
            cfg = config.apply_overrides(self._cfg, overrides)
        except ConfigError as exc:
            self._sync_gui_from_cfg()   # put the widgets back to the running values
            self._status_note(f"⚠ refused: {exc}")
            if raise_errors:
                raise
            return
        self._user_cfg = user
        what = ", ".join(f"{k} = {_fmt_val(v)}" for k, v in overrides.items())
        if self._error is None:
            state = self._sim.get_state()
            new = sim.Simulation(cfg)
            new.set_state(state)
            self._sim, self._cfg = new, cfg
            self._status_note(f"applied {what}")
        else:   # a failed run is not continued: the change applies on Reset
            self._status_note(f"{what}: applies on Reset")
        self._sync_gui_from_cfg()
        self._dirty = True

    def _cmd_gain(self, name: str, value: Any, raise_errors: bool = False) -> None:
        trial = dict(self._pending)
        current = getattr(self._user_cfg.gains, name)
        if value == current:
            trial.pop(name, None)
        else:
            trial[name] = value
        try:
            config.apply_overrides(self._user_cfg, {f"gains.{k}": v for k, v in trial.items()})
        except ConfigError as exc:
            h = self._gain_handles.get(name)
            if h is not None:   # put the widget back to what is staged or running
                self._quiet.on = True
                try:
                    h.value = self._pending.get(name, current)
                finally:
                    self._quiet.on = False
            self._gains_note(f"⚠ not staged: {exc}")
            if raise_errors:
                raise
            return
        self._pending = trial
        self._gains_note()

    def _period(self) -> float:
        if self._h_fixed is not None:
            return self._h_fixed
        choice = self._gui["h"].value if "h" in self._gui else "auto"
        return H_CHOICES.get(choice, control_period_for(self._speed))

    def _new_run(self) -> None:
        """Fresh bookkeeping after a new Simulation at t = 0."""
        h = self._sim.h
        self._sample_every = max(1, int(round(self._chart_window / CHART_POINTS / h)))
        self._samples.clear()
        self._trail.clear()
        self._trail_dirty = True
        self._anchor = (time.perf_counter(), 0.0)
        self._rate.clear()
        self._cost.clear()
        self._dirty = True

    # ----------------------------------------------------------------- scene
    def _build_scene(self) -> None:
        srv, cfg = self._server, self._cfg
        sc, S = srv.scene, self._scene
        sc.set_up_direction("-z")
        ref = cfg.reference
        centre = np.array([ref.center_n, ref.center_e, 0.0])
        srv.initial_camera.position = tuple(centre + [-380.0, -300.0, -260.0])
        srv.initial_camera.look_at = tuple(centre)
        srv.initial_camera.near = 1.0
        srv.initial_camera.far = 20000.0
        sc.configure_default_lights(True, cast_shadow=False)  # shadows: ~1.6× frame time
        S["light"] = sc.add_light_hemisphere("/lights/sky", intensity=1.0)
        # The water is the grid's own plane: a full-screen PBR mesh costs ~3× the frame time
        # in software WebGL (SwiftShader), the grid shader almost nothing.
        S["grid"] = sc.add_grid("/water/grid", width=3000.0, height=3000.0, plane="xy",
                                cell_size=25.0, section_size=100.0, cell_color=(70, 130, 190),
                                section_color=(140, 185, 230), plane_color=(30, 90, 150),
                                plane_opacity=1.0, shadow_opacity=0.0, fade_distance=4000.0,
                                position=(ref.center_n, ref.center_e, 0.0))
        S["path"] = sc.add_line_segments("/reference/path", circle_segments(cfg),
                                         (60, 200, 90), thickness=2.5,
                                         thickness_units="screen")
        hv, hf = hull_mesh(cfg.vessel.length, cfg.vessel.beam)
        bv, bf = box_mesh(-cfg.vessel.length / 2 + 6, -cfg.vessel.length / 2 + 26,
                          -0.38 * cfg.vessel.beam, 0.38 * cfg.vessel.beam, -22.0, -6.0)
        S["vessel"] = sc.add_frame("/vessel", show_axes=False)
        S["hull"] = sc.add_mesh_simple("/vessel/hull", hv, hf, color=(200, 60, 50),
                                       flat_shading=True)
        S["bridge"] = sc.add_mesh_simple("/vessel/bridge", bv, bf, color=(240, 240, 240),
                                         flat_shading=True)
        S["desired"] = sc.add_frame("/reference/desired", show_axes=False)
        S["ghost"] = sc.add_mesh_simple("/reference/desired/hull", hv, hf, color=(80, 230, 110),
                           opacity=0.3, cast_shadow=False, receive_shadow=False)
        zero = np.zeros((3, 2, 3))
        S["tau"] = sc.add_arrows("/vessel/tau", zero, np.array([RED] * 3), shaft_radius=1.2,
                                 head_radius=3.0, head_length=8.0)
        S["w_env"] = sc.add_arrows("/vessel/w_env", zero, np.array([ORANGE] * 3),
                                   shaft_radius=0.8, head_radius=2.2, head_length=6.0)
        S["wind"] = sc.add_arrows("/environment/wind", np.zeros((1, 2, 3)), GREY,
                                  shaft_radius=1.5, head_radius=4.0, head_length=10.0)
        S["current"] = sc.add_arrows("/environment/current", np.zeros((1, 2, 3)), CYAN,
                                     shaft_radius=1.5, head_radius=4.0, head_length=10.0)
        S["trail"] = sc.add_line_segments("/trail", np.zeros((1, 2, 3)), (250, 210, 60),
                                          thickness=2.0, thickness_units="screen")
        S["label"] = sc.add_label("/hud/label", "", font_screen_scale=0.9,
                                  anchor="bottom-center")
        self._env_arrows()

    def _env_arrows(self) -> None:
        """Arrow shapes (relative to the ship) from the running wind and current."""
        S, cfg = self._scene, self._cfg
        if not S:
            return
        w, c = cfg.wind, cfg.current
        go = w.direction + math.pi   # where the air goes
        u = np.array([math.cos(go), math.sin(go), 0.0])
        ln = 4.0 * w.speed
        z = np.array([0.0, 0.0, -30.0])
        S["wind"].points = np.array([[z - u * (140 + ln), z - u * 140]])
        S["wind"].visible = bool(w.enabled and w.speed > 0)
        v = np.array([math.cos(c.direction), math.sin(c.direction), 0.0])
        ln = 60.0 * c.speed
        z = np.array([0.0, 0.0, -1.0])
        S["current"].points = np.array([[z - v * (120 + ln), z - v * 120]])
        S["current"].visible = bool(c.enabled and c.speed > 0)

    def _publish(self, force: bool = False) -> None:
        """Send one frame: everything that changed, in one batch (``server.atomic``)."""
        if self._server is None or not (force or self._dirty):
            return
        self._dirty = False
        s, S = self._sim, self._scene
        eta = s.row("eta") if s.k > 0 else np.array(self._cfg.eta0)
        if s.k > 0:
            eta_d = s.row("eta_d")
        else:   # y_d(0) of eq. 34
            r = self._cfg.reference
            eta_d = np.array([r.center_n, r.center_e + r.radius, r.heading])
        S1 = s.row("S1")
        tau, tau_cmd, w_env = s.row("tau"), s.row("tau_cmd"), s.row("w_env")
        pos = np.array([eta[0], eta[1], 0.0])
        slow = force or self._frames % SLOW_EVERY == 0
        with self._server.atomic():
            S["vessel"].position = pos
            S["vessel"].wxyz = _wxyz(eta[2])
            S["desired"].position = (eta_d[0], eta_d[1], 0.0)
            S["desired"].wxyz = _wxyz(eta_d[2])
            S["tau"].points = self._body_arrows(tau, -9.0)
            colors = self._sat_colors(tau, tau_cmd)
            if not np.array_equal(colors, S["tau"].colors):
                S["tau"].colors = colors
            S["w_env"].points = self._body_arrows(w_env, -7.0)
            S["wind"].position = pos
            S["current"].position = pos
            S["label"].position = pos + [0.0, 0.0, -45.0]
            if slow:   # text layout is the costly part of a label: ~10 Hz is plenty
                S["label"].text = (f"t = {s.t:.1f} s   |S1| = {np.hypot(S1[0], S1[1]):.2e} m, "
                                   f"{abs(S1[2]):.1e} rad")
            if "t" in self._gui:
                self._set_quiet("t", round(s.t, 3))
            if self._trail_dirty and (force or self._frames % TRAIL_EVERY == 0):
                self._trail_dirty = False
                if len(self._trail) >= 2:
                    p = np.array(self._trail)
                    S["trail"].points = np.stack([p[:-1], p[1:]], axis=1)
                    S["trail"].visible = True
                else:
                    S["trail"].visible = False
            if self._follow:
                self._follow_cameras(pos)
            if slow and self._gui:
                self._update_charts()
                self._update_readouts(S1, tau, tau_cmd)
        self._last_ship = pos
        self._frames += 1

    def _body_arrows(self, f: np.ndarray, z: float) -> np.ndarray:
        """(3, 2, 3) arrows in the hull frame for [X, Y, N]: X+Y amidships, N as a couple."""
        L = self._cfg.vessel.length
        out = np.zeros((3, 2, 3))
        out[:, :, 2] = z
        fxy = np.array([f[0], f[1]])
        mag = float(np.hypot(*fxy))
        if mag > 0:
            out[0, 1, :2] = fxy / mag * force_arrow_length(mag)
        arm = 0.9 * L
        fc = f[2] / arm
        ln = float(force_arrow_length(fc)) * (1.0 if fc >= 0 else -1.0)
        out[1, :, 0] = arm / 2
        out[1, 1, 1] = ln
        out[2, :, 0] = -arm / 2
        out[2, 1, 1] = -ln
        return out

    def _sat_colors(self, tau: np.ndarray, tau_cmd: np.ndarray) -> np.ndarray:
        flags = self._sat_flags(tau, tau_cmd)
        dark = (120, 0, 0)
        xy = dark if flags[0] or flags[1] else RED
        n = dark if flags[2] else RED
        return np.array([xy, n, n])

    def _sat_flags(self, tau: np.ndarray, tau_cmd: np.ndarray) -> list[str]:
        """Per axis: '' (inside the limits), 'max' or 'min' (clipped), from τ applied vs ν̂."""
        if not self._cfg.saturation.enabled:
            return ["", "", ""]
        out = []
        for i in range(3):
            if abs(tau[i] - tau_cmd[i]) <= 1e-9 * max(1.0, abs(tau_cmd[i])):
                out.append("")
            else:
                out.append("max" if tau_cmd[i] > tau[i] else "min")
        return out

    def _follow_cameras(self, pos: np.ndarray) -> None:
        """Keep every client's camera looking at the ship, with the client's own orbit offset.

        Absolute, not incremental: a client's camera report that arrives late (a slow page)
        changes the offset read here, never where the camera looks, so nobody falls behind.
        """
        for client in list(self._server.get_clients().values()):
            try:
                cam = client.camera
                if np.allclose(cam.look_at, pos, atol=1e-3):
                    continue
                # the position setter moves look_at along, so look_at ends exactly at pos
                cam.position = pos + (cam.position - cam.look_at)
            except (AssertionError, ValueError, KeyError, RuntimeError):
                continue   # camera not reported yet, or the client just left

    def _centre_cameras(self) -> None:
        pos = self._last_ship
        for client in list(self._server.get_clients().values()):
            try:
                client.camera.position = pos + [-260.0, -200.0, -180.0]
                client.camera.look_at = pos
            except (AssertionError, ValueError, KeyError, RuntimeError):
                continue

    # ----------------------------------------------------------------- GUI
    def _set_quiet(self, key: str, value: Any) -> None:
        """Set a widget's value without running its callback (programmatic sync)."""
        h = self._gui.get(key)
        if h is None:
            return
        self._quiet.on = True
        try:
            h.value = value
        finally:
            self._quiet.on = False

    def _on(self, handle: Any, fn: Callable[[Any], None]) -> None:
        """``handle.on_update`` that ignores programmatic syncs and runs on the frame thread."""
        def cb(_event: Any) -> None:
            if getattr(self._quiet, "on", False):
                return
            value = handle.value
            self._post(lambda: fn(value))
        handle.on_update(cb)

    def _build_gui(self) -> None:
        import viser.uplot as up

        gui, G, cfg = self._server.gui, self._gui, self._user_cfg
        # Only static widgets above the readouts: text that reflows while running would move
        # the buttons under the user's pointer.
        with gui.add_folder("Run"):
            G["play"] = gui.add_button("Play", color="green")
            G["pause"] = gui.add_button("Pause")
            G["step"] = gui.add_button("Step")
            G["reset"] = gui.add_button("Reset", color="red")
            G["play"].on_click(lambda _e: self._post(self._cmd_play))
            G["pause"].on_click(lambda _e: self._post(self._cmd_pause))
            G["step"].on_click(lambda _e: self._post(lambda: self._cmd_step(None)))
            G["reset"].on_click(lambda _e: self._post(self._cmd_reset))
            G["t"] = gui.add_number("t (s)", 0.0, min=0.0, max=1e9, step=0.001, disabled=True,
                                    hint="simulated time of the state shown")
            G["speed"] = gui.add_slider("Speed (×)", min=SPEED_MIN, max=SPEED_MAX, step=0.1,
                                        initial_value=self._speed,
                                        marks=((1.0, "1"), (100.0, "100"), (200.0, "200"),
                                               (500.0, "500")),
                                        hint="simulated seconds per wall-clock second")
            self._on(G["speed"], self._cmd_speed)
            G["step_n"] = gui.add_number("Step (periods)", 1, min=1, max=100000, step=1,
                                         hint="control periods advanced by Step")
            G["scenario"] = gui.add_dropdown("Scenario", tuple(config.SCENARIOS),
                                             initial_value=self._cfg.scenario
                                             if self._cfg.scenario in config.SCENARIOS
                                             else None, hint="switching resets the run")
            self._on(G["scenario"], self._cmd_scenario)
            G["scenario_help"] = gui.add_markdown("")
            G["controller"] = gui.add_dropdown("Controller", ("ftsmc", "dobsmc"),
                                               initial_value=self._cfg.controller,
                                               hint="switching resets the run")
            self._on(G["controller"], self._cmd_controller)
            opts = ("auto",) + tuple(H_CHOICES)
            init = "auto"
            if self._h_fixed is not None:
                init = next((k for k, v in H_CHOICES.items()
                             if abs(v - self._h_fixed) < 1e-12), "auto")
            G["h"] = gui.add_dropdown("Control period h", opts, initial_value=init,
                                      hint="applies on Reset; auto: 1 ms ≤ 40×, 5 ms ≤ 100×, "
                                           "10 ms above")
            self._on(G["h"], lambda _v: self._h_changed())
            G["follow"] = gui.add_checkbox("Camera follows ship", self._follow)
            self._on(G["follow"], self._cmd_follow)
        with gui.add_folder("Readouts"):
            G["status"] = gui.add_markdown("")
            G["readouts"] = gui.add_markdown("")
        with gui.add_folder("Environment"):
            w, c = cfg.wind, cfg.current
            G["wind.enabled"] = gui.add_checkbox("Wind", w.enabled)
            G["wind.gusts"] = gui.add_checkbox("Gusts", w.gusts)
            G["wind.speed"] = gui.add_number("Wind speed (m/s)", w.speed, min=0.0, max=100.0,
                                             step=0.1)
            G["wind.direction"] = gui.add_number("Wind from (deg)", _deg(w.direction), min=0.0,
                                                 max=360.0, step=1.0,
                                                 hint="where the wind comes from, clockwise "
                                                      "from north")
            G["current.enabled"] = gui.add_checkbox("Current", c.enabled)
            G["current.speed"] = gui.add_number("Current speed (m/s)", c.speed, min=0.0,
                                                max=20.0, step=0.01)
            G["current.direction"] = gui.add_number("Current to (deg)", _deg(c.direction),
                                                    min=0.0, max=360.0, step=1.0,
                                                    hint="where the water goes, clockwise "
                                                         "from north")
        with gui.add_folder("Saturation"):
            sat = cfg.saturation
            G["saturation.enabled"] = gui.add_checkbox("Saturation (eq. 38)", sat.enabled)
            for i, (ax, unit, scale) in enumerate(_SAT_AXES):
                G[f"saturation.tau_max.{i}"] = gui.add_number(
                    f"τ_max {ax} ({unit})", sat.tau_max[i] / scale, min=1e-3, max=1e6,
                    step=0.01)
            for i, (ax, unit, scale) in enumerate(_SAT_AXES):
                G[f"saturation.tau_min.{i}"] = gui.add_number(
                    f"τ_min {ax} ({unit})", sat.tau_min[i] / scale, min=-1e6, max=-1e-3,
                    step=0.01)
        for key in ("wind.enabled", "wind.gusts", "wind.speed", "wind.direction",
                    "current.enabled", "current.speed", "current.direction",
                    "saturation.enabled") + tuple(f"saturation.tau_{m}.{i}"
                                                  for m in ("max", "min") for i in range(3)):
            self._on(G[key], lambda v, key=key: self._option_from_gui(key, v))
        G["gains_folder"] = gui.add_folder("Gains", expand_by_default=False)
        with G["gains_folder"]:
            G["gains_note"] = gui.add_markdown("")
            G["apply_gains"] = gui.add_button("Apply gains (resets)")
            G["apply_gains"].on_click(lambda _e: self._post(self._cmd_reset))
        self._rebuild_gains()
        with gui.add_folder("Charts"):
            G["window"] = gui.add_number("Window (s)", self._chart_window, min=1.0, max=3600.0,
                                         step=1.0, hint="simulated seconds shown")
            self._on(G["window"], self._cmd_window)
            x = np.zeros(1)
            sx: up.Series = {"label": "t (s)"}

            def series(labels: tuple[str, ...], extra: int = 0) -> tuple:
                out = [sx] + [{"label": lab, "stroke": col, "width": 1.5}
                              for lab, col in zip(labels, SERIES_COLORS)]
                out += [{"label": "limit", "stroke": "#888", "dash": (4.0, 4.0), "width": 1.0}
                        for _ in range(extra)]
                return tuple(out)

            lin: dict[str, up.Scale] = {"x": {"time": False}}
            G["chart_S1"] = gui.add_uplot(
                (x,) + (x,) * 3, series(("n (m)", "e (m)", "ψ (rad)")),
                title=_CHART_TITLES["chart_S1"], height=170, scales=lin)
            G["chart_Dt"] = gui.add_uplot(
                (x,) + (x,) * 3, series(("n (m/s²)", "e (m/s²)", "ψ (rad/s²)")),
                title=_CHART_TITLES["chart_Dt"], height=170, scales=lin)
            G["chart_S2"] = gui.add_uplot(
                (x,) + (x,) * 3, series(("n (m/s)", "e (m/s)", "ψ (rad/s)")),
                title=_CHART_TITLES["chart_S2"], height=170, scales=lin)
            G["chart_tau"] = gui.add_uplot(
                (x,) + (x,) * 5, series(("X", "Y", "N"), extra=2),
                title="τ applied / limit (asinh scale; ±1 = eq. 38)", height=170,
                scales={"x": {"time": False}, "y": {"distr": 4, "asinh": 1}})
        self._sync_gui_from_cfg()

    def _option_from_gui(self, key: str, value: Any) -> None:
        """A widget of the environment/saturation folders changed: convert units, apply."""
        parts = key.split(".")
        if parts[-1] == "direction":
            value = math.radians(float(value))
        if parts[0] == "saturation" and parts[-1].isdigit():
            name, i = ".".join(parts[:2]), int(parts[2])
            vals = list(getattr(self._user_cfg.saturation, parts[1]))
            vals[i] = float(value) * _SAT_AXES[i][2]
            self._cmd_option({name: vals})
            return
        self._cmd_option({key: value})

    def _cmd_follow(self, on: bool) -> None:
        self._follow = bool(on)
        if self._follow:
            self._centre_cameras()

    def _cmd_window(self, window: float) -> None:
        w = float(window)
        if not (1.0 <= w <= 3600.0):
            self._set_quiet("window", self._chart_window)
            return
        self._chart_window = w
        self._sample_every = max(1, int(round(w / CHART_POINTS / self._sim.h)))
        self._dirty = True

    def _h_changed(self) -> None:
        self._status_note()

    def _client_count_changed(self) -> None:
        self._status_note()

    def _rebuild_gains(self) -> None:
        """(Re)create the gain inputs of the selected controller inside the Gains folder."""
        if "gains_folder" not in self._gui:
            return
        gui = self._server.gui
        for h in self._gain_handles.values():
            h.remove()
        self._gain_handles.clear()
        gains = self._user_cfg.gains
        with self._gui["gains_folder"]:
            for name, kind, value in gain_fields(gains):
                label = GAIN_LABELS.get(name, name)
                if kind == "diag":
                    lo, hi = DIAG_RANGE
                    h = gui.add_vector3(label, value, min=(lo,) * 3, max=(hi,) * 3, step=0.01,
                                        hint="diagonal entries, > 0")
                elif kind == "int":
                    lo, hi = INT_RANGE
                    h = gui.add_number(label, value, min=lo, max=hi, step=2, hint="odd integer")
                elif kind == "float":
                    lo, hi = GAIN_RANGES.get(name, (0.0, 1e12))
                    h = gui.add_number(label, value, min=lo, max=hi, step=1e-6 if hi <= 1
                                       else 0.01)
                else:
                    h = gui.add_dropdown(label, CHOICES[name], initial_value=value)
                self._gain_handles[name] = h

                def cb(_e: Any, name: str = name, h: Any = h) -> None:
                    if getattr(self._quiet, "on", False):
                        return
                    v = h.value
                    v = tuple(float(x) for x in v) if isinstance(v, tuple) else v
                    self._post(lambda: self._cmd_gain(name, v))
                h.on_update(cb)
        self._gains_note()

    def _gains_note(self, extra: str = "") -> None:
        h = self._gui.get("gains_note")
        if h is None:
            return
        ctl = self._user_cfg.controller
        if self._pending:
            items = ", ".join(f"{k} = {_fmt_val(v)}" for k, v in self._pending.items())
            text = f"**{ctl}** gains — **pending until Reset:** {items}"
        else:
            text = f"**{ctl}** gains — as running"
        self._set_md("gains_note", text + (f"\n\n{extra}" if extra else ""))

    def _status_note(self, note: str = "") -> None:
        if note:
            self._note = note
        self._update_status()

    def _update_status(self) -> None:
        h = self._gui.get("status")
        if h is None:
            return
        if self._error is not None:
            state = f"<span style='color:#d33'>**stopped:** {self._error}</span>"
        else:
            state = "**paused**" if self._paused else "**running**"
        h_run = self._sim.h
        h_next = self._period()
        cost = sum(c for _, c in self._cost) / max(1, sum(n for n, _ in self._cost))
        reach = f": ≈ {h_run / cost:.0f}× max" if cost > 0 else ""
        # short lines: a wrapped line would change the height and shift the widgets below
        lines = [f"{state} · {self.n_clients} client(s)",
                 f"speed {self.achieved_speed:.1f}× (target {self._speed:g}×)",
                 f"h = {h_run * 1e3:g} ms{reach}",
                 f"MuJoCo step {self._cfg.plant.timestep * 1e3:g} ms"]
        if abs(h_next - h_run) > 1e-12:
            lines.append(f"h = {h_next * 1e3:g} ms **on Reset**")
        if self._note:
            lines.append(self._note)
        self._set_md("status", "  \n".join(lines))
        self._set_md("scenario_help", f"_{config.SCENARIO_HELP.get(self._cfg.scenario, '')}_")

    def _set_md(self, key: str, text: str) -> None:
        """Set a markdown widget's text, sending nothing when it is unchanged."""
        h = self._gui.get(key)
        if h is not None and h.content != text:
            h.content = text

    def _sync_gui_from_cfg(self) -> None:
        """Widgets ← the running configuration (after a reset, switch or refused value)."""
        if not self._gui:
            return
        cfg = self._user_cfg
        vals: dict[str, Any] = {
            "wind.enabled": cfg.wind.enabled, "wind.gusts": cfg.wind.gusts,
            "wind.speed": cfg.wind.speed, "wind.direction": _deg(cfg.wind.direction),
            "current.enabled": cfg.current.enabled, "current.speed": cfg.current.speed,
            "current.direction": _deg(cfg.current.direction),
            "saturation.enabled": cfg.saturation.enabled,
            "controller": cfg.controller, "speed": self._speed,
        }
        if cfg.scenario in config.SCENARIOS:
            vals["scenario"] = cfg.scenario
        for i, (_, _, scale) in enumerate(_SAT_AXES):
            vals[f"saturation.tau_max.{i}"] = cfg.saturation.tau_max[i] / scale
            vals[f"saturation.tau_min.{i}"] = cfg.saturation.tau_min[i] / scale
        for k, v in vals.items():
            self._set_quiet(k, v)
        for name, h in self._gain_handles.items():
            if not hasattr(cfg.gains, name):
                continue
            v = self._pending.get(name, getattr(cfg.gains, name))
            self._quiet.on = True
            try:
                h.value = v
            finally:
                self._quiet.on = False
        self._env_arrows()
        self._gains_note()
        self._update_status()

    def _update_charts(self) -> None:
        if not self._samples:
            return
        a = np.array(self._samples)
        a = a[a[:, 0] >= a[-1, 0] - self._chart_window]
        t = a[:, 0]
        G = self._gui
        # uPlot's tick labels cannot be formatted from Python (they need JS callbacks) and
        # print 1e-7 as "0": plot log10|S1|, and scale the others by a power of 1000.
        s1 = np.log10(np.maximum(np.abs(_cols(a, "S1")), 1e-15))
        G["chart_S1"].data = (t,) + tuple(s1[:, i] for i in range(3))
        for key, v in (("chart_Dt", _cols(a, "D_hat") - _cols(a, "D_true")),
                       ("chart_S2", _cols(a, "S2"))):
            k, suffix = _eng_scale(v)
            title = _CHART_TITLES[key] + suffix
            if G[key].title != title:
                G[key].title = title
            G[key].data = (t,) + tuple(k * v[:, i] for i in range(3))
        sat = self._cfg.saturation
        hi, lo = np.array(sat.tau_max), -np.array(sat.tau_min)
        tau = _cols(a, "tau")
        norm = np.where(tau >= 0, tau / hi, tau / lo)
        one = np.ones_like(t)
        G["chart_tau"].data = (t,) + tuple(norm[:, i] for i in range(3)) + (one, -one)

    def _update_readouts(self, S1: np.ndarray, tau: np.ndarray, tau_cmd: np.ndarray) -> None:
        flags = self._sat_flags(tau, tau_cmd)
        sat_on = self._cfg.saturation.enabled
        flag_txt = [("**" + f + "**") if f else ("—" if sat_on else "off") for f in flags]
        # short cells and labels: a wrapped cell would change the table's height
        self._set_md("readouts", "\n".join([
            "| | n / X | e / Y | ψ / N |",
            "|---|---:|---:|---:|",
            f"| S1 | {S1[0]:.2e} | {S1[1]:.2e} | {S1[2]:.2e} |",
            f"| τ | {tau[0] / 1e6:.4g} | {tau[1] / 1e6:.4g} | {tau[2] / 1e9:.4g} |",
            f"| ν̂ | {tau_cmd[0] / 1e6:.4g} | {tau_cmd[1] / 1e6:.4g} | {tau_cmd[2] / 1e9:.4g} |",
            f"| sat. | {flag_txt[0]} | {flag_txt[1]} | {flag_txt[2]} |",
            "",
            "S1: m, m, rad; τ applied, ν̂ commanded: MN, MN, GN·m",
        ]))
        self._update_status()


_SAT_AXES = (("X", "MN", 1e6), ("Y", "MN", 1e6), ("N", "GN·m", 1e9))
_CHART_TITLES = {"chart_S1": "tracking error: log10 |S1|",
                 "chart_Dt": "observer error D̃ = D̂ − D", "chart_S2": "sliding surface S2"}


def _eng_scale(v: np.ndarray) -> tuple[float, str]:
    """(factor, title suffix) bringing max |v| into [1, 1000): 10^−3j and " (×1e3j)"."""
    m = float(np.max(np.abs(v))) if v.size else 0.0
    if not (m > 0.0 and math.isfinite(m)):
        return 1.0, ""
    e = 3 * math.floor(math.log10(m) / 3)
    return (1.0, "") if e == 0 else (10.0 ** -e, f" (×1e{e})")


def _deg(rad: float) -> float:
    return round(math.degrees(rad) % 360.0, 6)


def _fmt_val(v: Any) -> str:
    if isinstance(v, tuple):
        return "(" + ", ".join(f"{x:g}" for x in v) + ")"
    return f"{v:g}" if isinstance(v, float) else str(v)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


# ------------------------------------------------------------------ command line
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m ftsmc_mj.viewer",
        description="Live 3-D view of the vessel and its controller in the browser (viser).")
    p.add_argument("--scenario", default="paper-4.2", choices=tuple(config.SCENARIOS),
                   help="; ".join(f"{k}: {v}" for k, v in config.SCENARIO_HELP.items()))
    p.add_argument("--controller", default=None, choices=("ftsmc", "dobsmc"),
                   help="default: the scenario's (ftsmc)")
    p.add_argument("--host", default=DEFAULT_HOST,
                   help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help="TCP port (0: any free one)")
    p.add_argument("--speed", type=float, default=DEFAULT_SPEED,
                   help=f"simulated seconds per wall second, {SPEED_MIN:g}–{SPEED_MAX:g} "
                        "(h = 1 ms up to 40×, 5 ms up to 100×, 10 ms above)")
    p.add_argument("--rrd", type=Path, default=None, help="record the session to this rerun file")
    p.add_argument("--follow", action="store_true", help="cameras follow the ship")
    p.add_argument("--paused", action="store_true", help="start paused")
    p.add_argument("--fps", type=float, default=FRAME_RATE,
                   help=f"scene updates per second sent to the browsers (default {FRAME_RATE:g})")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field (dotted path, TOML value), repeatable")
    return p


def main(argv: list[str] | None = None) -> int:
    """``python -m ftsmc_mj.viewer``: serve until Ctrl-C; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        over: dict[str, Any] = {}
        if args.controller:
            over["controller"] = args.controller
        for item in args.set:
            if "=" not in item:
                raise ConfigError("--set", "must be KEY=VALUE", item)
            k, v = item.split("=", 1)
            over[k.strip()] = config.parse_value(v.strip())
        fixed_h = over.get("control_period")
        cfg = config.scenario(args.scenario, **over)
        viewer = Viewer(cfg, host=args.host, port=args.port, speed=args.speed, rrd=args.rrd,
                        follow=args.follow, paused=args.paused, frame_rate=args.fps,
                        control_period=cfg.control_period if fixed_h is not None else None)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    done = threading.Event()

    def on_signal(_sig: int, _frame: object) -> None:
        done.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        viewer.start()
        print(f"ftsmc_mj viewer: {viewer.url}  (h = {viewer.control_period * 1e3:g} ms, "
              f"speed {viewer.speed:g}×; Ctrl-C to stop)", flush=True)
        while not done.wait(0.5):
            pass
    finally:
        viewer.stop()
        for s, h in old.items():
            signal.signal(s, h)
    if args.rrd is not None:
        print(f"recorded {args.rrd}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
