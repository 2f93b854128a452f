"""Throughput and memory of the CAN logger on emulated RobStride motors (real time, python-can virtual bus).

    python bench/bench_can_throughput.py                       # 3 motors, 1 kHz and 500 Hz, 60 s each
    python bench/bench_can_throughput.py --rates 500 --seconds 600 --motors 3   # 10-minute memory run

Prints per rate: cycles run/skipped, frames, lost replies (never answered), late
replies (not within their poll period), loop period p50/p99/max, MCAP size, and
peak RSS with its growth over the run (sampled every second). It asserts nothing
about wall time; the figures depend on the machine's load.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from sysid.can.emulator import EmulatorConfig
from sysid.experiment.profiles import ChirpExperiment
from sysid.experiment.runner import Limits, run_emulated


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def bench(rate: float, seconds: float, motors: int, out: Path, watchdog_s: float = 0.02) -> dict:
    exp = ChirpExperiment(amplitude=0.2, offset=0.0, f0=0.1, f1=5.0, duration=seconds, lead=0.0)
    samples: list[tuple[float, float]] = []
    stop = threading.Event()

    def sample() -> None:
        t0 = time.perf_counter()
        while not stop.wait(1.0):
            samples.append((time.perf_counter() - t0, rss_mb()))

    th = threading.Thread(target=sample, daemon=True)
    rss0 = rss_mb()
    th.start()
    t = time.perf_counter()
    res = run_emulated(
        out,
        motors=list(range(1, motors + 1)),
        experiment=exp,
        rate_hz=rate,
        config=EmulatorConfig(),
        limits=Limits(watchdog_s=watchdog_s),
    )
    wall = time.perf_counter() - t
    stop.set()
    th.join()
    rss = np.array([r for _, r in samples]) if samples else np.array([rss_mb()])
    n = len(rss)
    return {
        "rate": rate,
        "motors": motors,
        "seconds": seconds,
        "wall": wall,
        "cycles": res.cycles,
        "skipped": res.overruns,
        "commands": res.commands,
        "replies": res.replies,
        "lost": res.lost,
        "late": res.drops,
        "p50_ms": res.period_p50_s * 1e3,
        "p99_ms": res.period_p99_s * 1e3,
        "max_ms": res.period_max_s * 1e3,
        "mcap_mb": out.stat().st_size / 2**20,
        "rss_start_mb": rss0,
        "rss_peak_mb": float(rss.max()),
        "rss_first_quarter_mb": float(rss[: max(1, n // 4)].mean()),
        "rss_last_quarter_mb": float(rss[-max(1, n // 4) :].mean()),
        "ru_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "frames_per_s": 2 * res.commands / max(res.duration_s, 1e-9),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="1000,500", help="poll rates [Hz], comma-separated")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--motors", type=int, default=3)
    ap.add_argument("--keep", help="directory to keep the MCAP files in")
    ap.add_argument(
        "--watchdog",
        type=float,
        default=0.02,
        metavar="S",
        help="watchdog [s] (default 0.02; a loaded machine can stall the in-process emulator longer)",
    )
    args = ap.parse_args()
    tmp = Path(args.keep or tempfile.mkdtemp(prefix="bench-can-"))
    tmp.mkdir(parents=True, exist_ok=True)
    print(f"load average before: {os.getloadavg()}, cpus: {os.cpu_count()}")
    for rate in (float(r) for r in args.rates.split(",")):
        r = bench(rate, args.seconds, args.motors, tmp / f"bench_{int(rate)}hz.mcap", args.watchdog)
        print(
            f"{r['motors']} motors @ {r['rate']:g} Hz for {r['seconds']:g} s (wall {r['wall']:.1f} s): "
            f"cycles {r['cycles']} run, {r['skipped']} skipped; commands {r['commands']}, replies {r['replies']}, "
            f"lost {r['lost']}, late {r['late']} ({100 * r['late'] / max(r['commands'], 1):.3f} %); "
            f"{r['frames_per_s']:.0f} frames/s"
        )
        print(
            f"   loop period p50 {r['p50_ms']:.3f} ms, p99 {r['p99_ms']:.3f} ms, max {r['max_ms']:.2f} ms; "
            f"MCAP {r['mcap_mb']:.1f} MiB; RSS start {r['rss_start_mb']:.0f} MiB, peak {r['rss_peak_mb']:.0f} MiB, "
            f"first-quarter mean {r['rss_first_quarter_mb']:.1f} MiB, "
            f"last-quarter mean {r['rss_last_quarter_mb']:.1f} MiB"
        )
        print(f"   load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
