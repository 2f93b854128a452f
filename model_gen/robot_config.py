"""Robot description files: another ballbot described in TOML or JSON, read into :class:`RobotParams`.

``ballbot gen --robot-config FILE`` builds the robot from such a file; docs/model-gen.md,
"Describing another robot", has the key table and two examples (``data/robots/``).

Format (TOML shown; JSON has the same structure as nested objects)::

    name = "small ballbot"              # optional, free text
    notes = "what it is, sources ..."   # optional, free text (or a list of strings)

    [ball]                              # -> BallParams
    radius = 0.07                       # m
    mass = 0.5                          # kg

    [wheel]                             # -> WheelParams
    radius = 0.03
    zenith_deg = 50                     # an angle: `zenith` in rad, or `zenith_deg` in degrees

    [wheel_motor]                       # -> MotorParams
    type = "rs05"                       # RobStride 05 defaults; any field below overrides them
    torque_limit = 3.0

Groups: ``ball``, ``wheel``, ``roller``, ``body``, ``wheel_motor``, ``servo_motor``, ``servo``,
``solver``, one per field of :class:`RobotParams` (its dataclass in ``model_gen/params.py``), plus the
top-level ``virtual_joint_damping``. A group or field left out keeps its default (asRoBallet), so an
empty file is the default robot. Units are SI; the angle fields (``wheel.zenith``,
``wheel.azimuth0``) are in radians under their own name and in degrees with a ``_deg`` suffix;
a number is never taken for degrees because it looks large (the range check of params.py says
"angles are in radians"). ``body.head`` (2 links) and ``body.arm`` (4 links) are lists of tables
with ``name``, ``mass``, ``length`` and ``radius``; a key left out of a link keeps the default link's value.
``head = []`` / ``arm = []`` is a robot without a head / without arms (no links, joints or servos), and the
top-level ``head_and_arms = false`` one without either: torso, wheels and ball only.

Motors: ``type = "rs05"`` or ``"rs01"`` starts from :func:`model_gen.params.robstride05` /
:func:`~model_gen.params.robstride01` and the other fields override those values; without a
``type`` (or ``type = "custom"``) the motor must give all of its fields (torque_limit,
velocity_limit, damping, frictionloss, armature), so no friction value is silently zero.
Without the group the wheel motor is a RobStride 05 and the servo motor a RobStride 01.
``wheel_motor.input = "duty"`` describes duty-driven geared DC wheels instead (:data:`DUTY_FIELDS`: kt, R and
supply required, gear and rotor_inertia optional; damping, frictionloss and armature at the wheel default to 0;
the torque and velocity limits follow as the stall torque and the free-running speed), read into
:class:`~model_gen.params.DutyDrive` (``RobotParams.wheel_drive``).

A UTF-8 byte-order mark at the start of the file is skipped (as for CSV recordings). After the
ranges of params.py, :func:`check_physics` checks the robot as a whole: the wheel smaller than the
ball and the three wheels clear of each other on it, the heights and positions within 30 ball radii
(a value 1000x too large is named as millimetres), the neck above the shoulders and both above the
ball, the hub no wider than the wheel, unique link names, positive solver iterations and frame skip,
non-negative floor friction.

Every problem (missing file, TOML/JSON syntax, unknown group or key, wrong type, a value outside
the physical ranges of params.py or the checks of :func:`check_physics`) raises
:class:`ModelGenError` with one line that starts with ``robot config FILE:`` and names the key,
which the CLI prints as is (exit 2).

TOML needs :mod:`tomllib` (Python 3.11+) or the ``tomli`` backport; without either a TOML file
is refused in one line (the JSON form needs nothing).
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from model_gen.params import (
    BallParams,
    BodyParams,
    DutyDrive,
    LinkParams,
    ModelGenError,
    MotorParams,
    RobotParams,
    RollerParams,
    ServoParams,
    SolverParams,
    WheelParams,
    robstride01,
    robstride05,
)

GROUPS: dict[str, type] = {
    "ball": BallParams,
    "wheel": WheelParams,
    "roller": RollerParams,
    "body": BodyParams,
    "wheel_motor": MotorParams,
    "servo_motor": MotorParams,
    "servo": ServoParams,
    "solver": SolverParams,
}
"""Group name -> the dataclass of model_gen/params.py it fills (the RobotParams field of the same name)."""

TOP_LEVEL = ("name", "notes", "virtual_joint_damping", "head_and_arms")
"""Keys allowed outside the groups."""

ANGLES: dict[str, tuple[str, ...]] = {"wheel": ("zenith", "azimuth0")}
"""Fields in radians; ``FIELD_deg`` gives them in degrees."""

MOTOR_TYPES = {"rs05": robstride05, "rs01": robstride01}
"""``wheel_motor.type`` / ``servo_motor.type`` -> the function in params.py with that motor's defaults."""

MOTOR_FIELDS = tuple(f.name for f in fields(MotorParams))
LINK_FIELDS = tuple(f.name for f in fields(LinkParams))
FORMATS = {".toml": "TOML", ".json": "JSON"}


@dataclass(frozen=True)
class RobotConfig:
    """A robot description read from a file: the parameters and where they came from."""

    params: RobotParams
    path: str
    sha256: str  # of the file's bytes, as read
    contents: str  # the file's text, as read
    name: str | None = None
    notes: str | None = None

    def provenance(self) -> dict[str, Any]:
        """The entry a generated model's provenance keeps for its description file."""
        return {
            "path": self.path,
            "sha256": self.sha256,
            "format": FORMATS.get(Path(self.path).suffix.lower(), "?"),
            "name": self.name,
            "notes": self.notes,
            "contents": self.contents,
        }


def load_robot_config(path: str | Path) -> RobotParams:
    """The :class:`RobotParams` described by the TOML or JSON file ``path`` (module docstring)."""
    return read_robot_config(path).params


def read_robot_config(path: str | Path) -> RobotConfig:
    """Read, parse and check the description file ``path``; the parameters with the file's sha256 and text."""
    source = f"robot config {path}"
    p = Path(path)
    fmt = FORMATS.get(p.suffix.lower())
    if fmt is None:
        raise ModelGenError(f"{source}: unknown format {p.suffix or '(no suffix)'!r}; name it .toml or .json")
    if p.is_dir():
        raise ModelGenError(f"{source}: is a directory, not a file")
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ModelGenError(f"{source}: no such file") from None
    except OSError as exc:
        raise ModelGenError(f"{source}: cannot read it ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ModelGenError(f"{source}: not UTF-8 text (byte {exc.start})") from None
    text = text.removeprefix("\ufeff")  # a byte-order mark (Windows editors), skipped as for CSV recordings
    data = _parse_toml(text, source) if fmt == "TOML" else _parse_json(text, source)
    params = robot_params_from_dict(data, source=source)
    name, notes = data.get("name"), data.get("notes")
    if isinstance(notes, list):
        notes = "\n".join(notes)
    return RobotConfig(params, str(path), hashlib.sha256(raw).hexdigest(), text, name, notes)


def _parse_toml(text: str, source: str) -> dict[str, Any]:
    try:
        import tomllib as toml
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as toml  # the backport, same API
        except ModuleNotFoundError:
            raise ModelGenError(
                f"{source}: reading TOML needs Python 3.11+ (tomllib) or `pip install tomli`; "
                "or write the description as JSON"
            ) from None
    try:
        return toml.loads(text)
    except toml.TOMLDecodeError as exc:
        raise ModelGenError(f"{source}: not valid TOML: {_one_line(exc)}") from None


def _parse_json(text: str, source: str) -> dict[str, Any]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelGenError(f"{source}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from None
    if not isinstance(data, dict):
        raise ModelGenError(f"{source}: the top level must be an object of groups (got {_kind(data)})")
    return data


def robot_params_from_dict(d: Mapping[str, Any], source: str = "robot config") -> RobotParams:
    """:class:`RobotParams` from a description already parsed into nested dicts (``source`` starts every error)."""
    if not isinstance(d, Mapping):
        raise ModelGenError(f"{source}: the top level must be a table of groups (got {_kind(d)})")
    for key, value in d.items():
        if key in GROUPS:
            if not isinstance(value, Mapping):
                raise ModelGenError(
                    f"{source}: {key} must be a table of {key} fields (got {_kind(value)} {_show(value)})"
                )
        elif key == "name" and not isinstance(value, str):
            raise ModelGenError(f"{source}: name must be a string (got {_kind(value)} {_show(value)})")
        elif key == "head_and_arms" and not isinstance(value, bool):
            raise ModelGenError(f"{source}: head_and_arms must be true or false (got {_kind(value)} {_show(value)})")
        elif key == "notes" and not (
            isinstance(value, str) or (isinstance(value, list) and all(isinstance(v, str) for v in value))
        ):
            raise ModelGenError(f"{source}: notes must be a string or a list of strings (got {_kind(value)})")
        elif key not in GROUPS and key not in TOP_LEVEL:
            options = [*GROUPS, *TOP_LEVEL]
            raise ModelGenError(
                f"{source}: {key!r} is not a group or top-level key{_did_you_mean(key, options)} "
                f"(groups: {', '.join(GROUPS)}; top level: {', '.join(TOP_LEVEL)})"
            )
    base = RobotParams()
    kw: dict[str, Any] = {}
    for group, cls in GROUPS.items():
        if group not in d:
            continue
        try:
            if group == "wheel_motor" and _input(d[group], source) == "duty":
                kw[group], kw["wheel_drive"] = _duty_motor(d[group], group, source)
            elif cls is MotorParams:
                kw[group] = _motor(d[group], group, source)
            else:
                kw[group] = _group(d[group], group, getattr(base, group), source)
        except ModelGenError as exc:
            raise _in_file(exc, group, source) from None
    if "virtual_joint_damping" in d:
        kw["virtual_joint_damping"] = _number(d["virtual_joint_damping"], "virtual_joint_damping", source)
    if d.get("head_and_arms") is False:
        kw["body"] = _without_head_and_arms(kw.get("body", base.body), d.get("body", {}), source)
    try:
        params = replace(base, **kw)
    except ModelGenError as exc:
        raise _in_file(exc, "", source) from None
    check_physics(params, source)
    return params


def _without_head_and_arms(body: BodyParams, table: Mapping[str, Any], source: str) -> BodyParams:
    """``head_and_arms = false``: the body without head and arm links (refused with links given in the file)."""
    given = [k for k in ("head", "arm") if table.get(k)]
    if given:
        raise ModelGenError(f"{source}: head_and_arms = false and body.{given[0]} lists links; leave out one of them")
    return replace(body, head=(), arm=())


# --- the robot as a whole -------------------------------------------------------------------------------------------
HEIGHT_RADII = 30.0
"""Heights and positions above the ball centre are at most this many ball radii (asRoBallet: 8.3, the neck)."""

POSITIONS = ("torso_com_height", "shoulder_height", "shoulder_offset", "neck_height", "imu_pos", "iphone_pos")
"""The ``body`` lengths [m] measured from the ball centre (or the torso axis) that :func:`check_physics` bounds."""


def check_physics(p: RobotParams, source: str = "robot config") -> None:
    """Refuse a robot the field ranges of params.py let through but physics does not (one line naming the key).

    The wheel must be smaller than the ball, the three wheels clear of each other where they touch it, the
    body lengths within :data:`HEIGHT_RADII` ball radii (1000x too large: "in mm?"), the neck above the
    shoulders and both above the ball, the hub no wider than the wheel, link names unique, solver iterations
    and the frame skip positive, the floor's torsional and rolling friction non-negative.
    """
    R, r = p.ball.radius, p.wheel.radius

    def fail(msg: str) -> ModelGenError:
        return ModelGenError(f"{source}: {msg}")

    if r >= R:
        raise fail(f"wheel.radius = {r:g} m is not smaller than ball.radius = {R:g} m; the wheels stand on the ball")
    spacing = math.sqrt(3.0) * (R + r) * math.sin(p.wheel.zenith)  # between two wheel centres, 120 deg apart
    if spacing <= 2.0 * r:
        raise fail(
            f"wheel.radius = {r:g} m: at wheel.zenith {math.degrees(p.wheel.zenith):g} deg on a {R:g} m ball the "
            f"three wheels overlap ({spacing:.3g} m between centres, at least {2 * r:.3g} m needed)"
        )
    if p.wheel.hub_halfwidth > r:
        raise fail(
            f"wheel.hub_halfwidth = {p.wheel.hub_halfwidth:g} m: the hub ({2 * p.wheel.hub_halfwidth:g} m wide) is "
            f"wider than the wheel ({2 * r:g} m across)"
        )
    _check_body(p, fail)
    _check_solver(p, fail)


def _check_body(p: RobotParams, fail: Any) -> None:
    """Body lengths against the ball's size, the neck above the shoulders, unique link names."""
    R, b = p.ball.radius, p.body
    most = HEIGHT_RADII * R
    for key in POSITIONS:
        value = getattr(b, key)
        for i, v in enumerate(value if isinstance(value, tuple) else (value,)):
            name = f"body.{key}" + (f"[{i}]" if isinstance(value, tuple) else "")
            if not math.isfinite(v):
                raise fail(f"{name} = {v} must be a finite length [m]")
            if abs(v) > most:
                mm = f"; in mm? {v / 1000:g} m" if abs(v) / 1000 <= most else ""
                raise fail(
                    f"{name} = {v:g} m is implausible for a {R:g} m ball (at most {HEIGHT_RADII:g} x ball.radius "
                    f"= {most:g} m){mm}"
                )
    present = (("shoulder_height", bool(b.arm)), ("neck_height", bool(b.head)))
    for key in (k for k, has in present if has):
        if getattr(b, key) <= R:
            raise fail(f"body.{key} = {getattr(b, key):g} m is not above the ball (ball.radius = {R:g} m)")
    if b.head and b.arm and b.neck_height <= b.shoulder_height:
        raise fail(
            f"body.neck_height = {b.neck_height:g} m is not above body.shoulder_height = {b.shoulder_height:g} m; "
            "the head sits on the shoulders"
        )
    names = [link.name for link in (*b.head, *b.arm)]
    dup = next((n for i, n in enumerate(names) if n in names[:i]), None)
    if dup is not None:
        raise fail(f"body link name {dup!r} is used twice (body.head, body.arm); give each link its own name")


def _check_solver(p: RobotParams, fail: Any) -> None:
    """Solver iterations and the frame skip positive, the floor friction's torsion and rolling not negative."""
    s = p.solver
    for key, least in (("frame_skip", 1), ("iterations", 1), ("ls_iterations", 1), ("noslip_iterations", 0)):
        if getattr(s, key) < least:
            raise fail(f"solver.{key} = {getattr(s, key)} must be at least {least}")
    for i, what in ((1, "torsional"), (2, "rolling")):
        v = s.floor_friction[i]
        if not (math.isfinite(v) and 0.0 <= v <= 1.0):
            raise fail(f"solver.floor_friction[{i}] = {v:g} m ({what} friction) must be within [0, 1] m")


# --- one group ------------------------------------------------------------------------------------------------------
def _field_list(group: str, names: tuple[str, ...]) -> str:
    angles = ANGLES.get(group, ())
    return ", ".join(f"{n} (or {n}_deg)" if n in angles else n for n in names)


def _did_you_mean(key: str, options: list[str] | tuple[str, ...]) -> str:
    close = difflib.get_close_matches(key, list(options), n=1, cutoff=0.6)
    return f", did you mean {close[0]}?" if close else ""


def _values(
    table: Mapping[str, Any], group: str, names: tuple[str, ...], source: str, extra: tuple[str, ...] = ()
) -> dict[str, Any]:
    """The table's entries by field name, degrees converted; unknown keys refused (``extra``: keys taken
    out before, named in that error)."""
    angles = ANGLES.get(group, ())
    out: dict[str, Any] = {}
    for key, value in table.items():
        field_ = key[:-4] if key.endswith("_deg") else key
        if key.endswith("_deg") and field_ in angles:
            if field_ in table:
                raise ModelGenError(f"{source}: {group}.{field_} and {group}.{key} both given; give one of them")
            out[field_] = math.radians(_number(value, f"{group}.{key}", source))
            continue
        if key.endswith("_deg") and field_ in names:
            raise ModelGenError(
                f"{source}: {group}.{key}: {field_} is not an angle; give it in SI units as {group}.{field_}"
            )
        if key not in names:
            options = [*extra, *names, *(f"{a}_deg" for a in angles)]
            raise ModelGenError(
                f"{source}: {group}.{key} is not a {group} field{_did_you_mean(key, options)} "
                f"(fields: {_field_list(group, (*extra, *names))})"
            )
        out[key] = value
    return out


def _group(table: Mapping[str, Any], group: str, default: Any, source: str) -> Any:
    names = tuple(f.name for f in fields(default))
    given = _values(table, group, names, source)
    kw = {k: _typed(v, getattr(default, k), f"{group}.{k}", source) for k, v in given.items()}
    try:
        return replace(default, **kw)
    except ModelGenError as exc:  # a range check of params.py; say so when the value came in degrees
        msg = str(exc)
        for a in ANGLES.get(group, ()):
            if msg.startswith(f"{group}.{a}=") and f"{a}_deg" in table:
                raise ModelGenError(f"{msg} (given as {group}.{a}_deg = {_show(table[a + '_deg'])})") from None
            if msg.startswith(f"{group}.{a}="):
                raise ModelGenError(f"{msg}; give degrees as {group}.{a}_deg") from None
        raise


def _motor(table: Mapping[str, Any], group: str, source: str) -> MotorParams:
    table = dict(table)
    if group == "wheel_motor":
        table.pop("input", None)  # "torque" (the default), checked by _input
    kind = table.pop("type", "custom")
    if not isinstance(kind, str) or kind not in (*MOTOR_TYPES, "custom"):
        raise ModelGenError(
            f"{source}: {group}.type={_show(kind)} is not a motor type (types: {', '.join(MOTOR_TYPES)}, custom)"
        )
    given = _values(table, group, MOTOR_FIELDS, source, extra=("type",))
    kw = {k: _number(v, f"{group}.{k}", source) for k, v in given.items()}
    if kind == "custom":
        missing = [f for f in MOTOR_FIELDS if f not in kw]
        if missing:
            raise ModelGenError(
                f"{source}: {group}: a custom motor needs {', '.join(f'{group}.{f}' for f in missing)} "
                f'(or type = "rs05" / "rs01" for RobStride defaults)'
            )
        return MotorParams(**kw)
    return MOTOR_TYPES[kind](**kw)


WHEEL_INPUTS = ("torque", "duty")
"""``wheel_motor.input``: the wheel command is a torque [N m] (the default) or a PWM duty in [-1, 1]."""

DUTY_FIELDS = ("kt", "R", "supply", "gear", "rotor_inertia")
"""``wheel_motor`` keys of a duty-driven geared DC motor (:class:`model_gen.params.DutyDrive`); kt, R, supply needed."""

DUTY_MOTOR_FIELDS = ("damping", "frictionloss", "armature")
"""``wheel_motor`` keys that keep their torque-motor meaning with ``input = "duty"`` (default 0): the wheel joint's
viscous friction [N m s/rad] besides the back-EMF, Coulomb friction [N m], inertia besides the rotor's [kg m^2]."""


def _input(table: Any, source: str) -> str:
    """``wheel_motor.input`` (default torque), or a one-line error."""
    kind = table.get("input", "torque") if isinstance(table, Mapping) else "torque"
    if not isinstance(kind, str) or kind not in WHEEL_INPUTS:
        raise ModelGenError(
            f"{source}: wheel_motor.input={_show(kind)} is not a wheel input (inputs: {', '.join(WHEEL_INPUTS)})"
        )
    return kind


def _duty_motor(table: Mapping[str, Any], group: str, source: str) -> tuple[MotorParams, DutyDrive]:
    """``input = "duty"``: the DutyDrive and the wheel joint's MotorParams (limits: stall torque, free speed)."""
    table = {k: v for k, v in table.items() if k != "input"}
    names = (*DUTY_FIELDS, *DUTY_MOTOR_FIELDS)
    for key in table:
        if key not in names:
            hint = ' (with input = "duty" they follow from kt, R, supply and gear)' if key in MOTOR_FIELDS else ""
            raise ModelGenError(
                f"{source}: {group}.{key} is not a duty-driven motor field{_did_you_mean(key, names)}{hint} "
                f"(fields: input, {', '.join(names)})"
            )
    kw = {k: _number(v, f"{group}.{k}", source) for k, v in table.items()}
    missing = [f for f in ("kt", "R", "supply") if f not in kw]
    if missing:
        raise ModelGenError(
            f'{source}: {group}: input = "duty" needs {", ".join(f"{group}.{f}" for f in missing)} '
            "(torque constant [N m/A] and resistance [ohm] of the motor, the driver's supply [V])"
        )
    try:
        drive = DutyDrive(**{k: kw[k] for k in DUTY_FIELDS if k in kw})
    except ModelGenError as exc:
        raise _in_file(exc, group, source) from None
    limits = (
        ("stall torque gear kt supply / R", drive.stall_torque, 0.01, 500.0, "N m"),
        ("free speed supply / (kt gear)", drive.free_speed, 0.1, 1000.0, "rad/s"),
    )
    for what, v, lo, hi, units in limits:
        if not lo <= v <= hi:
            raise ModelGenError(
                f"{source}: {group}: the {what} = {v:.4g} {units} is outside [{lo:g}, {hi:g}] {units}; "
                "check kt (N m/A at the motor shaft), R (ohm), supply (V) and gear"
            )
    motor = MotorParams(
        torque_limit=drive.stall_torque,
        velocity_limit=drive.free_speed,
        **{k: kw.get(k, 0.0) for k in DUTY_MOTOR_FIELDS},
    )
    return motor, drive


# --- values ---------------------------------------------------------------------------------------------------------
def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple)):
        return "a list"
    return type(value).__name__


def _show(value: Any) -> str:
    text = json.dumps(value, default=str) if not isinstance(value, float) else f"{value:g}"
    return text if len(text) <= 40 else text[:37] + "..."


def _number(value: Any, key: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelGenError(f"{source}: {key} must be a number (got {_kind(value)} {_show(value)})")
    return float(value)


def _typed(value: Any, default: Any, key: str, source: str) -> Any:
    """``value`` as the type of the field's ``default`` value, or a one-line error naming ``key``."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ModelGenError(f"{source}: {key} must be true or false (got {_kind(value)} {_show(value)})")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not float(value).is_integer():
            raise ModelGenError(f"{source}: {key} must be an integer (got {_kind(value)} {_show(value)})")
        return int(value)
    if isinstance(default, float):
        return _number(value, key, source)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ModelGenError(f"{source}: {key} must be a string (got {_kind(value)} {_show(value)})")
        return value
    if isinstance(default, tuple) and default and isinstance(default[0], LinkParams):
        return _links(value, default, key, source)
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)) or len(value) != len(default):
            raise ModelGenError(
                f"{source}: {key} must be a list of {len(default)} numbers (got {_kind(value)} {_show(value)})"
            )
        return tuple(_number(v, f"{key}[{i}]", source) for i, v in enumerate(value))
    raise ModelGenError(f"{source}: {key} cannot be set from a description file")  # pragma: no cover


def _links(value: Any, default: tuple[LinkParams, ...], key: str, source: str) -> tuple[LinkParams, ...]:
    """``body.head`` / ``body.arm``: a list of link tables, each key left out kept from the default link; an empty
    list is a robot without that part."""
    if not isinstance(value, (list, tuple)) or len(value) not in (0, len(default)):
        raise ModelGenError(
            f"{source}: {key} must be a list of {len(default)} link tables ({', '.join(LINK_FIELDS)}), or [] for "
            f"none (got {_kind(value)}{f' of {len(value)}' if isinstance(value, (list, tuple)) else ''})"
        )
    out = []
    for i, (table, base) in enumerate(zip(value, default)):
        where = f"{key}[{i}]"
        if not isinstance(table, Mapping):
            raise ModelGenError(f"{source}: {where} must be a table with {', '.join(LINK_FIELDS)} (got {_kind(table)})")
        kw: dict[str, Any] = {}
        for k, v in table.items():
            if k not in LINK_FIELDS:
                raise ModelGenError(
                    f"{source}: {where}.{k} is not a link field{_did_you_mean(k, LINK_FIELDS)} "
                    f"(fields: {', '.join(LINK_FIELDS)})"
                )
            kw[k] = _typed(v, getattr(base, k), f"{where}.{k}", source)
        try:
            out.append(replace(base, **kw))
        except ModelGenError as exc:
            name = kw.get("name", base.name)
            msg = str(exc)
            raise ModelGenError(f"{where}.{msg[len(name) + 1 :]}" if msg.startswith(f"{name}.") else msg) from None
    return tuple(out)


def _in_file(exc: ModelGenError, group: str, source: str) -> ModelGenError:
    """A range error of params.py as a description-file error: the file first, the owner as the group."""
    msg = str(exc)
    if msg.startswith(f"{source}:"):
        return exc
    if group and msg.startswith("motor.") and group.endswith("_motor"):  # MotorParams names itself "motor"
        msg = group + msg[len("motor") :]
    return ModelGenError(f"{source}: {msg}")


def _one_line(exc: Exception) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__
