"""Checks of a written HTML report: its numbers against the JSON report, and how a real browser renders it.

:func:`page_mismatches` compares every value the page tags with a JSON pointer (``data-path``) with the value
at that pointer in the report, as the page formats it (:func:`sysid.report.html.fmt_value`).
:func:`render_in_browser` loads the page in headless Chromium (Debian's ``chromium``), returns the DOM after
the scripts ran, every console message, and a screenshot; :func:`image_spread` says whether that screenshot
shows anything (the standard deviation of its pixels).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from html.parser import HTMLParser
from pathlib import Path

import numpy as np

from sysid.report.html import fmt_value, resolve

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


class _Tagged(HTMLParser):
    """Collects ``(data-path, text)`` of every element carrying a ``data-path``."""

    def __init__(self) -> None:
        super().__init__()
        self.found: list[tuple[str, str]] = []
        self._spans: list[tuple[str, list[str]] | None] = []  # open spans; None for one without a data-path

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "span":
            path = dict(attrs).get("data-path")
            self._spans.append((path, []) if path is not None else None)

    def handle_endtag(self, tag: str) -> None:
        if tag == "span" and self._spans:
            top = self._spans.pop()
            if top is not None:
                self.found.append((top[0], "".join(top[1])))

    def handle_data(self, data: str) -> None:
        for span in self._spans:
            if span is not None:
                span[1].append(data)


def page_values(page_html: str) -> list[tuple[str, str]]:
    """``(JSON pointer, shown text)`` of every report value on the page."""
    parser = _Tagged()
    parser.feed(page_html)
    return parser.found


def page_mismatches(page_html: str, report: dict) -> list[str]:
    """One line per value the page shows differently from the report (or at a pointer the report lacks)."""
    out = []
    for path, text in page_values(page_html):
        try:
            expected = fmt_value(resolve(report, path))
        except (KeyError, IndexError, ValueError, TypeError):
            out.append(f"{path}: on the page ({text!r}) but not in the report")
            continue
        if text != expected:
            out.append(f"{path}: page {text!r}, report {expected!r}")
    return out


def find_browser() -> str | None:
    """The first headless-capable Chromium on PATH, or None."""
    return next((p for name in BROWSERS if (p := shutil.which(name))), None)


@dataclass
class Rendered:
    """What the browser made of a page: the DOM after its scripts ran, its console messages, a screenshot."""

    dom: str
    console: list[str]
    screenshot: Path


def render_in_browser(page: str | Path, browser: str, out_dir: str | Path, timeout_s: float = 300.0) -> Rendered:
    """Load ``page`` in headless ``browser`` (a 1280 x 2000 window, 3 s of virtual time for the scripts);
    the screenshot goes into ``out_dir``. Console messages are the browser log's ``CONSOLE`` lines."""
    out = Path(out_dir)
    shot = out / (Path(page).stem + ".png")
    with tempfile.TemporaryDirectory(prefix="report-browser-") as profile:
        cmd = [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--no-first-run",
            f"--user-data-dir={profile}",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=3000",
            "--window-size=1280,2000",
            f"--screenshot={shot}",
            "--dump-dom",
            Path(page).resolve().as_uri(),
        ]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=False)
    console = [line for line in done.stderr.splitlines() if ":CONSOLE" in line]
    return Rendered(done.stdout, console, shot)


def image_spread(png: str | Path) -> float:
    """Standard deviation of a PNG's pixel values in [0, 1] (0 for a blank, single-colour image)."""
    import matplotlib.image

    return float(np.std(matplotlib.image.imread(str(png))[..., :3]))
