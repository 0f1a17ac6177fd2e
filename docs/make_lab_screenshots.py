"""Screenshots of the lab for the README: its three scenes (docs/lab-fetch.png, lab-maze.png,
lab-cardio.png) and its Runs panel over real training runs (docs/lab-runs.png).

    .venv/bin/python docs/make_lab_screenshots.py [--checkpoint-dir DIR] [--out docs]
    .venv/bin/python docs/make_lab_screenshots.py --envs --recordings recordings   # the Runs panel only

Each environment's lab is started on its checkpoint (DIR/<env>/model.pt, by default the shipped
radt/checkpoints/<env>/model.pt); where none exists, a tiny RADT with random weights stands in, and
the script says so (the scene is what the shot shows, not the policy's skill). With
`--recordings ROOT`, the Runs panel is shot over the runs there: the env with the most
checkpoints, its run with the most checkpoints selected (and prompted, its latest checkpoint), the
next one overlaid. ROOT is only read (checkpoints are complete files once listed: they are written
atomically), so runs may be training meanwhile. Headless Debian chromium renders the page (software
WebGL, ~20 s a shot); each PNG is kept under 500 KB.
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
MAX_BYTES = 500_000


def random_checkpoint(env: str, path: Path) -> Path:
    import torch

    from radt.config import Config, ModelConfig
    from radt.envs import spec
    from radt.model import RADT
    from radt.policy import checkpoint_dict

    torch.manual_seed(0)
    sp = spec(env)
    cfg = Config()
    cfg.env.name = env
    cfg.model = ModelConfig(n_layer=2, n_head=2, embed_dim=32)
    model = RADT(
        cfg.model, sp.state_dim, sp.action_dim, sp.discrete, max_len=sp.max_episode_steps, box_dims=sp.box_dims
    )
    torch.save(checkpoint_dict(model, cfg, env, step=0), path)
    return path


def small_png(png: bytes) -> bytes:
    """The PNG as is if small enough, else palette-quantised (a UI screenshot loses nothing visible)."""
    if len(png) <= MAX_BYTES:
        return png
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    for colors in (256, 128, 64):
        buf = io.BytesIO()
        img.quantize(colors=colors, method=Image.Quantize.MEDIANCUT).save(buf, format="PNG", optimize=True)
        if buf.tell() <= MAX_BYTES:
            return buf.getvalue()
    raise RuntimeError(f"screenshot still {buf.tell()} bytes after quantising; lower the viewport size")


def shoot(env: str, checkpoint: Path, out: Path, page, settle_s: float, setup=None) -> int:
    """The env's lab as it opens (its default task, lab/scenes/defaults.json, and the first rollout
    beside its counterfactuals); `setup(session)` may change the view first (the counterfactual shot)."""
    from lab.app import LabServer

    with tempfile.TemporaryDirectory() as rec:
        lab = LabServer(env, checkpoint=checkpoint, port=0, recordings_root=rec)
        try:
            page.goto(lab.url, timeout=300_000)  # a loaded machine: software WebGL and the first rollout are slow
            (s,) = lab.wait_for_session(1, timeout=900)
            if s.policy is not None:
                s.wait(1, 300)
            page.locator("canvas").first.wait_for(timeout=300_000)
            if setup is not None:
                setup(s)
            if s.policy is not None:  # again, now that the page has drawn: the run line's time is the lab's,
                s.wait(s.request_rollout(), 300)  # not the first page load's (the same prompt, the same rollout)
            page.get_by_text("Avoid boxes").first.wait_for(timeout=300_000)  # the tab's panel is there
            close = page.locator(".mantine-Notification-closeButton")
            if close.count():
                close.first.click()  # the "Software WebGL" notice is about this headless machine
            time.sleep(settle_s)
            png = small_png(page.screenshot(timeout=90_000))
            out.write_bytes(png)
            return len(png)
        finally:
            lab.stop()


COUNTERFACTUAL_ENV = "fetch"


def counterfactual_view(page):
    """The counterfactual shot: the arm hidden and the task framed closer, so that the three paths
    (the box prompt's, z = 0's and the goal alone's) and the box fill the view; the legend open."""

    def setup(s):
        s.scene.show_robot("hidden")
        s.gui.robot.value = "hidden"
        for client in s.lab.server.get_clients().values():
            s.scene.set_camera(client.camera, "task")
        page.get_by_text("What you see", exact=True).first.click()

    return setup


def pick_runs(root: Path) -> tuple[str, dict, dict | None, str]:
    """(env, run to show, run to overlay or None, checkpoint to prompt) for the Runs panel shot."""
    from radt import runs as run_folders

    rows = [r for r in run_folders.list_runs(root) if r["env"]]
    n_ckpt = {r["name"]: len(run_folders.checkpoints(r["path"])) for r in rows}
    with_ckpt = [r for r in rows if n_ckpt[r["name"]]]
    if not with_ckpt:
        raise SystemExit(f"{root}: no run has a checkpoint yet; wait for the first ckpt_every steps")
    env = max({r["env"] for r in with_ckpt}, key=lambda e: sum(n_ckpt[r["name"]] for r in rows if r["env"] == e))
    same = sorted((r for r in rows if r["env"] == env), key=lambda r: (n_ckpt[r["name"]], r["step"] or 0), reverse=True)
    run = same[0]
    ckpts = run_folders.checkpoints(run["path"])
    ckpt = next((c["path"] for c in ckpts if c["chosen"]), ckpts[-1]["path"])
    return env, run, (same[1] if len(same) > 1 else None), ckpt


def shoot_runs(root: Path, out: Path, page, settle_s: float) -> int:
    """The Runs panel open with a run's curves (and a second run's, dashed), the other folders closed."""
    from lab.app import LabServer

    env, run, other, ckpt = pick_runs(root)
    print(
        f"runs: {env}, showing {run['name']}" + (f" with {other['name']}" if other else "") + f", prompting {ckpt}",
        flush=True,
    )
    lab = LabServer(env, checkpoint=ckpt, port=0, recordings_root=root)
    try:
        page.goto(lab.url)
        (s,) = lab.wait_for_session(1, timeout=60)
        p = s.runs
        if other is not None:
            p.overlay_runs([p.names[other["path"]]])
        s.wait(1, 120)
        page.get_by_text("Avoid boxes").first.wait_for(timeout=300_000)
        close = page.locator(".mantine-Notification-closeButton")
        if close.count():
            close.first.click()
        for folder in ("Prompt", "Avoid boxes", "Result", "Attention", "Runs"):  # close four, open Runs
            page.get_by_text(folder, exact=True).first.click()
        time.sleep(settle_s)  # the charts draw (and re-draw on their first data) before the scroll
        # the panel's last control, so the charts above it are in view (a chart's title node is replaced on redraws)
        page.get_by_role("button", name="Open in replay").scroll_into_view_if_needed(timeout=30_000)
        time.sleep(1.0)
        png = small_png(page.screenshot(timeout=90_000))
        out.write_bytes(png)
        return len(png)
    finally:
        lab.stop()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint-dir", type=Path, default=None, help="folder with <env>/model.pt")
    ap.add_argument("--out", type=Path, default=ROOT / "docs")
    ap.add_argument("--envs", nargs="*", default=["fetch", "maze", "cardio"], help="scenes to shoot (none: --envs)")
    ap.add_argument(
        "--recordings",
        type=Path,
        default=None,
        help="a runs root (read only): also shoot the Runs panel to OUT/lab-runs.png",
    )
    ap.add_argument("--settle", type=float, default=8.0, help="seconds to let software WebGL draw")
    args = ap.parse_args(argv)
    if not Path(CHROMIUM).exists():
        sys.exit(f"{CHROMIUM} is missing: install Debian's chromium with `apt-get install chromium`")
    from playwright.sync_api import sync_playwright

    from lab.app import default_checkpoint

    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        for env in args.envs:
            ckpt = (args.checkpoint_dir / env / "model.pt") if args.checkpoint_dir else default_checkpoint(env)
            if not ckpt.is_file():
                print(f"{env}: no checkpoint at {ckpt}; a random-weight RADT stands in", flush=True)
                ckpt = random_checkpoint(env, Path(tmp) / f"{env}.pt")
            out = args.out / f"lab-{env}.png"
            size = shoot(env, ckpt, out, page, args.settle)
            print(f"{env}: {out} ({size / 1024:.0f} KB)", flush=True)
            if env == COUNTERFACTUAL_ENV:  # the same default, the robot hidden, the legend open
                out = args.out / "lab-counterfactuals.png"
                size = shoot(env, ckpt, out, page, args.settle, setup=counterfactual_view(page))
                print(f"{env}: {out} ({size / 1024:.0f} KB)", flush=True)
        if args.recordings is not None:
            page.set_viewport_size({"width": 1280, "height": 1400})  # the panel's table and its three charts
            out = args.out / "lab-runs.png"
            size = shoot_runs(args.recordings, out, page, args.settle)
            print(f"runs: {out} ({size / 1024:.0f} KB)", flush=True)
        browser.close()


if __name__ == "__main__":
    main()
