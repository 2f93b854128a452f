"""Plot a held-out BAM XL330 log: measured angle against our baseline and an effect's model, fitted on other gains.

Both models are fitted on the training logs alone (:func:`sysid.fit.servo.servo_heldout_fit`; the effect
started from the baseline's training values with the effect at its null, as the diagnosis screens it) and
simulated in closed loop over the held-out log from its first sample. Default: fit on kp 100/200,
plot kp 400 sin_sin (``2026-01-15_10h29m14``), effect ``backdrive_asymmetry``.

    python3 scripts/bam_xl330_plot.py --out docs/results/bam_xl330_heldout.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sysid.fit.servo import servo_heldout_fit, servo_models
from sysid.fit.servo_sim import servo_run, simulate_batch
from sysid.output import pyplot, save_figure
from sysid.recording.load import load_recordings
from tribology import effect_by_name

DATA = Path(__file__).resolve().parents[1] / "data" / "recordings" / "bam_xl330"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="PNG to write")
    ap.add_argument("--heldout", default="400,800", help="kp values held out (',' between)")
    ap.add_argument("--log", default="2026-01-15_10h29m14", help="the held-out log to plot (file stem)")
    ap.add_argument("--effect", default="backdrive_asymmetry", help="the effect added to the baseline")
    args = ap.parse_args(argv)
    recs = [r for p in sorted(DATA.glob("*.json.gz")) for r in load_recordings(p)]
    base = servo_heldout_fit(recs, (), holdout_by="kp", holdout_value=args.heldout)
    values = dict(base.heldout["train_params"])
    warm = {**values, **effect_by_name(args.effect).null(values)}
    eff = servo_heldout_fit(recs, (args.effect,), holdout_by="kp", holdout_value=args.heldout, warm=warm)
    rec = next(r for r in recs if Path(r.source).name.startswith(args.log))
    run = servo_run(rec)
    fig, (ax, bx) = pyplot().subplots(2, 1, figsize=(9, 6), sharex=True)
    ax.plot(run.t, rec.q, "k", lw=1.2, label="measured")
    ax.plot(run.t, rec.goal_position, "0.6", lw=0.8, ls="--", label="goal")
    for fit, effects, colour in ((base, (), "tab:blue"), (eff, (args.effect,), "tab:red")):
        sim = simulate_batch(servo_models(effects)[0], [run], [fit.heldout["train_params"]])[0][0]
        mae = 1000.0 * float(np.mean(np.abs(sim - run.q)))
        name = "baseline" if not effects else f"baseline + {args.effect}"
        ax.plot(run.t, sim, colour, lw=1, label=f"{name} ({mae:.1f} mrad)")
        bx.plot(run.t, 1000.0 * (sim - run.q), colour, lw=1, label=name)
        print(f"{args.log}: {name}: held-out MAE {mae:.1f} mrad")
    ax.set_ylabel("angle [rad]")
    ax.set_title(
        f"{args.log} (kp {rec.meta['servo']['kp']:g}, {rec.meta['trajectory']}), fitted on kp not in {args.heldout}"
    )
    ax.legend(fontsize=8)
    bx.set_ylabel("sim - measured [mrad]")
    bx.set_xlabel("t [s]")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, args.out)


if __name__ == "__main__":
    main()
