"""The live viewer under load: what reaches the browser, and how fast the simulation runs.

For each target speed (20× and 200×) and 0, 1 and 2 attached browsers (headless Chromium via
Playwright, one browser context each, software WebGL), after a warm-up, over ``REPS`` windows
of ``WINDOW`` s it measures (medians over windows and pages):

* simulated seconds per wall second reached (the target is the speed);
* frames the server sent per second (batched scene updates; the target is 30);
* updates delivered per second: distinct values of the page's "t (s)" readout seen by a
  4 ms poll in the page (it changes with every frame that reaches the browser);
* frames rendered per second by the page (requestAnimationFrame; viser renders on demand).

Run: ``PYTHONPATH=. python benchmarks/bench_viewer.py`` (needs /usr/bin/chromium). The
machine's core count matters: software WebGL keeps about one core busy per page.
"""

from __future__ import annotations

import os
import statistics
import sys
import time

from ftsmc_mj import config, viewer

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
        "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync"]
SPEEDS = (20.0, 200.0)
CLIENTS = (0, 1, 2)
WARMUP = 4.0
WINDOW = 3.0
REPS = 3
VIEWPORT = {"width": 1024, "height": 720}   # or: bench_viewer.py WIDTHxHEIGHT

# Counts, in the page, distinct 't (s)' values (4 ms poll) and animation frames for ms.
PAGE_PROBE = """(ms) => new Promise(resolve => {
    const input = Array.from(document.querySelectorAll('label'))
        .filter(l => l.textContent === 't (s)')
        .map(l => document.getElementById(l.htmlFor))[0];
    let last = input ? input.value : null, updates = 0, frames = 0;
    const t0 = performance.now();
    const poll = setInterval(() => {
        const v = input ? input.value : null;
        if (v !== last) { updates++; last = v; }
    }, 4);
    function raf() {
        frames++;
        if (performance.now() - t0 < ms) requestAnimationFrame(raf);
        else {
            clearInterval(poll);
            const s = (performance.now() - t0) / 1000;
            resolve([updates / s, frames / s]);
        }
    }
    requestAnimationFrame(raf);
})"""


def measure(v: viewer.Viewer, pages: list) -> dict[str, float]:
    """One window: start the page probes, sample the server, collect."""
    for pg in pages:   # start the probes without waiting for them ...
        pg.evaluate(f"() => {{ window.__probe = ({PAGE_PROBE})({WINDOW * 1000}); }}")
    w0, t0, f0 = time.perf_counter(), v.sim_time, v.frames_sent
    time.sleep(WINDOW)
    w1, t1, f1 = time.perf_counter(), v.sim_time, v.frames_sent
    probes = [pg.evaluate("() => window.__probe") for pg in pages]   # ... then collect
    out = {"speed": (t1 - t0) / (w1 - w0), "sent": (f1 - f0) / (w1 - w0)}
    if probes:
        out["delivered"] = statistics.median(p[0] for p in probes)
        out["rendered"] = statistics.median(p[1] for p in probes)
    return out


def run(speed: float, n_clients: int, browser) -> dict[str, float]:
    v = viewer.Viewer(config.scenario("paper-4.2"), port=0, speed=speed)
    v.start()
    contexts, pages = [], []
    try:
        for _ in range(n_clients):
            ctx = browser.new_context(viewport=VIEWPORT)
            pg = ctx.new_page()
            pg.goto(v.url)
            pg.get_by_text("Connected").first.wait_for(timeout=30000)
            contexts.append(ctx)
            pages.append(pg)
        v.reset()   # start the measured run with everything attached
        time.sleep(WARMUP)
        rows = [measure(v, pages) for _ in range(REPS)]
        res = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
        res["h"] = v.control_period
        res["clients_seen"] = v.n_clients
        return res
    finally:
        for ctx in contexts:
            ctx.close()
        v.stop()


def main() -> None:
    if not os.path.exists(CHROMIUM):
        sys.exit(f"{CHROMIUM} is missing (apt-get install chromium fonts-liberation)")
    from playwright.sync_api import sync_playwright

    if len(sys.argv) > 1:
        w, h = (int(x) for x in sys.argv[1].lower().split("x"))
        VIEWPORT.update(width=w, height=h)

    print(f"viewer benchmark: {os.cpu_count()} cores, viewport {VIEWPORT['width']}×"
          f"{VIEWPORT['height']}, medians of {REPS} × {WINDOW:g} s after {WARMUP:g} s warm-up")
    print(f"{'target':>7} {'h':>6} {'clients':>7} {'sim s/wall s':>13} {'sent fps':>9} "
          f"{'delivered/s':>12} {'rendered fps':>13}")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        try:
            for speed in SPEEDS:
                for n in CLIENTS:
                    r = run(speed, n, browser)
                    deliv = f"{r['delivered']:12.1f}" if "delivered" in r else f"{'—':>12}"
                    rend = f"{r['rendered']:13.1f}" if "rendered" in r else f"{'—':>13}"
                    print(f"{speed:6.0f}× {r['h'] * 1e3:4g}ms {n:7d} {r['speed']:13.1f} "
                          f"{r['sent']:9.1f} {deliv} {rend}", flush=True)
        finally:
            browser.close()


if __name__ == "__main__":
    main()
