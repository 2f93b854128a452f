"""The options of ``ballbot log``, one function per group: bus and motors, experiment, safety limits, emulated
motors (``--interface virtual``) and the emulated robot twin (``--experiment balance``)."""

from __future__ import annotations

import argparse


def _repeatable(g: argparse._ArgumentGroup, flag: str, metavar: str, text: str) -> None:
    g.add_argument(flag, action="append", default=[], metavar=metavar, help=text)


def bus_arguments(g: argparse._ArgumentGroup) -> None:
    from sysid.experiment.runner import INTERFACES
    from sysid.experiment.session import ACK_FLAG

    g.add_argument(
        "--interface",
        default="virtual",
        choices=INTERFACES,
        help="python-can interface (virtual = emulated motors, no hardware; default virtual)",
    )
    g.add_argument(
        "--channel", help="interface channel, e.g. can0, /dev/ttyACM0@1000000, PCAN_USBBUS1 (virtual: any name)"
    )
    g.add_argument("--bitrate", type=int, default=1_000_000, help="CAN bitrate for real interfaces (default 1000000)")
    g.add_argument("--motors", help="motor CAN ids, e.g. 1,2,3 or 1-3 (required for the motor experiments)")
    g.add_argument(
        "--model", default="rs05", choices=("rs05", "rs01"), help="motor model: selects the u16 scaling (default rs05)"
    )
    g.add_argument("--host-id", type=lambda s: int(s, 0), default=0xFD, help="host CAN id (default 0xFD)")
    g.add_argument("--set-zero", action="store_true", help="set the current position as zero before the run")
    g.add_argument(
        ACK_FLAG, dest="ack", action="store_true", help="required for any non-virtual interface: the motors will turn"
    )


def experiment_arguments(g: argparse._ArgumentGroup) -> None:
    g.add_argument(
        "--experiment",
        default="ramp",
        choices=("ramp", "hold", "chirp", "balance"),
        help="torque profile (default ramp), or balance: the emulated robot twin balancing through a command "
        "script (rl.twin)",
    )
    g.add_argument(
        "--rate",
        type=float,
        default=None,
        help="poll rate [Hz]: one command and one reply per motor per period (default 500); balance: the "
        "control rate (default 100)",
    )
    g.add_argument("--ramp-rate", type=float, help="ramp: torque slope [N m/s] (default 0.1)")
    g.add_argument("--peak", type=float, help="ramp: peak torque [N m] (default 0.2)")
    g.add_argument("--hold", type=float, help="ramp/hold: hold time at peak / each level [s]")
    g.add_argument("--rest", type=float, help="ramp/hold: rest at zero after each phase [s]")
    g.add_argument("--directions", choices=("pos", "neg", "both"), help="ramp: directions (default both)")
    g.add_argument("--cycles", type=int, help="ramp: repetitions (default 1)")
    g.add_argument("--lead", type=float, help="zero-torque lead-in [s] (default 0.5)")
    g.add_argument("--levels", help="hold: comma-separated torque levels [N m]")
    g.add_argument("--amplitude", type=float, help="chirp: amplitude [N m]")
    g.add_argument("--offset", type=float, help="chirp: offset [N m]")
    g.add_argument("--f0", type=float, help="chirp: start frequency [Hz]")
    g.add_argument("--f1", type=float, help="chirp: end frequency [Hz]")
    g.add_argument("--duration", type=float, help="chirp: sweep duration [s]; balance: run length [s] (default 60)")


def safety_arguments(g: argparse._ArgumentGroup) -> None:
    from sysid.experiment.runner import EMULATED_WATCHDOG_S, Limits

    d = Limits()
    g.add_argument(
        "--max-torque", type=float, default=d.max_torque, help=f"hard torque limit [N m] (default {d.max_torque:g})"
    )
    g.add_argument(
        "--max-speed", type=float, default=d.max_speed, help=f"abort above this |qd| [rad/s] (default {d.max_speed:g})"
    )
    g.add_argument(
        "--max-temp",
        type=float,
        default=d.max_temp_c,
        help=f"abort above this temperature [degC] (default {d.max_temp_c:g})",
    )
    g.add_argument(
        "--watchdog",
        type=float,
        default=None,
        help=f"abort when a motor is silent this long [s] (default {d.watchdog_s:g}; "
        f"{EMULATED_WATCHDOG_S:g} on emulated motors, which share this process's CPU)",
    )


def emulator_arguments(g: argparse._ArgumentGroup) -> None:
    _repeatable(
        g,
        "--emulate-effect",
        "NAME",
        "extra tribology effect on top of Coulomb + viscous + inertia (e.g. stribeck, cogging, latency, deadzone); "
        "repeatable",
    )
    g.add_argument("--emulate-J", type=float, help="emulated inertia [kg m^2]")
    g.add_argument("--emulate-Dc", type=float, help="emulated Coulomb friction [N m]")
    g.add_argument("--emulate-Dv", type=float, help="emulated viscous friction [N m s/rad]")
    _repeatable(g, "--emulate-param", "NAME=VALUE", "any other parameter of the emulated model (repeatable)")
    fault = "inject a fault: overtemp, encoder, drop (VALUE = duration s), latency (VALUE = delay s); repeatable"
    _repeatable(g, "--emulate-fault", "KIND@T[:VALUE][/MOTOR]", fault)
    g.add_argument("--emulate-seed", type=int, default=0, help="noise seed of the emulated sensors")
    g.add_argument("--emulate-qd-noise", type=float, help="velocity noise std [rad/s] (default 0.02)")


def twin_arguments(g: argparse._ArgumentGroup) -> None:
    g.add_argument(
        "--emulate-robot",
        action="store_true",
        help="run the emulated robot twin (implied by --experiment balance; a real robot is out of scope)",
    )
    _repeatable(
        g,
        "--twin-effect",
        "NAME=VALUE",
        "concealed physics of the twin, e.g. com_offset_x=0.02, latency=0.015, torsion_scale=5, imu_pitch_deg=1.5, "
        "wheel_torque_scale_1=0.8, or a structural difference from the model: integrator=rk4, timestep_ms=0.5, "
        "ball_radius_scale=1.01, wheel_zenith_offset_deg=0.5, n_rollers=8, torso_inertia_ixz=0.02, arm_offset_x=0.03 "
        "(repeatable; names: rl.twin.EFFECT_OPTIONS)",
    )
    g.add_argument("--jitter", type=float, help="balance: std of the control period [s] (default 0)")
    g.add_argument("--seed", type=int, help="balance: seed of the command script and the sensor noise (default 0)")
    g.add_argument(
        "--script",
        default=None,
        help="balance: the command script, mixed (velocity steps, turns, pushes; default) or spin (short hard "
        "turns, to test the floor's torsional friction)",
    )
    g.add_argument(
        "--robot-config",
        metavar="FILE",
        help="balance: robot description (TOML or JSON, e.g. data/robots/small_ballbot.toml) instead of asRoBallet",
    )
