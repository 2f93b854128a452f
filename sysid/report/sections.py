"""Sections every diagnosis page shares, built from the diagnosis report's common keys (motor, servo, robot).

A diagnosis report has a ``verdict``, ``findings`` (each with its evidence and its MJCF element), what was
tested, what could not be tested (``not_tested``) or only in one direction (``tested_one_way``), with the
reasons, ``warnings`` and ``provenance``. :func:`diagnosis_sections` adds a table for each of these that the
report has, and one for every other top-level key the page's own sections do not show.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from sysid.report.html import Num, Page, flat_rows, pointer

TONES = {"explained": "good", "no_missing_physics": "good", "unexplained": "bad"}

LISTS = (  # (report key, section title, leading columns, note)
    ("findings", "Findings: accepted effects, their evidence and MJCF element", ("effect", "params", "mjcf"), ""),
    ("partial", "Partial findings (improve the fit but do not explain the residual)", ("effect",), ""),
    ("proposals", "Proposed terms outside the effect vocabulary", (), ""),
    ("tested", "Every effect tested", ("effect", "accepted"), ""),
    (
        "not_tested",
        "Not tested: what the recording cannot show, and why",
        ("effect", "reason"),
        "The reason names the excitation a recording needs before the effect can be tested.",
    ),
    (
        "tested_one_way",
        "Tested one way only (a change in the other direction cannot show)",
        ("effect", "reason"),
        "The reason names the excitation a recording needs before the other direction can be tested.",
    ),
)
COMMON = tuple(k for k, *_ in LISTS) + ("verdict", "warnings", "provenance", "schema")


def verdict_line(report: dict, scores: str) -> tuple[str, str]:
    """``"verdict: <verdict>; <scores>"`` and its tone (good, bad or neutral) for :class:`Page`."""
    verdict = str(report.get("verdict", "?"))
    return f"verdict: {verdict}; {scores}", TONES.get(verdict, "neutral")


def diagnosis_sections(page: Page, report: dict, shown: Iterable[str] = ()) -> None:
    """Add the shared sections of ``report`` to ``page``: the lists of :data:`LISTS` it has, then a table of
    every other top-level key; keys in ``shown`` (the page's own sections) are left out of both. Keys added to
    the report later appear in that last table."""
    shown = set(shown)
    for key, title, first, note in LISTS:
        if key in report and key not in shown:
            page.records(title, report[key], pointer(key), first, note)
    skip = set(COMMON) | shown
    rest = flat_rows({k: v for k, v in report.items() if k not in skip})
    if rest:
        page.table("Further results", ["item", "value"], rest)


def warnings_section(page: Page, report: dict) -> None:
    """The report's ``warnings`` (about the recording and the fit), one row each; "none" when empty."""
    items: Sequence[Any] = report.get("warnings") or []
    page.table("Warnings", ["warning"], [[Num(w, pointer("warnings", i))] for i, w in enumerate(items)])
