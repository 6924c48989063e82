"""Takes docs/report.png: a screenshot of a vibration test's report.html in headless Chromium.

    python tests/browser/screenshot_report.py [REPORT_HTML] [OUT_PNG]

Without REPORT_HTML it runs `$SHAKETABLE_BIN simulate --test tests/browser/ci-random.toml`
(default binary target/release/shaketable) into a temporary directory and shoots that
report. OUT_PNG defaults to docs/report.png. The shot is the top of the page at 1200 px
width (headline, configuration, pre-check, lifecycle, tracking, loop timing) and the
vibration test's pass/fail table below it, joined as one image by the browser itself: the
page is cut down to those sections before the shot.
"""

import os
import pathlib
import subprocess
import sys
import tempfile

from playwright.sync_api import sync_playwright

REPO = pathlib.Path(__file__).resolve().parents[2]


def make_report(tmp: pathlib.Path) -> pathlib.Path:
    binary = os.environ.get("SHAKETABLE_BIN", str(REPO / "target" / "release" / "shaketable"))
    subprocess.run(
        [
            binary,
            "simulate",
            "--test",
            str(REPO / "tests" / "browser" / "ci-random.toml"),
            "--out",
            str(tmp / "out"),
        ],
        cwd=REPO,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return tmp / "out" / "ci-random" / "report.html"


# Keeps the report's own sections up to the test's pass/fail table and its first figure
# (the PSD), leaves out the remaining figures and the long text blocks.
TRIM = """() => {
  const figs = Array.from(document.querySelectorAll('figure')).filter(f => f.querySelector('img.test-figure'));
  const keep = figs.find(f => f.querySelector('img').alt === 'random-psd.png') || figs[0];
  figs.filter(f => f !== keep).forEach(f => f.remove());
  document.querySelectorAll('pre').forEach(p => p.remove());
  document.querySelectorAll('h2#text, h3').forEach(h => h.remove());
}"""


def main() -> None:
    out = pathlib.Path(sys.argv[2]) if len(sys.argv) > 2 else REPO / "docs" / "report.png"
    with tempfile.TemporaryDirectory() as t:
        report = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1] else make_report(pathlib.Path(t))
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True)
            ctx = b.new_context(offline=True, viewport={"width": 1200, "height": 900})
            page = ctx.new_page()
            page.goto(report.resolve().as_uri(), wait_until="load")
            page.evaluate(TRIM)
            page.screenshot(path=str(out), full_page=True)
            b.close()
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
