"""BAM's XL330 pendulum logs, bundled gzip-compressed: read unchanged, the same as the plain JSON, one-line errors."""

from __future__ import annotations

import gzip
import hashlib
from pathlib import Path

import numpy as np
import pytest

from ballbot.cli import main
from sysid.recording.load import load_recordings
from tribology.servo import servo_family

DATA = Path(__file__).resolve().parents[3] / "data" / "recordings" / "bam_xl330"
LOGS = sorted(DATA.glob("*.json.gz"))


def test_sixteen_logs_decompress_to_the_published_files():
    sums = dict(reversed(line.split()) for line in (DATA / "SHA256SUMS").read_text().splitlines())
    assert len(LOGS) == 16 and len(sums) == 16
    for path in LOGS:
        assert hashlib.sha256(gzip.decompress(path.read_bytes())).hexdigest() == sums[path.name[:-3]]
    assert (DATA / "LICENSE").read_text().lstrip().startswith("Apache License")


def test_every_log_reads_as_an_xl330_servo_recording():
    recs = [r for p in LOGS for r in load_recordings(p)]
    assert len(recs) == 16
    assert sorted({r.meta["servo"]["kp"] for r in recs}) == [100.0, 200.0, 400.0, 800.0]
    assert {r.meta["trajectory"] for r in recs} == {"sin_sin", "lift_and_drop", "up_and_down", "sin_time_square"}
    for r in recs:
        assert r.meta["servo"]["family"] == "xl330" and r.meta["input"] == "servo"
        assert r.supply_v is not None and 5.0 < r.supply_v.min() <= r.supply_v.max() < 10.0  # measured, V
        for note in r.validate():  # a software-timed host loop (3.5-5.3 ms) and the 885-count PWM limit
            assert "jittered time stamps" in note or "duty saturated" in note, note


def test_gzip_and_plain_json_give_the_same_recording(tmp_path):
    plain = tmp_path / LOGS[1].name[:-3]
    plain.write_bytes(gzip.decompress(LOGS[1].read_bytes()))
    a, b = load_recordings(LOGS[1])[0], load_recordings(plain)[0]
    for name in ("t", "q", "qd", "goal_position", "torque_enable", "supply_v", "tau_cmd"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_the_firmware_voltage_uses_bam_s_xl330_gain():
    rec = load_recordings(LOGS[0])[0]
    k = 200
    duty = np.clip(100 * servo_family("xl330").error_gain * (rec.goal_position[k] - rec.q[k]), -1.0, 1.0)
    assert rec.tau_cmd[k] == pytest.approx(duty * rec.supply_v[k])
    assert servo_family("xl330").error_gain == pytest.approx(4096 / (2 * np.pi) / (256 * 885))


@pytest.mark.parametrize(
    "content, needle",
    [(b"\x1f\x8b\x08\x00garbage", "not a readable gzip file"), (gzip.compress(b"{oops", mtime=0), "not valid JSON")],
    ids=["truncated-gzip", "gzip-of-bad-json"],
)
def test_a_broken_gzip_log_is_one_line(capsys, tmp_path, content, needle):
    path = tmp_path / "bad.json.gz"
    path.write_bytes(content)
    code = main(["fit", str(path)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err
