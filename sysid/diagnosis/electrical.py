"""Voltage- or duty-driven DC motors in the diagnosis: the torque-equivalent recording.

A brushed DC motor under a terminal voltage V applies ``tau = kt/R*V - kt^2/R*qd``: a torque
proportional to the voltage plus a damping that adds to the viscous friction. With kt and R
fitted (``sysid.fit.electrical``: two of kt, R, J known from the metadata), the recording is
diagnosed as a torque-commanded one whose command is ``kt/R*V`` [N m]; the nominal model's
``Dv`` then holds ``Dv + kt^2/R``, which the report splits again. This is exact, not an
approximation: the same equation of motion, so every candidate effect (a dead band on the duty,
a delay of the voltage, friction physics) keeps its meaning, with torques in N m at the shaft.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from sysid.fit.electrical import electrical_setup
from sysid.fit.problem import fit_recordings
from sysid.recording.base import Recording


def torque_equivalent(recordings: Sequence[Recording]) -> tuple[list[Recording], dict | None]:
    """(recordings with the command in N m, the electrical model) — unchanged and None for torque commands."""
    recordings = list(recordings)
    setup = electrical_setup(recordings, recordings[0].motor if recordings else "1")
    if setup is None:
        return recordings, None
    if "kt" in setup.fixed and "R" in setup.fixed:  # the datasheet gives the conversion: nothing to fit
        kt, R = setup.fixed["kt"], setup.fixed["R"]
    else:
        fit = fit_recordings(
            recordings, setup.model, holdout_fraction=0.0, initial=setup.initial, free=setup.free, fixed=setup.fixed
        )
        kt, R = fit.params["kt"].value, fit.params["R"].value
    gain, damping = kt / R, kt * kt / R
    converted = [
        dataclasses.replace(r, tau_cmd=gain * r.tau_cmd, meta={**r.meta, "input": "torque", "converted_from": "volts"})
        for r in recordings
    ]
    electrical = {
        "model": "dc_motor",
        "equation": "tau = kt/R*V - kt^2/R*qd (ke = kt, SI)",
        "kt": kt,
        "R": R,
        "torque_per_volt": gain,
        "back_emf_damping": damping,
        "fixed_from_metadata": setup.fixed,
        "method": (
            "kt, R from the metadata, or fitted with the dc_motor model (two of kt, R, J known); the diagnosis "
            "runs on the command kt/R*V in N m, so its Dv includes the back-EMF damping kt^2/R (split out as "
            "Dv_friction)"
        ),
    }
    return converted, electrical
