"""The viewer without a browser: stepping, pausing, resets, switches, pending gains, live
environment changes, failures, the rerun file, the command line, and a clean shutdown."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from ftsmc_mj import config, viewer
from ftsmc_mj.validation import ConfigError

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def v():
    """A started viewer without its frame thread (tests drive it with ``step_frame``)."""
    vw = viewer.Viewer(config.scenario("paper-4.2"), port=0, speed=20.0)
    vw.start(background=False)
    yield vw
    vw.stop()


def test_default_host_is_loopback():
    vw = viewer.Viewer(port=0)
    assert vw.host == "127.0.0.1"
    assert viewer.build_parser().parse_args([]).host == "127.0.0.1"
    assert viewer._is_loopback("127.0.0.1") and viewer._is_loopback("::1")
    assert not viewer._is_loopback("0.0.0.0")


def test_port_zero_picks_a_free_port(v):
    assert v.port > 0
    assert v.url == f"http://127.0.0.1:{v.port}"
    assert v.server.get_host() == "127.0.0.1"


def test_step_frame_advances_by_speed_over_frame_rate(v):
    f0 = v.frames_sent
    v.step_frame()
    assert v.sim_time == pytest.approx(20.0 / viewer.FRAME_RATE, abs=v.control_period)
    v.step_frame(sim_seconds=1.0)
    assert v.sim_time == pytest.approx(20.0 / viewer.FRAME_RATE + 1.0, abs=2 * v.control_period)
    assert v.frames_sent == f0 + 2
    # the scene follows the simulation (NED position at z = 0, heading about +z down)
    eta = v._sim.row("eta")
    assert np.allclose(v._scene["vessel"].position, [eta[0], eta[1], 0.0])
    assert np.allclose(v._scene["vessel"].wxyz, [math.cos(eta[2] / 2), 0, 0,
                                                 math.sin(eta[2] / 2)])
    assert v._gui["t"].value == pytest.approx(v.sim_time, abs=1e-3)


def test_viewer_does_not_perturb_the_simulation(v):
    """Stepped in sample-aligned chunks by the viewer, the run is bit-identical to a script's."""
    from ftsmc_mj import sim

    for _ in range(12):
        v.step_frame()
    ref = sim.Simulation(viewer.with_period(config.scenario("paper-4.2"), v.control_period))
    ref.advance(v._sim.k)
    for name in ("eta", "nu", "S1", "S2", "D_hat", "tau"):
        assert np.array_equal(v._sim.row(name), ref.row(name)), name
    assert len(v._samples) > 0
    assert v._samples[-1][0] <= v.sim_time


def test_pause_stops_time_and_step_advances_one_period(v):
    v.step_frame()
    v.pause()
    assert v.paused
    t = v.sim_time
    for _ in range(3):
        v.step_frame()
    assert v.sim_time == t
    v.step(1)
    assert v.sim_time == pytest.approx(t + v.control_period)
    assert v.paused
    v.play()
    v.step_frame()
    assert v.sim_time > t + v.control_period


def test_reset_returns_to_zero(v):
    v.step_frame(sim_seconds=2.0)
    assert v.sim_time > 1.9
    v.reset()
    assert v.sim_time == 0.0
    assert not v._samples and not v._trail


def test_scenario_switch_resets_and_updates_the_gui(v):
    v.step_frame(sim_seconds=1.0)
    v.set_scenario("calm")
    assert v.sim_time == 0.0
    assert v.scenario == "calm"
    assert not v.cfg.wind.enabled and not v.cfg.saturation.enabled
    assert v._gui["scenario"].value == "calm"
    assert v._gui["wind.enabled"].value is False
    v.step_frame()
    assert v.sim_time > 0.0


def test_controller_switch_resets_and_rebuilds_gains(v):
    v.step_frame(sim_seconds=1.0)
    v.set_controller("dobsmc")
    assert v.sim_time == 0.0 and v.controller == "dobsmc"
    assert set(v._gain_handles) == {"lam", "L", "k", "eta", "boundary_layer"}
    v.step_frame()
    assert v.error is None


def test_gains_are_pending_until_reset(v):
    v.step_frame(sim_seconds=1.0)
    v.set_gain("delta", (50.0, 50.0, 50.0))
    assert v.pending_gains == {"delta": (50.0, 50.0, 50.0)}
    assert v.cfg.gains.delta == (60.0, 60.0, 60.0)   # the running run is untouched
    assert "pending until Reset" in v._gui["gains_note"].content
    assert v.sim_time > 0.0
    with pytest.raises(ConfigError):
        v.set_gain("p", 4)                             # p, q must be odd: refused, not staged
    assert "p" not in v.pending_gains
    assert v._gain_handles["p"].value == 5 and "not staged" in v._gui["gains_note"].content
    v.reset()
    assert v.cfg.gains.delta == (50.0, 50.0, 50.0) and not v.pending_gains
    assert "as running" in v._gui["gains_note"].content


def test_environment_change_applies_at_once_and_continues_the_state(v):
    v.step_frame(sim_seconds=1.0)
    t, eta = v.sim_time, v._sim.row("eta")
    v.set_option("wind.speed", 25.0)
    v.set_option("saturation.enabled", False)
    assert v.cfg.wind.speed == 25.0 and not v.cfg.saturation.enabled
    assert v.sim_time == t and np.array_equal(v._sim.row("eta"), eta)
    assert v._gui["wind.speed"].value == 25.0
    with pytest.raises(ConfigError):
        v.set_option("wind.speed", -1.0)
    assert v.cfg.wind.speed == 25.0
    v.step_frame()
    assert v.sim_time > t


def test_gui_inputs_have_limits(v):
    for key in ("wind.speed", "wind.direction", "current.speed", "current.direction",
                "saturation.tau_max.0", "saturation.tau_min.2", "step_n", "window"):
        h = v._gui[key]
        assert h.min is not None and h.max is not None, key
    assert v._gui["speed"].max >= 200.0
    for name, h in v._gain_handles.items():
        assert h.__class__.__name__.endswith("DropdownHandle") or h.min is not None, name


def test_control_period_follows_speed_on_reset(v):
    assert v.control_period == 0.001
    v.set_speed(80.0)
    assert v.control_period == 0.001                      # pending until reset
    v.reset()
    assert v.control_period == 0.005 and v.cfg.plant.timestep == 0.005
    assert [viewer.control_period_for(s) for s in (1, 40, 41, 100, 101, 500)] == [
        0.001, 0.001, 0.005, 0.005, 0.01, 0.01]
    with pytest.raises(ConfigError):
        v.set_speed(1e4)


def test_simulation_error_pauses_and_is_shown(v):
    v.set_scenario("paper-4.1")
    v.set_gain("delta", (1e12, 1e12, 1e12))            # commands beyond the plant's range
    v.reset()
    v.step_frame()
    assert v.error is not None and "control range" in v.error
    assert v.paused
    assert "stopped" in v._gui["status"].content
    v.play()                                            # refused until reset
    assert v.paused
    v.set_gain("delta", (60.0, 60.0, 60.0))
    v.reset()
    v.play()
    v.step_frame()
    assert v.error is None and v.sim_time > 0.0


def test_background_thread_runs_pauses_and_stops():
    vw = viewer.Viewer(config.scenario("calm"), port=0, speed=20.0)
    vw.start()
    try:
        assert vw.running
        time.sleep(0.6)
        t1 = vw.sim_time
        assert t1 >= 0.5 * 20.0 * 0.5, t1
        vw.pause()
        t2 = vw.sim_time
        time.sleep(0.2)
        assert vw.sim_time == t2
        vw.reset()
        assert vw.sim_time == 0.0
        vw.play()
        time.sleep(0.2)
        assert vw.sim_time > 0.0 and vw.frames_sent > 10
    finally:
        thread = vw._thread
        vw.stop()
    assert not vw.running and thread is not None and not thread.is_alive()
    assert vw.server is None
    vw.stop()                                            # idempotent


def test_hull_mesh_is_closed_true_scale_and_outward():
    verts, faces = viewer.hull_mesh(185.0, 39.2)
    ext = verts.max(axis=0) - verts.min(axis=0)
    assert ext[0] == pytest.approx(185.0) and ext[1] == pytest.approx(39.2, rel=1e-6)
    assert verts[:, 0].argmax() in np.flatnonzero(np.abs(verts[:, 1]) < 1e-9)  # pointed bow
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)                            # closed surface
    a, b, c = (verts[faces[:, i]].astype(float) for i in range(3))
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
    assert vol > 0.0                                      # wound outwards


def test_rrd_recording(tmp_path):
    from rerun.chunk import RrdReader

    path = tmp_path / "session.rrd"
    vw = viewer.Viewer(config.scenario("calm"), port=0, speed=20.0, rrd=path)
    vw.start(background=False)
    for _ in range(15):
        vw.step_frame()
    vw.reset()
    vw.step_frame(sim_seconds=1.0)
    vw.stop()
    assert path.stat().st_size > 0
    times: dict[str, list[float]] = {}
    for ch in RrdReader(str(path)).stream():
        rb = ch.to_record_batch()
        if "sim_time" in rb.schema.names and "S1" in ch.entity_path:
            times.setdefault(ch.entity_path, []).extend(
                rb.column("sim_time").cast("int64").to_pylist())
    assert set(times) == {"/run0/surface/S1", "/run1/surface/S1"}
    t0 = np.sort(np.array(times["/run0/surface/S1"])) * 1e-9
    assert len(t0) >= 15 and t0[-1] == pytest.approx(10.0, abs=0.1)


def test_non_loopback_host_warns(monkeypatch, capsys):
    monkeypatch.setattr(viewer, "_is_loopback", lambda host: False)
    vw = viewer.Viewer(port=0)
    vw.start(background=False)
    vw.stop()
    assert "warning: listening on 127.0.0.1" in capsys.readouterr().err


def test_command_line_serves_until_interrupted():
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "ftsmc_mj.viewer", "--port", "0",
                             "--scenario", "calm", "--speed", "5"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 30.0
        while not any("ftsmc_mj viewer: http://127.0.0.1:" in x for x in lines):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, lines
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=15) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(timeout=5)


def test_command_line_rejects_bad_values(capsys):
    assert viewer.main(["--speed", "0", "--port", "0"]) == 2
    assert "speed" in capsys.readouterr().err
    assert viewer.main(["--set", "wind.speed=-3", "--port", "0"]) == 2


def test_gui_has_no_way_to_name_a_file():
    """Nothing in the page can read or write a file: the GUI is made only of buttons,
    checkboxes, dropdowns, numbers, sliders, vectors, text display and charts (no text
    field, no upload button), and the only file the viewer writes is the --rrd path given on
    its command line (RerunRecorder.save)."""
    import ast

    tree = ast.parse((ROOT / "ftsmc_mj" / "viewer.py").read_text())
    adds, opens = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("add_"):
            owner = node.value
            if (isinstance(owner, ast.Attribute) and owner.attr == "gui") or \
                    (isinstance(owner, ast.Name) and owner.id == "gui"):
                adds.add(node.attr)
        if isinstance(node, ast.Call) and isinstance(node.func, (ast.Name, ast.Attribute)):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr
            on_os = isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and \
                f.value.id in ("os", "shutil")
            if name in ("open", "write_text", "write_bytes", "unlink", "rmtree", "save",
                        "read_text", "read_bytes") or on_os:
                opens.append(name)
    allowed = {"add_button", "add_checkbox", "add_dropdown", "add_folder", "add_markdown",
               "add_number", "add_slider", "add_uplot", "add_vector3"}
    assert adds and adds <= allowed, adds - allowed
    assert opens == ["save"], opens
