"""Column names of a robot recording and the column mapping file (``--columns MAP.json``).

A robot recording (:mod:`robot_sysid.recording.recording`) has one flat column per value: ``t``, per wheel k
``tau_cmd_k``, ``q_k``, ``qd_k`` (optional ``tau_meas_k``), the orientation ``quat_w..quat_z`` and/or
``roll, pitch, yaw``, the IMU ``gyro_x..gyro_z`` (optional ``acc_x..acc_z``), optional ``x, y``,
``vx, vy``, ``cmd_vx, cmd_vy, cmd_wz`` and ``arm_<joint>``. CSV files use these names as their
header; MCAP step messages are flattened to them (``tau_cmd: [a, b, c]`` -> ``tau_cmd_0..2``).

A :class:`ColumnMap` reads a foreign log under its own names and units: each field names its
source ``column``, and the value is ``raw * (sign * scale) + offset``; or it is a ``constant`` (a
value for every sample), or ``derive``d from other fields (the gyro from the orientation, a wheel
rate from its angle: :mod:`robot_sysid.recording.derive`). ``sep`` names a text log's separator
(``whitespace`` for space-separated ``.txt`` logs). Fields not in the map are read under their own
names. Format and a worked example: docs/recording-format.md, "Robot recordings".
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sysid.provenance import sha256_file
from sysid.recording.text_file import read_json
from tribology.errors import RecordingError

WHEEL_GROUPS = ("tau_cmd", "q", "qd", "tau_meas")  # one column per wheel: <group>_<k>
# fixed-size groups: RobotRecording attribute (MCAP message key) -> its columns
VECTOR_GROUPS: dict[str, tuple[str, ...]] = {
    "quat": ("quat_w", "quat_x", "quat_y", "quat_z"),
    "rpy": ("roll", "pitch", "yaw"),
    "gyro": ("gyro_x", "gyro_y", "gyro_z"),
    "acc": ("acc_x", "acc_y", "acc_z"),
    "xy": ("x", "y"),
    "vxy": ("vx", "vy"),
    "cmd_vel": ("cmd_vx", "cmd_vy", "cmd_wz"),
}
ARM_PREFIX = "arm_"
SCALAR_FIELDS = ("t",)
_WHEEL_RE = re.compile(r"^(tau_cmd|q|qd|tau_meas)_(0|[1-9][0-9]*)$")
_FIXED = frozenset(SCALAR_FIELDS) | frozenset(c for cols in VECTOR_GROUPS.values() for c in cols)
_SPEC_KEYS = ("column", "scale", "sign", "offset", "constant", "derive")
_MAP_KEYS = ("fields", "meta", "comment", "description", "sep")
ORIENTATION = "orientation"  # ``derive`` of a gyro field: the body rate of the recorded orientation
SEPARATORS = {"whitespace": None, "tab": "\t", "comma": ",", "semicolon": ";", ",": ",", ";": ";", "\t": "\t", "|": "|"}
SCALE_RANGE = (1e-10, 1e6)  # |scale|: ns -> s and high-resolution encoder counts .. any plausible unit change


def wheel_field(name: str) -> tuple[str, int] | None:
    """(group, wheel index) of a per-wheel field name such as ``q_2``, else None."""
    m = _WHEEL_RE.match(name)
    return (m.group(1), int(m.group(2))) if m else None


def is_field(name: str) -> bool:
    """``name`` is a robot recording column: fixed, per wheel or ``arm_<joint>``."""
    return name in _FIXED or wheel_field(name) is not None or (name.startswith(ARM_PREFIX) and len(name) > 4)


def wheel_columns(group: str, n_wheels: int) -> list[str]:
    return [f"{group}_{k}" for k in range(n_wheels)]


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class FieldSource:
    """Where a field comes from: its ``column`` in the file, and ``raw * (sign * scale) + offset``; or a
    ``constant`` [the field's SI unit] for every sample; or ``derive``: the field it is derived from
    (``orientation`` for a gyro field, ``q_k`` for ``qd_k``). Exactly one of column, constant, derive."""

    column: str | None
    scale: float = 1.0
    sign: int = 1
    offset: float = 0.0
    constant: float | None = None
    derive: str | None = None

    def apply(self, raw: np.ndarray) -> np.ndarray:
        factor = self.sign * self.scale
        out = raw * factor if factor != 1.0 else raw
        return out + self.offset if self.offset != 0.0 else out

    @property
    def identity(self) -> bool:
        return self.column is not None and self.scale == 1.0 and self.sign == 1 and self.offset == 0.0

    def to_json(self) -> dict[str, Any]:
        if self.constant is not None:
            return {"constant": self.constant}
        if self.derive is not None:
            return {"derive": self.derive}
        out: dict[str, Any] = {"column": self.column}
        if self.scale != 1.0:
            out["scale"] = self.scale
        if self.sign != 1:
            out["sign"] = self.sign
        if self.offset != 0.0:
            out["offset"] = self.offset
        return out


class ColumnMap:
    """Field name -> :class:`FieldSource`, plus metadata to add to the recording.

    Build it with :meth:`from_file` (a JSON file) or :meth:`from_dict`; both check every entry and raise
    a one-line :class:`RecordingError` (unknown field, non-numeric scale, sign not +1/-1, ...).
    """

    def __init__(
        self,
        fields: Mapping[str, FieldSource],
        meta: Mapping[str, Any] | None = None,
        source: str = "<memory>",
        sha256: str = "",
        sep: str = "comma",
    ):
        self.fields = dict(fields)
        self.meta = dict(meta or {})
        self.source = source
        self.sha256 = sha256
        self.sep = sep  # a key of SEPARATORS: how a text log separates its cells

    @property
    def delimiter(self) -> str | None:
        """The text log's cell delimiter, None for any run of whitespace."""
        return SEPARATORS[self.sep]

    @classmethod
    def from_file(cls, path: str | Path) -> ColumnMap:
        path = Path(path)
        if not path.is_file():
            raise RecordingError(f"{path}: no such columns map file")
        data = read_json(path, "columns map is not UTF-8 text", "columns map is not JSON ({msg} at line {lineno})")
        return cls.from_dict(data, source=str(path), sha256=sha256_file(path))

    @classmethod
    def from_dict(cls, data: Any, source: str = "<memory>", sha256: str = "") -> ColumnMap:
        where = f"{source}: columns map"
        if not isinstance(data, Mapping):
            raise RecordingError(f"{where} is a {type(data).__name__}; expected an object with 'fields'")
        unknown = [k for k in data if k not in _MAP_KEYS]
        if unknown:
            raise RecordingError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))}; expected fields, meta, sep")
        sep = data.get("sep", "comma")
        if not isinstance(sep, str) or sep not in SEPARATORS:
            raise RecordingError(
                f"{where}: sep is {sep!r}; expected whitespace, tab, comma, semicolon or one of , ; | (a tab: \\t)"
            )
        raw_fields = data.get("fields")
        if not isinstance(raw_fields, Mapping):
            raise RecordingError(f"{where}: 'fields' is missing or not an object (field -> {{column, scale, ...}})")
        meta = data.get("meta", {})
        if not isinstance(meta, Mapping):
            raise RecordingError(f"{where}: 'meta' is a {type(meta).__name__}; expected an object")
        fields = {str(name): _field_source(name, spec, where) for name, spec in raw_fields.items()}
        _check_derived(fields, where)
        by_column: dict[str, list[str]] = {}
        for name, spec in fields.items():
            if spec.column is not None:
                by_column.setdefault(spec.column, []).append(name)
        shared = {c: names for c, names in by_column.items() if len(names) > 1}
        if shared:
            c, names = next(iter(shared.items()))
            raise RecordingError(
                f"{where}: fields {', '.join(names)} all map to column {c}; each field needs its own column"
            )
        sep_name = {",": "comma", ";": "semicolon", "\t": "tab"}.get(sep, sep)
        return cls(fields, meta, source, sha256, sep_name)

    def column(self, field: str) -> str | None:
        """The file column that holds ``field`` (None for a constant or derived field)."""
        spec = self.fields.get(field)
        return spec.column if spec is not None else field

    def read_fields(self) -> dict[str, FieldSource]:
        """The mapped fields read from a column (not constant, not derived)."""
        return {f: spec for f, spec in self.fields.items() if spec.column is not None}

    def describe(self, field: str) -> str:
        """How messages name a field's column: ``column enc2 (field q_0)``, ``column q_0``, or for a field
        without a column ``field gyro_z (constant 0)`` / ``field gyro_x (derived from the orientation)``."""
        spec = self.fields.get(field)
        if spec is not None and spec.constant is not None:
            return f"field {field} (constant {spec.constant:g})"
        if spec is not None and spec.derive is not None:
            return f"field {field} (derived from the {spec.derive})"
        col = self.column(field)
        return f"column {col}" if col == field else f"column {col} (field {field})"

    def resolve(self, file_columns: list[str]) -> list[str]:
        """The fields this map and the file's columns provide (mapped fields first, in map order); raises when a
        mapped column is also read under its own name (two fields from one column)."""
        out = list(self.fields)
        for name, spec in self.read_fields().items():
            native = spec.column in file_columns and is_field(spec.column) and spec.column not in self.fields
            if spec.column != name and native:
                raise RecordingError(
                    f"{self.source}: columns map: field {name} maps to column {spec.column}, which is also read as "
                    f"field {spec.column}; each field needs its own column (map {spec.column} elsewhere too)"
                )
        out += [c for c in file_columns if is_field(c) and c not in self.fields]
        return out

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "source": self.source,
            "sha256": self.sha256,
            "fields": {name: spec.to_json() for name, spec in self.fields.items()},
        }
        if self.sep != "comma":
            out["sep"] = self.sep
        return out


IDENTITY = ColumnMap({})


def _field_source(name: Any, spec: Any, where: str) -> FieldSource:
    if not isinstance(name, str) or not is_field(name):
        raise RecordingError(
            f"{where}: unknown field {name!r}; expected t, tau_cmd_k, q_k, qd_k, tau_meas_k, quat_w..quat_z, "
            "roll, pitch, yaw, gyro_x..gyro_z, acc_x..acc_z, x, y, vx, vy, cmd_vx, cmd_vy, cmd_wz or arm_<joint>"
        )
    if isinstance(spec, str):  # shorthand: "q_0": "enc2"
        spec = {"column": spec}
    if not isinstance(spec, Mapping):
        raise RecordingError(f"{where}: field {name} is {spec!r}; expected a column name or {{column, scale, ...}}")
    unknown = [k for k in spec if k not in _SPEC_KEYS]
    if unknown:
        raise RecordingError(
            f"{where}: field {name}: unknown key(s) {', '.join(map(repr, unknown))}; expected column, scale, sign, "
            "offset, or constant, or derive"
        )
    kinds = [k for k in ("column", "constant", "derive") if k in spec]
    if len(kinds) > 1:
        raise RecordingError(
            f"{where}: field {name}: gives {' and '.join(kinds)}; expected one of column (read it), constant (a value "
            "for every sample), derive (from another field)"
        )
    if kinds and kinds[0] != "column":
        extra = [k for k in ("scale", "sign", "offset") if k in spec]
        if extra:
            raise RecordingError(f"{where}: field {name}: {', '.join(extra)} applies to a column, not to {kinds[0]}")
    if "constant" in spec:
        value = spec["constant"]
        if not _number(value):
            raise RecordingError(f"{where}: field {name}: constant is {value!r}; expected a finite number (SI unit)")
        return FieldSource(None, constant=float(value))
    if "derive" in spec:
        return FieldSource(None, derive=_derive_source(name, spec["derive"], where))
    column = spec.get("column")
    if not isinstance(column, str) or not column.strip():
        raise RecordingError(
            f"{where}: field {name}: 'column' is {column!r}; expected the source column's name (or a constant, or "
            "derive)"
        )
    scale = spec.get("scale", 1.0)
    if not _number(scale):
        raise RecordingError(f"{where}: field {name}: scale is {scale!r}; expected a finite number")
    if scale == 0:
        raise RecordingError(f"{where}: field {name}: scale is 0; that erases the signal")
    lo, hi = SCALE_RANGE
    if not lo <= abs(scale) <= hi:
        raise RecordingError(
            f"{where}: field {name}: scale is {scale:g}, outside the plausible {lo:g}..{hi:g} (in size) for a unit "
            "change (ns -> s is 1e-9); a typo in the map?"
        )
    sign = spec.get("sign", 1)
    if isinstance(sign, bool) or sign not in (1, -1):
        raise RecordingError(f"{where}: field {name}: sign is {sign!r}; expected +1 or -1")
    offset = spec.get("offset", 0.0)
    if not _number(offset):
        raise RecordingError(f"{where}: field {name}: offset is {offset!r}; expected a finite number")
    return FieldSource(column.strip(), float(scale), int(sign), float(offset))


def _derive_source(name: str, source: Any, where: str) -> str:
    """The field ``name`` may be derived from: ``orientation`` for gyro_x..gyro_z, q_k for qd_k."""
    wf = wheel_field(name)
    allowed = ORIENTATION if name in VECTOR_GROUPS["gyro"] else (f"q_{wf[1]}" if wf and wf[0] == "qd" else None)
    if allowed is None:
        raise RecordingError(
            f"{where}: field {name}: derive applies to gyro_x..gyro_z (from the orientation) and qd_k (from q_k) only"
        )
    if source != allowed:
        raise RecordingError(f"{where}: field {name}: derive is {source!r}; expected {allowed!r}")
    return allowed


def _check_derived(fields: Mapping[str, FieldSource], where: str) -> None:
    """A derived or constant field needs its source read from the file: q_k not itself derived or constant."""
    for name, spec in fields.items():
        src = fields.get(spec.derive) if spec.derive and spec.derive != ORIENTATION else None
        if src is not None and src.column is None:
            raise RecordingError(f"{where}: field {name} is derived from {spec.derive}, which has no column of its own")
    const_t = fields.get("t")
    if const_t is not None and const_t.column is None:
        raise RecordingError(f"{where}: field t must be read from a column (the time stamps)")


def as_column_map(columns: str | Path | ColumnMap | Mapping[str, Any] | None) -> ColumnMap:
    """A :class:`ColumnMap` from a file path, a parsed JSON object, a map, or None (identity)."""
    if columns is None:
        return IDENTITY
    if isinstance(columns, ColumnMap):
        return columns
    if isinstance(columns, Mapping):
        return ColumnMap.from_dict(columns)
    return ColumnMap.from_file(columns)
