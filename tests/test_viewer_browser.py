"""The viewer in a real browser: Debian's Chromium driven by Playwright (software WebGL).

Needs ``/usr/bin/chromium`` (``apt-get install chromium fonts-liberation``) and the
``playwright`` Python package (no browser download: Playwright launches the system one).
"""

from __future__ import annotations

import io
import os
import time
from collections.abc import Callable

import numpy as np
import pytest

from ftsmc_mj import config, viewer

pytestmark = pytest.mark.browser

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                 "--use-angle=swiftshader", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync"]

if not os.path.exists(CHROMIUM):
    pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium fonts-liberation)",
                allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api",
                               reason="the playwright package is missing (pip install playwright)")


def wait_until(cond: Callable[[], bool], timeout: float = 10.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        br = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield br
        br.close()


@pytest.fixture(scope="module")
def vw():
    v = viewer.Viewer(config.scenario("paper-4.2"), port=0, speed=20.0)
    v.start()
    yield v
    v.stop()


def open_page(browser, v):
    page = browser.new_page(viewport={"width": 800, "height": 600})
    page.goto(v.url)
    page.get_by_text("Connected").first.wait_for(timeout=20000)
    return page


@pytest.fixture(scope="module")
def page(browser, vw):
    pg = open_page(browser, vw)
    yield pg
    pg.close()


def page_time(page) -> float:
    """The simulated time the page shows (the 't (s)' readout)."""
    return float(page.get_by_label("t (s)").input_value())


def test_page_connects(page, vw):
    assert page.get_by_text("Connected").first.is_visible()
    wait_until(lambda: vw.n_clients == 1, what="the server to see the client")
    wait_until(lambda: page_time(page) > 0.0, what="the page to show time advancing")


def test_canvas_is_not_blank(page, vw):
    from PIL import Image

    time.sleep(1.0)   # a few rendered frames
    # the 3-D canvas is the largest one (the charts are canvases too); a page screenshot
    # clipped to it takes ~1 s, Playwright's element screenshot ~20 s under software WebGL
    box = page.evaluate("""() => {
        const r = Array.from(document.querySelectorAll('canvas'))
            .map(c => c.getBoundingClientRect()).sort((a, b) => b.width * b.height
                                                       - a.width * a.height)[0];
        return {x: r.x, y: r.y, width: r.width, height: r.height}; }""")
    png = page.screenshot(clip=box)
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), float)
    assert img.shape[0] > 200 and img.shape[1] > 200
    assert img.std(axis=(0, 1)).max() > 10.0, img.std(axis=(0, 1))
    # the water (blue) fills most of the view; the red hull is somewhere on it
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    assert np.mean(b > r + 30) > 0.2
    assert np.sum((r > 150) & (g < 110) & (b < 110)) > 20


def test_pause_button_stops_time(page, vw):
    vw.play()
    page.get_by_role("button", name="Pause").click()
    wait_until(lambda: vw.paused, what="the Pause click to reach Python")
    t = vw.sim_time
    time.sleep(0.5)
    assert vw.sim_time == t
    wait_until(lambda: abs(page_time(page) - t) < 1e-3, what="the page to show the paused t")
    page.get_by_role("button", name="Play").click()
    wait_until(lambda: vw.sim_time > t + 1.0, what="Play to restart time")


def test_scenario_switch_resets_time(page, vw):
    page.get_by_role("button", name="Pause").click()
    wait_until(lambda: vw.paused, what="pause")
    assert vw.sim_time > 0.0
    page.get_by_role("combobox", name="Scenario").click()
    page.get_by_role("option", name="calm", exact=True).click()
    wait_until(lambda: vw.scenario == "calm", what="the scenario switch")
    assert vw.sim_time == 0.0
    wait_until(lambda: page_time(page) == 0.0, what="the page to show t = 0")
    page.get_by_role("button", name="Play").click()
    wait_until(lambda: vw.sim_time > 0.5, what="the new run to advance")


def test_out_of_range_input_is_refused_in_the_page(page, vw):
    box = page.get_by_label("Wind speed (m/s)")
    before = vw.cfg.wind.speed
    box.fill("1000")                             # max is 100 m/s
    box.press("Tab")
    time.sleep(0.5)
    assert vw.cfg.wind.speed == before
    assert float(box.input_value()) <= 100.0
    box.fill("25")
    box.press("Tab")
    wait_until(lambda: vw.cfg.wind.speed == 25.0, what="a valid wind speed to apply")


def test_camera_follows_the_ship(page, vw):
    vw.play()
    page.get_by_label("Camera follows ship").check()
    wait_until(lambda: vw._follow, what="the follow checkbox to reach Python")

    def gap() -> float:
        client = next(iter(vw.server.get_clients().values()))
        return float(np.linalg.norm(client.camera.look_at[:2] - vw._last_ship[:2]))

    wait_until(lambda: gap() < 5.0, what="the camera to centre on the ship")
    t = vw.sim_time
    wait_until(lambda: vw.sim_time > t + 20.0, what="the ship to move on")
    assert gap() < 5.0                           # still looking at the ship
    page.get_by_label("Camera follows ship").uncheck()
    wait_until(lambda: not vw._follow, what="follow off")


def test_two_clients_and_closing_one(browser, page, vw):
    vw.play()
    second = open_page(browser, vw)
    wait_until(lambda: vw.n_clients == 2, what="the server to see 2 clients")
    wait_until(lambda: page_time(second) > 0.0, what="the second page to show time")
    second.close()
    wait_until(lambda: vw.n_clients == 1, what="the server to notice the closed page")
    assert vw.running and vw.error is None
    t = vw.sim_time
    wait_until(lambda: vw.sim_time > t + 1.0, what="time to go on after a page closed")
    assert page.get_by_text("Connected").first.is_visible()


def test_speed_200_with_a_browser_attached(page, vw):
    vw.set_speed(200.0)
    vw.reset()                                   # h = 10 ms for 200×
    assert vw.control_period == 0.01
    vw.play()
    time.sleep(0.5)
    w0, t0 = time.perf_counter(), vw.sim_time
    time.sleep(3.0)
    w1, t1 = time.perf_counter(), vw.sim_time
    rate = (t1 - t0) / (w1 - w0)
    print(f"\nspeed 200× with one browser attached: {rate:.0f} simulated s per wall s "
          f"(h = {vw.control_period * 1e3:g} ms)")
    assert rate >= 0.5 * 200.0
    vw.set_speed(20.0)


def test_short_soak_pages_come_and_go(browser):
    """A 40 s version of benchmarks/soak_viewer.py (whose 600 s figures are in issue 7): at
    200×, 1–2 pages connect, stay 1–3 s and close, over and over. No error is logged, the
    viewer keeps no error, resident memory after the first quarter grows by < 40 MB, and
    the simulation keeps its speed (median ≥ 150×; the 600 s soak measured 190×)."""
    import logging
    import random

    import psutil

    records: list[str] = []

    class Count(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(self.format(record))

    h = Count(logging.ERROR)
    logging.getLogger().addHandler(h)
    v = viewer.Viewer(config.scenario("paper-4.2"), port=0, speed=200.0)
    v.start()
    proc = psutil.Process()
    rss, speeds, cycles, opened = [], [], 0, 0
    rng = random.Random(1)
    t_end = time.monotonic() + 40.0
    try:
        while time.monotonic() < t_end:
            pages = [open_page(browser, v) for _ in range(rng.choice((1, 2)))]
            opened += len(pages)
            time.sleep(rng.uniform(1.0, 3.0))
            for pg in pages:
                pg.close()
            cycles += 1
            rss.append(proc.memory_info().rss / 2**20)
            speeds.append(v.achieved_speed)
        err = v.error
    finally:
        v.stop()
        logging.getLogger().removeHandler(h)
    assert cycles >= 3 and opened >= 4  # a page takes 2–6 s to connect with software WebGL
    assert records == [] and err is None
    late = rss[len(rss) // 4:]
    assert max(late) - min(late) < 40.0, rss
    assert sorted(speeds)[len(speeds) // 2] >= 150.0, speeds
