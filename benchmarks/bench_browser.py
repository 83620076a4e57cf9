"""The frame browser in Debian's chromium (headless, Playwright): the page's size, its first frame,
and the time to show the next frame, key press to tiles, data and bird's-eye view drawn.

    python -m benchmarks browser [PAGE_FOLDER ...]   (default: results/browser/seq1, the default run's)

A page is built by the workflow (rule frame_browser); without one this prints how to make it."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from benchmarks.common import REPO

STEPS = 20


def chromium() -> str:
    return shutil.which("chromium") or subprocess.run(["bash", str(REPO / "envs" / "browser.sh")], check=True,
                                                       capture_output=True, text=True).stdout.split()[-1]


def measure(folder: Path) -> None:
    from playwright.sync_api import sync_playwright

    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium(), args=["--no-sandbox"])
        page = browser.new_context(viewport={"width": 1400, "height": 1000}, offline=True).new_page()
        page.goto((folder / "index.html").as_uri())
        page.wait_for_function("Number(document.body.dataset.shown || 0) > 0", timeout=60000)
        first = float(page.get_attribute("body", "data-switch-ms"))
        frames = int(page.get_attribute("#slider", "max")) + 1
        times = []
        for k in range(min(STEPS, frames - 1)):
            page.keyboard.press("ArrowRight")
            page.wait_for_function(f"Number(document.body.dataset.shown) > {k + 1}", timeout=60000)
            times.append(float(page.get_attribute("body", "data-switch-ms")))
        browser.close()
    t = np.array(times)
    print(f"browser {folder}: {frames} frames, {size / 1e6:.1f} MB; first frame {first:.0f} ms; next frame over "
          f"{len(t)} steps: median {np.median(t):.0f} ms, max {t.max():.0f} ms (goal < 100 ms)")


def main(folders: list[str] | None = None) -> None:
    folders = folders or [str(REPO / "results" / "browser" / "seq1")]
    for name in folders:
        folder = Path(name)
        if not (folder / "index.html").is_file():
            print(f"browser: no page at {folder} (build it: .venv/bin/snakemake --cores 2 results/browser/seq1)")
            continue
        measure(folder)


if __name__ == "__main__":
    main(sys.argv[1:])
