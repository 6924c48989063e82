"""Takes docs/console.png: the console of a live `simulate --realtime` vibration test
(tests/browser/console-random.toml) at level, then aborts the test from the page's own
controls.

    SHAKETABLE_BIN=target/debug/shaketable .venv-browser/bin/python tests/browser/screenshots.py [--out docs]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from conftest import CHROMIUM, ROOT, browser_deployment, start_simulate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs")
    a = ap.parse_args()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        tmp = Path(tmp)
        run = start_simulate(tmp / "run", "--config", str(browser_deployment(tmp)),
                             "--test", str(ROOT / "tests" / "browser" / "console-random.toml"),
                             "--out", str(tmp / "vib"))
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True)
        pg = b.new_page(viewport={"width": 1400, "height": 1000})
        pg.goto(run.url + "/")
        # At level, with the running control PSD the live test publishes (`vib`).
        pg.wait_for_function("() => { const s = window.console_state; return s && s.frame"
                             " && s.frame.state === 'running' && s.frame.t > 14 && s.points['pose-x'] > 300"
                             " && s.vib && s.points['psd-x'] > 0; }", timeout=90e3)
        time.sleep(1.0)
        pg.fill("#token", run.token)
        a.out.mkdir(parents=True, exist_ok=True)
        shot = a.out / "console.png"
        pg.screenshot(path=str(shot), full_page=True)
        pg.click("#cmd-abort")
        run.wait(timeout=60)
        b.close()
        print(f"screenshot: {shot} ({shot.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
