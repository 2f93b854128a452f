"""Bench recordings from a generator that shares nothing with the project's own motor model.

The fit and the diagnosis are tested here on data made by a different simulation: a rotor
``J*qdd = tau_drive - Dv*qd - F_dry`` integrated with semi-implicit (symplectic) Euler at a
fine step, a Karnopp stick band, its own time base (optionally jittered), its own noise
processes and its own u16 quantiser. Concealed effects are switched on by keys of a truth
dict (SI units, radians; a missing key means the effect is absent):

============  =========================================  ==========================================
effect        keys                                       model
============  =========================================  ==========================================
base          ``J``, ``Dc``, ``Dv`` (required)           Coulomb ``Dc`` [N m], viscous ``Dv`` [N m s/rad]
stribeck      ``Ds``, ``ws``                             ``F = Dc + (Ds-Dc)*exp(-(v/ws)^2)``
asymmetry     ``Dc_pos``, ``Dc_neg``                     replace ``Dc`` per direction (Stribeck excess
                                                         stays ``Ds - Dc``)
cogging       ``amplitude``, ``harmonic``, ``phase``     ``drive += amplitude*sin(harmonic*q + phase)``
latency       ``delay`` [s], 0..0.06                     applied command = command ``delay`` s earlier
deadband      ``width`` [N m]                            ``applied = sign(c)*max(|c| - width, 0)``
drift         ``Dc_rate`` [N m/s]                        ``Dc(t) = Dc + Dc_rate*t``
thermal       ``Dc_temp`` [N m/K], ``temp_tau`` [s],      ``Dc(T) = Dc + Dc_temp*(T - 25 degC)``, winding
              ``temp_gain`` [K/(N m)^2]                  ``dT/dt = (25 + temp_gain*tau_applied^2 - T)/temp_tau``
load          ``Kl`` [-]                                 ``F = Dc + Kl*|tau_applied|``
bump          ``bump_dF``, ``bump_q0``, ``bump_q1``      ``+bump_dF`` on the arc ``q mod 2pi`` in [q0, q1)
vibration     ``vib_amp`` [N m], ``vib_hz`` [Hz]         ``drive += vib_amp*sin(2*pi*vib_hz*t)``
lugre         ``sigma0`` [N m/rad], ``Fs`` [N m],         bristles ``dz/dt = v - sigma0*|v|*z/g(v)``,
              ``vs`` [rad/s], ``sigma1`` [N m s/rad]      ``g = Dc + (Fs-Dc)*exp(-(v/vs)^2)``, friction
              (optional: 2*sqrt(J*sigma0), critical)     ``sigma0*z + sigma1*dz/dt`` (replaces the stick rule)
dc motor      ``kt`` [N m/A], ``R`` [ohm]                the command is a PWM duty: terminal voltage
                                                         ``V = duty*supply``, current ``i = (V - kt*v)/R``,
                                                         drive ``kt*i`` (back-EMF ``kt*v``, inductance 0)
============  =========================================  ==========================================

The LuGre bristle state is advanced with the exact solution of its linear equation over each fine
step at the step's velocity; LuGre replaces the dry-friction rule, so it cannot be combined with
the other friction keys (Stribeck, asymmetry, drift, load, bump). For a DC motor the dead band
``width`` is in volts (it acts on the driver's voltage) and the current is solved implicitly with
the new velocity; the recording then has the duty (quantised to ``PWM_LEVELS`` steps per unit),
``tau_cmd`` = duty * supply [V] and no torque reply.

The thermal law is the copper loss ``I^2 R`` (``I = tau/kt``) through a thermal resistance to a 25 degC
ambient, lumped into ``temp_gain`` (steady rise per squared torque) and the winding's time constant
``temp_tau``; it is solved exactly over each fine step with that step's applied torque, the friction of a
step uses the temperature at its start, and ``temp_c`` logs the winding temperature at each sample
instant in 0.1 degC steps (without the thermal keys ``temp_c`` is a slow 2 K rise that no friction follows).
Not combined with a DC motor (its current depends on the velocity) or with LuGre.

``encoder_cpr`` (counts per revolution) reports the angle as whole encoder counts (floor) instead
of the u16 field; with ``velocity_from_counts`` the velocity is the count difference over each
sample period (what a logger computes from an incremental encoder), without added noise.

Sampling follows the project's CSV convention: row k reports the state at ``t[k]``, then
``tau_cmd[k]`` is sent and held until ``t[k+1]``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np
from scipy import signal

from sysid.experiment.profiles import RampExperiment
from sysid.recording.base import Recording

GENERATOR = "sysid.experiment.independent"
V_STICK = 1e-3  # rad/s: Karnopp band in which the rotor is held at rest unless the drive breaks it away
Q_RANGE = 4.0 * math.pi  # rad: full scale of the RobStride angle field (wraps; reported unwrapped)
TAU_RANGE = 5.5  # N m: full scale of the RS05 torque fields (command and reply)
U16_LEVELS = 65535
TAU_MEAS_NOISE = 0.002  # N m: white noise on the reported torque (current sensing)
TEMP_START = 25.0  # degC
TEMP_RISE = 2.0  # degC: asymptotic winding temperature rise, time constant TEMP_TAU
TEMP_TAU = 600.0  # s
MAX_DELAY = 0.06  # s
NOISE_KINDS = ("white", "ar1", "ma", "lowpass")
PWM_LEVELS = 1000  # duty steps per unit duty (0.1 % PWM resolution)
TRUTH_KEYS = frozenset(
    "J Dc Dv Ds ws Dc_pos Dc_neg amplitude harmonic phase delay width Dc_rate Kl "
    "bump_dF bump_q0 bump_q1 vib_amp vib_hz sigma0 Fs vs sigma1 kt R Dc_temp temp_tau temp_gain".split()
)
# friction laws the bristle law replaces
LUGRE_EXCLUDES = ("Ds", "Dc_pos", "Dc_neg", "Dc_rate", "Kl", "bump_dF", "Dc_temp")
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class NoiseSpec:
    """Velocity noise added to every reported sample (std in rad/s, the stationary marginal std).

    ``kind``: "white"; "ar1" (``x[k] = phi*x[k-1] + e[k]``); "ma" (boxcar mean of ``m`` white
    samples); "lowpass" (white noise through a low-pass at ``cutoff_hz``: one pole for
    ``order`` 1, a Butterworth of that order otherwise). Every kind is scaled so that its
    stationary standard deviation is exactly ``std`` and starts in its stationary state.
    """

    kind: str = "white"
    std: float = 0.02
    phi: float = 0.0
    m: int = 1
    cutoff_hz: float = 50.0
    order: int = 1

    def __post_init__(self) -> None:
        if self.kind not in NOISE_KINDS:
            raise ValueError(f"noise kind {self.kind!r}; choose from {', '.join(NOISE_KINDS)}")
        if not (self.std >= 0.0 and math.isfinite(self.std)):
            raise ValueError("noise std must be finite and >= 0")
        if not -1.0 < self.phi < 1.0:
            raise ValueError("ar1 phi must lie in (-1, 1)")
        if self.m < 1 or self.order < 1 or not self.cutoff_hz > 0.0:
            raise ValueError("noise needs m >= 1, order >= 1 and cutoff_hz > 0")


def _noise_filter(spec: NoiseSpec, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the filter that shapes unit white noise into ``spec``'s process (before scaling)."""
    if spec.kind == "ar1":
        return np.array([1.0]), np.array([1.0, -spec.phi])
    if spec.kind == "ma":
        return np.full(spec.m, 1.0 / spec.m), np.array([1.0])
    if spec.kind == "lowpass":
        if spec.order == 1:
            alpha = math.exp(-TWO_PI * spec.cutoff_hz / rate_hz)
            return np.array([1.0 - alpha]), np.array([1.0, -alpha])
        if spec.cutoff_hz >= rate_hz / 2.0:
            raise ValueError(f"Butterworth cutoff {spec.cutoff_hz} Hz must lie below the Nyquist rate {rate_hz / 2} Hz")
        b, a = signal.butter(spec.order, spec.cutoff_hz, fs=rate_hz)
        return np.asarray(b, float), np.asarray(a, float)
    return np.array([1.0]), np.array([1.0])


def _settling_length(b: np.ndarray, a: np.ndarray, tol: float = 1e-10) -> int:
    """Samples after which the filter's impulse response has decayed below ``tol`` (its memory)."""
    radius = float(np.max(np.abs(np.roots(a)))) if a.size > 1 else 0.0
    if radius >= 1.0:
        raise ValueError("noise filter is not stable")
    tail = 0 if radius == 0.0 else int(math.ceil(math.log(tol) / math.log(radius)))
    return b.size + tail


def velocity_noise(spec: NoiseSpec, n: int, rate_hz: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` samples [rad/s] of the stationary noise process ``spec`` sampled at ``rate_hz``.

    The filter runs over a burn-in as long as its memory, so sample 0 is already stationary;
    the gain is ``std / sqrt(sum(h**2))`` with ``h`` the impulse response, which makes the
    stationary std equal to ``spec.std``. The first ``n`` values do not depend on ``n``.
    """
    if spec.std == 0.0 or n == 0:
        return np.zeros(n)
    b, a = _noise_filter(spec, rate_hz)
    burn = _settling_length(b, a)
    impulse = np.zeros(burn + 1)
    impulse[0] = 1.0
    h = signal.lfilter(b, a, impulse)
    gain = spec.std / math.sqrt(float(np.sum(h * h)))
    white = rng.standard_normal(burn + n)
    return gain * signal.lfilter(b, a, white)[burn:]


def u16_quantise(x: np.ndarray, limit: float, wrap: bool = False) -> np.ndarray:
    """Round ``x`` to the RobStride u16 grid ``u*(2*limit)/65535 - limit``.

    Without ``wrap`` the value saturates at +-limit; with ``wrap`` (an unwrapped angle
    reported through a wrapping field) the grid continues periodically, which is the same
    as quantising the wrapped field and unwrapping it (2*limit is exactly 65535 steps).
    """
    step = 2.0 * limit / U16_LEVELS
    u = np.round((np.asarray(x, dtype=float) + limit) / step)
    if not wrap:
        u = np.clip(u, 0, U16_LEVELS)
    return u * step - limit


def encoder_counts(q: np.ndarray, cpr: int) -> np.ndarray:
    """Angle [rad] as an incremental encoder of ``cpr`` counts per revolution reports it (whole counts, floor)."""
    step = TWO_PI / cpr
    return np.floor(np.asarray(q, dtype=float) / step + 1e-9) * step


# -- excitation ------------------------------------------------------------------------------


def _excitation_params(amplitude: float, rng: np.random.Generator | None) -> dict[str, float]:
    """Ramp and chirp parameters: nominal without ``rng``, drawn around the nominal with it."""
    p = {"peak": amplitude, "ramp_time": 2.0, "f0": 0.3, "f1": 6.0, "offset": 0.5, "offset_cycles": 1.0, "sign": 1.0}
    if rng is not None:
        p["peak"] = amplitude * rng.uniform(0.85, 1.15)
        p["ramp_time"] = rng.uniform(1.5, 3.0)
        p["f0"] = rng.uniform(0.2, 0.45)
        p["f1"] = rng.uniform(4.0, 8.0)
        p["offset"] = rng.uniform(0.4, 0.6)
        p["offset_cycles"] = float(rng.choice([1.0, 2.0]))
        p["sign"] = float(rng.choice([-1.0, 1.0]))
    return p


def _chirp(n: int, rate_hz: float, amplitude: float, f0: float, f1: float) -> np.ndarray:
    """Log sweep ``amplitude*sin(phase)`` from ``f0`` to ``f1`` Hz over ``n`` samples, faded in and out over 0.5 s."""
    t = np.arange(n) / rate_hz
    span = n / rate_hz
    k = math.log(f1 / f0) / span
    phase = TWO_PI * f0 * np.expm1(k * t) / k
    fade = np.clip(np.minimum(t, span - t) / 0.5, 0.0, 1.0)
    return amplitude * fade * np.sin(phase)


def ramp_chirp(
    rate_hz: float = 500.0,
    *,
    opposing: bool = False,
    amplitude: float = 0.2,
    duration: float = 40.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Torque command [N m], one value per sample: slow ramps both ways, then a log chirp 0.3 -> 6 Hz.

    The ramps rise 0 -> +-``amplitude`` in 2 s and fall back (the project's ramp experiment,
    after a 0.5 s lead), the chirp of amplitude ``amplitude`` fills the rest of ``duration``
    s. With ``opposing`` the chirp rides on a slow offset of +-``amplitude/2`` (one sine period
    over the chirp): the wheel keeps turning with the offset while the chirp's troughs pull the
    command against the motion. ``rng`` given: the peak, ramp time, sweep band, offset and the
    direction of the first ramp are drawn from it (families of cases); ``rng`` None: the
    nominal excitation, the same on every call.
    """
    if not 15.0 <= duration <= 600.0:
        raise ValueError("ramp_chirp duration must lie in 15..600 s")
    if amplitude <= 0.0:
        raise ValueError("ramp_chirp amplitude must be positive")
    p = _excitation_params(amplitude, rng)
    ramps = RampExperiment(rate=p["peak"] / p["ramp_time"], peak=p["peak"], rest=1.0, lead=0.5).profile(rate_hz)
    n_chirp = int(round(duration * rate_hz)) - ramps.size
    if n_chirp < rate_hz * 3.0:
        raise ValueError(f"duration {duration} s leaves under 3 s for the chirp after the ramps")
    chirp = _chirp(n_chirp, rate_hz, amplitude, p["f0"], p["f1"])
    if opposing:
        t = np.arange(n_chirp) / rate_hz
        chirp += p["offset"] * amplitude * np.sin(TWO_PI * p["offset_cycles"] * t / (n_chirp / rate_hz))
    return p["sign"] * np.concatenate([ramps, chirp])


# -- truth ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Physics:
    """The truth dict resolved into the quantities the integrator uses (SI units)."""

    J: float
    Dv: float
    Dc_pos: float
    Dc_neg: float
    excess: float  # static minus kinetic friction at rest [N m] (Stribeck Ds - Dc), 0 without Stribeck
    ws: float
    cog_amp: float
    cog_harmonic: float
    cog_phase: float
    delay: float
    width: float
    Dc_rate: float
    Kl: float
    bump_dF: float
    bump_q0: float
    bump_arc: float  # arc length [rad] from bump_q0
    vib_amp: float
    vib_hz: float
    sigma0: float  # LuGre bristle stiffness [N m/rad], 0 without LuGre
    sigma1: float  # bristle damping [N m s/rad]
    Fs: float  # LuGre static friction [N m]
    vs: float  # LuGre Stribeck velocity [rad/s]
    Dc: float  # LuGre kinetic friction [N m]
    kt: float  # DC motor torque constant [N m/A], 0 for a torque-commanded motor
    R: float  # DC motor terminal resistance [ohm]
    Dc_temp: float = 0.0  # Coulomb change per kelvin of winding temperature above 25 degC [N m/K]
    temp_tau: float = 0.0  # winding thermal time constant [s], 0 without the thermal law
    temp_gain: float = 0.0  # steady temperature rise per squared applied torque [K/(N m)^2]

    @property
    def emf_damping(self) -> float:
        """Back-EMF damping kt^2/R [N m s/rad] of a DC motor (0 for a torque-commanded one)."""
        return self.kt * self.kt / self.R if self.kt else 0.0


def _need_all(truth: Mapping[str, float], keys: tuple[str, ...]) -> bool:
    """True when the effect named by ``keys`` is present; a partial set is an error."""
    present = [k in truth for k in keys]
    if any(present) and not all(present):
        raise ValueError(f"truth gives {[k for k in keys if k in truth]} but the effect needs all of {list(keys)}")
    return all(present)


def _physics(truth: Mapping[str, float]) -> _Physics:
    """Check ``truth`` (unknown keys, partial effects, ranges) and resolve it."""
    unknown = set(truth) - TRUTH_KEYS
    if unknown:
        raise ValueError(f"unknown truth keys {sorted(unknown)}; known: {sorted(TRUTH_KEYS)}")
    for key in ("J", "Dc", "Dv"):
        if key not in truth:
            raise ValueError(f"truth needs {key}")
    g = {k: float(v) for k, v in truth.items()}
    if not (g["J"] > 0.0 and g["Dv"] >= 0.0 and g["Dc"] >= 0.0):
        raise ValueError("truth needs J > 0, Dc >= 0 and Dv >= 0")
    stribeck = _need_all(g, ("Ds", "ws"))
    if stribeck and not g["ws"] > 0.0:
        raise ValueError("Stribeck velocity ws must be positive")
    cogging = _need_all(g, ("amplitude", "harmonic"))
    bump = _need_all(g, ("bump_dF", "bump_q0", "bump_q1"))
    vibration = _need_all(g, ("vib_amp", "vib_hz"))
    delay = g.get("delay", 0.0)
    if bump and not 0.0 < g["bump_q1"] - g["bump_q0"] <= TWO_PI:
        raise ValueError("friction bump needs 0 < bump_q1 - bump_q0 <= 2*pi")
    if not 0.0 <= delay <= MAX_DELAY:
        raise ValueError(f"delay {delay} s outside 0..{MAX_DELAY} s")
    lugre = _need_all(g, ("sigma0", "Fs", "vs"))
    if lugre and not (g["sigma0"] > 0.0 and g["vs"] > 0.0 and g["Fs"] >= g["Dc"] and g.get("sigma1", 0.0) >= 0.0):
        raise ValueError("LuGre needs sigma0 > 0, vs > 0, Fs >= Dc and sigma1 >= 0")
    if lugre and any(k in g for k in LUGRE_EXCLUDES):
        raise ValueError(f"LuGre replaces the dry-friction law: leave out {[k for k in LUGRE_EXCLUDES if k in g]}")
    if "sigma1" in g and not lugre:
        raise ValueError("sigma1 is the LuGre bristle damping: give sigma0, Fs and vs with it")
    motor = _need_all(g, ("kt", "R"))
    if motor and not (g["kt"] > 0.0 and g["R"] > 0.0):
        raise ValueError("DC motor needs kt > 0 and R > 0")
    if motor and "Kl" in g:
        raise ValueError("load-dependent friction Kl is not modelled for a DC motor")
    thermal = _thermal(g, motor)
    return _Physics(
        J=g["J"],
        Dv=g["Dv"],
        Dc_pos=g.get("Dc_pos", g["Dc"]),
        Dc_neg=g.get("Dc_neg", g["Dc"]),
        excess=g["Ds"] - g["Dc"] if stribeck else 0.0,
        ws=g["ws"] if stribeck else 1.0,
        cog_amp=g["amplitude"] if cogging else 0.0,
        cog_harmonic=g["harmonic"] if cogging else 0.0,
        cog_phase=g.get("phase", 0.0),
        delay=delay,
        width=g.get("width", 0.0),
        Dc_rate=g.get("Dc_rate", 0.0),
        Kl=g.get("Kl", 0.0),
        bump_dF=g["bump_dF"] if bump else 0.0,
        bump_q0=g["bump_q0"] if bump else 0.0,
        bump_arc=g["bump_q1"] - g["bump_q0"] if bump else 0.0,
        vib_amp=g["vib_amp"] if vibration else 0.0,
        vib_hz=g["vib_hz"] if vibration else 0.0,
        sigma0=g["sigma0"] if lugre else 0.0,
        sigma1=g.get("sigma1", 2.0 * math.sqrt(g["J"] * g["sigma0"])) if lugre else 0.0,
        Fs=g["Fs"] if lugre else 0.0,
        vs=g["vs"] if lugre else 1.0,
        Dc=g["Dc"],
        kt=g["kt"] if motor else 0.0,
        R=g["R"] if motor else 1.0,
        Dc_temp=g["Dc_temp"] if thermal else 0.0,
        temp_tau=g["temp_tau"] if thermal else 0.0,
        temp_gain=g["temp_gain"] if thermal else 0.0,
    )


def _thermal(g: Mapping[str, float], motor: bool) -> bool:
    """True when the truth has the temperature-driven friction (all three keys, in range)."""
    if not _need_all(g, ("Dc_temp", "temp_tau", "temp_gain")):
        return False
    if not (g["temp_tau"] > 0.0 and g["temp_gain"] >= 0.0):
        raise ValueError("thermal drift needs temp_tau > 0 s and temp_gain >= 0 K/(N m)^2")
    if motor:
        raise ValueError("temperature-driven friction is not modelled for a DC motor (its current needs the velocity)")
    return True


# -- time base and drive --------------------------------------------------------------------


def _sample_times(n_intervals: int, rate_hz: float, jitter: float, rng: np.random.Generator) -> np.ndarray:
    """Instants [s] of the poll loop: ``n_intervals + 1`` values from 0, periods ``dt*(1 + jitter*N(0,1))``
    clipped to [0.3, 3]*dt."""
    dt = 1.0 / rate_hz
    periods = np.full(n_intervals, dt)
    if jitter > 0.0:
        periods = np.clip(dt * (1.0 + jitter * rng.standard_normal(n_intervals)), 0.3 * dt, 3.0 * dt)
    return np.concatenate([[0.0], np.cumsum(periods)])


def _fine_grid(times: np.ndarray, fine_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Fine steps per sample interval and the fine-step boundaries [s] (each interval split evenly)."""
    periods = np.diff(times)
    counts = np.maximum(1, np.round(periods * fine_hz)).astype(int)
    start = np.repeat(times[:-1], counts)
    step = np.repeat(periods / counts, counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    within = np.arange(start.size) - first
    return counts, np.concatenate([start + within * step, times[-1:]])


def _applied_torque(
    cmd: np.ndarray, times: np.ndarray, counts: np.ndarray, edges: np.ndarray, phys: _Physics
) -> np.ndarray:
    """Motor torque [N m] applied over each fine step: the dead band, then the command delayed by
    ``phys.delay`` s on its zero-order hold, averaged over the step (exactly, from its integral,
    so a delayed switch inside a step counts pro rata; zero before the first command)."""
    c = np.sign(cmd) * np.maximum(np.abs(cmd) - phys.width, 0.0)
    if phys.delay == 0.0:
        return np.repeat(c, counts)
    integral = np.concatenate([[0.0], np.cumsum(c * np.diff(times))])
    at = np.interp(edges - phys.delay, times, integral, left=0.0)
    return np.diff(at) / np.diff(edges)


def winding_temperature(applied: np.ndarray, steps: np.ndarray, gain: float, tau: float) -> np.ndarray:
    """Winding temperature [degC] at every fine-step boundary, from 25 degC at the first.

    ``dT/dt = (25 + gain*u^2 - T)/tau`` with ``u`` [N m] held over each step of length ``steps`` [s]:
    ``T+ = T_ss + (T - T_ss)*exp(-h/tau)``, exact for the held torque.
    """
    decay = np.exp(-np.asarray(steps, dtype=float) / tau).tolist()
    steady = (TEMP_START + gain * np.asarray(applied, dtype=float) ** 2).tolist()
    temps = [TEMP_START] * (len(decay) + 1)
    T = TEMP_START
    for i, (a, ss) in enumerate(zip(decay, steady)):
        T = ss + (T - ss) * a
        temps[i + 1] = T
    return np.asarray(temps)


def _friction_levels(
    applied: np.ndarray, mid: np.ndarray, phys: _Physics, temp: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Kinetic Coulomb level [N m] opposing positive and negative motion in each fine step:
    per-direction ``Dc``, its drift ``Dc_rate*t``, the load term ``Kl*|tau_applied|`` and, with ``temp``
    (degC at each step's start), ``Dc_temp*(temp - 25)`` (never below 0)."""
    common = phys.Dc_rate * mid + phys.Kl * np.abs(applied)
    if temp is not None:
        common = common + phys.Dc_temp * (temp - TEMP_START)
    return np.maximum(phys.Dc_pos + common, 0.0), np.maximum(phys.Dc_neg + common, 0.0)


# -- the integrator -------------------------------------------------------------------------


def _integrate(
    phys: _Physics,
    drive: list[float],
    f_pos: list[float],
    f_neg: list[float],
    counts: list[int],
    steps: list[float],
    filter_gains: list[float] | None,
) -> tuple[list[float], list[float]]:
    """Angle [rad] and reported velocity [rad/s] at every sample instant (one more than ``counts``).

    Semi-implicit Euler per fine step ``h``: the velocity first, with the drive and the dry
    friction at the old state and the viscous term implicit, ``v+ = (v + h/J*(f - F)) /
    (1 + h*Dv/J)``, then ``q+ = q + h*v+`` (a DC motor's drive is ``kt/R*V`` and its back-EMF torque
    ``kt^2/R*v`` joins ``Dv``: the current ``(V - kt*v+)/R`` at the new velocity). Karnopp stick band
    ``|v| < V_STICK``: the rotor is held at rest (``v = 0``) while the drive lies within the static
    friction of its direction, otherwise it breaks away against the static level. A sliding step that would reverse the
    velocity stops the rotor instead (it came to rest inside the step). ``filter_gains``: the
    per-step gain of a one-pole velocity observer whose output is reported instead of ``v``.
    """
    inv_j, dv, excess = 1.0 / phys.J, phys.Dv + phys.emf_damping, phys.excess
    stribeck, inv_ws2 = excess != 0.0, 1.0 / (phys.ws * phys.ws)
    cogging, c_amp, c_harm, c_phase = phys.cog_amp != 0.0, phys.cog_amp, phys.cog_harmonic, phys.cog_phase
    bump, b_df, b_q0, b_arc = phys.bump_dF != 0.0, phys.bump_dF, phys.bump_q0, phys.bump_arc
    observe = filter_gains is not None
    sin, exp, band = math.sin, math.exp, V_STICK
    q = v = vf = extra = 0.0
    qs, vs = [0.0] * (len(counts) + 1), [0.0] * (len(counts) + 1)
    start = 0
    for j, n in enumerate(counts):
        qs[j], vs[j] = q, (vf if observe else v)
        h = steps[j]
        hj = h * inv_j
        den = 1.0 + hj * dv
        gain = filter_gains[j] if observe else 0.0
        for i in range(start, start + n):
            f = drive[i]
            if cogging:
                f += c_amp * sin(c_harm * q + c_phase)
            if bump:
                extra = b_df if (q - b_q0) % TWO_PI < b_arc else 0.0
            if -band < v < band:
                stat = f_pos[i] + excess + extra
                if f > stat:
                    v = (v + hj * (f - stat)) / den
                else:
                    stat = f_neg[i] + excess + extra
                    v = (v + hj * (f + stat)) / den if f < -stat else 0.0
            else:
                level = (f_pos[i] if v > 0.0 else f_neg[i]) + extra
                if stribeck:
                    level += excess * exp(-v * v * inv_ws2)
                new = (v + hj * (f - level if v > 0.0 else f + level)) / den
                v = new if new * v > 0.0 else 0.0
            q += h * v
            if observe:
                vf += gain * (v - vf)
        start += n
    qs[-1], vs[-1] = q, (vf if observe else v)
    return qs, vs


def _integrate_lugre(
    phys: _Physics,
    drive: list[float],
    counts: list[int],
    steps: list[float],
    filter_gains: list[float] | None,
) -> tuple[list[float], list[float]]:
    """Angle [rad] and reported velocity [rad/s] at every sample instant with LuGre bristle friction.

    Per fine step ``h``: the velocity from ``J*dv/dt = f - sigma0*z - sigma1*(v - a*z) - Dv*v``
    (``a = sigma0*|v|/g(v)``) with the damping terms in ``v`` implicit and the bristle terms at the
    old ``z``; then ``z`` from the exact solution of ``dz/dt = v - a*z`` over ``h`` with ``v`` held at
    the new value (``z -> v/a``, i.e. ``g(v)*sign(v)/sigma0``, while sliding); then ``q += h*v``.
    No stick rule: at rest the bristles deflect by ``tau/sigma0`` (pre-sliding motion).
    """
    inv_j, dv, s0, s1 = 1.0 / phys.J, phys.Dv + phys.emf_damping, phys.sigma0, phys.sigma1
    fc, excess, inv_vs2 = phys.Dc, phys.Fs - phys.Dc, 1.0 / (phys.vs * phys.vs)
    cogging, c_amp, c_harm, c_phase = phys.cog_amp != 0.0, phys.cog_amp, phys.cog_harmonic, phys.cog_phase
    observe = filter_gains is not None
    sin, exp = math.sin, math.exp
    q = v = vf = z = 0.0
    qs, vs = [0.0] * (len(counts) + 1), [0.0] * (len(counts) + 1)
    start = 0
    for j, n in enumerate(counts):
        qs[j], vs[j] = q, (vf if observe else v)
        h = steps[j]
        hj = h * inv_j
        den = 1.0 + hj * (s1 + dv)
        gain = filter_gains[j] if observe else 0.0
        for i in range(start, start + n):
            f = drive[i]
            if cogging:
                f += c_amp * sin(c_harm * q + c_phase)
            a = s0 * abs(v) / max(fc + excess * exp(-v * v * inv_vs2), 1e-9)
            v = (v + hj * (f - s0 * z + s1 * a * z)) / den
            a = s0 * abs(v) / max(fc + excess * exp(-v * v * inv_vs2), 1e-9)
            if a * h > 1e-12:
                zs = v / a
                z = zs + (z - zs) * exp(-a * h)
            else:
                z += h * v
            q += h * v
            if observe:
                vf += gain * (v - vf)
        start += n
    qs[-1], vs[-1] = q, (vf if observe else v)
    return qs, vs


# -- the recording --------------------------------------------------------------------------


def _check_options(
    rate_hz: float, fine_hz: float, jitter: float, qd_range: float, vf_hz: float | None, cpr: int | None
) -> None:
    """Refuse sampling options no poll loop has (rates in Hz, ranges in rad/s, encoder counts per revolution)."""
    if cpr is not None and not (isinstance(cpr, int) and cpr >= 4):
        raise ValueError("encoder_cpr must be an integer >= 4 (counts per revolution) or None")
    if not rate_hz > 0.0 or not fine_hz >= rate_hz:
        raise ValueError("need rate_hz > 0 and fine_hz >= rate_hz")
    if not 0.0 <= jitter <= 1.0:
        raise ValueError("jitter (relative std of the loop period) must lie in 0..1")
    if not qd_range > 0.0:
        raise ValueError("qd_range must be positive")
    if vf_hz is not None and not vf_hz > 0.0:
        raise ValueError("velocity_filter_hz must be positive or None")


def _simulate(
    phys: _Physics,
    cmd: np.ndarray,
    times: np.ndarray,
    fine_hz: float,
    velocity_filter_hz: float | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """(q, reported velocity before noise, applied torque, winding temperature or None) at each instant of
    ``times``; ``cmd[j]`` is held over [times[j], times[j+1])."""
    counts, edges = _fine_grid(times, fine_hz)
    applied = _applied_torque(cmd, times, counts, edges, phys)
    mid = 0.5 * (edges[:-1] + edges[1:])
    if phys.kt:  # the driver's voltage drives the current kt/R*V (the back-EMF part is in the integrator)
        applied = phys.kt / phys.R * applied
    drive = applied + (phys.vib_amp * np.sin(TWO_PI * phys.vib_hz * mid) if phys.vib_amp else 0.0)
    steps = np.diff(times) / counts
    gains = None
    if velocity_filter_hz is not None:
        gains = (-np.expm1(-TWO_PI * velocity_filter_hz * steps)).tolist()
    fine_steps = np.diff(edges)
    temp = winding_temperature(applied, fine_steps, phys.temp_gain, phys.temp_tau) if phys.temp_tau else None
    if phys.sigma0:
        q, v = _integrate_lugre(phys, drive.tolist(), counts.tolist(), steps.tolist(), gains)
    else:
        f_pos, f_neg = _friction_levels(applied, mid, phys, None if temp is None else temp[:-1])
        q, v = _integrate(phys, drive.tolist(), f_pos.tolist(), f_neg.tolist(), counts.tolist(), steps.tolist(), gains)
    last = np.cumsum(counts) - 1  # fine step that ends at each instant after the first
    torque = np.concatenate([[0.0], applied[last]])
    at_samples = None if temp is None else temp[np.concatenate([[0], last + 1])]
    return np.asarray(q), np.asarray(v), torque, at_samples


def independent_recording(
    truth: Mapping[str, float],
    tau_cmd: np.ndarray | None = None,
    *,
    rate_hz: float = 500.0,
    seed: int = 0,
    noise: NoiseSpec = NoiseSpec(),
    fine_hz: float = 10000.0,
    jitter: float = 0.0,
    sample_offset: int = 0,
    qd_range: float = 50.0,
    velocity_filter_hz: float | None = None,
    motor: str = "1",
    encoder_cpr: int | None = None,
    velocity_from_counts: bool = False,
    supply_voltage: float = 12.0,
) -> Recording:
    """Simulate a torque command on one rotor and report it like a RobStride 05 polled at ``rate_hz``.

    ``tau_cmd`` [N m] per row (default: the nominal :func:`ramp_chirp`) is put on the u16
    torque grid (+-5.5 N m) as the motor receives it; row k's state is taken at ``t[k]``, then
    ``tau_cmd[k]`` acts until ``t[k+1]``. ``fine_hz``: integration rate [Hz] (each sample
    interval is split into ``round(dt_k*fine_hz)`` equal steps). ``jitter``: relative std of
    the loop period; the commands act at the jittered instants, which ``t`` records.
    ``sample_offset``: row k holds the state at ``t[k + sample_offset]`` (+1: a logger that pairs
    each command with the reply after it). Velocity: true (or, with ``velocity_filter_hz``,
    one-pole observer output) plus ``noise``, u16 over +-``qd_range`` rad/s. Angle: u16 over
    +-4*pi, unwrapped; ``tau_meas``: the applied motor torque + white noise, u16 over +-5.5 N m;
    ``temp_c``: the winding temperature with the thermal keys, else 25 degC with a slow rise, 0.1 degC
    steps. ``seed`` draws the jitter and noise.

    A DC motor (``kt``, ``R`` in ``truth``): ``tau_cmd`` is the PWM duty in [-1, 1] (rounded to
    ``PWM_LEVELS`` steps), the terminal voltage ``duty*supply_voltage`` [V]; the recording holds
    ``duty``, ``tau_cmd`` in volts, metadata ``input: duty`` and ``supply_voltage``, no ``tau_meas``.
    ``encoder_cpr``: the angle in whole counts of an incremental encoder (``velocity_from_counts``:
    the velocity from the counts too, see the module docstring).
    """
    phys = _physics(truth)
    _check_options(rate_hz, fine_hz, jitter, qd_range, velocity_filter_hz, encoder_cpr)
    if velocity_from_counts and encoder_cpr is None:
        raise ValueError("velocity_from_counts needs encoder_cpr")
    if phys.kt and not supply_voltage > 0.0:
        raise ValueError("supply_voltage must be positive")
    given = tau_cmd is not None
    cmd = np.asarray(ramp_chirp(rate_hz) if tau_cmd is None else tau_cmd, dtype=float)
    if cmd.ndim != 1 or cmd.size < 2 or not np.all(np.isfinite(cmd)):
        raise ValueError("tau_cmd must be a finite 1-D array of at least 2 samples")
    duty = None
    if phys.kt:
        if np.max(np.abs(cmd)) > 1.0:
            raise ValueError("a DC motor's command is a PWM duty in [-1, 1]")
        duty = np.round(cmd * PWM_LEVELS) / PWM_LEVELS
        cmd = duty * supply_voltage
    else:
        cmd = u16_quantise(cmd, TAU_RANGE)
    n, shift = cmd.size, int(sample_offset)
    lead, size = max(-shift, 0), cmd.size + abs(shift)  # rows start at instant `lead`; instants simulated
    applied_cmd = np.zeros(size - 1)
    applied_cmd[lead : lead + min(n, size - 1 - lead)] = cmd[: size - 1 - lead]
    jitter_rng, qd_rng, tau_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
    times = _sample_times(size - 1, rate_hz, jitter, jitter_rng)
    q, v, torque, winding = _simulate(phys, applied_cmd, times, fine_hz, velocity_filter_hz)
    qd = u16_quantise(v + velocity_noise(noise, size, rate_hz, qd_rng), qd_range)
    tau_meas = u16_quantise(torque + TAU_MEAS_NOISE * tau_rng.standard_normal(size), TAU_RANGE)
    if encoder_cpr is None:
        q = u16_quantise(q, Q_RANGE, wrap=True)
    else:
        q = encoder_counts(q, encoder_cpr)
        if velocity_from_counts:
            qd = np.concatenate([[0.0], np.diff(q) / np.diff(times)])
    if winding is None:
        winding = TEMP_START - TEMP_RISE * np.expm1(-times / TEMP_TAU)
    temp = np.round(winding * 10.0) / 10.0  # logged in 0.1 degC steps
    rows, states = slice(lead, lead + n), slice(lead + shift, lead + shift + n)
    meta = {
        "synthetic": True,
        "generator": GENERATOR,
        "truth": {k: float(x) for k, x in truth.items()},
        "noise": asdict(noise),
        "seed": int(seed),
        "sample_offset": shift,
        "jitter": float(jitter),
        "rate_hz": float(rate_hz),
        "fine_hz": float(fine_hz),
        "velocity_filter_hz": velocity_filter_hz,
        "excitation": "given" if given else "ramp_chirp",
        "motor_model": "rs05",
        "qd_range": float(qd_range),
        "encoder_cpr": encoder_cpr,
        "velocity_from_counts": bool(velocity_from_counts),
    }
    if duty is not None:
        meta.update({"motor_model": "dc_motor", "input": "duty", "supply_voltage": float(supply_voltage)})
    return Recording(
        t=times[rows] - times[lead],
        tau_cmd=cmd,
        q=q[states],
        qd=qd[states],
        tau_meas=None if duty is not None else tau_meas[states],
        temp_c=temp[states],
        duty=duty,
        motor=motor,
        meta=meta,
        source=f"<independent seed={seed}>",
    )
