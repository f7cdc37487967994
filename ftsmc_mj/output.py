"""Files a run writes (``--out DIR``), atomically.

All files are first written into a staging folder inside DIR, then moved into place one by
one with ``os.replace`` while SIGINT/SIGTERM are held back, so an interrupted run leaves
either the previous files or the complete new set, each readable.

* ``results.npz`` — every array of ``sim.Result`` under its public name, plus ``t``;
* ``metrics.json`` — ``metrics.compute``, t1/t2, status, versions of ftsmc_mj and MuJoCo, seed;
* ``config.toml`` — the full resolved ``Config`` (``run --config`` reproduces the run);
* ``run.rrd`` — ``recording.write_rrd``;
* ``figures/*.png`` — ``figures.run_figures``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path

import mujoco
import numpy as np

from . import figures, recording
from .config import save_toml
from .metrics import compute
from .validation import ConfigError


def version() -> str:
    try:
        return metadata.version("ftsmc-mj")
    except metadata.PackageNotFoundError:  # running from a checkout without install
        return "0.1.0+src"


def prepare_out(path: Path | str) -> Path:
    """Create DIR if needed and prove it writable, before anything runs."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=p, prefix=".probe-"):
            pass
    except OSError as exc:
        raise ConfigError("--out", f"cannot write to {p}: {exc.strerror or exc}") from None
    return p


@contextlib.contextmanager
def held_signals() -> Iterator[None]:
    """Defer SIGINT and SIGTERM until the block ends (then re-raise the first one)."""
    got: list[int] = []
    old = {}

    def handler(signum, frame):
        got.append(signum)

    for s in (signal.SIGINT, signal.SIGTERM):
        try:
            old[s] = signal.signal(s, handler)
        except ValueError:  # not in the main thread
            pass
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if got:
            raise KeyboardInterrupt


def json_safe(x):
    """NaN and ±inf become null (JSON has no such numbers; ``allow_nan`` output is not JSON)."""
    if isinstance(x, float):
        return x if np.isfinite(x) else None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, np.generic):
        return json_safe(x.item())
    return x


def dumps(doc) -> str:
    """Strict JSON (NaN → null), indented."""
    return json.dumps(json_safe(doc), indent=2, allow_nan=False) + "\n"


def save_npz(result, path: Path) -> None:
    with open(path, "wb") as fh:
        np.savez(fh, **{k: np.ascontiguousarray(v) for k, v in result.arrays().items()})


def metrics_doc(result, extra: dict | None = None) -> dict:
    doc = compute(result)
    doc.update({"status": int(result.status), "message": result.message,
                "scenario": result.config.scenario, "controller": result.controller,
                "seed": result.config.seed, "duration_requested": result.config.duration,
                "wall_time_s": result.wall_time,
                "versions": {"ftsmc_mj": version(), "mujoco": mujoco.__version__}})
    if extra:
        doc.update(extra)
    return doc


@contextlib.contextmanager
def staged(out: Path | str) -> Iterator[tuple[Path, list[Path]]]:
    """Write into a staging folder inside ``out``; on success ``publish`` it into ``out``.

    Yields ``(stage, stale)``: append to ``stale`` files of an earlier run that this one does
    not replace. The staging folder is removed whatever happens.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".staging-", dir=out))
    stale: list[Path] = []
    try:
        yield stage, stale
        publish(stage, out, stale)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def write_run(out: Path | str, result, *, rrd: bool = True, figs: bool = True,
              extra: dict | None = None) -> None:
    """Write the run's files into ``out`` atomically."""
    out = Path(out)
    with staged(out) as (stage, stale):
        save_npz(result, stage / "results.npz")
        (stage / "metrics.json").write_text(dumps(metrics_doc(result, extra)))
        save_toml(result.config, stage / "config.toml")
        draw = figs and len(result.t) > 1
        # Figures are drawn by two processes (a fork drawing every other one, made before any
        # other thread exists) while rerun encodes the recording in its own threads.
        child = _fork_figures(result, stage / "figures") if draw else None
        writer = None
        if rrd:
            writer = threading.Thread(target=recording.write_rrd,
                                      args=(result, stage / "run.rrd"))
            writer.start()
        try:
            if draw:
                figures.run_figures(result, stage / "figures",
                                    part=(0, 2) if child else None)
        finally:
            if writer is not None:
                writer.join()
            if child and os.waitpid(child, 0)[1] != 0:
                figures.run_figures(result, stage / "figures", part=(1, 2))  # child failed
        if not rrd:
            stale.append(out / "run.rrd")
        if not draw:
            stale += sorted((out / "figures").glob("*.png"))


def _fork_figures(result, folder: Path) -> int | None:
    """Fork a child that draws the odd-numbered figures; its pid, or None (no fork here)."""
    if not hasattr(os, "fork") or threading.active_count() > 1:
        return None
    folder.mkdir(parents=True, exist_ok=True)
    pid = os.fork()
    if pid == 0:  # pragma: no cover - runs in the child
        code = 1
        try:
            figures.run_figures(result, folder, part=(1, 2))
            code = 0
        finally:
            os._exit(code)
    return pid


def publish(stage: Path, out: Path, stale: list[Path] = ()) -> list[Path]:
    """Move every file of ``stage`` into ``out`` (same relative path), and remove ``stale``
    files of an earlier run that this one does not replace, signals held: the folder then
    describes one run only."""
    done = []
    with held_signals():
        for p in stale:
            p.unlink(missing_ok=True)
        for src in sorted(stage.rglob("*")):
            if src.is_dir():
                continue
            dst = out / src.relative_to(stage)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)
            done.append(dst)
    return done
