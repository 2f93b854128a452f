"""The robot diagnosis: where the model's prediction of a balancing recording misses, and which physics explains it.

1. Restarts every ``stride`` seconds; the held-out restarts are the last 30 % of each time block.
2. The nominal model's prediction error per signal, against the model-consistent floor
   (:mod:`robot_sysid.diagnosis.floor`): the excess says whether there is a mismatch.
3. Located: restarts whose error stands out (time ranges), regimes (turning, accelerating,
   standing, high tilt, fast wheels) and signals.
4. Candidates (:data:`ROBOT_EFFECTS`) that the recording can test are screened by one
   Gauss-Newton step on the training restarts; the best few are fitted fully; the one with the
   largest held-out gain is accepted if the gain is at least MIN_GAIN of the current error and
   consistent across restarts (paired t over held-out restarts >= MIN_T), and only if it lowers the
   held-out error of the signal groups that carry its physics (:data:`PHYSICAL_GROUPS`, informative
   components only) by MIN_PHYSICAL_GAIN. Forward selection repeats with the accepted effects refitted
   jointly, up to MAX_EFFECTS.
5. Verdict (:func:`robot_sysid.diagnosis.verdict.robot_verdict`): ``explained`` when the effects bring the
   error to the floor and lower the excess over the nominal model's floor too, with at least one finding
   not pinned at a bound; ``no_missing_physics`` when there was no excess and no effect was accepted,
   ``unexplained`` otherwise (the mismatch stays located; accepted effects are listed as partial, and as
   ``effective`` when they predict much better but leave more than a correct model leaves: they then stand in
   for a structural difference, ``structure_differs`` in the report).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from scipy.ndimage import uniform_filter1d

from robot_sysid.diagnosis.effects import (
    ROBOT_EFFECTS,
    Excitation,
    RobotDiagnosisError,
    RobotEffect,
    apply_effects,
    floor_pair,
)
from robot_sysid.diagnosis.fit import (
    Scales,
    cost,
    fit_effects,
    group_cost,
    one_sided_bounds,
    residual_vector,
    window_costs,
)
from robot_sysid.diagnosis.floor import SensorNoise, consistency_floor, estimate_sensor_noise
from robot_sysid.diagnosis.predict import (
    CommandSensorPath,
    Prediction,
    RestModel,
    Windows,
    make_windows,
    predict,
)
from robot_sysid.diagnosis.report import RobotDiagnosis, Scored, build_report, t_ranges
from robot_sysid.diagnosis.verdict import Verdict, VerdictCosts, robot_verdict
from robot_sysid.recording import RobotRecording
from robot_sysid.recording.sanity import excluded_spans

HORIZON_S = 0.25  # s, prediction horizon after each restart
MAX_RESTARTS = 160  # restarts per recording (the stride grows with the duration)
MIN_STRIDE_S = 0.2  # s
HELDOUT_FRACTION = 0.3  # last share of each time block held out
BLOCK_S = 10.0  # s, length of a time block (at least 2 blocks when the recording allows)
SCREEN_KEEP = 3  # candidates fitted fully after screening
SCREEN_FRACTIONS = (1.0, 0.5, 0.2)  # shares of the Gauss-Newton step tried in screening
MIN_GAIN = 0.08  # held-out error reduction an effect must bring, share of the current error
MIN_T = 3.0  # paired t of the log error ratio over held-out restarts
TIE_T = 2.0  # a runner-up closer than this to the accepted effect is reported as indistinguishable
# ... and so is a fitted runner-up whose one-step screening gain is within this share of the accepted effect's: to
# first order the training data cannot tell them apart (a duty drive's hidden wheel damping screened 0.344 against
# the torque scale's 0.380, 9.5 % apart, and the full fits then favoured the wrong one)
SCREEN_TIE = 0.1
MAX_EFFECTS = 3
# the signal groups that carry each effect's physics: a finding is accepted only if the held-out prediction of
# these improves (a torque scale must predict tilt or wheel rates better, not only a degenerate gyro column)
PHYSICAL_GROUPS: dict[str, tuple[str, ...]] = {
    "torso_com_offset": ("tilt", "wheel_rate", "position"),
    "imu_mount_tilt": ("tilt", "gyro", "wheel_rate"),
    "gyro_bias": ("gyro", "tilt"),
    "actuation_latency": ("tilt", "gyro", "wheel_rate"),
    "wheel_torque_scale": ("tilt", "wheel_rate"),
    "wheel_coulomb_friction": ("wheel_rate", "tilt", "position"),
    "ball_floor_torsional_friction": ("yaw", "gyro"),
    "ball_floor_sliding_friction": ("position", "wheel_rate", "tilt"),
    "ball_floor_rolling_resistance": ("wheel_rate", "position", "tilt"),
    "torso_mass": ("tilt", "wheel_rate"),
    "wheel_ball_friction": ("wheel_rate", "tilt", "yaw"),
    "wheel_contact_softness": ("wheel_rate", "tilt", "gyro"),
    "wheel_viscous_damping": ("wheel_rate", "tilt"),
    "wheel_rotor_inertia": ("wheel_rate", "tilt"),
    "driver_voltage_limit": ("wheel_rate", "tilt"),
}
DRIVE_GROUPS = ("tilt", "wheel_rate")  # an effect not in PHYSICAL_GROUPS acts through the drive
MIN_PHYSICAL_GAIN = 0.02  # held-out error reduction on an effect's own groups, share of the current error
# a finding that makes one of its own groups' held-out error (NRMSE^2) this many times worse is refused, whatever
# the others gain (a latency that predicts tilt 4 % better and wheel rates 8x worse explains nothing)
MAX_GROUP_WORSENING = 4.0
# a fitted value within this share of its parameter's typical size (``scale``) from a bound is pinned there (the
# share of the range would not do: a contact time constant of 5 ms for 4-200 ms is a finding, not a bound)
AT_BOUND = 0.01
TELL_APART = {
    frozenset(("torso_com_offset", "imu_mount_tilt")): (
        "in balancing both shift the measured equilibrium tilt alike (CoM offset ~ CoM height x IMU tilt) and the "
        "gyro sees turns about the vertical the same way in both; they differ only through the torso's inertia "
        "and wheel geometry. An IMU reading with the torso levelled on a stand measures the mounting directly; "
        "weighing the robot on three scales locates the CoM"
    ),
    frozenset(("torso_com_offset", "gyro_bias")): "a stand-still reading of the gyro measures its bias directly",
    frozenset(("imu_mount_tilt", "gyro_bias")): "a stand-still reading of the gyro measures its bias directly",
    frozenset(("wheel_torque_scale", "wheel_viscous_damping")): (
        "in balancing the wheel command and the wheel speed move together, so a weaker drive (torque in proportion "
        "to the command) and a viscous loss (in proportion to the speed) predict alike; fast wheel spins at a "
        "steady command, the ball held off the floor, tell them apart"
    ),
}
ONSET_DEMAND = 0.5  # spin demand (share of the model's torsional friction limit) whose onsets get a restart
ONSET_LEAD_S = 0.03  # s, a turn-onset restart this long before the demand rises past ONSET_DEMAND
MAX_ONSETS = MAX_RESTARTS // 2  # turn-onset restarts per recording
EVENT_FACTOR = 15.0  # a restart whose nominal error exceeds this times the median one holds an isolated event
LOCATE_FACTOR = 3.0  # a restart stands out when its error exceeds this times the floor's median


@dataclass(frozen=True)
class RobotDiagnosisOptions:
    horizon_s: float = HORIZON_S
    stride_s: float | None = None  # s between restarts (default: duration / MAX_RESTARTS, >= MIN_STRIDE_S)
    nthread: int = 2
    effects: tuple[RobotEffect, ...] = ROBOT_EFFECTS
    seed: int = 0
    base_path: CommandSensorPath = CommandSensorPath()  # the model's own command path (a wheel delay it had)
    turn_restarts: bool = True  # extra restarts just before hard turn starts and stops (see turn_onsets)


def split_restarts(rec: RobotRecording, windows: Windows) -> np.ndarray:
    """Held-out mask: in each time block of ~BLOCK_S the restarts in its last HELDOUT_FRACTION."""
    t0, T = float(rec.t[0]), float(rec.t[-1] - rec.t[0])
    nb = int(np.clip(round(T / BLOCK_S), 2 if T >= 20 else 1, 8))
    L = T / nb
    ts = rec.t[windows.start] - t0
    pos = (ts % L) / L
    return pos >= 1.0 - HELDOUT_FRACTION


def spin_demand(rm: RestModel, rec: RobotRecording) -> np.ndarray:
    """Per sample, the spin torque the floor must give the ball (the yaw inertia above it times the gyro's
    yaw acceleration, smoothed over 0.1 s) over the model's torsional friction limit (mu_torsion x weight)."""
    dt = float(np.median(np.diff(rec.t)))
    wz_s = uniform_filter1d(rec.gyro[:, 2], max(1, int(round(0.1 / dt))), mode="nearest")
    spin_torque = rm.yaw_inertia * np.abs(np.gradient(wz_s, rec.t))
    fp = floor_pair(rm.m, rm.idx)
    weight = float(rm.m.body_subtreemass[0]) * float(np.linalg.norm(rm.m.opt.gravity))
    return spin_torque / max(float(rm.m.pair_friction[fp, 2]) * weight, 1e-9)


def turn_onsets(rec: RobotRecording, demand: np.ndarray, horizon: int) -> np.ndarray:
    """Sample indices ONSET_LEAD_S before each instant the spin demand rises past ONSET_DEMAND (a hard turn
    start or stop, where the model's floor contact nears its spin limit), at most one per horizon, each
    with a whole horizon of recording after it, and MAX_ONSETS in all (the strongest kept)."""
    lead = int(round(ONSET_LEAD_S / float(np.median(np.diff(rec.t)))))
    above = demand > ONSET_DEMAND
    rising = np.flatnonzero(above[1:] & ~above[:-1]) + 1
    kept: list[int] = []
    for k in rising:
        if k - lead + horizon + 1 >= len(rec.t):
            break
        if not kept or k - kept[-1] >= horizon:
            kept.append(int(k))
    if len(kept) > MAX_ONSETS:
        peak = [float(demand[k : k + horizon].max()) for k in kept]
        kept = sorted(np.asarray(kept)[np.argsort(peak)[::-1][:MAX_ONSETS]].tolist())
    return np.maximum(np.asarray(kept, int) - lead, 0)


def restart_windows(rm: RestModel, rec: RobotRecording, o: RobotDiagnosisOptions) -> tuple[Windows, int, float]:
    """The diagnosis's restarts: uniform every ``stride`` s (MAX_RESTARTS, at least MIN_STRIDE_S apart) plus
    the turn-onset restarts: (windows, how many restarts the turn onsets added, stride [s])."""
    stride = o.stride_s or max(MIN_STRIDE_S, float(rec.t[-1] - rec.t[0]) / MAX_RESTARTS)
    uniform = make_windows(rec, o.horizon_s, stride)
    if not o.turn_restarts:
        return uniform, 0, stride
    start = np.union1d(uniform.start, turn_onsets(rec, spin_demand(rm, rec), uniform.horizon))
    return replace(uniform, start=start), len(start) - len(uniform.start), stride


def leave_out_spans(rec: RobotRecording, windows: Windows, spans: Sequence[tuple[float, float]]) -> Windows:
    """``windows`` without the restarts whose horizon [t[start], t[start + H]] overlaps one of ``spans`` [s]
    (falls and aborts, IMU re-zero jumps, held-still stretches: :func:`robot_sysid.recording.sanity.excluded_spans`)."""
    if not spans:
        return windows
    a = rec.t[windows.start]
    b = rec.t[np.minimum(windows.start + windows.horizon, len(rec.t) - 1)]
    hit = np.zeros(len(a), bool)
    for t0, t1 in spans:
        hit |= (a <= t1) & (b >= t0)
    return windows.subset(~hit)


def excitation(rm: RestModel, rec: RobotRecording) -> Excitation:
    """What the recording shows (see :class:`Excitation`), from the sensors and the model's rest forces."""
    dt = np.diff(rec.t)
    dts = np.append(dt, np.median(dt))
    wz = np.abs(rec.gyro[:, 2])
    v = ball_velocity(rec, rm.wheel_radius)
    speed = np.linalg.norm(v, axis=1)
    vs = uniform_filter1d(v, max(1, int(round(0.1 / float(np.median(dt))))), axis=0, mode="nearest")
    acc = np.linalg.norm(np.gradient(vs, rec.t, axis=0), axis=1)
    n_wheel = max(rm.wheel_normal_force / len(rm.idx.wheel_joints), 1e-6)
    tau = np.abs(rec.tau_cmd)
    return Excitation(
        duration=float(rec.t[-1] - rec.t[0]),
        max_yaw_rate=float(np.percentile(wz, 95)),
        turning_s=float(np.sum(dts[wz > 0.3])),
        max_speed=float(np.percentile(speed, 95)),
        moving_s=float(np.sum(dts[speed > 0.05])),
        floor_demand=float(np.percentile(acc, 99.5) / 9.81),
        wheel_demand=float(np.percentile(tau, 99.5) / rm.wheel_radius / n_wheel),
        torque_rms=float(np.sqrt(np.mean(tau**2))),
        torsion_demand=float(np.percentile(spin_demand(rm, rec), 99.5)),
    )


def ball_velocity(rec: RobotRecording, wheel_radius: float) -> np.ndarray:
    """Ball-centre velocity (n, 2) [m/s]: localisation's, else the derivative of its position, else a speed
    from the wheel rates (mean wheel surface speed, along x: a magnitude for regimes, not a direction)."""
    if rec.vxy is not None:
        return np.asarray(rec.vxy, float)
    if rec.xy is not None:
        return np.gradient(rec.xy, rec.t, axis=0)
    v = np.zeros((len(rec.t), 2))
    v[:, 0] = np.abs(rec.qd).mean(axis=1) * wheel_radius
    return v


@dataclass
class _Restarts:
    """What every model variant is scored on: the model at rest, the recording, its restarts and their split."""

    rm: RestModel
    rec: RobotRecording
    windows: Windows  # the restarts, isolated events left out
    train: Windows  # the training restarts
    test: np.ndarray  # held-out mask over ``windows``
    scales: Scales
    base_path: CommandSensorPath  # the model's own command path
    nthread: int

    def score(self, effects: tuple[RobotEffect, ...], values: dict[str, dict[str, float]]) -> Scored:
        """The model with ``effects`` at ``values`` predicted on every restart, its training and held-out cost."""
        m, path = apply_effects(self.rm.m, self.rm.idx, effects, values, self.base_path)
        p = predict(self.rm, [m], [path], self.rec, self.windows)[0]
        return Scored(effects, values, None, p, cost(p, self.scales, ~self.test), cost(p, self.scales, self.test))


def _screen(
    r: _Restarts, base: Scored, candidates: Sequence[RobotEffect]
) -> list[tuple[float, RobotEffect, dict[str, float]]]:
    """Train-cost gain of one Gauss-Newton step per candidate (from nominal, on top of ``base``), best first.

    The step is tried whole and shortened (SCREEN_FRACTIONS), and a parameter's ``probes`` (factors of
    its nominal value) are tried too: a friction limit or a contact stiffness is far from linear, and a
    step out of a flat start (a contact that never slipped in the model) overshoots to a bound or
    stalls. Each candidate keeps its best point, the full fit's start.
    """
    rm, rec, wtr, scales, base_path = r.rm, r.rec, r.train, r.scales, r.base_path
    m_b, path_b = apply_effects(rm.m, rm.idx, base.effects, base.values, base_path)
    models, paths, info = [m_b], [path_b], []
    for e in candidates:
        nom = e.nominal(rm.m, rm.idx)
        x0 = np.array([nom[p.name] for p in e.params])
        typ = np.array([p.scale for p in e.params])
        lo = np.array([p.lower for p in e.params])
        hi = np.array([p.upper for p in e.params])
        h = 0.1 * typ
        h = np.where(x0 + h > hi, -h, h)
        for i in range(len(x0)):
            xi = x0.copy()
            xi[i] += h[i]
            mm, pp = apply_effects(m_b, rm.idx, (e,), {e.name: dict(zip(e.names, xi))}, path_b)
            models.append(mm)
            paths.append(pp)
        info.append((e, x0, h, lo, hi))
    preds = predict(rm, models, paths, rec, wtr)
    f0 = residual_vector(preds[0], scales).ravel()
    trials, k = [], 1
    for e, x0, h, lo, hi in info:
        J = np.stack([(residual_vector(preds[k + i], scales).ravel() - f0) / h[i] for i in range(len(x0))], axis=1)
        k += len(x0)
        dx = np.clip(x0 + np.linalg.lstsq(J, -f0, rcond=None)[0], lo, hi) - x0
        trials.extend((e, x0 + a * dx) for a in SCREEN_FRACTIONS)
        for i, prm in enumerate(e.params):
            for f in prm.probes:
                xi = x0.copy()
                xi[i] = np.clip(f * x0[i], lo[i], hi[i])
                trials.append((e, xi))
    models2, paths2 = [], []
    for e, x in trials:
        mm, pp = apply_effects(m_b, rm.idx, (e,), {e.name: dict(zip(e.names, x))}, path_b)
        models2.append(mm)
        paths2.append(pp)
    preds2 = predict(rm, models2, paths2, rec, wtr)
    c0 = float(np.sum(f0**2))
    best: dict[str, tuple[float, RobotEffect, dict[str, float]]] = {}
    for (e, x), p in zip(trials, preds2, strict=True):
        g = 1.0 - float(np.sum(residual_vector(p, scales) ** 2)) / c0
        if e.name not in best or g > best[e.name][0]:
            best[e.name] = (g, e, dict(zip(e.names, map(float, x))))
    return sorted(best.values(), key=lambda b: -b[0])


def _paired_t(before: np.ndarray, after: np.ndarray) -> float:
    """Paired t of the per-restart log cost ratio (scale-free: a few violent restarts do not dominate)."""
    d = np.log(np.maximum(before, 1e-300)) - np.log(np.maximum(after, 1e-300))
    if len(d) < 3:
        return 0.0
    se = float(np.std(d, ddof=1)) / np.sqrt(len(d))
    return float(np.mean(d) / se) if se > 0 else (np.inf if np.mean(d) > 0 else 0.0)


def diagnose_robot(
    rec: RobotRecording, m: mujoco.MjModel, options: RobotDiagnosisOptions | None = None
) -> tuple[dict, RobotDiagnosis]:
    """Diagnose ``rec`` against model ``m``: (report, the result it is built from, for plots and --write-model)."""
    o = options or RobotDiagnosisOptions()
    t_start = time.perf_counter()
    if m.nhistory:
        raise RobotDiagnosisError(
            "the compiled model has actuator or sensor delays; pass it through model.split_delays "
            "(the delay then travels on the command path)"
        )
    rm = RestModel.build(m, o.nthread)
    windows, n_onsets, stride = restart_windows(rm, rec, o)
    spans = excluded_spans(rec)
    n_all = len(windows.start)
    windows = leave_out_spans(rec, windows, spans)
    if len(windows.start) < 10:
        raise RobotDiagnosisError(
            f"the recording gives {len(windows.start)} restarts of {o.horizon_s:g} s"
            + (f" ({n_all - len(windows.start)} left out in falls, IMU jumps or held-still spans)" if spans else "")
            + f"; it needs at least 10 (record at least {10 * stride + o.horizon_s:.0f} s of balancing)"
        )
    r, events = _restarts(rm, rec, windows, o)
    nominal = r.score((), {})
    noise = estimate_sensor_noise(rec)
    exc = excitation(rm, rec)
    tested, not_tested, tested_one_way = _testable(o.effects, exc)
    final, accepted, screening, rejected = _select(r, nominal, tested)
    bounds = (
        one_sided_bounds(rm, rec, r.train, r.scales, final.fit, (rm.m, o.base_path), o.nthread) if final.fit else {}
    )
    pinned = at_bound(final)
    floor, v = _verdict(r, nominal, final, noise, o.seed, pinned)
    floor_cost = cost(floor, r.scales)
    floor_w = float(np.median(window_costs(floor, r.scales)))  # the floor's median restart cost
    result = RobotDiagnosis(
        rec=rec,
        rest_model=rm,
        horizon_s=o.horizon_s,
        stride_s=stride,
        turn_onset_restarts=n_onsets,
        excluded={"spans": [[round(a, 3), round(b, 3)] for a, b in spans], "restarts": n_all - len(windows.start)},
        split=f"time blocks of ~{BLOCK_S:g} s, last {HELDOUT_FRACTION:.0%} of each held out",
        windows=r.windows,
        test=r.test,
        scales=r.scales,
        events=events,
        excitation=exc,
        sensor_noise=noise,
        not_tested=not_tested,
        tested_one_way=tested_one_way,
        screening=screening,
        nominal=nominal,
        final=final,
        accepted=accepted,
        bounds=bounds,
        floor=floor,
        floor_cost=floor_cost,
        floor_cost_after=v.floor_after,
        excess_before=v.excess_before,
        excess_after=v.excess_after,
        verdict=v.verdict,
        regimes=_regimes(rec, r.windows, rm.wheel_radius),
        flagged=window_costs(nominal.prediction, r.scales) > LOCATE_FACTOR * floor_w,
        excess_after_nominal_floor=v.excess_after_nominal_floor,
        verdict_reason=v.reason,
        effective=v.effective,
        warnings=list(v.warnings),
        at_bound=pinned,
        rejected=rejected,
    )
    report = build_report(result)
    report["wall_s"] = round(time.perf_counter() - t_start, 2)
    return report, result


def _restarts(rm: RestModel, rec: RobotRecording, windows: Windows, o: RobotDiagnosisOptions) -> tuple[_Restarts, dict]:
    """The restarts the models are scored on, isolated events left out, and the report's entry of those events.

    An isolated event (a push, a collision: an external force no model effect predicts) is a restart whose
    nominal error exceeds EVENT_FACTOR times the median one; it leaves the fit and the scores and is reported
    on its own. The signal scales are the recorded signals' spread, events included."""
    first = _nominal(rm, rec, windows, o.base_path)
    wc_first = window_costs(first, Scales.from_prediction(first))
    events = wc_first > EVENT_FACTOR * float(np.median(wc_first))
    entry = {
        "t_ranges": t_ranges(rec, windows, events),
        "restarts": int(events.sum()),
        "note": f"restarts with more than {EVENT_FACTOR:g}x the median nominal error (an external push or "
        "collision no effect predicts): left out of the fit and the scores",
    }
    windows = windows.subset(~events)
    test = split_restarts(rec, windows)
    scales = Scales.from_prediction(first)
    return _Restarts(rm, rec, windows, windows.subset(~test), test, scales, o.base_path, o.nthread), entry


def _testable(effects: Sequence[RobotEffect], exc: Excitation) -> tuple[list[RobotEffect], list[dict], list[dict]]:
    """(the effects the recording can test, rows of those it cannot, rows of those it tests one way only)."""
    tested, not_tested = [], []
    for e in effects:
        reason = e.excitation(exc)
        (not_tested.append({"effect": e.name, "reason": reason}) if reason else tested.append(e))
    tested_one_way = [{"effect": e.name, "reason": r} for e in tested if (r := e.one_way(exc))]
    return tested, not_tested, tested_one_way


def _select(
    r: _Restarts, nominal: Scored, tested: Sequence[RobotEffect]
) -> tuple[Scored, list[dict], list[list[dict]], list[dict]]:
    """Forward selection from ``nominal`` (module docstring, step 4): (the final model, the evidence of each
    accepted effect, each step's screening gains, the fitted candidates rejected for not improving their own
    signal groups)."""
    current = nominal
    accepted: list[dict] = []
    screened_log = []
    rejected: list[dict] = []
    while len(current.effects) < MAX_EFFECTS:
        pool = [e for e in tested if e not in current.effects]
        if not pool:
            break
        screened = _screen(r, current, pool)
        screened_log.append([{"effect": e.name, "train_gain_one_step": round(g, 4)} for g, e, _ in screened])
        if screened[0][0] < 0.5 * MIN_GAIN:
            break
        fitted = _fit_screened(r, current, screened)
        if not fitted:
            break
        kept = []
        for s in fitted:
            row = physical_check(r, current, s)
            ok = row["physical_gain"] >= MIN_PHYSICAL_GAIN and row["worsened_group"] is None
            (kept.append((s, row)) if ok else rejected.append(row))
        gains = {e.name: g for g, e, _ in screened}
        evidence = _acceptance(r, current, [s for s, _ in kept], gains) if kept else None
        if evidence is None:
            break
        evidence.update({k: kept[0][1][k] for k in ("physical_groups", "physical_gain")})
        accepted.append(evidence)
        current = kept[0][0]
    return current, accepted, screened_log, rejected


def physical_check(r: _Restarts, current: Scored, candidate: Scored) -> dict:
    """How much ``candidate`` lowers the held-out error of the signal groups that carry its newest effect's
    physics (:data:`PHYSICAL_GROUPS`, informative components only) against ``current``: a report row."""
    e = candidate.effects[-1]
    groups = tuple(g for g in PHYSICAL_GROUPS.get(e.name, DRIVE_GROUPS) if g not in derived_groups(r.rec))
    before = group_cost(current.prediction, r.scales, groups, r.test)
    after = group_cost(candidate.prediction, r.scales, groups, r.test)
    gain = 1.0 - after / before if np.isfinite(before) and np.isfinite(after) and before > 0 else -np.inf
    reason = (
        f"its own signal groups ({', '.join(groups)}) predict held-out data {gain:+.1%} better, "
        f"under the {MIN_PHYSICAL_GAIN:.0%} an effect must bring there"
    )
    worsened = None
    for g in groups:  # one of its own groups much worse: refused, whatever the others gain
        b, a = (group_cost(s.prediction, r.scales, (g,), r.test) for s in (current, candidate))
        if np.isfinite(b) and np.isfinite(a) and a > MAX_GROUP_WORSENING * max(b, 1e-300):
            worsened = g
            reason = f"its own signal group {g} predicts held-out data {a / b:.1f}x worse (NRMSE^2)"
            break
    return {
        "effect": e.name,
        "params": candidate.values[e.name],
        "heldout_gain": 1.0 - candidate.test_cost / current.test_cost,
        "physical_groups": list(groups),
        "physical_gain": float(gain),
        "worsened_group": worsened,
        "reason": reason,
    }


def derived_groups(rec: RobotRecording) -> set[str]:
    """Signal groups the log did not measure: the gyro when its rates were derived from the orientation or set
    constant by the column map (it repeats the tilt and yaw, or carries nothing)."""
    return {"gyro"} if any(k.startswith("gyro") for k in rec.derived) else set()


def at_bound(final: Scored) -> dict[str, list[str]]:
    """Per effect of ``final``, the parameters whose fitted value is pinned at a bound (within AT_BOUND of the
    parameter's typical size)."""
    out: dict[str, list[str]] = {}
    for e in final.effects:
        for p in e.params:
            x, margin = final.values[e.name][p.name], AT_BOUND * p.scale
            if x <= p.lower + margin or x >= p.upper - margin:
                out.setdefault(e.name, []).append(p.name)
    return out


def _fit_screened(
    r: _Restarts, current: Scored, screened: list[tuple[float, RobotEffect, dict[str, float]]]
) -> list[Scored]:
    """The best SCREEN_KEEP screened candidates with a positive gain, each fitted fully on top of ``current``
    from its screening point and scored, lowest held-out cost first."""
    fitted = []
    for g, e, x_screen in screened[:SCREEN_KEEP]:
        if g <= 0.0:
            continue
        effects = (*current.effects, e)
        start = {**current.values, e.name: x_screen}
        f = fit_effects(
            r.rm, r.rec, r.train, r.scales, effects, start=start, base=(r.rm.m, r.base_path), nthread=r.nthread
        )
        s = r.score(effects, f.values)
        s.fit = f
        fitted.append(s)
    fitted.sort(key=lambda s: s.test_cost)
    return fitted


def _acceptance(
    r: _Restarts, current: Scored, fitted: list[Scored], screen_gains: dict[str, float] | None = None
) -> dict | None:
    """The evidence for the best of ``fitted`` (held-out gain over ``current``, paired t, the runners-up as
    good as it: a paired t under TIE_T, or a one-step screening gain in ``screen_gains`` within SCREEN_TIE of the
    best's), or None when it does not pass MIN_GAIN and MIN_T."""
    best = fitted[0]
    wc_cur, wc_best = (
        window_costs(current.prediction, r.scales)[r.test],
        window_costs(best.prediction, r.scales)[r.test],
    )
    gain = 1.0 - best.test_cost / current.test_cost
    t_val = _paired_t(wc_cur, wc_best)
    if gain < MIN_GAIN or t_val < MIN_T:
        return None
    alternatives = []
    g_best = (screen_gains or {}).get(best.effects[-1].name)
    for s in fitted[1:]:
        e = s.effects[-1]
        t_alt = _paired_t(window_costs(s.prediction, r.scales)[r.test], wc_best)
        g_alt = (screen_gains or {}).get(e.name)
        screened_alike = (
            g_best is not None and g_alt is not None and g_best > 0 and abs(g_alt - g_best) <= SCREEN_TIE * g_best
        )
        if (t_alt < TIE_T or screened_alike) and 1.0 - s.test_cost / current.test_cost >= MIN_GAIN:
            alternatives.append(
                {
                    "effect": e.name,
                    "params": s.values[e.name],
                    "heldout_cost": s.test_cost,
                    "paired_t_vs_finding": t_alt,
                    "by": "held-out paired t" if t_alt < TIE_T else "screening gain",
                    "tell_apart": TELL_APART.get(frozenset((e.name, best.effects[-1].name)), ""),
                }
            )
    return {
        "effect": best.effects[-1].name,
        "heldout_gain": gain,
        "paired_t": t_val,
        "indistinguishable_from": alternatives,
    }


def _verdict(
    r: _Restarts, nominal: Scored, final: Scored, noise: SensorNoise, seed: int, pinned: dict[str, list[str]]
) -> tuple[Prediction, Verdict]:
    """(the nominal model's floor, the verdict of :func:`robot_sysid.diagnosis.verdict.robot_verdict`).

    The costs are over every restart (the floor's restarts are not the held-out ones). A correct improved model
    is judged against its own floor where that is higher (restarts rebuilt without floor spin cost a model whose
    ball slips, a low torsional friction, more than the nominal one), and over the nominal floor too."""
    floor_nom = consistency_floor(r.rm, r.rm.m, r.base_path, r.rec, r.windows, noise, seed=seed)
    floor_improved = None
    if final.effects:
        m_f, path_f = apply_effects(r.rm.m, r.rm.idx, final.effects, final.values, r.base_path)
        floor_improved = cost(consistency_floor(r.rm, m_f, path_f, r.rec, r.windows, noise, seed=seed), r.scales)
    costs = VerdictCosts(
        nominal=cost(nominal.prediction, r.scales),
        final=cost(final.prediction, r.scales),
        floor=cost(floor_nom, r.scales),
        floor_improved=floor_improved,
        effects=len(final.effects),
        at_bound=sum(1 for e in final.effects if e.name in pinned),
    )
    return floor_nom, robot_verdict(costs)


def _nominal(rm: RestModel, rec: RobotRecording, windows: Windows, path: CommandSensorPath) -> Prediction:
    return predict(rm, [rm.m], [path], rec, windows)[0]


REGIMES = ("standing", "rolling", "accelerating", "turning", "high_tilt", "fast_wheels")


def _regimes(rec: RobotRecording, windows: Windows, wheel_radius: float) -> dict[str, np.ndarray]:
    """Per restart, which regimes its horizon is in (boolean masks)."""
    from model_gen.rotations import euler_zyx_array as _euler_batch
    from model_gen.rotations import mats_from_quats as _mats_from_quats

    kk = windows.start[:, None] + np.arange(windows.horizon + 1)[None, :]
    wz = np.abs(rec.gyro[kk, 2]).mean(axis=1)
    eul = _euler_batch(_mats_from_quats(rec.quat))
    tilt = np.linalg.norm(eul[kk][..., :2], axis=-1).max(axis=1)
    qd = np.abs(rec.qd[kk]).max(axis=(1, 2))
    v = ball_velocity(rec, wheel_radius)
    speed = np.linalg.norm(v[kk], axis=-1).mean(axis=1)
    dv = np.linalg.norm(v[kk[:, -1]] - v[kk[:, 0]], axis=-1) / windows.horizon_s
    return {
        "standing": (speed < 0.05) & (wz < 0.1),
        "rolling": speed >= 0.05,
        "accelerating": dv > 0.3,
        "turning": wz > 0.3,
        "high_tilt": tilt > np.radians(2.0),
        "fast_wheels": qd > 5.0,
    }
