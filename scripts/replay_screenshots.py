"""Screenshots of a run's Rerun recording in the real web viewer, taken by headless Chromium.

    python scripts/replay_screenshots.py results/horseshoe/default --at 60 --at 250

serves ``RUN_DIR/recording.rrd`` with the Rerun CLI of this environment (``rerun --serve-web``: the web viewer over
HTTP on localhost and the recording over its gRPC proxy), opens the viewer in headless Chromium (driven by
Selenium through Debian's chromedriver), moves the time cursor to each ``--at`` step of the ``step`` timeline and
saves ``RUN_DIR/replay_step{N}.png``. The viewer (0.41) ignores a ``#when=step@N`` fragment on a proxy or .rrd URL,
so the cursor is set as a person would: a click into the time panel's time field (:data:`TIME_FIELD`, at the right
end of the bar the recording's blueprint collapses the time panel to), select all, type the step, Enter. Look at the
shots: the field shows the step they were taken at. WebGL comes from Chromium's software rasterizer (SwiftShader):
no GPU and no display are needed; the shots are taken with DevTools' ``Page.captureScreenshot``, as a busy machine's
software renderer can take longer for one frame than WebDriver's screenshot waits (10 s). Needs
``apt-get install chromium chromium-driver`` and ``pip install -e ".[screenshots]"``; nothing here runs in the tests.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

from bench_critic.tracking.recording import rerun_executable

CHROMIUM = "/usr/bin/chromium"
TIME_FIELD = (-50, 14)
"""Where the time panel's time field is (CSS px): x from the page's left edge (negative: from its right edge), y up
from its bottom edge. The recording's blueprint collapses the time panel to one bar along the bottom edge, whose
right end holds the field."""
CHROMEDRIVER = "/usr/bin/chromedriver"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for_port(port: int, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=1.0):
            return
        time.sleep(0.5)
    raise TimeoutError(f"nothing listens on port {port} after {timeout_s} s")


@contextlib.contextmanager
def served(recording: Path):
    """The rerun CLI serving ``recording``: yields the web viewer's page URL (without a ``url`` parameter) and the
    gRPC proxy's URL."""
    web, grpc = _free_port(), _free_port()
    cmd = [rerun_executable(), str(recording), "--serve-web", "--web-viewer-port", str(web), "--port", str(grpc),
           "--hide-welcome-screen"]
    # Its own process group: the ``rerun`` entry point is a Python wrapper that starts the viewer binary as a child,
    # and stopping the wrapper alone would leave the server running (and busy).
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        _wait_for_port(web, 60)
        _wait_for_port(grpc, 60)
        yield f"http://127.0.0.1:{web}/", f"rerun+http://127.0.0.1:{grpc}/proxy"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)


def browser(width: int, height: int):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-quic", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--ignore-gpu-blocklist", f"--window-size={width},{height}"):
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    # A large recording keeps the software renderer busy for seconds per frame: wait for it.
    driver.set_page_load_timeout(600)
    driver.set_script_timeout(600)
    return driver


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path, help="a planning run's directory (with recording.rrd)")
    ap.add_argument("--at", type=int, action="append", required=True, help="a step of the step timeline (repeat)")
    ap.add_argument("--size", default="1920x1200", help="the browser window, WIDTHxHEIGHT")
    ap.add_argument("--settle-s", type=float, default=45.0,
                    help="seconds to let the viewer load and draw before each screenshot (software WebGL is slow)")
    ap.add_argument("--time-field", default=f"{TIME_FIELD[0]},{TIME_FIELD[1]}",
                    help="where the time panel's time field is: X,Y in CSS px from the left (negative: right) and "
                         "from the bottom edge")
    ap.add_argument("--loaded-shot", type=Path, default=None,
                    help="also save the page as it is once loaded, before the cursor moves (to find the time field)")
    args = ap.parse_args(argv)
    recording = args.run_dir / "recording.rrd"
    if not recording.is_file():
        ap.error(f"{recording}: no recording here")
    width, height = (int(v) for v in args.size.lower().split("x"))
    with served(recording) as (page, source):
        driver = browser(width, height)
        try:
            url = page + "?url=" + urllib.parse.quote(source, safe="")
            driver.get(url)
            time.sleep(args.settle_s)
            if args.loaded_shot:
                save_screenshot(driver, args.loaded_shot)
            field = tuple(int(v) for v in args.time_field.split(","))
            set_time(driver, args.at[0], field)  # the page's first click only focuses it: the cursor stays at 0
            time.sleep(5.0)
            for step in args.at:
                set_time(driver, step, field)
                time.sleep(args.settle_s / 3)
                out = args.run_dir / f"replay_step{step}.png"
                save_screenshot(driver, out)
                print(f"{out}: {url} at step {step}")
        finally:
            driver.quit()
    return 0


def save_screenshot(driver, out: Path, tries: int = 6) -> None:
    """Save the page to ``out`` with DevTools' ``Page.captureScreenshot`` (WebDriver's own screenshot gives up after
    10 s, which a busy machine's software renderer can take for one frame); retried."""
    import base64

    from selenium.common.exceptions import WebDriverException

    for attempt in range(tries):
        try:
            shot = driver.execute_cdp_cmd("Page.captureScreenshot", {"format": "png"})
            out.write_bytes(base64.b64decode(shot["data"]))
            return
        except WebDriverException:
            if attempt == tries - 1:
                raise
            time.sleep(10.0)


def set_time(driver, step: int, field: tuple[int, int] = TIME_FIELD) -> None:
    """Move the viewer's time cursor to ``step``: type it into the time panel's time field (at ``field``: x from the
    page's left edge, y up from its bottom edge)."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    canvas = driver.find_element(By.TAG_NAME, "canvas")
    w, h = canvas.size["width"], canvas.size["height"]
    x, y = (field[0] if field[0] >= 0 else w + field[0]), h - field[1]
    ActionChains(driver).move_to_element_with_offset(canvas, x - w // 2, y - h // 2).click().perform()
    time.sleep(3.0)  # a frame of the software renderer can take seconds: let the field take the focus first
    ActionChains(driver).key_down(Keys.CONTROL).send_keys("a").key_up(Keys.CONTROL).send_keys(str(step)).send_keys(
        Keys.ENTER).perform()


if __name__ == "__main__":
    sys.exit(main())
