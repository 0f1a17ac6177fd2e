"""docs/eval-rrd.png: an evaluation's .rrd opened in Rerun's own viewer, as a user opens it, captured headless.

    python docs/make_eval_rrd_screenshot.py                        # evaluates the shipped fetch policy first
    python docs/make_eval_rrd_screenshot.py --rrd recordings/run/eval/default-model.rrd --out docs/eval-rrd.png

docs/eval-rrd.png: `radt-lab eval radt/checkpoints/fetch/model.pt --record --episodes 10 --out DIR`, then
`--rrd DIR/default-model.rrd --at 6 --nice 0` (playback #6 is the first episode's last step there; the
machine was so busy that the viewer at nice 10 drew no frame in minutes).

How: the viewer binary the rerun-sdk wheel ships runs as `rerun --headless` (no window: egui_kittest draws
it offscreen through wgpu), and `rerun.experimental.ViewerClient` drives it over gRPC: open the .rrd,
wait until it has loaded, put the time cursor on the `playback` timeline (paused) and take a screenshot.
The viewer shows the recording's own blueprint, which is what the picture shows.

Why this way: it needs a Vulkan adapter, and on a machine without a GPU that is Mesa's lavapipe
(`apt-get install mesa-vulkan-drivers`, the `lvp_icd` driver). Without it the viewer finds only the GL
llvmpipe adapter and panics ("Failed to get render context"), with `--screenshot-to` as well. The
web viewer in headless Chromium (software WebGL through SwiftShader) was tried before and never drew
on a 2-core machine kept busy by training runs; `--screenshot-to` draws, but at once, before the
recording has loaded and before a time can be picked.

The viewer runs at `nice -n 10` (--nice), beside training runs. On a busy CPU one frame in lavapipe can take longer
than a ViewerClient call waits (15 s), so every call is retried.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLAYBACK_TIMELINE = "playback"  # radt/record/layout.py: episodes play one after another on it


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
    subprocess.run(
        [
            sys.executable,
            "-m",
            "lab.cli",
            "eval",
            str(ckpt),
            "--record",
            "--episodes",
            str(episodes),
            "--out",
            str(out_dir),
        ],
        check=True,
        cwd=ROOT,
    )
    return out_dir / "default-model.rrd"


def retried(call, *args, deadline: float, **kwargs):
    """A ViewerClient call, again while the viewer is busy drawing (each call waits 15 s at most)."""
    while True:
        try:
            return call(*args, **kwargs)
        except (TimeoutError, ConnectionError):
            if time.monotonic() > deadline:
                raise
            time.sleep(2)


def screenshot(rrd: Path, out: Path, at: int | None, nice: int = 10, size=(1600, 900), timeout_s: float = 1200) -> None:
    from rerun.experimental import ViewerClient

    port = free_port()
    env = dict(os.environ, RUST_LOG=os.environ.get("RUST_LOG", "error"))
    env.setdefault("XDG_RUNTIME_DIR", tempfile.mkdtemp(prefix="rerun-xdg-"))
    viewer = subprocess.Popen(
        [
            "nice",
            "-n",
            str(nice),
            rerun_binary(),
            "--headless",
            "--window-size",
            f"{size[0]}x{size[1]}",
            "--port",
            str(port),
            "--bind",
            "127.0.0.1",
            "--hide-welcome-screen",
        ],
        env=env,
    )
    deadline = time.monotonic() + timeout_s
    try:
        client = retried(ViewerClient, f"rerun+http://127.0.0.1:{port}/proxy", deadline=deadline)
        try:
            client.open(str(rrd.resolve()))
        except TimeoutError:  # it answers within 10 s "even if still loading"; a starved viewer may not
            pass
        while True:
            state = retried(client.get_state, deadline=deadline)
            if state.recordings and not state.loading:
                break
            if time.monotonic() > deadline:
                raise TimeoutError(f"the viewer did not load {rrd}")
            time.sleep(3)
        rec = state.recordings[0]
        if at is None:  # the longest episode's last step: the first episode drawn whole (or, if it ended
            at = next(t.end for t in rec.timelines if t.name == "step")  # sooner, the second, part way)
        retried(client.set_time, PLAYBACK_TIMELINE, sequence=at, play_state="paused", deadline=deadline)
        time.sleep(5)
        png = retried(client.take_screenshot, deadline=deadline)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(png)
    finally:
        viewer.terminate()
        viewer.wait(timeout=30)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rrd", default=None, help="an evaluation recording (default: evaluate the shipped fetch policy)")
    ap.add_argument("--episodes", type=int, default=10, help="per setting, when evaluating the shipped policy")
    ap.add_argument("--out", default=str(ROOT / "docs" / "eval-rrd.png"))
    ap.add_argument(
        "--at", type=int, default=None, help="time on the playback timeline (default: the first episode's last step)"
    )
    ap.add_argument("--nice", type=int, default=10, help="the viewer's niceness (training runs may share the CPU)")
    a = ap.parse_args()
    rrd = Path(a.rrd) if a.rrd else evaluate_shipped(Path(tempfile.mkdtemp(prefix="eval-rrd-")), a.episodes)
    screenshot(rrd, Path(a.out), a.at, nice=a.nice)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
