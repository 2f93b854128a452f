"""Diagnosis speed and memory on a 40 s, 500 Hz recording with a concealed effect.

    python bench/bench_diagnose.py [--effect cogging|stribeck|latency|none|arc|latency15|deadband]

``cogging``, ``stribeck``, ``latency``, ``none``: the bench simulator's recordings (the fit's own
friction stepping). ``arc`` (a friction bump of 0.03 N m on 1.0-1.6 rad), ``latency15`` (15 ms)
and ``deadband`` (0.04 N m): 40 s ramp-and-chirp recordings from the independent generator.

Prints the wall time of ``sysid.diagnosis.diagnose`` (target < 30 s), the peak
resident memory of the main process and of the whole process tree (the main process
plus the candidate-fit workers, sampled every 0.1 s; target < 2 GB), and the ratio
against the nominal Coulomb-viscous fit of the same data run in the same process.
"""

from __future__ import annotations

import argparse
import os
import resource
import threading
import time
from pathlib import Path

import numpy as np

from sysid.diagnosis.selection import diagnose
from sysid.experiment.profiles import ChirpExperiment, RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from sysid.fit.problem import fit_recordings
from tribology import Cogging, ComposedModel, CoulombViscous, Latency, SensorSpec, Stribeck

NOM = {"J": 6e-4, "Dc": 0.1, "Dv": 0.005}
CASES = {
    "cogging": (
        ComposedModel([Cogging()]),
        {"amplitude": 0.015, "harmonic": 12, "phase": 0.4},
        RampExperiment(rate=0.05, peak=0.15, cycles=3, rest=0.9),
    ),
    "stribeck": (
        ComposedModel([Stribeck()]),
        {"Ds": 0.13, "ws": 0.7},
        RampExperiment(rate=0.1, peak=0.2, cycles=4, rest=0.95),
    ),
    "latency": (
        ComposedModel([Latency()]),
        {"delay": 0.006},
        ChirpExperiment(amplitude=0.22, f0=0.3, f1=5, duration=39.0),
    ),
    "none": (CoulombViscous(), {}, RampExperiment(rate=0.1, peak=0.2, cycles=4, rest=0.95)),
}
INDEPENDENT = {
    "arc": ({"bump_dF": 0.03, "bump_q0": 1.0, "bump_q1": 1.6}, False),
    "latency15": ({"delay": 0.015}, False),
    "deadband": ({"width": 0.04}, True),
}


def _recording(effect: str):
    if effect in INDEPENDENT:
        from sysid.experiment.independent import independent_recording, ramp_chirp

        truth, opposing = INDEPENDENT[effect]
        tau = ramp_chirp(500.0, opposing=opposing, duration=40.0, rng=np.random.default_rng(3))
        return independent_recording({**NOM, **truth}, tau, seed=3)
    model, extra, exp = CASES[effect]
    params = {k: v for k, v in {**NOM, **extra}.items() if k in model.parameter_names()}
    return synthetic_recording(params, exp, model=model, sensor=SensorSpec(qd_noise=0.03), seed=3)


def _tree_rss_bytes(root: int) -> int:
    """Resident memory of ``root`` and all its descendants [bytes] (Linux /proc)."""
    parent: dict[int, int] = {}
    rss: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            fields = stat[stat.rindex(")") + 2 :].split()
            parent[int(d.name)] = int(fields[1])
            rss[int(d.name)] = int(fields[21]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            continue
    tree, frontier = {root}, [root]
    while frontier:
        kids = [p for p, pp in parent.items() if pp in frontier and p not in tree]
        tree.update(kids)
        frontier = kids
    return sum(rss.get(p, 0) for p in tree)


class TreePeak(threading.Thread):
    """Peak of :func:`_tree_rss_bytes` of this process while running (shared pages count once per process)."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.peak = 0
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(0.1):
            self.peak = max(self.peak, _tree_rss_bytes(os.getpid()))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--effect", choices=[*CASES, *INDEPENDENT], default="cogging")
    args = ap.parse_args()
    rec = _recording(args.effect)
    rec.meta = {"motor_model": "rs05"}
    print(
        f"recording: {rec.duration:.1f} s, {rec.n} samples, concealed effect: {args.effect}; "
        f"cpus {os.cpu_count()}, load {os.getloadavg()[0]:.2f}"
    )
    t0 = time.perf_counter()
    fit_recordings([rec])
    t_fit = time.perf_counter() - t0
    sampler = TreePeak()
    sampler.start()
    t0, c0 = time.perf_counter(), time.process_time()
    report = diagnose([rec]).report
    t_diag, c_diag = time.perf_counter() - t0, time.process_time() - c0
    sampler.stop.set()
    sampler.join()
    rss_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
    tree_gb = sampler.peak / 1024**3
    print(f"nominal fit (incl. hold-out): {t_fit:.2f} s")
    print(f"diagnosis: {t_diag:.1f} s wall, {c_diag:.1f} s CPU (target < 30 s), {t_diag / t_fit:.1f}x the nominal fit")
    print(f"peak RSS: main process {rss_gb:.2f} GB, process tree {tree_gb:.2f} GB (target < 2 GB)")
    print(
        f"verdict {report['verdict']}; findings "
        + ", ".join(
            f"{f['effect']} {f['params'] if f['effect'] != 'position_dependent_friction' else ''}"
            for f in report["findings"]
        )
    )


if __name__ == "__main__":
    main()
