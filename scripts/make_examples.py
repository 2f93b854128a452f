"""Regenerate the bundled synthetic example recordings (python scripts/make_examples.py).

Each file is simulated by the project's own bench simulator (tribology.BenchSimulator)
and carries its true parameters in its header; data/recordings/README.md lists them.
"""

from __future__ import annotations

from pathlib import Path

from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from sysid.recording.csv_file import write_csv
from tribology import SensorSpec

HERE = Path(__file__).resolve().parents[1] / "data" / "recordings"

EXAMPLES = {
    "ramp_synthetic_a.csv": dict(
        params=dict(J=6.0e-4, Dc=0.100, Dv=0.005),
        noise=0.03,
        seed=11,
        motor="1",
        experiment=RampExperiment(rate=0.1, peak=0.2, cycles=2),
    ),
    "ramp_synthetic_b.csv": dict(
        params=dict(J=4.5e-4, Dc=0.085, Dv=0.008),
        noise=0.05,
        seed=12,
        motor="2",
        experiment=RampExperiment(rate=0.05, peak=0.18, cycles=1),
    ),
}


def main() -> None:
    HERE.mkdir(parents=True, exist_ok=True)
    for name, spec in EXAMPLES.items():
        rec = synthetic_recording(
            spec["params"],
            spec["experiment"],
            sensor=SensorSpec(qd_noise=spec["noise"]),
            seed=spec["seed"],
            motor=spec["motor"],
        )
        write_csv(HERE / name, rec)
        print(f"{name}: {rec.n} samples, truth {spec['params']}, qd noise {spec['noise']} rad/s")


if __name__ == "__main__":
    main()
