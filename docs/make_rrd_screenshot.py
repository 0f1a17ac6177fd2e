"""docs/eval-rrd.png: an evaluation .rrd in the Rerun web viewer, rendered headless in Chromium.

    .venv/bin/python docs/make_rrd_screenshot.py [--rrd recordings/x.rrd] [--out docs/eval-rrd.png] [--wait 45]

Without --rrd it first records a real evaluation: radt/checkpoints/fetch/model.pt if it exists,
else a random-weight RADT of the benchmark's size, on FetchReachObstacle (box width 0.16), through
radt.record.wiring.eval_recorder exactly as `radt-lab eval --record` does, with every 3rd of 8
episodes recorded with attention (0, 3 and 6). Then it serves the file with the rerun binary's own web viewer
(the Rust binary itself: killing the Python `rerun` wrapper leaves the real server running), opens
it in Debian's chromium through Playwright with software WebGL, waits for the data to arrive
(software rendering is slow) and saves the screenshot, re-encoded with a palette when it exceeds
MAX_BYTES. Needs /usr/bin/chromium (`apt-get install -y chromium`).
"""

from __future__ import annotations

import argparse
import io
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
TRAINED = ROOT / "radt" / "checkpoints" / "fetch" / "model.pt"
MAX_BYTES = 600_000
VIEWPORT = {"width": 1400, "height": 860}


def record_evaluation(prefix: Path, episodes: int = 8, every_nth: int = 3) -> tuple[Path, str]:
    """Evaluate a fetch policy on the training setting and record it; returns (.rrd, what was evaluated)."""
    from radt.evaluate import episode_seeds, rollout, suite_settings
    from radt.policy import Policy
    from radt.record.wiring import eval_recorder

    if TRAINED.exists():
        policy, ckpt, what = (
            Policy.from_checkpoint(TRAINED, expect_env="fetch"),
            TRAINED,
            f"trained checkpoint {TRAINED}",
        )
    else:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from benchmarks.record_bench import random_policy

        policy, source = random_policy(seed=0)
        ckpt, what = None, f"random-weight RADT ({source})"
    policy.config.setdefault("record", {}).update(every_nth_rollout=every_nth, attention=True)
    recorder, on_rollouts = eval_recorder(prefix, policy, ckpt, sinks=["rrd"])
    try:
        for options in suite_settings("fetch", "in_dist"):  # what evaluate_setting runs, with attention asked for
            ro = rollout(policy, "fetch", episode_seeds(0, episodes), options, attention=on_rollouts.wants_attention)
            on_rollouts(options, 0, ro)
    finally:
        recorder.close()
    return prefix.with_suffix(".rrd"), what


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rerun_binary() -> Path:
    import rerun_cli

    return Path(rerun_cli.__file__).parent / "rerun"


def screenshot(rrd: Path, out: Path, wait_s: float = 45.0) -> int:
    """Serve `rrd` in the web viewer, screenshot it into `out`; returns the PNG's size in bytes."""
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        raise SystemExit(f"{CHROMIUM} is missing: apt-get update && apt-get install -y chromium")
    web, grpc = _free_port(), _free_port()
    server = subprocess.Popen(
        [
            str(_rerun_binary()),
            str(rrd),
            "--web-viewer",
            "--web-viewer-port",
            str(web),
            "--port",
            str(grpc),
            "--bind",
            "127.0.0.1",
        ],
        env={**os.environ, "BROWSER": "true"},  # serve only: no browser of the system's opened
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        _wait_for_port(web, server)
        url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy&renderer=webgl"
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport=VIEWPORT)
            page.goto(url, timeout=90_000)
            page.wait_for_timeout(wait_s * 1000)  # software WebGL: the data and the first frames come late
            png = page.screenshot(timeout=90_000)
            browser.close()
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
    if len(png) > MAX_BYTES:
        png = _palette(png)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(png)
    return len(png)


def _wait_for_port(port: int, server: subprocess.Popen, timeout: float = 60.0) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if server.poll() is not None:
            raise SystemExit(f"rerun exited with {server.returncode}: {server.stderr.read().decode()[-2000:]}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                return
        except OSError:
            time.sleep(0.5)
    raise SystemExit(f"the rerun web viewer did not open port {port} within {timeout:.0f} s")


def _palette(png: bytes) -> bytes:
    """The same image with 256 colours: a viewer screenshot is flat UI colour almost everywhere."""
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rrd", default=None, help="an existing evaluation .rrd (default: record one now)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "eval-rrd.png"))
    ap.add_argument("--wait", type=float, default=45.0, help="seconds to let the viewer load and draw")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        if a.rrd:
            rrd, what = Path(a.rrd), a.rrd
        else:
            rrd, what = record_evaluation(Path(d) / "fetch-eval")
            print(f"recorded {what}: {rrd.stat().st_size / 2**20:.1f} MB")
        size = screenshot(rrd, Path(a.out), a.wait)
    print(f"wrote {a.out} ({size / 1000:.0f} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
