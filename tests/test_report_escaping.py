"""Scenario text in ``quadsim report``'s page of a run is text, never markup.

A scenario whose name, description and comments hold ``<script>alert(1)</script>`` and
``"><img src=x onerror=alert(1)>`` is flown with ``quadsim run`` and reported. The page,
parsed here with the standard library's HTML parser, holds no element those strings would
make if written unescaped, and shows each exactly as written, as text: in the title and
heading (the name), under the heading (the description), in the table of run.json and in
the scenario file's source. In headless Chromium (as tests/test_report_browser.py opens
pages) no dialog opens and the DOM holds no injected element.
"""

from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path

import pytest

from cli_helpers import run_cli
from test_report_browser import CHROMIUM, FLAGS, TIMEOUT_MS, VIEWPORT, _browser_or_skip

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = "<script>alert(1)</script>"
IMAGE = '"><img src=x onerror=alert(1)>'
#: A run's name names its default folder: no "/" (so the script tag goes in the description).
NAME = f"x{IMAGE}"
DESCRIPTION = f"{SCRIPT} and {IMAGE}"
COMMENT = f"# {SCRIPT} {IMAGE}"


class Page(HTMLParser):
    """Every element's tag and attributes, and the text inside each tag of interest."""

    def __init__(self, text: str):
        super().__init__(convert_charrefs=True)
        self.elements: list[tuple[str, dict]] = []
        self.text: dict[str, list[str]] = {}
        self._open: list[str] = []
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        self.elements.append((tag, dict(attrs)))
        if tag not in ("meta", "br", "link", "img", "input"):
            self._open.append(tag)

    def handle_endtag(self, tag):
        if tag in self._open:
            del self._open[len(self._open) - 1 - self._open[::-1].index(tag) :]

    def handle_data(self, data):
        for tag in set(self._open):
            self.text.setdefault(tag, []).append(data)

    def joined(self, tag: str) -> str:
        return "".join(self.text.get(tag, []))


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    """``quadsim run`` of a 1 s seed flight with the hostile text, then ``quadsim report``."""
    folder = tmp_path_factory.mktemp("escaping")
    text = (ROOT / "scenarios" / "seed.toml").read_text(encoding="utf-8")
    for old in ('name = "seed"\n', "duration = 10.0 "):
        assert text.count(old) == 1, old
    text = text.replace('name = "seed"\n', f"name = {toml_string(NAME)}\n", 1)
    text = text.replace("duration = 10.0 ", "duration = 1.0 ", 1)
    # The description line follows the name; the comment is the file's first line.
    lines = text.splitlines()
    assert lines[4].startswith("description = ")
    lines[4] = f"description = {toml_string(DESCRIPTION)}"
    scenario = folder / "hostile.toml"
    scenario.write_text("\n".join([COMMENT, *lines]) + "\n", encoding="utf-8")
    out = folder / "run"
    flown = run_cli("run", str(scenario), "--out", str(out))
    assert flown.returncode == 0, flown.stderr
    reported = run_cli("report", str(out))
    assert reported.returncode == 0, reported.stderr
    return out / "report.html"


def toml_string(text: str) -> str:
    """A TOML basic string of ``text`` (which holds no backslash or control character)."""
    assert "\\" not in text and all(c >= " " for c in text)
    return '"' + text.replace('"', '\\"') + '"'


def test_the_page_shows_the_scenario_text_as_text(report):
    source = report.read_text(encoding="utf-8")
    # Written unescaped, the strings would be markup; escaped, the source has neither.
    assert SCRIPT not in source and "<img" not in source
    page = Page(source)
    assert not [attrs for tag, attrs in page.elements if tag == "img"]
    assert not [attrs for _, attrs in page.elements if any(k.startswith("on") for k in attrs)]
    scripts = page.joined("script")
    assert "alert(1)" not in scripts
    # Each string once as written, as the text where the report shows it.
    assert page.joined("title") == f"quadsim report: {NAME}"
    assert page.joined("h1") == f"quadsim report: {NAME}"
    assert DESCRIPTION in page.joined("p")  # the subtitle
    cells = page.joined("td")
    assert NAME in cells and DESCRIPTION in cells  # run.json's table
    shown_file = page.joined("pre")
    assert shown_file.startswith(COMMENT + "\n")
    assert f"description = {toml_string(DESCRIPTION)}" in shown_file


def test_no_script_runs_and_nothing_is_injected_in_chromium(report):
    pytest.importorskip("plotly", reason="quadsim report needs plotly (the view extra)")
    sync_playwright = _browser_or_skip()
    dialogs: list[str] = []
    errors: list[str] = []
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=str(CHROMIUM), args=FLAGS, headless=True
        )
        try:
            page = browser.new_page(viewport=VIEWPORT)
            page.set_default_timeout(TIMEOUT_MS)

            def on_dialog(dialog):
                dialogs.append(f"{dialog.type}: {dialog.message}")
                dialog.dismiss()

            page.on("dialog", on_dialog)
            page.on("pageerror", lambda error: errors.append(str(error)))
            page.goto(report.resolve().as_uri(), wait_until="load")
            # Both plots drawn: any script of the page's has run by then.
            page.wait_for_function("() => window.quadsimPlotsDrawn === 2", timeout=TIMEOUT_MS)
            page.wait_for_timeout(500)  # an <img src=x> would have failed to load by now
            found = page.evaluate(
                """() => ({
                    images: document.querySelectorAll('img').length,
                    handlers: Array.from(document.querySelectorAll('*')).filter(
                        e => Array.from(e.attributes).some(a => a.name.startsWith('on'))
                    ).length,
                    alerts: Array.from(document.scripts).filter(
                        s => s.textContent.includes('alert(1)')).length,
                    title: document.title,
                    heading: document.querySelector('h1').textContent,
                    subtitle: document.querySelector('.subtitle').textContent,
                })"""
            )
        finally:
            browser.close()
    assert dialogs == []
    assert errors == []
    assert found["images"] == 0 and found["handlers"] == 0 and found["alerts"] == 0
    assert found["title"] == found["heading"] == f"quadsim report: {NAME}"
    assert DESCRIPTION in found["subtitle"]
