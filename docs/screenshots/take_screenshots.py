"""Screenshots of the viewer at 1600×1000 for docs/viewer.md (headless Chromium, software WebGL).

``PYTHONPATH=. python docs/screenshots/take_screenshots.py`` writes, next to this file:
``first-render.png`` (the page as it first renders: t = 0), ``t10.png`` (paused at t ≈ 10 s,
the transient just over) and ``after-reset.png`` (after Reset, paused); with ``thrusters``
as argument only ``thrusters.png`` (supply-dp paused at t ≈ 10.5 s, the camera close to the
hull: the six thrusters' arrows, four at their limits, two building up). Small PNGs
(palette quantised with Pillow).
"""

from __future__ import annotations

import io
import sys
import time
from pathlib import Path

from PIL import Image
from playwright.sync_api import sync_playwright

from ftsmc_mj import config, viewer

HERE = Path(__file__).resolve().parent
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
        "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync"]


def save(page, name: str) -> None:
    png = page.screenshot()
    img = Image.open(io.BytesIO(png)).convert("RGB").quantize(
        colors=256, method=Image.Quantize.FASTOCTREE)
    img.save(HERE / name, optimize=True)
    print(f"{name}: {(HERE / name).stat().st_size / 1024:.0f} kB")


def close_notifications(page) -> None:
    for b in page.locator(".mantine-Notification-closeButton").all():
        try:
            b.click(timeout=1000)
        except Exception:  # noqa: BLE001 - already gone
            pass


def thrusters_shot() -> None:
    """supply-dp at t ≈ 4 s, looked at from the south-west, close: the thrust arrows."""
    v = viewer.Viewer(config.scenario("supply-dp"), port=0, speed=2.0)
    v.start()
    try:
        with sync_playwright() as p:
            br = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
            page = br.new_page(viewport={"width": 1600, "height": 1000})
            page.goto(v.url)
            page.get_by_text("Connected").first.wait_for(timeout=60000)
            close_notifications(page)
            while v.sim_time < 10.5:
                time.sleep(0.05)
            v.pause()
            ship = v.scene.vessel.position
            for client in v.server.get_clients().values():
                client.camera.position = ship + [-45.0, -30.0, -120.0]
                client.camera.look_at = ship
            page.get_by_role("tab", name="State").click()
            time.sleep(3.0)
            close_notifications(page)
            time.sleep(0.5)
            save(page, "thrusters.png")
            br.close()
    finally:
        v.stop()


def main() -> int:
    if sys.argv[1:] == ["thrusters"]:
        thrusters_shot()
        return 0
    v = viewer.Viewer(config.scenario("paper-4.2"), port=0, speed=5.0)
    v.start()
    try:
        with sync_playwright() as p:
            br = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
            page = br.new_page(viewport={"width": 1600, "height": 1000})
            page.goto(v.url)
            page.get_by_text("Connected").first.wait_for(timeout=60000)
            v.pause()                   # hold the first render at t ≈ 0 for the picture
            close_notifications(page)
            time.sleep(1.5)
            save(page, "first-render.png")
            v.play()
            while v.sim_time < 10.0:
                time.sleep(0.05)
            v.pause()
            time.sleep(2.0)
            save(page, "t10.png")
            page.get_by_role("button", name="Reset", exact=True).click()
            while v.sim_time != 0.0:
                time.sleep(0.05)
            time.sleep(2.0)
            save(page, "after-reset.png")
            br.close()
    finally:
        v.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
