"""The HTML page builder: numbers shown as in the JSON report and traceable to it, keys added later still shown,
plotly's bundle inline once (offline), display thinning that keeps peaks and gaps, bad pages caught."""

from __future__ import annotations

import functools
import json
import re

import numpy as np
import pytest

from sysid.report.check import page_mismatches, page_values
from sysid.report.html import (
    PLOT_POINTS,
    Num,
    Page,
    Panel,
    Trace,
    flat_rows,
    fmt_value,
    merged,
    param_rows,
    pointer,
    resolve,
    thin,
    time_figure,
)
from sysid.report.sections import diagnosis_sections, verdict_line

REPORT = {
    "verdict": "explained",
    "params": {"J": {"value": 6.0e-4, "ci95": [5.99e-4, 6.01e-4], "units": "kg m^2", "std": 1e-7}},
    "findings": [{"effect": "cogging", "params": {"amplitude": 0.015, "harmonic": 12}, "mjcf": "dcmotor cogging"}],
    "not_tested": [{"effect": "latency", "reason": "the command changes too slowly: add steps or a chirp"}],
    "a/key~odd": {"nested": 1.2345678912},  # a key added later, with the characters a JSON pointer escapes
    "warnings": ["time gaps"],
    "provenance": {"tool": "ballbot-sysid", "inputs": [{"path": "x.csv", "sha256": "ab" * 32}]},
}


@functools.cache
def _page() -> str:
    """The test page, rendered once for the file (a plotly figure takes about a second)."""
    page = Page("test", *verdict_line(REPORT, "scores"))
    page.table("parameters", ["p", "v", "u", "ci", "std"], param_rows(REPORT["params"], "/params"))
    t = np.linspace(0.0, 60.0, 30000)
    fig = time_figure(
        [Panel("qd [rad/s]", [Trace("measured", t, np.sin(t), "measured", markers=True)])], shade=[(1, 2)]
    )
    page.figure("a plot", fig)
    page.figure("another plot", fig)
    diagnosis_sections(page, REPORT, ("params",))
    page.provenance(REPORT["provenance"], "/provenance", ["ballbot", "fit", "x.csv"])
    return page.render()


def test_page_numbers_are_the_reports_and_every_key_is_shown():
    html = _page()
    assert page_mismatches(html, REPORT) == []
    paths = {p for p, _ in page_values(html)}
    # parameters with their 95 % interval, findings' parameters, the reasons, a key no section knows, provenance
    for p in ("/params/J/value", "/params/J/ci95/1", "/findings/0/params/harmonic", "/not_tested/0/reason"):
        assert p in paths
    assert pointer("a/key~odd", "nested") in paths and resolve(REPORT, pointer("a/key~odd", "nested")) == 1.2345678912
    assert "/provenance/inputs/0/sha256" in paths
    assert "1.23457" in html and "ballbot fit x.csv" in html and "verdict: explained" in html


def test_a_wrong_number_on_the_page_is_caught():
    html = _page()
    changed = json.loads(json.dumps(REPORT))
    changed["params"]["J"]["ci95"][1] = 6.02e-4
    assert page_mismatches(html, changed) == ["/params/J/ci95/1: page '0.000601', report '0.000602'"]
    del changed["findings"]
    assert any("not in the report" in m for m in page_mismatches(html, changed))


def test_plotly_is_inline_once_and_nothing_is_fetched():
    html = _page()
    assert html.count("plotly.js v") == 1  # the bundle's banner: written with the first figure only
    assert html.count('class="plotly-graph-div"') == 2
    from plotly.offline import get_plotlyjs

    bundle = get_plotlyjs()
    assert bundle in html  # plotly.js itself, inline
    rest = html.replace(bundle, "")  # the page and plotly's figure scripts fetch no script, style or image
    assert re.search(r"(src|href)\s*=\s*[\"']?(https?:)?//", rest) is None


def test_thinning_keeps_peaks_gaps_and_the_ends():
    x = np.arange(100000, dtype=float)
    y = np.zeros_like(x)
    y[31337], y[77777] = 5.0, -3.0  # single-sample spikes
    y[50000] = np.nan  # a gap between segments
    xt, yt = thin(x, y)
    assert xt.size <= PLOT_POINTS + 2 * (PLOT_POINTS // 4) and xt[0] == 0 and xt[-1] == 99999
    assert 5.0 in yt and -3.0 in yt and np.isnan(yt).sum() == 1 and np.all(np.diff(xt) > 0)
    short = np.arange(10.0)
    assert np.array_equal(thin(short, short)[1], short)


@pytest.mark.parametrize("value, shown", [(None, "–"), (True, "yes"), (0.1 + 0.2, "0.3"), (12, "12"), ("a", "a")])
def test_values_are_written_one_way(value, shown):
    assert fmt_value(value) == shown


def test_flat_rows_reach_every_leaf():
    rows = flat_rows({"a": {"b": [1, 2], "c": [{"d": 3.5}]}}, "/x")
    assert [(k, n.path) for k, n in rows] == [("a.b", "/x/a/b"), ("a.c[0].d", "/x/a/c/0/d")]
    assert all(isinstance(n, Num) for _, n in rows)


def test_overlapping_shading_is_merged():
    assert merged([(3.0, 4.0), (1.0, 2.0), (1.5, 2.5), (4.0, 5.0)]) == [(1.0, 2.5), (3.0, 5.0)]
