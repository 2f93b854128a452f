"""The HTML page of every fit and diagnosis kind, made by ``--report`` next to ``--json``: the numbers on the
page are the JSON report's, plotly is inline, and headless Chromium (Debian's ``chromium``, installed by
``.ci/run`` where missing) draws every plot without a console message into a screenshot that is not blank.

The recordings are short (a 10 s robot twin, four 3 s emulated servo logs for the fit and two of them for the
diagnosis) to keep the suite's time; the page of a 60 s robot recording and its size are in docs/reports.md.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from ballbot.cli import main
from sysid.report.check import find_browser, image_spread, page_mismatches, page_values, render_in_browser

pytestmark = pytest.mark.slow  # fits and diagnoses of every kind, then a browser per page: about a minute

ROOT = Path(__file__).resolve().parents[2]
CSV = ROOT / "data" / "recordings" / "ramp_synthetic_a.csv"


def _servo_logs(tmp: Path, trajectories: tuple[str, ...] = ("lift_and_drop", "sin_sin")) -> list[Path]:
    """Emulated servo + pendulum logs (BAM JSON): ``trajectories`` at firmware kp 8 and 32, 3 s each at 250 Hz."""
    from sysid.experiment.servo import emulated_servo_log
    from sysid.recording.bam_json import write_bam_json

    paths = []
    for kp, seed in ((8.0, 0), (32.0, 1)):
        for trajectory in trajectories:
            friction, motor = {"J": 0.004, "Dc": 0.08, "Dv": 0.02}, {"kt": 1.3, "R": 2.4}
            rec, load = emulated_servo_log(
                "mx64", kp, trajectory, friction=friction, motor=motor, seed=seed, firmware_hz=250.0, duration=3.0
            )
            paths.append(write_bam_json(tmp / f"mx64_{trajectory}_kp{kp:g}.json", rec, load))
    return paths


def _dc_csv(tmp: Path) -> Path:
    """A duty-driven DC motor recording (12 V supply, kt and R in the metadata) as CSV."""
    import numpy as np

    from sysid.experiment.profiles import RampExperiment
    from sysid.experiment.synthetic import synthetic_voltage_recording
    from sysid.recording.csv_file import write_csv
    from tribology import SensorSpec

    up = RampExperiment(rate=0.05, peak=0.15, rest=0.0, directions="pos", lead=0.0).profile(250.0)
    steps = [np.full(150, d) for d in (0.3, 0.7, 0.95, 0.2, -0.3, -0.7, -0.95, -0.2)]
    duty = np.concatenate([np.zeros(200), up[: up.size // 2], *steps, np.zeros(200), -up])
    truth = dict(J=2e-3, Dc=0.03, Dv=0.002, kt=0.3, R=3.0)
    rec = synthetic_voltage_recording(truth, duty, 12.0, known=("kt", "R"), sensor=SensorSpec(rate_hz=250.0), seed=0)
    return write_csv(tmp / "dc.csv", rec)


def _motor_csv(tmp: Path) -> Path:
    """A motor with concealed cogging on the bench simulator (the demo's diagnosis stage, without the CAN bus)."""
    from ballbot.demo import CONCEALED_COGGING, EMULATED_TRUTH
    from sysid.experiment.profiles import RampExperiment
    from sysid.experiment.synthetic import synthetic_recording
    from sysid.recording.csv_file import write_csv
    from tribology import Cogging, ComposedModel

    rec = synthetic_recording(
        {**EMULATED_TRUTH, **CONCEALED_COGGING},
        RampExperiment(rate=0.05, peak=0.15, cycles=1, rest=0.8),
        model=ComposedModel([Cogging()]),
        seed=2,
    )
    return write_csv(tmp / "motor.csv", rec)


def _robot_mcap(tmp: Path) -> Path:
    """10 s of the emulated robot balancing with a weak wheel."""
    path = tmp / "robot.mcap"
    argv = ["log", "--experiment", "balance", "--twin-effect", "wheel_torque_scale_1=0.8", "--duration", "10"]
    assert main([*argv, "--seed", "13", "--out", str(path)]) == 0
    return path


CASES = {  # kind -> (command, inputs maker, extra options)
    "motor-fit": ("fit", lambda tmp: [CSV], []),
    "dc-motor-fit": ("fit", lambda tmp: [_dc_csv(tmp)], []),
    "servo-fit": ("fit", lambda tmp: _servo_logs(tmp), ["--holdout-by", "kp"]),
    "motor-diagnosis": ("diagnose", lambda tmp: [_motor_csv(tmp)], []),
    # the free fall at both gains: 3.8 s instead of 15.8 s with the sin_sin logs too, and a not-tested section
    "servo-diagnosis": ("diagnose", lambda tmp: _servo_logs(tmp, ("lift_and_drop",)), []),
    "robot-diagnosis": ("diagnose", lambda tmp: [_robot_mcap(tmp)], ["--stride", "0.5"]),
}
BROWSER_CASES = ("motor-fit", "motor-diagnosis", "servo-diagnosis", "robot-diagnosis")  # one per page builder


@pytest.fixture(scope="module")
def pages(tmp_path_factory) -> dict[str, tuple[Path, dict, str]]:
    """Per kind: the page's path, the JSON report written with it, and the command's output."""
    out = {}
    for kind, (command, inputs, extra) in CASES.items():
        tmp = tmp_path_factory.mktemp(kind)
        page, report = tmp / f"{kind}.html", tmp / f"{kind}.json"
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = main([command, *map(str, inputs(tmp)), *extra, "--json", str(report), "--report", str(page)])
        assert rc == 0, (kind, buf.getvalue()[-2000:])
        out[kind] = (page, json.loads(report.read_text()), buf.getvalue())
    return out


@pytest.mark.parametrize("kind", list(CASES))
def test_page_numbers_are_the_json_reports(pages, kind):
    page, report, stdout = pages[kind]
    html = page.read_text()
    assert f"HTML report: {page}" in stdout
    shown = page_values(html)
    assert len(shown) > 40 and page_mismatches(html, report) == []
    paths = {p for p, _ in shown}
    assert "/provenance/inputs/0/sha256" in paths and "id='verdict'" in html
    if kind.endswith("fit"):
        assert any(p.endswith("/ci95/0") for p in paths)  # parameters with their 95 % intervals
    else:
        assert f"verdict: {report['verdict']}" in html and "Not tested: what the recording cannot show" in html
        assert any(p.startswith("/not_tested/") for p in paths) == bool(report["not_tested"])
    if kind == "robot-diagnosis":
        assert any(p.startswith("/tested_one_way/") for p in paths) and "Predictions from the held-out" in html
    assert page.stat().st_size < 6e6  # plotly's bundle is 4.7 MB of it


@pytest.fixture(scope="module")
def browser() -> str:
    path = find_browser()
    if path is None:
        pytest.skip("no headless Chromium on PATH (Debian: apt-get install chromium; .ci/run installs it)")
    return path


@pytest.mark.parametrize("kind", BROWSER_CASES)
def test_chromium_draws_every_plot_without_a_console_message(pages, browser, kind, tmp_path):
    page, report, _ = pages[kind]
    html = page.read_text()
    shown = render_in_browser(page, browser, tmp_path)
    assert shown.console == []
    plots = html.count('class="plotly-graph-div"')
    assert plots >= 1 and shown.dom.count('class="main-svg"') >= plots  # plotly drew an SVG in each plot div
    assert page_mismatches(shown.dom, report) == []  # the numbers as the browser shows them
    assert image_spread(shown.screenshot) > 0.05  # not a blank page
