"""``--report OUT.html``: the option's check (before any work) and the page of each fit or diagnosis kind; what
``ballbot diagnose`` shows of a diagnosis (text, plots, JSON report, page).

The page is built from the same JSON-safe report dict the command writes with ``--json`` (so the numbers on
the page are the report's), plus the traces the fit or diagnosis computed; :mod:`sysid.report.html` is the
page builder and each kind's sections live with the code that knows its data.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Protocol

from ballbot.paths import OutputPathError, output_file
from sysid.output import jsonable


def report_file(path: str | None, option: str = "--report") -> Path | None:
    """``path`` as the HTML page to write, or None: refused (one line) onto a directory or into a folder that
    does not exist (the page is written into an existing folder; ``--json`` and ``--plots`` create theirs)."""
    if path is None:
        return None
    p = Path(path)
    if p.is_dir():
        raise OutputPathError(f"{option} {p}: is a directory; give a file name such as {p / 'report.html'}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise OutputPathError(f"{option} {p}: folder {parent} does not exist; create it or write elsewhere")
    if not parent.is_dir():
        raise OutputPathError(f"{option} {p}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"{option} {p}: folder {parent} is not writable")
    return output_file(path, option)


def write_fit_page(path: str | Path, report: dict, results: dict) -> Path:
    """Write the HTML page of a fit (``report`` as written by ``--json``, ``results`` the fits); its path."""
    from sysid.fit.html import fit_page

    return fit_page(jsonable(report), results).write(path)


def write_diagnosis_page(path: str | Path, diagnosis: Any) -> Path:
    """Write the HTML page of a motor, servo or robot diagnosis run (``diagnosis.report`` made JSON-safe, as
    ``--json`` writes it); its path."""
    from model_gen.motor_diagnosis import MotorDiagnosisRun
    from model_gen.servo_diagnosis import ServoDiagnosisRun
    from robot_sysid.diagnosis.run import RobotDiagnosisRun

    report = jsonable(diagnosis.report)
    if isinstance(diagnosis, MotorDiagnosisRun):
        from sysid.diagnosis.html import motor_diagnosis_page

        page = motor_diagnosis_page(report, diagnosis.diagnosis, diagnosis.recordings[0].dt)
    elif isinstance(diagnosis, ServoDiagnosisRun):
        from sysid.diagnosis.servo_html import servo_diagnosis_page

        page = servo_diagnosis_page(report, diagnosis.recordings)
    elif isinstance(diagnosis, RobotDiagnosisRun):
        from robot_sysid.diagnosis.html import robot_diagnosis_page

        page = robot_diagnosis_page(report, diagnosis.result)
    else:
        raise TypeError(f"no HTML page for {type(diagnosis).__name__}")
    return page.write(path)


class Diagnosis(Protocol):
    """What each kind's diagnosis gives the command: the report, its console text, its plots."""

    @property
    def report(self) -> dict: ...

    def text(self) -> str: ...

    def plots(self, out_dir: str) -> list[Path]: ...


def show_diagnosis(diagnosis: Diagnosis, plots_dir: str | None, json_path: str | None, page: str | None) -> int:
    """Print a diagnosis (``text()``), write its plots (``plots(dir)``) into ``plots_dir``, its JSON ``report`` to
    ``json_path`` and its HTML page to ``page`` when given; the exit status (0)."""
    print(diagnosis.text())
    if plots_dir:
        paths = diagnosis.plots(plots_dir)
        print("plots: " + ", ".join(str(p) for p in paths))
    if json_path:
        from sysid.output import write_json

        write_json(json_path, diagnosis.report)
        print(f"diagnosis report: {json_path}")
    if page:
        print(f"HTML report: {write_diagnosis_page(page, diagnosis)}")
    return 0
