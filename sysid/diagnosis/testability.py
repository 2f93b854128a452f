"""What a recording can test: coverage facts and, per candidate, the change a typical-size effect makes vs the noise."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from sysid.diagnosis.scoring import Split, candidate_model, clip_to_bounds
from sysid.diagnosis.thresholds import DETECTABLE_SNR, TWO_PI
from sysid.fit.problem import OutputErrorProblem
from sysid.recording.base import Recording
from tribology import (
    Effect,
)


def coverage(recordings: Sequence[Recording], sigma: float) -> dict:
    """Facts that decide which effects a recording can test."""
    pos = neg = slow = 0
    travel = 0.0
    revs_bins = np.zeros(36, int)
    dtau = []
    temp_range = 0.0
    reversals = 0
    duration = 0.0
    opposing = 0
    braking = []  # |tau_cmd| while the command opposes the sliding wheel
    for r in recordings:
        thr = max(5 * sigma, 0.05)
        mv = np.abs(r.qd) > thr
        pos += int(np.count_nonzero(mv & (r.qd > 0)))
        neg += int(np.count_nonzero(mv & (r.qd < 0)))
        slow += int(np.count_nonzero(mv & (np.abs(r.qd) < 1.0)))
        travel += float(np.sum(np.abs(np.diff(r.q))[mv[1:]]))
        k = np.minimum((np.mod(r.q[mv], TWO_PI) / TWO_PI * 36).astype(int), 35)
        revs_bins += np.bincount(k, minlength=36)
        dtau.append(np.abs(np.diff(r.tau_cmd)) / np.diff(r.t))
        if r.temp_c is not None:
            temp_range = max(temp_range, float(np.ptp(r.temp_c)))
        s = np.sign(r.qd[mv])
        reversals += int(np.count_nonzero(np.diff(s) != 0))
        opp = mv & (np.sign(r.tau_cmd) * np.sign(r.qd) < 0)
        opposing += int(np.count_nonzero(opp))
        braking.append(np.abs(r.tau_cmd[opp]))
        duration += r.duration
    dtau_all = np.concatenate(dtau) if dtau else np.zeros(1)
    return {
        "duration_s": duration,
        "moving_pos_samples": pos,
        "moving_neg_samples": neg,
        "slow_sliding_samples": slow,
        "travel_rad": travel,
        "angle_bins_covered": int(np.count_nonzero(revs_bins >= 10)),
        "command_rate_p99": float(np.percentile(dtau_all, 99)),
        "temperature_range_c": temp_range,
        "direction_changes": reversals,
        "peak_torque": float(max(np.max(np.abs(r.tau_cmd)) for r in recordings)),
        "opposing_command_samples": opposing,
        "braking_torque_p90": float(np.percentile(np.concatenate(braking), 90)) if opposing else 0.0,
    }


def _probe(effect: Effect, base: Mapping[str, float], cov: dict) -> dict[str, float]:
    """Parameters of a typical-size effect, used to decide testability."""
    Dc = base["Dc"]
    name = effect.name
    headroom = max(cov.get("peak_torque", 2 * Dc) - Dc, 0.0)  # the probe must still let the wheel break away
    if name == "stribeck":
        return {"Ds": Dc + min(0.3 * Dc, 0.5 * headroom), "ws": 0.5}
    if name == "coulomb_asymmetry":
        return {"Dc_pos": 1.1 * Dc, "Dc_neg": 0.9 * Dc}
    if name == "cogging":
        return {"amplitude": 0.1 * Dc, "harmonic": 12.0, "phase": 0.0}
    if name == "latency":
        return {"delay": 0.005}
    if name == "deadzone":
        return {"width": 0.015}
    if name == "friction_drift":
        span = (
            max(cov["duration_s"], 1e-3)
            if effect.parameters[0].name == "Dc_rate"
            else max(cov["temperature_range_c"], 1e-3)
        )
        return {effect.parameters[0].name: 0.1 * Dc / span}
    if name == "lugre":
        return {"sigma0": 20.0, "Fs": Dc + min(0.2 * Dc, 0.5 * headroom), "vs": 0.5}
    if name == "position_dependent_friction":
        return {p.name: (0.15 * Dc if i % 2 == 0 else -0.15 * Dc) for i, p in enumerate(effect.parameters)}
    if name == "load_dependent_friction":
        # J, Dc, Dv scaled by (1 - Kl): the baseline's behaviour wherever the command does not brake the wheel
        k = 0.15
        return {"Kl": k, "J": base["J"] * (1 - k), "Dc": Dc * (1 - k), "Dv": base["Dv"] * (1 - k)}
    return effect.null(base)


def effect_size(effect: Effect, values: Mapping[str, float], base: Mapping[str, float], cov: dict) -> float:
    """How large a fitted effect is, as a fraction of the typical-size probe (largest over its parameters).

    Each parameter's distance from the effect's null value is divided by the probe's; parameters the
    probe leaves at null (a Stribeck velocity, a cogging phase) do not count. The knot profile of
    position-dependent friction counts by its RMS.
    """
    probe, null = _probe(effect, base, cov), effect.null(base)
    if effect.name == "latency":  # its null is the bracket's nearest value to zero; the physics' null is zero
        return abs(values["delay"]) / probe["delay"]
    if effect.name == "position_dependent_friction":
        names = [p.name for p in effect.parameters]
        fitted = np.array([values[n] - null[n] for n in names])
        typical = np.array([probe[n] - null[n] for n in names])
        return float(np.sqrt(np.mean(fitted**2)) / np.sqrt(np.mean(typical**2)))
    sizes = [
        abs(values[n] - null[n]) / abs(probe[n] - null[n])
        for n in probe
        if n in null and n in values and abs(probe[n] - null[n]) > 0 and n not in effect.integer
    ]
    return max(sizes) if sizes else float("inf")


def _coverage_reason(effect: Effect, cov: dict) -> str:
    name = effect.name
    if name == "coulomb_asymmetry" and min(cov["moving_pos_samples"], cov["moving_neg_samples"]) < 200:
        return "the wheel moved in one direction only (no reversals): run the ramp both ways"
    if name == "stribeck" and cov["slow_sliding_samples"] < 100:
        return "the wheel never slid slowly (|qd| < 1 rad/s): use a slower ramp or holds just above breakaway"
    if name in ("cogging", "position_dependent_friction") and (
        cov["travel_rad"] < TWO_PI or cov["angle_bins_covered"] < 30
    ):
        return (
            f"no position coverage ({cov['travel_rad']:.1f} rad travelled, {cov['angle_bins_covered']}/36 angle bins): "
            "turn the wheel through at least one revolution"
        )
    if name == "latency" and cov["command_rate_p99"] < 2.0:
        return (
            f"the command changes too slowly (p99 |dtau/dt| {cov['command_rate_p99']:.2g} N m/s) for a delay to "
            "show: add steps or a chirp"
        )
    if name == "deadzone" and cov["opposing_command_samples"] < 50:
        return (
            "the command never opposes the motion (no braking or reversals under torque): "
            "add a chirp or torque reversals"
        )
    if name == "load_dependent_friction" and (
        cov["opposing_command_samples"] < 50 or cov["braking_torque_p90"] < 0.2 * cov["peak_torque"]
    ):
        return (
            f"the command never brakes the sliding wheel ({cov['opposing_command_samples']} samples opposing the "
            f"motion, p90 |tau| {cov['braking_torque_p90']:.3g} N m): while the torque drives the motion or is zero, "
            "friction Dc + Kl*|tau| equals Coulomb + viscous with J, Dc, Dv / (1 - Kl); add a chirp or torque "
            "reversals while moving"
        )
    if name == "friction_drift":
        if effect.parameters[0].name == "Dc_temp" and cov["temperature_range_c"] < 2.0:
            return f"temperature spans only {cov['temperature_range_c']:.1f} K"
        if cov["duration_s"] < 10.0:
            return f"too short ({cov['duration_s']:.1f} s) to see friction drift"
    return ""


def testability(
    effect: Effect,
    base: Mapping[str, float],
    split: Split,
    sigma: float,
    cov: dict,
    nominal_jac: np.ndarray,
    base_sim: np.ndarray,
) -> tuple[bool, str, float]:
    """(testable, reason, SNR): would a typical-size effect change the prediction beyond the noise?

    The change a typical-size effect makes to the free-run prediction is projected
    onto what a re-fit of J, Dc, Dv cannot absorb (the complement of the nominal
    sensitivities ``nominal_jac``); its energy over the noise variance is the SNR.
    """
    model = candidate_model([effect])
    probe = {**base, **{k: v for k, v in _probe(effect, base, cov).items()}}
    if "Dc" in effect.replaces:
        probe.pop("Dc", None)
    values = {n: probe.get(n, model.parameter(n).nominal) for n in model.parameter_names()}
    values = clip_to_bounds(model, values)
    prob = OutputErrorProblem(model, split.full, [], values)
    w = prob.data["w"] > 0
    dv = (prob.simulate(values) - base_sim)[w]
    Jn = nominal_jac[w]
    dv = dv - Jn @ np.linalg.lstsq(Jn, dv, rcond=None)[0]
    snr = float(np.sum(dv**2) / sigma**2)
    reason = _coverage_reason(effect, cov)
    if snr < DETECTABLE_SNR:
        why = reason or "the excitation barely changes the prediction for a typical-size effect"
        return False, f"{why} (typical {effect.name} changes the prediction by SNR {snr:.1f} < {DETECTABLE_SNR:g})", snr
    if reason and effect.name in ("coulomb_asymmetry", "cogging", "position_dependent_friction"):
        return False, reason, snr
    return True, "", snr
