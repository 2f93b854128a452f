"""Confirm a diagnosis in MuJoCo: write the improved bench-rig model and replay the recording through it."""

from __future__ import annotations

import hashlib
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from model_gen.identified import generate
from model_gen.mjcf_mapping import EFFECTS
from model_gen.replay import replay_torque
from sysid.fit.metrics import nrmse
from sysid.fit.report import SCHEMA, check_report
from tribology import ComposedModel, CoulombViscous


def _fit_like_report(model_name: str, values: dict[str, float], model, source: dict[str, Any]) -> dict:
    """A checked fit report (in memory) holding a diagnosis's values, for :func:`model_gen.generate`."""
    params = {}
    for name, v in values.items():
        try:
            units = model.parameter(name).units
        except KeyError:
            units = ""
        params[name] = {"value": float(v), "units": units}
    report = {
        "schema": SCHEMA,
        "motor": "1",
        "model": model_name,
        "params": params,
        "provenance": {"inputs": [source], "generator": "ballbot diagnose"},
    }
    digest = hashlib.sha256(json.dumps(report, sort_keys=True).encode()).hexdigest()
    return check_report(report, f"diagnosis of {source['path']} ({model_name})", digest)


def _heldout(diag, recordings) -> list[tuple[Any, int, int]]:
    """The held-out segments the diagnosis scored (of its recordings: a DC motor's in torque-equivalent form)."""
    if diag.split is None:
        fraction = diag.report["holdout_fraction"]
        return [(r, int(round(r.n * (1.0 - fraction))), r.n) for r in recordings]
    return list(diag.split.test)


def mujoco_confirmation(diag, recordings, out_xml: str | Path | None, window_s: float = 0.25) -> dict[str, Any]:
    """Replay the held-out part of each recording on the MuJoCo bench rig, nominal vs improved.

    The replay restarts from the measured angle and velocity every ``window_s``
    seconds (a k-step-ahead prediction, the same for both models): a free run
    over many seconds lets the simulated angle drift from the measured one, which
    scrambles any angle-dependent torque such as cogging regardless of the model.
    Only effects with native MuJoCo elements are written; the others are named in
    ``not_native`` and the model keeps the refitted nominal values for them.
    """
    import mujoco

    final = diag.final
    offset = [e for e in final.effects if e.name == "latency" and final.values["delay"] < 0]  # a logging offset
    native = [e for e in final.effects if EFFECTS[e.name].native and e not in offset]
    skipped = [e.name for e in final.effects if not EFFECTS[e.name].native] + ["timing_offset" for _ in offset]
    improved_model = ComposedModel(native) if native else CoulombViscous()
    names = improved_model.parameter_names()
    values = {k: final.values[k] for k in names if k in final.values}
    if "Dc" in names and "Dc" not in values:  # e.g. asymmetry dropped: use the mean of the two directions
        values["Dc"] = 0.5 * (final.values.get("Dc_pos", 0.0) + final.values.get("Dc_neg", 0.0))
    base_vals = diag.report["baseline"]["params"]
    src = {"path": recordings[0].source, "sha256": recordings[0].sha256, "motor": recordings[0].motor}
    nominal = _fit_like_report("coulomb_viscous", base_vals, CoulombViscous(), src)
    improved = _fit_like_report(improved_model.name, values, improved_model, src)
    with tempfile.TemporaryDirectory() as tmp:
        out_nom = Path(tmp) / "nominal.xml"
        generate(nominal, kind="bench", out=out_nom, speed_seconds=0, tune=False)
        target = Path(out_xml) if out_xml else Path(tmp) / "improved.xml"
        generate(improved, kind="bench", out=target, speed_seconds=0, tune=False)
        m_nom = mujoco.MjModel.from_xml_path(str(out_nom))
        m_imp = mujoco.MjModel.from_xml_path(str(target))
    y, s_nom, s_imp = [], [], []
    for rec, a, b in _heldout(diag, recordings):
        starts = [a]
        while starts[-1] < b - 2:
            nxt = int(np.searchsorted(rec.t, rec.t[starts[-1]] + window_s))
            starts.append(min(max(nxt, starts[-1] + 2), b - 1))
        for i0, i1 in zip(starts[:-1], starts[1:]):
            t = rec.t[i0 : i1 + 1] - rec.t[i0]
            for mdl, acc in ((m_nom, s_nom), (m_imp, s_imp)):
                tr = replay_torque(mdl, t, rec.tau_cmd[i0 : i1 + 1], float(rec.q[i0]), float(rec.qd[i0]))
                acc.append(tr.qd[1:])
            y.append(rec.qd[i0 + 1 : i1 + 1])
    y = np.concatenate(y)
    keep = np.abs(y) < 0.995 * recordings[0].limits["qd_range"]
    before = nrmse(y[keep], np.concatenate(s_nom)[keep])
    after = nrmse(y[keep], np.concatenate(s_imp)[keep])
    return {
        "model": str(out_xml) if out_xml else None,
        "written_effects": [e.name for e in native],
        "not_native": skipped,
        "heldout_nrmse_nominal": before,
        "heldout_nrmse_improved": after,
        "confirmed": bool(after < before) if native else None,
        "method": f"held-out k-step-ahead replay, restarted from the measured state every {window_s:g} s",
    }
