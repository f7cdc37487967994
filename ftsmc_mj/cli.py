"""Command line: ``python -m ftsmc_mj {run,compare,reproduce,sweep,scenarios}`` (also
``ftsmc_mj``).

Metrics (``metrics.json``, the summary line): settling time = first t after which the
tracking error stays within 0.01 m, 0.01 m, 0.001 rad; "after the transient" = the second
half of the run.

Exit codes: 0 success; 2 bad input (nothing run, nothing written); 3 the run went numerically
wrong (files hold the part simulated); 130 interrupted (files hold the part simulated).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path
from typing import Any

from . import config as cfgmod
from .validation import ConfigError

#: units of the scalar configuration fields, shown by ``--help``
UNITS = {
    "duration": "s", "control_period": "s", "seed": "", "record_every": "steps",
    "eta0": "m, m, rad (NED)", "eta_dot0": "m/s, m/s, rad/s (NED)",
    "reference.radius": "m", "reference.omega": "rad/s", "reference.heading": "rad",
    "reference.center_n": "m", "reference.center_e": "m",
    "vessel.mass": "kg", "vessel.length": "m", "vessel.beam": "m", "vessel.Iz_rb": "kg·m²",
    "vessel.M": "SI, body frame", "vessel.D": "SI, body frame",
    "wind.speed": "m/s", "wind.direction": "rad, from, NED", "wind.gust_sigma": "m/s",
    "wind.gust_time_constant": "s", "wind.area_front": "m²", "wind.area_lat": "m²",
    "wind.s_l": "m", "wind.rho_air": "kg/m³",
    "current.speed": "m/s", "current.direction": "rad, towards, NED",
    "saturation.tau_max": "N, N, N·m (body)", "saturation.tau_min": "N, N, N·m (body)",
    "plant.timestep": "s",
    "ftsmc.K": "1/s", "ftsmc.beta": "m/s² (rad/s²)", "ftsmc.eps": "(m/s)^(1-p/q)/s",
    "ftsmc.alpha1": "1/s", "ftsmc.beta1": "m^(1-p1/q1)/s", "ftsmc.delta": "1/s",
    "ftsmc.mu": "(m/s)^(1-p2/q2)/s", "ftsmc.s1_floor": "m (rad)",
    "ftsmc.boundary_layer": "m/s (rad/s)", "dobsmc.lam": "1/s", "dobsmc.L": "1/s",
    "dobsmc.k": "1/s", "dobsmc.eta": "m/s² (rad/s²)", "dobsmc.boundary_layer": "m/s (rad/s)",
}


def _flat(d: dict, prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for k, v in d.items():
        if isinstance(v, dict):
            out += _flat(v, f"{prefix}{k}.")
        else:
            out.append((f"{prefix}{k}", v))
    return out


def _fields_help() -> str:
    base = cfgmod.to_dict(cfgmod.scenario("paper-4.2"))
    lines = ["configuration fields for --set KEY=VALUE (defaults of paper-4.2; "
             "gains.X = the selected controller's gain X):"]
    for key, val in _flat(base):
        unit = UNITS.get(key, "")
        lines.append(f"  {key} = {json.dumps(val)}" + (f"  [{unit}]" if unit else ""))
    lines.append("scenarios: " + "; ".join(f"{k}: {v}" for k, v in cfgmod.SCENARIO_HELP.items()))
    return "\n".join(lines)


def _onoff(p: argparse.ArgumentParser, name: str, what: str) -> None:
    p.add_argument(f"--{name}", dest=name.replace("-", "_"), action=argparse.BooleanOptionalAction,
                   default=None, help=f"{what} on/off (default: the scenario's)")


def _common(p: argparse.ArgumentParser, with_controller: bool = True) -> None:
    p.add_argument("--scenario", default=None,
                   help=f"scenario preset: {', '.join(cfgmod.SCENARIOS)} (default: paper-4.2)")
    if with_controller:
        p.add_argument("--controller", default=None,
                       help="ftsmc (the paper's) or dobsmc (the baseline) (default: ftsmc)")
    p.add_argument("--config", type=Path, default=None,
                   help="a config.toml to start from (e.g. a previous run's)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time, s (default: the scenario's)")
    p.add_argument("--control-period", type=float, default=None,
                   help="control period h, s (default: 0.001)")
    p.add_argument("--seed", type=int, default=None, help="gust noise seed (default: 0)")
    p.add_argument("--plant-model", default=None,
                   help="design | paper | physical (default: paper)")
    p.add_argument("--record-every", type=int, default=None,
                   help="keep every n-th control step in the results (default: 0 = auto: "
                        "every step up to 500 000 rows, decimated beyond; metrics use every "
                        "step)")
    _onoff(p, "wind", "wind")
    _onoff(p, "gusts", "gusts")
    _onoff(p, "current", "current")
    _onoff(p, "saturation", "input saturation (eq. 38)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override any configuration field (TOML value), e.g. wind.speed=20")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: runs/NAME)")
    p.add_argument("--no-rrd", action="store_true", help="do not write run.rrd")
    p.add_argument("--no-figures", action="store_true", help="do not write figures/*.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def parser() -> argparse.ArgumentParser:
    epilog = _fields_help()
    fmt = argparse.RawDescriptionHelpFormatter
    ap = argparse.ArgumentParser(prog="ftsmc_mj", description=__doc__, formatter_class=fmt)
    sub = ap.add_subparsers(dest="cmd", required=True)
    run = sub.add_parser("run", help="run one scenario with one controller", epilog=epilog,
                         formatter_class=fmt)
    _common(run)
    cmp_ = sub.add_parser("compare", help="FTSMC and DOB-SMC on the same scenario",
                          epilog=epilog, formatter_class=fmt)
    _common(cmp_, with_controller=False)
    rep = sub.add_parser("reproduce", help="both paper cases, the comparison, every figure "
                         "and the reproduction table", formatter_class=fmt)
    rep.add_argument("--out", type=Path, default=Path("runs/paper"), help="output folder")
    rep.add_argument("--docs", type=Path, default=None,
                     help="also refresh DOCS/reproduction.md and DOCS/figures "
                          "(default: the checkout's docs/ if present)")
    rep.add_argument("--no-docs", action="store_true", help="do not touch docs/")
    rep.add_argument("--quiet", action="store_true", help="no progress output")
    sw = sub.add_parser("sweep", help="parameter sweeps and Monte Carlo runs (table + plots)",
                        epilog=epilog, formatter_class=fmt)
    sw.add_argument("--scenario", default="paper-4.2", help="scenario preset (paper-4.2)")
    sw.add_argument("--grid", action="append", default=[], metavar="KEY=a:b:n|v1,v2",
                    help="a swept field: n values from a to b, or a list (repeatable)")
    sw.add_argument("--seeds", default="0:1", help="gust seeds a:b (b excluded) or a list "
                    "(default 0:1)")
    sw.add_argument("--sample", action="append", default=[], metavar="KEY=lo:hi",
                    help="a field drawn uniformly from [lo, hi] (repeatable)")
    sw.add_argument("--samples", type=int, default=0, help="number of random draws (0)")
    sw.add_argument("--sample-seed", type=int, default=0, help="seed of the draws (0)")
    sw.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="a field fixed for every run, e.g. duration=30")
    sw.add_argument("--out", type=Path, default=Path("runs/sweep"), help="output folder")
    sw.add_argument("--workers", type=int, default=None,
                    help="worker processes (default 1: one process whose batches use every "
                         "core; measured fastest, benchmarks/bench_sweep.py)")
    sw.add_argument("--batch", type=int, default=0,
                    help="at most this many runs advanced together in a worker, on its "
                         "threads (0: auto, ≤ 256; always ≤ 1 GB of recorded rows; 1: one "
                         "run at a time, on one core: add --workers N for N cores)")
    sw.add_argument("--threads", type=int, default=0,
                    help="threads per batch (0: auto, the cores divided among the workers; "
                         "1 per Ray task)")
    sw.add_argument("--backend", default="local", help="local (default) or ray")
    sw.add_argument("--address", default=None, help="Ray cluster address (default: local)")
    sw.add_argument("--no-plots", action="store_true", help="do not write plots/*.png")
    sw.add_argument("--quiet", action="store_true", help="no progress output")
    sub.add_parser("scenarios", help="list the scenarios")
    return ap


def resolve_config(ns: argparse.Namespace, controller: str | None = None) -> cfgmod.Config:
    """The configuration the flags describe; ConfigError names the bad field."""
    if ns.config is not None:
        if ns.scenario is not None:
            raise ConfigError("--scenario", "give either --scenario or --config, not both")
        cfg = cfgmod.load_toml(ns.config)
    else:
        cfg = cfgmod.scenario(ns.scenario or "paper-4.2")
    ov: dict[str, Any] = {}
    ctl = controller or getattr(ns, "controller", None)
    if ctl is not None:
        ov["controller"] = ctl
    for flag, key in (("duration", "duration"), ("control_period", "control_period"),
                      ("seed", "seed"), ("plant_model", "plant.model"),
                      ("record_every", "record_every"), ("wind", "wind.enabled"),
                      ("gusts", "wind.gusts"), ("current", "current.enabled"),
                      ("saturation", "saturation.enabled")):
        v = getattr(ns, flag, None)
        if v is not None:
            ov[key] = v
    for item in ns.sets:
        if "=" not in item:
            raise ConfigError("--set", "expects KEY=VALUE", item)
        k, v = item.split("=", 1)
        ov[k.strip()] = cfgmod.parse_value(v.strip())
    return cfgmod.apply_overrides(cfg, ov) if ov else cfg


class Progress:
    """A one-line progress bar on stderr, shown once a run has taken more than a second."""

    def __init__(self, total_s: float, h: float, quiet: bool, label: str = "") -> None:
        self.total_s, self.h, self.quiet, self.label = total_s, h, quiet, label
        self.t0 = time.perf_counter()
        self.shown = False

    def __call__(self, k: int, n: int) -> None:
        wall = time.perf_counter() - self.t0
        if self.quiet or wall < 1.0:
            return
        tty = sys.stderr.isatty()
        if not tty and wall - getattr(self, "_last", -10.0) < 5.0 and k < n:
            return  # in a log file: a line every 5 s, not one per chunk
        self._last = wall
        self.shown = True
        sim_t = k * self.h
        frac = k / max(n, 1)
        bar = "#" * int(30 * frac)
        line = (f"{self.label}[{bar:<30}] t {sim_t:8.1f}/{self.total_s:.1f} s | "
                f"wall {wall:6.1f} s | {sim_t / max(wall, 1e-9):6.1f}× ")
        sys.stderr.write(("\r" + line) if tty else (line + "\n"))
        sys.stderr.flush()

    def close(self) -> None:
        if self.shown and sys.stderr.isatty():
            sys.stderr.write("\n")


def _sigterm_as_interrupt() -> None:
    def handler(signum, frame):
        raise KeyboardInterrupt
    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:
        pass


def _simulate(cfg: cfgmod.Config, quiet: bool, label: str = ""):
    from . import sim
    prog = Progress(cfg.duration, cfg.control_period, quiet, label)
    try:
        return sim.run(cfg, progress=prog)
    finally:
        prog.close()


def _summary(res, out: Path) -> str:
    from .metrics import compute
    m = compute(res)
    err = m.get("max_error_after_transient", [float("nan")] * 3)
    st = m.get("settling_time", [float("nan")] * 3)
    return (f"{res.config.scenario} / {res.controller}: {m['t_end']:.6g} s simulated in "
            f"{res.wall_time:.2f} s; settling to 0.01 m, 0.01 m, 0.001 rad (n, e, ψ) = "
            + ", ".join(f"{x:.3g}" for x in st) + " s; max error after transient = "
            + ", ".join(f"{x:.2e}" for x in err) + f"; files in {out}")


def cmd_run(ns) -> int:
    from . import output
    cfg = resolve_config(ns)
    out = output.prepare_out(ns.out or Path("runs") / f"{cfg.scenario}-{cfg.controller}")
    res = _simulate(cfg, ns.quiet)
    output.write_run(out, res, rrd=not ns.no_rrd, figs=not ns.no_figures)
    return _finish(res, out, ns.quiet)


def _finish(res, out: Path, quiet: bool) -> int:
    if res.status == 0:
        if not quiet:
            print(_summary(res, out))
        return 0
    kind = "interrupted" if res.status == -1 else "failed"
    print(f"error: run {kind}: {res.message}; wrote complete files for the "
          f"{len(res.t) and res.t[-1]:.6g} s simulated (of {res.config.duration:g} s) to {out}",
          file=sys.stderr)
    return 130 if res.status == -1 else 3


def cmd_compare(ns) -> int:
    from . import figures, output
    from .metrics import compute
    cfgs = {c: resolve_config(ns, controller=c) for c in ("ftsmc", "dobsmc")}
    name = cfgs["ftsmc"].scenario
    out = output.prepare_out(ns.out or Path("runs") / f"compare-{name}")
    results = {}
    code = 0
    for c, cfg in cfgs.items():
        res = _simulate(cfg, ns.quiet, label=f"{c:7s}")
        results[c] = res
        output.write_run(out / c, res, rrd=not ns.no_rrd, figs=not ns.no_figures)
        if res.status == -1:
            return _finish(res, out / c, ns.quiet)
        if res.status != 0:
            print(f"error: {c} stopped early: {res.message}", file=sys.stderr)
            code = 3
    if not ns.no_figures:
        with output.staged(out) as (stage, _):
            figures.case42_figures(results, stage / "figures")
    table = metrics_table({c: compute(r) for c, r in results.items()})
    (out / "metrics.md").write_text(table)
    if not ns.quiet:
        print(table)
    return code


def metrics_table(ms: dict[str, dict]) -> str:
    """A markdown table of the main metrics, one column per run."""
    rows = [("settling time n, e, ψ (s)", "settling_time", "{:.3g}"),
            ("max |S1| after transient", "max_error_after_transient", "{:.2e}"),
            ("RMS S1 after transient", "rms_error_after_transient", "{:.2e}"),
            ("RMS D̃ after transient", "rms_D_tilde_after_transient", "{:.2e}"),
            ("τ total variation per s", "chatter_tv_rate", "{:.2e}"),
            ("τ power share > 10 Hz", "chatter_hf_share", "{:.2f}"),
            ("saturated fraction", "saturated_fraction", "{:.3f}")]
    names = list(ms)
    lines = ["| metric | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for label, key, fmt in rows:
        cells = []
        for n in names:
            v = ms[n].get(key)
            cells.append(", ".join(fmt.format(x) for x in v) if isinstance(v, list) else "—")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("| complete | " + " | ".join(str(ms[n].get("complete")) for n in names) + " |")
    return "\n".join(lines) + "\n"


def cmd_reproduce(ns) -> int:
    from . import reproduce
    docs = None
    if not ns.no_docs:
        docs = ns.docs or reproduce.default_docs_dir()
    return reproduce.reproduce(ns.out, docs, quiet=ns.quiet)


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    ns = ap.parse_args(argv)
    _sigterm_as_interrupt()
    try:
        if ns.cmd == "scenarios":
            for k, v in cfgmod.SCENARIO_HELP.items():
                print(f"{k:10s} {v}")
            return 0
        if ns.cmd == "sweep":
            from . import sweep
            return sweep.main(ns)
        return {"run": cmd_run, "compare": cmd_compare, "reproduce": cmd_reproduce}[ns.cmd](ns)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
