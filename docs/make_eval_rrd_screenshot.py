"""docs/eval-rrd.png: an evaluation's .rrd opened in Rerun's own viewer, as a user opens it, captured headless.

    python docs/make_eval_rrd_screenshot.py                        # evaluates the shipped fetch policy first
    python docs/make_eval_rrd_screenshot.py --rrd recordings/run/eval/default-model.rrd --out docs/eval-rrd.png

The native viewer cannot render without a GPU here (`rerun --screenshot-to` panics on llvmpipe), so
this starts the same viewer as its web build (`rerun FILE --web-viewer`, the binary the rerun-sdk
wheel ships), opens it in headless Chromium with software WebGL, waits for the data to arrive and
saves a screenshot. The viewer opens on the recording's own blueprint, which is what is shown.
"""

from __future__ import annotations

import argparse
import base64
import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rerun_binary() -> str:
    """The real viewer binary: stopping the Python `rerun` wrapper would leave it running."""
    import rerun_cli

    return str(Path(rerun_cli.__file__).with_name("rerun"))


def evaluate_shipped(out_dir: Path, episodes: int) -> Path:
    ckpt = ROOT / "radt" / "checkpoints" / "fetch" / "model.pt"
    subprocess.run([sys.executable, "-m", "lab.cli", "eval", str(ckpt), "--record", "--episodes", str(episodes),
                    "--out", str(out_dir)], check=True, cwd=ROOT)
    return out_dir / "default-model.rrd"


def screenshot(rrd: Path, out: Path, wait_s: float, size=(1600, 900)) -> None:
    from playwright.sync_api import sync_playwright

    web, grpc = free_port(), free_port()
    viewer = subprocess.Popen([rerun_binary(), str(rrd), "--web-viewer", "--web-viewer-port", str(web), "--port", str(grpc),
                               "--bind", "127.0.0.1"], env=dict(os.environ, BROWSER="true"),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        source = urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc}/proxy", safe="")
        url = f"http://127.0.0.1:{web}/?url={source}&renderer=webgl"
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            deadline = time.monotonic() + 60
            while True:  # the web server comes up a moment after the process starts
                try:
                    page.goto(url, wait_until="commit", timeout=120000)
                    break
                except Exception:  # noqa: BLE001 - connection refused until it listens
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(1)
            # the wasm bundle compiles first (minutes on a busy CPU); then the data arrives and is drawn,
            # which software rendering makes slow too
            # through the DevTools protocol: Playwright's own screenshot first waits for the page's fonts,
            # which a viewer busy drawing in software never reports
            cdp = page.context.new_cdp_session(page)

            def shot() -> bytes:
                return base64.b64decode(cdp.send("Page.captureScreenshot", {"format": "png"})["data"])

            # the wasm bundle compiles first (minutes on a busy CPU) behind a plain loading page, a small
            # PNG; the viewer's panels make a much larger one
            deadline = time.monotonic() + 900
            while len(shot()) < 40_000:
                if time.monotonic() > deadline:
                    raise TimeoutError("the Rerun web viewer did not start within 15 minutes")
                page.wait_for_timeout(10_000)
            page.wait_for_timeout(int(wait_s * 1000))  # the data arrives and is drawn, in software
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(shot())
            browser.close()
    finally:
        viewer.terminate()
        viewer.wait(timeout=30)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rrd", default=None, help="an evaluation recording (default: evaluate the shipped fetch policy)")
    ap.add_argument("--episodes", type=int, default=10, help="per setting, when evaluating the shipped policy")
    ap.add_argument("--out", default=str(ROOT / "docs" / "eval-rrd.png"))
    ap.add_argument("--wait", type=float, default=40.0, help="seconds to let the viewer load and draw")
    a = ap.parse_args()
    rrd = Path(a.rrd) if a.rrd else evaluate_shipped(Path(tempfile.mkdtemp(prefix="eval-rrd-")), a.episodes)
    screenshot(rrd, Path(a.out), a.wait)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
