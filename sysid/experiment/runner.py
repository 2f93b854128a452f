"""Experiment runner: poll RobStride motors with torque commands and record to MCAP.

One poll cycle per period (500 Hz default): a type 1 torque command (Kp = Kd =
0) to every motor, then the replies are collected until the period ends. Every
sent and received frame goes to the recording as it happens (streamed).

Safety, on every path:

- the planned profile is checked against ``max_torque`` before anything moves,
  the motor's own ``limit_torque`` parameter is written and read back, and each
  command is clamped again;
- abort on any fault bit, on a type 21 fault frame, when a motor leaves run
  mode, when ``|qd|`` exceeds ``max_speed`` or the temperature ``max_temp_c``;
- watchdog: abort when a motor has not answered for ``watchdog_s`` seconds;
- on abort, SIGINT/SIGTERM, exception or normal end: a zero-torque command and
  a stop frame to every motor, then the recording is closed cleanly.
"""

from __future__ import annotations

import math
import os
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import can
import numpy as np

from sysid.can import protocol as P
from sysid.provenance import tool_version
from sysid.recording.mcap_file import McapRecorder
from sysid.signals import StopSignals
from tribology.errors import BallbotError, HardwareError

INTERFACES = ("virtual", "socketcan", "slcan", "pcan", "gs_usb")
REAL_BUS_WATCHDOG_S = 0.02  # s: a real bus at 500 Hz answers within a few ms
# s: emulated motors share this process and its CPU with the logger, so a busy host can stall
# their replies by tens of ms (measured on 2-core CI machines); that is not a motor fault
EMULATED_WATCHDOG_S = 0.25


@dataclass(frozen=True)
class Limits:
    """Hard limits (SI units). ``max_torque`` [N m] bounds every command."""

    max_torque: float = 1.0
    max_speed: float = 30.0  # rad/s
    max_temp_c: float = 70.0  # degC
    watchdog_s: float = REAL_BUS_WATCHDOG_S  # s without a reply from a motor

    def check(self, scale: P.ScaleTable) -> None:
        if not 0 < self.max_torque <= scale.torque_max:
            raise BallbotError(
                f"max torque {self.max_torque:g} N m must be in (0, {scale.torque_max:g}] for {scale.model}"
            )
        if not 0 < self.max_speed <= scale.velocity_max:
            raise BallbotError(
                f"max speed {self.max_speed:g} rad/s must be in (0, {scale.velocity_max:g}] for {scale.model}"
            )
        if not self.watchdog_s > 0 or not self.max_temp_c > 0:
            raise BallbotError("watchdog and max temperature must be positive")


@dataclass
class RunResult:
    """Outcome of one run. ``reason``: completed, aborted, interrupted or error."""

    path: Path
    reason: str
    message: str
    cycles: int  # poll cycles run (profile samples sent; the rest were skipped as overruns)
    duration_s: float
    commands: int  # torque commands sent during the experiment (per motor, summed)
    replies: int  # feedback replies received for them (on time or late)
    lost: int  # commands that never got a reply: commands - replies
    drops: int  # commands with no reply within their own poll period (late or lost)
    extra_replies: int  # replies with no open command (late ones after the next command went out)
    overruns: int  # poll slots skipped because the loop was late
    period_p50_s: float
    period_p99_s: float
    period_max_s: float
    max_abs_qd: float
    t0_perf: float  # perf_counter() at t_host = 0
    abort_t_host: float | None = None
    abort_motor: int | None = None

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["path"] = str(self.path)
        return d


class _Abort(Exception):
    def __init__(self, message: str, motor: int | None = None):
        super().__init__(message)
        self.motor = motor


@dataclass
class _RunEnd:
    """How a run ended, filled in by the exit path: ``reason`` (completed, aborted, interrupted, error), its
    message, the abort time [s, host clock] and motor, and the exception to raise once the motors are stopped."""

    reason: str = "completed"
    message: str = ""
    abort_t: float | None = None
    abort_motor: int | None = None
    error: BaseException | None = None


class _PeriodHistogram:
    """Bounded-memory histogram of loop periods: 5 us bins up to 100 ms."""

    BIN = 5e-6

    def __init__(self) -> None:
        self.counts = np.zeros(20001, dtype=np.int64)
        self.max = 0.0
        self.n = 0

    def add(self, dt: float) -> None:
        i = min(int(dt / self.BIN), self.counts.size - 1)
        self.counts[i] += 1
        self.n += 1
        if dt > self.max:
            self.max = dt

    def quantile(self, q: float) -> float:
        if self.n == 0:
            return float("nan")
        c = np.cumsum(self.counts)
        i = int(np.searchsorted(c, q * self.n))
        return (i + 0.5) * self.BIN


def parse_motors(text: str) -> list[int]:
    """'1,2,3' or '1-3' -> [1, 2, 3]; BallbotError on a bad list."""
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                if b < a:
                    raise ValueError
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise BallbotError(f"bad motor list {text!r}; expected ids like 1,2,3 or 1-3") from None
    if not out:
        raise BallbotError("no motors given")
    bad = [m for m in out if not 1 <= m <= 254]
    if bad:
        raise BallbotError(f"motor id(s) {bad} out of range 1..254")
    if len(set(out)) != len(out):
        raise BallbotError(f"motor list {text!r} repeats an id")
    return out


def open_bus(interface: str, channel: str, bitrate: int = 1_000_000) -> can.BusABC:
    """Open a python-can bus; HardwareError with one line if it cannot be opened."""
    if interface not in INTERFACES:
        raise BallbotError(f"unknown interface {interface!r}; choose from {', '.join(INTERFACES)}")
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel}
    if interface != "virtual":
        kwargs["bitrate"] = bitrate
    try:
        return can.Bus(**kwargs)
    except Exception as exc:  # python-can raises many types (CanInitializationError, OSError, ImportError)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise HardwareError(f"cannot open {interface} channel {channel!r}: {first}") from None


def describe_profile(
    profile: np.ndarray,
    rate_hz: float,
    motors: Sequence[int],
    limits: Limits,
    experiment: Mapping[str, Any],
    step_s: float = 0.5,
) -> str:
    """Human-readable plan for ``--dry-run``: summary plus torque every ``step_s`` seconds."""
    n = profile.size
    lines = [
        f"experiment {experiment.get('kind', '?')}: {n} cycles at {rate_hz:g} Hz = {n / rate_hz:.2f} s, "
        f"motors {','.join(map(str, motors))} (same profile each)",
        f"torque min {profile.min():+.4f} N m, max {profile.max():+.4f} N m; "
        f"limits: |tau| <= {limits.max_torque:g} N m, |qd| <= {limits.max_speed:g} rad/s, "
        f"T <= {limits.max_temp_c:g} degC, watchdog {limits.watchdog_s * 1e3:g} ms",
        "options: " + ", ".join(f"{k}={v}" for k, v in experiment.items() if k != "kind"),
        "   t [s]   tau [N m]",
    ]
    stride = max(1, int(round(step_s * rate_hz)))
    for i in list(range(0, n, stride)) + ([n - 1] if (n - 1) % stride else []):
        lines.append(f"{i / rate_hz:8.3f}   {profile[i]:+.4f}")
    return "\n".join(lines)


@dataclass
class Runner:
    """Run one torque profile on ``motors`` over an open python-can ``bus``."""

    bus: can.BusABC
    motors: list[int]
    profile: np.ndarray  # N m per cycle, same for every motor
    rate_hz: float = 500.0
    motor_model: str = "rs05"
    limits: Limits = field(default_factory=Limits)
    host_id: int = P.DEFAULT_HOST_ID
    set_zero: bool = False
    progress: Callable[[dict[str, Any]], None] | None = None
    progress_interval: float = 0.5
    reply_timeout: float = 0.1  # setup frames [s]
    fail_after: int | None = None  # test hook: raise RuntimeError at this cycle (exception path)

    def __post_init__(self) -> None:
        self.scale = P.scale_for(self.motor_model)
        self.limits.check(self.scale)
        self.profile = np.asarray(self.profile, dtype=float)
        if self.profile.ndim != 1 or self.profile.size == 0 or not np.all(np.isfinite(self.profile)):
            raise BallbotError("the torque profile must be a non-empty finite 1-D array")
        peak = float(np.max(np.abs(self.profile)))
        if peak > self.limits.max_torque + 1e-12:
            raise BallbotError(
                f"the planned profile reaches {peak:g} N m, above the torque limit "
                f"{self.limits.max_torque:g} N m (raise --max-torque or lower --peak)"
            )
        if not 1.0 <= self.rate_hz <= 2000.0:
            raise BallbotError(f"poll rate {self.rate_hz:g} Hz outside 1..2000 Hz")

    # -- frame I/O -------------------------------------------------------------------
    def _t(self) -> float:
        return time.perf_counter() - self.t0

    def _send(self, msg: can.Message) -> None:
        self.bus.send(msg)
        self._defer(self.rec.frame, self._t(), msg, "tx")
        self.n_tx += 1

    def _defer(self, fn: Callable, *args: Any) -> None:
        """Queue a recorder call; written by :meth:`_write_deferred` once the replies are in.

        Serialising while replies are due would hold the GIL and delay the
        thread that receives them (or, with the emulator, the motors).
        """
        self._deferred.append((fn, args))

    def _write_deferred(self) -> None:
        q, self._deferred = self._deferred, []
        for fn, args in q:
            fn(*args)

    def _handle(self, msg: can.Message, t_rx: float, running: bool) -> None:
        self._defer(self.rec.frame, t_rx, msg, "rx")
        self.n_rx += 1
        if not msg.is_extended_id or len(msg.data) != 8:
            return
        comm, _, _ = P.split_id(msg.arbitration_id)
        if comm == P.CommType.FEEDBACK:
            fb = P.decode_feedback(msg, self.scale)
            m = fb.motor_id
            if m not in self.unwrap:
                return
            q = self.unwrap[m](fb.angle)
            self.last_fb[m] = fb
            self.last_reply[m] = t_rx
            seq = self.outstanding.pop(m, None)
            if running:
                self.n_fb += 1
            if seq is None:
                self.extra += running
                seq = -1
            if seq >= 0 or running:
                self._defer(
                    self.rec.state,
                    m,
                    seq,
                    t_rx,
                    msg.timestamp,
                    q,
                    fb.angle,
                    fb.velocity,
                    fb.torque,
                    fb.temp_c,
                    fb.mode,
                    fb.faults,
                )
            if running:
                self.max_qd = max(self.max_qd, abs(fb.velocity))
                self._check_feedback(fb)
        elif comm == P.CommType.PARAM_READ:
            try:
                pv = P.decode_param(msg, from_motor=True)
            except ValueError:
                return
            self.params_read[(pv.motor_id, pv.name)] = pv
        elif comm == P.CommType.FAULT and running:
            fr = P.decode_fault_frame(msg)
            if fr.motor_id in self.unwrap:
                raise _Abort(
                    f"motor {fr.motor_id} sent a fault frame (fault word {fr.fault_word:#010x}, "
                    f"warning word {fr.warning_word:#010x})",
                    fr.motor_id,
                )

    def _check_feedback(self, fb: P.Feedback) -> None:
        m, lim = fb.motor_id, self.limits
        if fb.faults:
            raise _Abort(
                f"motor {m} reported fault(s): {', '.join(fb.fault_names)} (temperature {fb.temp_c:.1f} degC)", m
            )
        if fb.mode != P.Mode.RUN:
            raise _Abort(f"motor {m} left run mode (now {fb.mode_name})", m)
        if abs(fb.velocity) > lim.max_speed:
            raise _Abort(f"motor {m} speed {fb.velocity:+.2f} rad/s beyond the {lim.max_speed:g} rad/s limit", m)
        if fb.temp_c > lim.max_temp_c:
            raise _Abort(f"motor {m} temperature {fb.temp_c:.1f} degC above the {lim.max_temp_c:g} degC limit", m)

    def _pump(self, until: float, running: bool, want: Callable[[], bool] | None = None) -> None:
        """Receive and handle frames until ``until`` (perf_counter) or until ``want()`` is satisfied."""
        while True:
            if want is not None and want():
                return
            remaining = until - time.perf_counter()
            msg = self.bus.recv(max(remaining, 0.0))
            if msg is None:
                if remaining <= 0:
                    return
                continue
            self._handle(msg, self._t(), running)

    def _request(self, frames: Sequence[can.Message], what: str, check: Callable[[int], bool]) -> None:
        """Send one setup frame per motor and wait until ``check(motor)`` holds for all of them."""
        for msg in frames:
            self._send(msg)
        self._pump(
            time.perf_counter() + self.reply_timeout, running=False, want=lambda: all(check(m) for m in self.motors)
        )
        missing = [m for m in self.motors if not check(m)]
        if missing:
            raise HardwareError(
                f"motor(s) {','.join(map(str, missing))} did not answer {what} within "
                f"{self.reply_timeout * 1e3:.0f} ms (wrong id, model, bitrate or wiring?)"
            )

    def _setup(self) -> None:
        h = self.host_id
        self.last_fb.clear()
        self._request(
            [P.encode_stop(m, clear_faults=True, host_id=h) for m in self.motors],
            "stop/clear faults",
            lambda m: m in self.last_fb,
        )
        self._request(
            [P.encode_param_write(m, "run_mode", P.RunMode.OPERATION_CONTROL, h) for m in self.motors],
            "run_mode write",
            lambda m: m in self.last_fb,
        )
        self._request(
            [P.encode_param_write(m, "limit_torque", self.limits.max_torque, h) for m in self.motors],
            "limit_torque write",
            lambda m: m in self.last_fb,
        )
        self._request(
            [P.encode_param_read(m, "limit_torque", h) for m in self.motors],
            "limit_torque read",
            lambda m: (m, "limit_torque") in self.params_read,
        )
        for m in self.motors:
            got = self.params_read[(m, "limit_torque")].value
            if not math.isclose(got, self.limits.max_torque, rel_tol=1e-6, abs_tol=1e-6):
                raise HardwareError(f"motor {m} limit_torque reads back {got:g} N m, wrote {self.limits.max_torque:g}")
        if self.set_zero:
            self._request([P.encode_set_zero(m, h) for m in self.motors], "set zero", lambda m: m in self.last_fb)
        self.last_fb.clear()
        self._request([P.encode_enable(m, h) for m in self.motors], "enable", lambda m: m in self.last_fb)
        for m in self.motors:
            fb = self.last_fb[m]
            if fb.faults or fb.mode != P.Mode.RUN:
                raise HardwareError(
                    f"motor {m} did not enter run mode after enable (mode {fb.mode_name}, "
                    f"faults: {', '.join(fb.fault_names) or 'none'})"
                )
            if fb.temp_c > self.limits.max_temp_c:
                raise HardwareError(
                    f"motor {m} is at {fb.temp_c:.1f} degC, above the {self.limits.max_temp_c:g} degC limit"
                )

    def _shutdown(self, seq: int) -> None:
        """Zero torque (cycle ``seq``) then stop to every motor; every send is tried even if one fails."""
        errors = []
        self.outstanding.clear()
        for phase in ("zero", "stop"):
            for m in self.motors:
                msg = (
                    P.encode_operation_control(m, self.scale, 0.0)
                    if phase == "zero"
                    else P.encode_stop(m, clear_faults=False, host_id=self.host_id)
                )
                for attempt in range(2):
                    try:
                        self.bus.send(msg)
                        if phase == "zero":
                            self.outstanding[m] = seq
                        break
                    except Exception as exc:
                        if attempt:
                            errors.append(f"motor {m} {phase}: {exc}")
                t = self._t()
                try:
                    if phase == "zero":
                        tau_q = P.u16_to_float(
                            P.split_id(msg.arbitration_id)[1], -self.scale.torque_max, self.scale.torque_max
                        )  # zero is half a u16 step away
                        self._defer(self.rec.command, m, seq, t, tau_q, 0.0, "shutdown")
                    self._defer(self.rec.frame, t, msg, "tx")
                except Exception:
                    pass
                self.n_tx += 1
        try:  # collect the last replies so the recording shows the motors stopping
            self._pump(time.perf_counter() + 0.02, running=False)
        except Exception:
            pass
        self.outstanding.clear()
        self.shutdown_errors = errors

    # -- main ------------------------------------------------------------------------
    def run(self, out_path: str | Path, metadata: Mapping[str, Any] | None = None) -> RunResult:
        """Set up the motors, run the profile, shut down, close ``out_path``.

        Returns the :class:`RunResult` on a normal end or an interruption
        (``reason='interrupted'``); raises :class:`HardwareError` (with
        ``.result``) after an abort, once the motors are stopped and the file closed.
        """
        out_path = Path(out_path)
        self._reset_state()
        self.rec = McapRecorder(out_path, self.motors, self._metadata(metadata))
        self.t0 = time.perf_counter()
        end = _RunEnd()
        with StopSignals() as sig:
            try:
                self.rec.event(self._t(), "setup", "clearing faults, writing run_mode and limit_torque, enabling")
                self._setup()
                self._write_deferred()
                self.rec.flush()
                self._run_profile(sig)
            except _Abort as exc:
                end.message, end.abort_t, end.abort_motor = str(exc), self._t(), exc.motor
                end.reason = "interrupted" if exc.motor is None and "interrupted" in end.message else "aborted"
            except BaseException as exc:  # exception path: still stop the motors and close the file
                end.reason, end.message, end.error = "error", f"{type(exc).__name__}: {exc}", exc
                end.abort_t = self._t()
            finally:
                result = self._stop_and_close(out_path, end)
        if end.error is not None:
            raise end.error
        if end.reason == "aborted":
            err = HardwareError(f"aborted: {end.message}; motors stopped, recording closed: {out_path}")
            err.result = result  # type: ignore[attr-defined]
            raise err
        return result

    def _reset_state(self) -> None:
        """Fresh per-run state: angle unwrappers, last replies, open commands, counters, the period histogram."""
        self.unwrap = {m: P.AngleUnwrapper(self.scale.angle_max) for m in self.motors}
        self.last_fb: dict[int, P.Feedback] = {}
        self.last_reply: dict[int, float] = {}
        self.outstanding: dict[int, int] = {}
        self.params_read: dict[tuple[int, str], P.ParamValue] = {}
        self.n_tx = self.n_rx = self.n_cmd = self.n_fb = self.extra = self.drops = self.overruns = 0
        self.max_qd = 0.0
        self.shutdown_errors: list[str] = []
        self._deferred: list[tuple[Callable, tuple]] = []
        self.periods = _PeriodHistogram()
        self.cycle = -1  # the profile sample sent last
        self.n_cycles = 0
        self._last_send: float | None = None  # perf_counter() of the last command burst
        self._next_progress = 0.0
        self._frames_at_progress, self._t_at_progress = 0, 0.0

    def _metadata(self, metadata: Mapping[str, Any] | None) -> dict[str, Any]:
        """The recording's metadata: format, motors, scaling, limits, cycle count, then the caller's ``metadata``."""
        return {
            "format": "ballbot-log/1",
            "tool_version": tool_version(),
            "motor_model": self.motor_model,
            "motors": self.motors,
            "host_id": self.host_id,
            "rate_hz": self.rate_hz,
            "scaling": self.scale.to_json(),
            "limits": asdict(self.limits),
            "n_cycles": int(self.profile.size),
            "pid": os.getpid(),
            **(metadata or {}),
        }

    def _run_profile(self, sig: StopSignals) -> None:
        """Poll cycle by cycle until the profile ends, then collect the last replies; raises _Abort on a signal,
        a watchdog timeout or a feedback beyond the limits."""
        n = self.profile.size
        period = 1.0 / self.rate_hz
        t_start = time.perf_counter()
        self.rec.event(self._t(), "start", f"{n} cycles at {self.rate_hz:g} Hz")
        while True:
            if sig.signum is not None:
                raise _Abort(f"interrupted by {sig.name}")
            now = time.perf_counter()
            k = self._next_slot(now, t_start)
            if k is None:
                break
            if self.fail_after is not None and k >= self.fail_after:
                raise RuntimeError(f"injected exception at cycle {k}")
            self._pump(now, running=True)  # drain anything already received
            self._check_replies()
            self._send_commands(k)
            deadline = t_start + (k + 1) * period
            self._pump(deadline, running=True, want=lambda: not self.outstanding)
            self._write_deferred()
            self.rec.maybe_flush()
            self._report_progress(k)
            self._pump(deadline, running=True)
        # last cycle's replies (and late ones), up to the watchdog time
        self._pump(time.perf_counter() + period, running=True, want=lambda: not self.outstanding)
        self.drops += len(self.outstanding)
        self._pump(time.perf_counter() + self.limits.watchdog_s, running=True, want=lambda: self.n_fb >= self.n_cmd)
        self.outstanding.clear()

    def _next_slot(self, now: float, t_start: float) -> int | None:
        """The profile sample due at ``now`` (perf_counter), at least the one after the last; the slots skipped
        while the loop was late count as overruns. None once the profile has ended."""
        n, k = self.profile.size, self.cycle
        slot = int((now - t_start) * self.rate_hz)
        if slot <= k:
            slot = k + 1
        if slot >= n:
            self.overruns += n - 1 - k  # the last slots, missed while the loop was late
            return None
        self.overruns += max(0, slot - k - 1)
        self.cycle = slot
        self.n_cycles += 1
        return slot

    def _check_replies(self) -> None:
        """Count the last cycle's unanswered commands as drops; the watchdog: _Abort when a motor is silent."""
        t_now = self._t()
        for m in self.motors:
            if self.outstanding.pop(m, None) is not None:
                self.drops += 1
            last = self.last_reply.get(m, t_now)
            if t_now - last > self.limits.watchdog_s:
                raise _Abort(
                    f"watchdog: motor {m} has not answered for {(t_now - last) * 1e3:.1f} ms "
                    f"(limit {self.limits.watchdog_s * 1e3:g} ms)",
                    m,
                )

    def _send_commands(self, k: int) -> None:
        """One torque command per motor for profile sample ``k``, clamped to +-max_torque [N m]."""
        req = float(self.profile[k])
        tau = max(-self.limits.max_torque, min(self.limits.max_torque, req))
        send_t = time.perf_counter()
        if self._last_send is not None:
            self.periods.add(send_t - self._last_send)
        self._last_send = send_t
        for m in self.motors:
            msg = P.encode_operation_control(m, self.scale, tau)
            tau_q = P.u16_to_float(P.split_id(msg.arbitration_id)[1], -self.scale.torque_max, self.scale.torque_max)
            self.outstanding[m] = k
            t = self._t()
            self.bus.send(msg)
            self._defer(self.rec.command, m, k, t, tau_q, req)
            self._defer(self.rec.frame, t, msg, "tx")
            self.n_tx += 1
            self.n_cmd += 1

    def _report_progress(self, k: int) -> None:
        """Call ``progress`` every ``progress_interval`` s with the elapsed time, frame rate, drops and max |qd|."""
        t_now = self._t()
        if self.progress is None or t_now < self._next_progress:
            return
        n = self.profile.size
        frames = self.n_tx + self.n_rx
        dt = max(t_now - self._t_at_progress, 1e-9)
        self.progress(
            {
                "elapsed": t_now,
                "duration": n / self.rate_hz,
                "cycle": k,
                "cycles": n,
                "frames_per_s": (frames - self._frames_at_progress) / dt,
                "drops": self.drops,
                "max_abs_qd": self.max_qd,
                "overruns": self.overruns,
            }
        )
        self._frames_at_progress, self._t_at_progress = frames, t_now
        self._next_progress = t_now + self.progress_interval

    def _stop_and_close(self, out_path: Path, end: _RunEnd) -> RunResult:
        """On every exit path: write what was received, zero torque and stop to every motor, close the recording
        with the result (a failure here becomes ``end.error`` unless one is already set)."""
        try:
            self._write_deferred()  # what was received before the abort comes first
        except Exception as exc:
            end.error = end.error or exc
        self._shutdown(self.cycle + 1)
        duration = self._t()
        result = self._result(out_path, end, duration)
        try:
            self._write_deferred()
            self.rec.event(
                duration,
                "abort" if end.reason == "aborted" else "end" if end.reason == "completed" else end.reason,
                end.message or "profile completed",
                end.abort_motor,
            )
            record = result.to_json()
            record["shutdown_errors"] = self.shutdown_errors
            self.rec.close(record)
        except Exception as exc:
            if end.error is None:
                end.error = exc
        return result

    def _result(self, out_path: Path, end: _RunEnd, duration: float) -> RunResult:
        return RunResult(
            path=out_path,
            reason=end.reason,
            message=end.message,
            cycles=self.n_cycles,
            duration_s=duration,
            commands=self.n_cmd,
            replies=self.n_fb,
            lost=max(self.n_cmd - self.n_fb, 0),
            drops=self.drops,
            extra_replies=self.extra,
            overruns=self.overruns,
            period_p50_s=self.periods.quantile(0.5),
            period_p99_s=self.periods.quantile(0.99),
            period_max_s=self.periods.max,
            max_abs_qd=self.max_qd,
            t0_perf=self.t0,
            abort_t_host=end.abort_t,
            abort_motor=end.abort_motor,
        )


def run_emulated(
    out_path: str | Path,
    motors: Sequence[int] = (1,),
    experiment=None,
    rate_hz: float = 500.0,
    config=None,
    limits: Limits | None = None,
    note: str = "",
    progress=None,
    extra_metadata: Mapping[str, Any] | None = None,
    fail_after: int | None = None,
) -> RunResult:
    """Run ``experiment`` on emulated motors (a private virtual channel); return the RunResult.

    ``config`` is an :class:`sysid.can.emulator.EmulatorConfig` (default:
    Coulomb-viscous at nominal parameters, RS05); ``limits`` default to the real bus's, with
    the watchdog at ``EMULATED_WATCHDOG_S``. Raises HardwareError on an abort.
    """
    from sysid.can.emulator import EmulatorConfig, MotorEmulator
    from sysid.experiment.profiles import RampExperiment

    config = config or EmulatorConfig()
    experiment = experiment or RampExperiment()
    motors = list(motors)
    channel = f"ballbot-emulated-{uuid.uuid4().hex[:8]}"
    profile = experiment.profile(rate_hz)
    meta = {
        "interface": "virtual",
        "channel": channel,
        "emulated": True,
        "emulator": config.describe(motors),
        "experiment": experiment.describe(),
        "note": note,
        **(extra_metadata or {}),
    }
    # the emulator's truth in the same place the synthetic recordings keep it
    if len(motors) == 1 or all(config.motor_params(m) == config.motor_params(motors[0]) for m in motors):
        meta["truth"] = config.motor_params(motors[0])
    with MotorEmulator(channel, motors, config):
        bus = open_bus("virtual", channel)
        try:
            runner = Runner(
                bus,
                motors,
                profile,
                rate_hz=rate_hz,
                motor_model=config.motor_model,
                limits=limits or Limits(watchdog_s=EMULATED_WATCHDOG_S),
                host_id=config.host_id,
                progress=progress,
                fail_after=fail_after,
            )
            return runner.run(out_path, meta)
        finally:
            bus.shutdown()


def run_emulated_experiment(
    out_path: str | Path,
    motors: Sequence[int] = (1,),
    emulate_params: Mapping[str, float] | None = None,
    experiment=None,
    rate_hz: float = 500.0,
    seed: int = 0,
    model=None,
    faults: Sequence = (),
    motor_model: str = "rs05",
    note: str = "",
    limits: Limits | None = None,
) -> Path:
    """Emulated experiment -> MCAP file (used by ``ballbot demo``); returns ``out_path``.

    ``emulate_params``: rotor parameters (default: the model's nominal J, Dc, Dv);
    ``model``: any :class:`tribology.RotorModel` (default CoulombViscous);
    ``experiment``: a :mod:`sysid.experiments` object (default the paper's ramp).
    """
    from sysid.can.emulator import EmulatorConfig, FaultInjection

    kwargs: dict[str, Any] = {
        "motor_model": motor_model,
        "seed": seed,
        "faults": tuple(f if isinstance(f, FaultInjection) else FaultInjection.parse(f) for f in faults),
    }
    if model is not None:
        kwargs["rotor"] = model
    if emulate_params is not None:
        kwargs["params"] = dict(emulate_params)
    config = EmulatorConfig(**kwargs)
    run_emulated(out_path, motors, experiment, rate_hz, config, limits, note)
    return Path(out_path)
