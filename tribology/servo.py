"""Position-controlled hobby servos (Dynamixel, Feetech): the firmware's P(D) loop as a voltage source.

The servo's firmware turns the goal position into a PWM duty; the H-bridge applies
duty * supply to a brushed DC motor (:class:`~tribology.dc_motor.DCMotor`):

    duty    = clip(kp_s*(goal - q) - kd_s*qd, -max_duty, max_duty)
    V       = duty * supply                          (torque enabled)
    tau_m   = kt/R*V - kt^2/R*qd                     (the DC motor's electrical model)

with ``kp_s = error_gain * kp`` [duty/rad] for the firmware P gain ``kp`` as written to the
servo's register, ``error_gain`` a per-family constant measured by Rhoban's BAM toolkit
(:data:`SERVO_FAMILIES`), and ``kd_s`` [duty s/rad] a D term given in physical units (no
family table here documents its firmware D scaling). Friction acts on top, as for any rotor.

Torque disabled: no voltage is applied. ``torque_off="coast"`` (every family's default, BAM's
model: the bridge is open, no current flows, so no back-EMF torque either) gives tau_m = 0;
``torque_off="brake"`` models a driver that shorts the windings: V = 0 but the back-EMF
current still flows, tau_m = -kt^2/R*qd.

Every function takes a backend ``xp`` (numpy, scalar math or CasADi), like the effects.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from tribology._backend import MATH
from tribology.dc_motor import DCMotor

TORQUE_OFF = ("coast", "brake")
XL330_COUNTS_PER_REV = 4096  # BAM bam/dynamixel/actuator.py l.80
XL330_KP_DIVISOR = 256.0  # BAM l.81: PWM counts = kp * error counts / 256 ("manual mentions 128")
XL330_PWM_LIMIT = 885.0  # BAM l.82: Present PWM limit [counts] for duty 1


@dataclass(frozen=True)
class ServoFamily:
    """Firmware constants of one servo family (values and source: :data:`SERVO_FAMILIES`, docs/servo-gains.md)."""

    name: str
    error_gain: float  # duty per rad of position error per unit of firmware kp
    max_duty: float  # largest duty the firmware outputs (fraction of the supply)
    supply_voltage: float  # V, the supply BAM records by default for this family
    kp: float  # firmware P gain BAM records by default
    counts_per_rev: int  # position encoder counts per output revolution
    source: str  # where the values come from
    torque_off: str = "coast"  # what torque disabled does (module docstring)
    nominal: tuple[tuple[str, float], ...] = ()  # BAM's starting values for kt [N m/A], R [ohm], J [kg m^2]


# Values from Rhoban's BAM ("Better Actuator Models", Apache-2.0, github.com/Rhoban/bam), read there:
#   mx64/mx106: bam/dynamixel/actuator.py MXActuator, error_gain 0.158 and max_pwm 0.9625 "determined using
#     an oscilloscope"; vin 15 V, kp 32; 12-bit position (bam/dynamixel/dynamixel.py: 4096 per turn).
#   xl320: bam/dynamixel/actuator.py XL320Actuator, error_gain 0.05048199 (oscilloscope), max_pwm 1.0, vin 7.5 V,
#     kp 32; 10-bit position over 300 deg (1023 counts over 300 deg: 1228 per turn, dynamixel.py).
#   sts3215: bam/feetech/actuator.py STS3215Actuator, error_gain 0.166 (oscilloscope), max_pwm 0.97 (marked TODO
#     there), vin 7.4 V, kp 32; 4096 steps per turn (its max velocity is written 3400*2*pi/4096).
#   xm430: XM430_BAM_Guide.md, error_gain 1/128 derived from the control table (Kp = KPP/128), marked there as an
#     initial approximation not yet measured with an oscilloscope; max duty 1.0, vin 12 V, kp 800 (factory default).
#   xc330m288t: bam/actuator.py (older layout) XC330M288T, error_gain 0.00575504, max_pwm 1.0, vin 5.1 V, kp 1100.
#   xl330: bam/dynamixel/actuator.py XL330Actuator at BAM HEAD 1b5a1ce (l.80-82: 4096 counts/rev, kp divisor 256
#     "Empirically observed for XL330 (manual mentions 128)", PWM limit 885; l.85-97: error_gain
#     = (4096/(2 pi))/(256*885), max_pwm 1.0); supply 7.4 V as the 16 pendulum logs record it (bam/xl330/record.py
#     --vin default at af22604, l.26; the actuator's own default is 7.5 V); kp 400 (XL330Actuator's default);
#     nominal kt, R, armature are BAM's fitted m1 values (bam/params/xl330/m1.json at 1b5a1ce), not its start values.
#   nominal: BAM's initial parameter values for its optimiser (kt, R, armature), not datasheet values.
SERVO_FAMILIES: dict[str, ServoFamily] = {
    "mx64": ServoFamily(
        "mx64", 0.158, 0.9625, 15.0, 32.0, 4096, "BAM bam/dynamixel/actuator.py (oscilloscope)",
        nominal=(("kt", 1.6), ("R", 2.0), ("J", 0.005)),
    ),
    "mx106": ServoFamily(
        "mx106", 0.158, 0.9625, 15.0, 32.0, 4096, "BAM bam/dynamixel/actuator.py (oscilloscope)",
        nominal=(("kt", 1.6), ("R", 2.0), ("J", 0.005)),
    ),
    "xl320": ServoFamily(
        "xl320", 0.05048199, 1.0, 7.5, 32.0, 1228, "BAM bam/dynamixel/actuator.py (oscilloscope)",
    ),
    "sts3215": ServoFamily(
        "sts3215", 0.166, 0.97, 7.4, 32.0, 4096, "BAM bam/feetech/actuator.py (oscilloscope; max duty marked TODO)",
        nominal=(("kt", 0.784532), ("R", 2.0), ("J", 0.0001)),
    ),
    "xm430": ServoFamily(
        "xm430", 1.0 / 128.0, 1.0, 12.0, 800.0, 4096, "BAM XM430_BAM_Guide.md (control table, not measured)",
        nominal=(("kt", 1.78), ("R", 5.2), ("J", 0.005)),
    ),
    "xc330m288t": ServoFamily(
        "xc330m288t", 0.00575504, 1.0, 5.1, 1100.0, 4096, "BAM bam/actuator.py XC330M288T",
    ),
    "xl330": ServoFamily(
        "xl330", XL330_COUNTS_PER_REV / (2.0 * math.pi) / (XL330_KP_DIVISOR * XL330_PWM_LIMIT), 1.0, 7.4, 400.0,
        XL330_COUNTS_PER_REV, "BAM bam/dynamixel/actuator.py XL330Actuator (kp divisor 256 observed by BAM)",
        nominal=(("kt", 0.3866957639281311), ("R", 4.017129222290597), ("J", 0.0018141672784458866)),
    ),
}  # fmt: skip


def servo_family(name: str) -> ServoFamily:
    """The family ``name`` (case and ``-``/``_`` ignored: ``MX-64`` is ``mx64``); ValueError listing the known ones."""
    key = str(name).strip().lower().replace("-", "").replace("_", "")
    if key not in SERVO_FAMILIES:
        raise ValueError(
            f"unknown servo family {name!r}; known: {', '.join(SERVO_FAMILIES)} (a new family is an entry of "
            "tribology.servo.SERVO_FAMILIES: error_gain [duty/rad per kp unit], max_duty, supply [V], default kp, "
            "encoder counts/rev, optionally nominal kt, R, J; document where each was read in docs/servo-gains.md)"
        )
    return SERVO_FAMILIES[key]


def firmware_duty(goal: Any, q: Any, qd: Any, kp_duty: Any, kd_duty: Any, max_duty: Any, xp=MATH) -> Any:
    """The firmware's duty: clip(kp_duty*(goal - q) - kd_duty*qd, -max_duty, max_duty) (angles [rad], qd [rad/s])."""
    raw = kp_duty * (goal - q) - kd_duty * qd
    return xp.fmin(xp.fmax(raw, -max_duty), max_duty)


def firmware_voltage(
    goal: Any, q: Any, qd: Any, supply: Any, enabled: Any, kp_duty: Any, kd_duty: Any, max_duty: Any, xp=MATH
) -> Any:
    """Terminal voltage [V]: the firmware duty times the supply [V] while enabled, 0 with torque disabled."""
    return xp.where(enabled, firmware_duty(goal, q, qd, kp_duty, kd_duty, max_duty, xp) * supply, 0.0)


def current_flows(enabled: Any, brakes: Any, xp=MATH) -> Any:
    """1 where current can flow (torque enabled, or a braking driver: the back-EMF then damps), else 0."""
    return xp.where(enabled, 1.0, xp.where(brakes, 1.0, 0.0))


@dataclass(frozen=True)
class ServoInput:
    """One servo's input path: firmware gains, duty limit and what torque-off does."""

    family: str
    kp: float  # firmware P gain (register value)
    kd_duty: float = 0.0  # D term [duty s/rad], physical units
    torque_off: str | None = None  # None: the family's default

    def __post_init__(self) -> None:
        servo_family(self.family)
        if not self.kp >= 0.0 or not self.kd_duty >= 0.0:
            raise ValueError(f"servo gains must be non-negative (kp {self.kp!r}, kd_duty {self.kd_duty!r})")
        if self.torque_off is not None and self.torque_off not in TORQUE_OFF:
            raise ValueError(f"torque_off is {self.torque_off!r}; expected one of {', '.join(TORQUE_OFF)}")

    @property
    def spec(self) -> ServoFamily:
        return servo_family(self.family)

    @property
    def kp_duty(self) -> float:
        """P gain in duty per rad: error_gain * kp."""
        return self.spec.error_gain * self.kp

    @property
    def max_duty(self) -> float:
        return self.spec.max_duty

    @property
    def brakes(self) -> bool:
        """True when torque-off shorts the windings (back-EMF braking), False when the bridge opens."""
        return (self.torque_off or self.spec.torque_off) == "brake"

    def duty(self, goal: Any, q: Any, qd: Any, xp=MATH) -> Any:
        """Firmware duty in [-max_duty, max_duty] for goal and measured angle [rad] and velocity [rad/s]."""
        return firmware_duty(goal, q, qd, self.kp_duty, self.kd_duty, self.max_duty, xp)

    def voltage(self, goal: Any, q: Any, qd: Any, supply: Any, enabled: Any, xp=MATH) -> Any:
        """Terminal voltage [V]: duty * supply [V] while enabled, 0 with torque disabled."""
        return firmware_voltage(goal, q, qd, supply, enabled, self.kp_duty, self.kd_duty, self.max_duty, xp)

    def connected(self, enabled: Any, xp=MATH) -> Any:
        """Whether current can flow (torque enabled, or a braking driver): the back-EMF then damps."""
        return current_flows(enabled, self.brakes, xp)

    def motor_torque(self, p: Mapping[str, Any], volts: Any, qd: Any, enabled: Any, xp=MATH) -> Any:
        """Motor torque before friction [N m]: kt/R*(V - kt*qd) while current flows, else 0."""
        dc = DCMotor()
        return self.connected(enabled, xp) * (dc.to_torque(p, volts, xp) - dc.damping(p) * qd)
