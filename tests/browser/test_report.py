"""report.html of a live vibration test in headless Chromium (Debian's /usr/bin/chromium,
driven by Playwright): it opens with no console error and no page error, asks the network
for nothing (every request seen is the file itself; any http(s) or ws(s) request is routed,
counted and refused; an offline browser context renders the same), every figure decodes
(each <img> complete with naturalWidth > 0, one per PNG the test wrote plus the loop-timing
figure) and the pass/fail table holds the rows of the test's verdict.json, cell for cell.

The binary is $SHAKETABLE_BIN (default target/release/shaketable); the test is
tests/browser/ci-random.toml (about 20 s of simulated table: the shipped random tests run
minutes).
"""

import json
import os
import pathlib
import re
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
SPEC = REPO / "tests" / "browser" / "ci-random.toml"


def shaketable_bin() -> str:
    return os.environ.get("SHAKETABLE_BIN", str(REPO / "target" / "release" / "shaketable"))


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory) -> pathlib.Path:
    """A live vibration test's report directory (`simulate --test ci-random.toml`)."""
    d = tmp_path_factory.mktemp("report")
    r = subprocess.run(
        [
            shaketable_bin(),
            "simulate",
            "--test",
            str(SPEC),
            "--out",
            str(d / "out"),
            "--telemetry",
            str(d / "telemetry"),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    out = d / "out" / "ci-random"
    assert (out / "report.html").is_file(), r.stdout
    return out


@pytest.fixture(scope="module")
def report_browser(browser):
    """The session's Chromium (conftest.py): one Playwright per process, since a second
    `sync_playwright()` inside the first one's loop is refused."""
    return browser


def open_report(browser, path: pathlib.Path, offline: bool = False):
    """Opens `path` in a fresh context; returns the page and what it did on the way."""
    ctx = browser.new_context(offline=offline)
    page = ctx.new_page()
    seen = {"errors": [], "requests": [], "refused": []}
    page.on(
        "console",
        lambda m: seen["errors"].append(m.text) if m.type == "error" else None,
    )
    page.on("pageerror", lambda e: seen["errors"].append(str(e)))
    page.on("request", lambda r: seen["requests"].append(r.url))

    def refuse(route):
        seen["refused"].append(route.request.url)
        route.abort()

    page.route(re.compile(r"^(https?|wss?|ftp)://"), refuse)
    url = path.as_uri()
    page.goto(url, wait_until="load")
    # Every image decoded (inline data decodes asynchronously after load in Chromium).
    page.wait_for_function(
        "() => Array.from(document.images).every(i => i.complete)", timeout=30_000
    )
    return ctx, page, url, seen


def test_report_opens_offline_with_every_figure_and_the_pass_fail_table(
    report_dir, report_browser
):
    ctx, page, url, seen = open_report(report_browser, report_dir / "report.html")
    assert seen["errors"] == []
    assert seen["refused"] == []
    # Inline data: URIs are not network requests; anything else is the file itself.
    assert [u for u in seen["requests"] if not u.startswith("data:")] == [url]

    imgs = page.eval_on_selector_all(
        "img",
        "els => els.map(e => ({alt: e.alt, cls: e.className, ok: e.complete, "
        "w: e.naturalWidth, h: e.naturalHeight}))",
    )
    assert imgs and all(i["ok"] and i["w"] > 0 and i["h"] > 0 for i in imgs), imgs
    pngs = sorted(p.name for p in report_dir.glob("*.png"))
    assert len(pngs) >= 2
    assert sorted(i["alt"] for i in imgs if i["cls"] == "test-figure") == pngs
    assert [i["alt"] for i in imgs if i["cls"] != "test-figure"] == ["loop timing histograms"]

    verdict = json.loads((report_dir / "verdict.json").read_text())
    rows = page.eval_on_selector_all(
        "#verdict tr.pass, #verdict tr.fail",
        "trs => trs.map(t => Array.from(t.cells).map(c => c.textContent))",
    )
    assert len(rows) == len(verdict) == 13
    for cells, v in zip(rows, verdict):
        assert cells == [
            v["criterion"],
            v["dof"],
            v["measured"],
            v["tolerance"],
            "pass" if v["pass"] else "fail",
        ]
    # The tracking tables of the run are there too, six rows each.
    assert page.locator("#tracking-dof tr").count() == 7
    assert page.locator("#tracking-actuator tr").count() == 7
    ctx.close()


def test_report_renders_the_same_in_an_offline_browser(report_dir, report_browser):
    ctx, page, _, seen = open_report(
        report_browser, report_dir / "report.html", offline=True
    )
    assert seen["errors"] == [] and seen["refused"] == []
    widths = page.eval_on_selector_all("img", "els => els.map(e => e.naturalWidth)")
    assert widths and all(w > 0 for w in widths)
    ctx.close()
