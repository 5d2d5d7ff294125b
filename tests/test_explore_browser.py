"""granmix explore in a real browser: Debian's headless Chromium driven by Playwright.

Skipped where /usr/bin/chromium is absent, except under CI (the CI script
installs it), where its absence is a failure.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from granmix.cli import main
from granmix.explore._server import running
from granmix.explore import create_app

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def _need_browser():
    missing = []
    if not CHROMIUM.exists():
        missing.append(str(CHROMIUM))
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("the playwright package")
    if missing:
        message = "explore browser test needs " + " and ".join(missing)
        if os.environ.get("CI"):
            pytest.fail(message + " (.ci/run installs it)")
        pytest.skip(message)


@pytest.fixture(scope="module")
def browser():
    _need_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    cache = tmp_path_factory.mktemp("explore-cache")
    with running(create_app(cache_dir=cache)) as url:
        yield url


def cli_ratio(capsys, *args) -> float:
    with pytest.raises(SystemExit) as info:
        main(["ratio", *args, "--json"])
    assert info.value.code == 0
    return json.loads(capsys.readouterr().out)["temperature_ratio"]


def revision(page) -> int:
    return int(page.get_attribute("#plot", "data-revision") or 0)


def wait_redraw(page, before: int):
    page.wait_for_function(f"Number(document.getElementById('plot').dataset.revision) > {before}",
                           timeout=20000)


def curve_y(page):
    return page.evaluate("document.getElementById('plot').data[0].y")


def test_page_in_chromium(browser, server, capsys):
    page = browser.new_page(viewport={"width": 1300, "height": 900})
    problems = []
    page.on("pageerror", lambda exc: problems.append(str(exc)))
    outside = []
    local = (server, "blob:" + server, "data:")
    page.on("request", lambda req: None if req.url.startswith(local) else outside.append(req.url))

    # a URL with parameters shows that point: the value of granmix ratio
    page.goto(server + "?dim=3&mass=1,3.6&alpha=0.85&heating=white-noise")
    wait_redraw(page, 0)
    expected = cli_ratio(capsys, "--dim", "3", "--mass", "1", "3.6", "--alpha", "0.85",
                         "--heating", "white-noise")
    shown = page.text_content("#temperature-ratio")
    assert shown == f"{expected:.6g}" == "0.700665"  # six significant digits
    assert int(page.get_attribute("#plot", "data-points")) >= 200
    assert page.input_value("#alpha") == "0.85"
    assert page.evaluate("document.getElementById('plot').data[1].x[0]") == 0.85

    # change a control: the value, the curve and the URL follow
    before, y_before = revision(page), curve_y(page)
    page.select_option("#x", "mass-ratio")
    wait_redraw(page, before)
    assert curve_y(page) != y_before
    before = revision(page)
    page.fill("#species-rows tr:nth-child(2) .mass", "2")
    wait_redraw(page, before)
    expected2 = cli_ratio(capsys, "--mass", "1", "2", "--alpha", "0.85")
    assert float(page.text_content("#temperature-ratio")) == float(f"{expected2:.6g}")
    assert "mass=1,2" in page.url and "x=mass-ratio" in page.url
    assert page.input_value("#share-url") == page.url
    page.click("#copy-link")
    page.wait_for_function("document.getElementById('copy-status').textContent.length > 0")

    # a bad value: an inline message next to the control, no number shown
    page.fill("#alpha", "1.5")
    page.wait_for_function("document.getElementById('error-alpha').textContent.length > 0")
    assert "alpha" in page.text_content("#error-alpha")
    assert "[0, 1]" in page.text_content("#error-alpha")
    assert "\u2014" == page.text_content("#temperature-ratio")
    assert "invalid" in page.get_attribute("#alpha", "class")

    # two bad values: both marked, each with its own message
    page.fill("#xmax", "abc")
    page.wait_for_function("document.getElementById('error-xmax').textContent.length > 0")
    assert "alpha" in page.text_content("#error-alpha")
    assert "invalid" in page.get_attribute("#xmax", "class")
    assert page.text_content("#point-message") == "fix the marked values"
    page.fill("#xmax", "")
    page.wait_for_function("document.getElementById('error-xmax').textContent.length == 0")

    # back to a good value, then a short DSMC check draws its point with an error bar
    before = revision(page)
    page.fill("#alpha", "0.85")
    wait_redraw(page, before)
    assert page.text_content("#error-alpha") == ""
    page.fill("#particles", "400")
    page.fill("#collisions", "8")
    before = revision(page)
    page.click("#dsmc-run")
    # long only where the numba kernels are compiled for the first time (a cold cache)
    page.wait_for_function("document.getElementById('dsmc-result').textContent.includes('z =')",
                           timeout=900000)
    wait_redraw(page, before)
    traces = page.evaluate("document.getElementById('plot').data.map(t => t.name)")
    assert "DSMC" in traces
    dsmc = page.evaluate("document.getElementById('plot').data.find(t => t.name == 'DSMC')")
    assert dsmc["x"] == [2.0] and dsmc["error_y"]["array"][0] > 0
    assert abs(float(page.get_attribute("#dsmc-result", "data-z"))) < 6
    assert page.evaluate("document.getElementById('dsmc-progress').value") == 1

    # exports: the figure as SVG and PNG (drawn by plotly.js in the page), the curve as CSV
    for button, head in (("#export-svg", b"<svg"), ("#export-png", b"\x89PNG")):
        with page.expect_download() as info:
            page.click(button)
        assert Path(info.value.path()).read_bytes().startswith(head)
    with page.expect_download() as info:
        page.click("#export-csv")
    assert Path(info.value.path()).read_text().startswith("mass-ratio,T1/T2\n")

    assert not problems, problems
    assert not outside, outside  # offline: every request went to granmix's own server
    page.close()
