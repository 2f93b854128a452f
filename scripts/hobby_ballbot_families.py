"""Twin logs that look like a real hobby ballbot's, through ``ballbot diagnose``: warnings, wiring, findings, verdict.

Validation harness behind docs/diagnosis.md, "Logs that look like a hobby ballbot's". Each case balances the
small duty-driven robot of data/robots/duty_ballbot.toml in the twin (rl.twin; pushes of 4-7 N, scaled to its
3 kg), writes the log as a hobby robot's loop does: a space-separated ``.txt`` of PWM duty, encoder angles and
rates, and ZYX Euler angles in degrees, no gyro. It is read back through a ``--columns`` map that derives the
gyro from the orientation and diagnosed with ``ballbot diagnose LOG --robot-config data/robots/duty_ballbot.toml
--columns MAP --json OUT``. The cases: clean; extra wheel viscous damping concealed (the twin built with a higher
wheel damping, diagnosed against the nominal config); duty saturation (an aggressive script); wheels 0 and 1
swapped in the log's columns; a fall (a big push at the end); an IMU re-zero (a yaw step in the written log).
A row says what was expected, the verdict, findings, warnings, exit code, whether the expectation held and
whether the verdict was never a wrong ``explained`` (``explained`` only with the concealed effect first).

    python scripts/hobby_ballbot_families.py [--seeds 5] [--duration 20] [--out docs/results/hobby_ballbot_families]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from ballbot.cli import main as ballbot_main
from model_gen.robot_config import load_robot_config
from rl.twin import BalanceScript, TwinRunOptions, nominal_setup, parse_effects, run_twin
from rl.twin.run import TwinFallError
from robot_sysid.diagnosis.wiring import WheelMapping
from robot_sysid.recording import RobotRecording

DUTY = "data/robots/duty_ballbot.toml"
DEG = math.pi / 180.0
EXTRA_DAMPING = 0.05  # N m s/rad at the wheel, concealed on top of the config's 0.002 (back-EMF 0.088)
REZERO_DEG = 80.0  # deg, the yaw step of the IMU re-zero
SWAP = WheelMapping((1, 0, 2), (1, 1, 1), (1, 1, 1))
COLUMNS = {  # the hobby log's columns -> the recording's fields; the gyro derived from the orientation
    "sep": "whitespace",
    "fields": {
        "t": "time_s",
        **{f"tau_cmd_{k}": f"pwm{k + 1}" for k in range(3)},
        **{f"q_{k}": f"enc{k + 1}_rad" for k in range(3)},
        **{f"qd_{k}": f"w{k + 1}_rads" for k in range(3)},
        "roll": {"column": "roll_deg", "scale": DEG},
        "pitch": {"column": "pitch_deg", "scale": DEG},
        "yaw": {"column": "yaw_deg", "scale": DEG},
        "gyro_x": {"derive": "orientation"},
        "gyro_y": {"derive": "orientation"},
        "gyro_z": {"derive": "orientation"},
    },
}
# name: what the diagnosis must produce (expect key), the concealed effect a finding must name (or None)
CASES = {
    "clean": ("no wrong explained; the derived-gyro warning; no_missing_physics or unexplained", None),
    "extra wheel damping": (f"wheel_viscous_damping named (+{EXTRA_DAMPING} N m s/rad)", "wheel_viscous_damping"),
    "duty saturation": ("the saturation warning", None),
    "wheels 0, 1 swapped": ("the wiring refusal (exit 2) with the map that swaps wheels 0 and 1 back", None),
    "fall": ("the fall warning, its span left out", None),
    f"IMU re-zero (+{REZERO_DEG:g} deg yaw)": ("the re-zero (orientation jump) warning", None),
}


def twin_log(case: str, seed: int, duration: float) -> RobotRecording:
    """The twin recording of ``case`` (before the log's own changes: column swap, yaw step)."""
    p = load_robot_config(DUTY)
    if case == "extra wheel damping":
        wm = p.wheel_motor
        p = dataclasses.replace(p, wheel_motor=dataclasses.replace(wm, damping=wm.damping + EXTRA_DAMPING))
    kw: dict = {"push_force": (4.0, 7.0)}
    if case == "duty saturation":  # station keeping against pushes the 2.4 N m stall torque barely holds
        kw = {"kinds": ("push",), "push_force": (7.0, 9.0), "push_time": (0.3, 0.4), "settle": (1.0, 1.5)}
    if case == "fall":  # station keeping, then one push it cannot take
        kw = {"lead": duration - 3.0, "kinds": ("push",), "push_force": (60.0, 80.0), "push_time": (0.2, 0.3)}
    script = BalanceScript(seed=seed, duration=duration, **kw)
    try:
        return run_twin(p, parse_effects([]), script, TwinRunOptions(seed=seed), setup=nominal_setup(p, 100.0))
    except TwinFallError as exc:
        return exc.recording  # up to the fall


def hobby_columns(rec: RobotRecording) -> dict[str, np.ndarray]:
    """What a hobby loop logs of ``rec``: time [s], PWM duty, encoder angles [rad] and rates [rad/s], roll, pitch,
    yaw [deg] (yaw unwrapped), no gyro."""
    rpy = rec.rpy()
    rpy[:, 2] = np.unwrap(rpy[:, 2])
    cols = {"time_s": rec.t}
    for k in range(3):
        cols |= {f"pwm{k + 1}": rec.tau_cmd[:, k], f"enc{k + 1}_rad": rec.q[:, k], f"w{k + 1}_rads": rec.qd[:, k]}
    return cols | {f"{a}_deg": np.degrees(rpy[:, i]) for i, a in enumerate(("roll", "pitch", "yaw"))}


def tip_over(cols: dict[str, np.ndarray], height: float, lie_s: float = 2.0) -> dict[str, np.ndarray]:
    """``cols`` of a twin run that aborted at 20 deg tilt, continued as the robot falls: the loop cuts the motors
    (duty 0, wheels still), the tilt grows along its last direction as a point mass ``height`` [m] above the
    floor contact falls (theta'' = g / height sin theta) to 80 deg, where the robot lies for ``lie_s`` [s].
    The twin stops at the abort; this tail is constructed, not simulated."""
    t, dt = cols["time_s"], float(np.median(np.diff(cols["time_s"])))
    tilt = np.radians(np.column_stack([cols["roll_deg"], cols["pitch_deg"]]))
    th, w = float(np.linalg.norm(tilt[-1])), float(np.linalg.norm(tilt[-1]) - np.linalg.norm(tilt[-2])) / dt
    u = tilt[-1] / th
    angles = []
    while th < math.radians(80.0):
        w += 9.81 / height * math.sin(th) * dt
        th += w * dt
        angles.append(min(th, math.radians(80.0)))
    angles += [math.radians(80.0)] * int(round(lie_s / dt))
    n = len(angles)
    out = {k: np.concatenate([v, np.full(n, v[-1])]) for k, v in cols.items()}
    out["time_s"] = np.concatenate([t, t[-1] + dt * np.arange(1, n + 1)])
    for k in (1, 2, 3):
        out[f"pwm{k}"][-n:] = 0.0
        out[f"w{k}_rads"][-n:] = 0.0
    out["roll_deg"][-n:], out["pitch_deg"][-n:] = (np.degrees(u[i] * np.array(angles)) for i in (0, 1))
    return out


def write_txt(cols: dict[str, np.ndarray], path: Path) -> None:
    """A space-separated text log with one header row."""
    np.savetxt(path, np.column_stack(list(cols.values())), fmt="%.9g", header=" ".join(cols), comments="")


def diagnose(log: Path, cmap: Path, out: Path) -> tuple[int, dict | None, str]:
    """``ballbot diagnose`` on the log: exit code, the report (None when none was written), stderr."""
    err = io.StringIO()
    argv = ["diagnose", str(log), "--robot-config", DUTY, "--columns", str(cmap), "--json", str(out)]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            rc = ballbot_main(argv)
        except SystemExit as exc:
            rc = int(exc.code or 0)
    report = json.loads(out.read_text()) if out.exists() else None
    return rc, report, err.getvalue().strip()


def held(case: str, rc: int, report: dict | None, stderr: str) -> bool:
    """Whether the diagnosis produced what ``case`` must produce."""
    warns = " ".join(report["warnings"]).lower() if report else ""
    if case == "clean":
        return rc == 0 and report["verdict"] in ("no_missing_physics", "unexplained") and "deriv" in warns
    if case == "extra wheel damping":
        return bool(report) and any(f["effect"] == "wheel_viscous_damping" for f in _findings(report))
    if case == "duty saturation":
        return "saturat" in warns
    if case == "wheels 0, 1 swapped":
        fit = suggested_map(stderr)
        wheel = {f: (fit or {}).get("fields", {}).get(f, {}) for f in ("tau_cmd_0", "tau_cmd_1", "q_0", "qd_1")}
        cols = {f: (v.get("column") if isinstance(v, dict) else v) for f, v in wheel.items()}
        return (
            rc == 2
            and report is None
            and cols == {"tau_cmd_0": "pwm2", "tau_cmd_1": "pwm1", "q_0": "enc2_rad", "qd_1": "w1_rads"}
        )
    if case == "fall":
        return "fall" in warns or "fell" in warns
    return "jump" in warns or "re-zero" in warns


def suggested_map(stderr: str) -> dict | None:
    """The ``--columns`` map a wiring refusal prints (None when it prints none)."""
    tag = "the column map that fits: "
    if tag not in stderr:
        return None
    return json.JSONDecoder().raw_decode(stderr[stderr.index(tag) + len(tag) :])[0]


def _findings(report: dict) -> list[dict]:
    return report["findings"] or report["partial_findings"]


def row(case: str, seed: int, duration: float, tmp: Path) -> dict:
    """One case: twin, hobby log, ``ballbot diagnose``, the row."""
    t0 = time.time()
    rec = twin_log(case, seed, duration)
    if case == "wheels 0, 1 swapped":
        rec = SWAP.apply(rec)
    log, cmap, out = tmp / f"{seed}_{case[:5]}.txt", tmp / "map.json", tmp / f"{seed}_{case[:5]}.json"
    cols = hobby_columns(rec)
    if case.startswith("IMU re-zero"):  # the IMU re-zeroed midway: its yaw steps by REZERO_DEG
        cols["yaw_deg"][cols["time_s"] >= cols["time_s"][-1] / 2] += REZERO_DEG
    if case == "fall":
        body = load_robot_config(DUTY)
        cols = tip_over(cols, body.body.torso_com_height + body.ball.radius)
    write_txt(cols, log)
    cmap.write_text(json.dumps(COLUMNS))
    out.unlink(missing_ok=True)
    rc, report, stderr = diagnose(log, cmap, out)
    expect, concealed = CASES[case]
    verdict = report["verdict"] if report else None
    names = [f["effect"] for f in _findings(report)] if report else []
    wrong = verdict == "explained" and (concealed is None or not report["findings"] or names[0] != concealed)
    return {
        "case": case,
        "seed": seed,
        "duration_s": round(float(cols["time_s"][-1] - cols["time_s"][0]), 2),
        "expected": expect,
        "verdict": verdict,
        "findings": names,
        "warnings": (report["warnings"][:3] if report else []),
        "n_warnings": len(report["warnings"]) if report else 0,
        "stderr": stderr.splitlines()[-1].split("; the column map that fits")[0][:400] if stderr else "",
        "suggested_columns": suggested_map(stderr),
        "exit_code": rc,
        "held": held(case, rc, report, stderr),
        "never_wrong_explained": not wrong,
        "seconds": round(time.time() - t0, 1),
    }


def markdown(rows: list[dict]) -> str:
    """The rows as a Markdown table."""
    lines = [
        "| case | seed | expected | verdict | findings | warnings (first 3) | exit | held | never a wrong explained |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        warns = "; ".join(w.split(".txt: ", 1)[-1][:100] for w in r["warnings"])
        warns = warns or (r["stderr"][:160] if r["stderr"] else "-")
        cells = [r["case"], r["seed"], r["expected"], r["verdict"] or "(refused)", ", ".join(r["findings"]) or "-"]
        cells += [warns.replace("|", "/"), r["exit_code"], "yes" if r["held"] else "**no**"]
        cells += ["yes" if r["never_wrong_explained"] else "**no**"]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[5], help="twin seeds")
    ap.add_argument("--duration", type=float, default=20.0, help="s of balance script per log (20-30)")
    ap.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES), help="cases to run")
    ap.add_argument("--out", default="docs/results/hobby_ballbot_families", help="rows go to OUT.json and OUT.md")
    ap.add_argument("--keep", default=None, help="folder that keeps each case's log, column map and report")
    args = ap.parse_args()
    out = Path(args.out)
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as d:
        where = Path(args.keep or d)
        where.mkdir(parents=True, exist_ok=True)
        for seed in args.seeds:
            for case in args.cases:
                rows.append(row(case, seed, args.duration, where))
                print(json.dumps(rows[-1]), flush=True)
                meta = {"robot": DUTY, "duration_s": args.duration, "columns": COLUMNS, "rows": rows}
                out.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n")
                out.with_suffix(".md").write_text(markdown(rows))
    ok = sum(r["never_wrong_explained"] for r in rows)
    print(f"{sum(r['held'] for r in rows)} of {len(rows)} held; {ok} of {len(rows)} never a wrong explained")


if __name__ == "__main__":
    main()
