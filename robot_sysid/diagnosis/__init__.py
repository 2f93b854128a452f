"""Robot-level sim-vs-real diagnosis: predict a balancing recording from measured states, locate where the
roller-level model misses, and name, fit and write the physics it leaves out.

Modules: ``predict`` (restarts from sensors, batched rollouts), ``effects`` (the robot vocabulary and how
each effect lands in the model and the MJCF), ``fit`` (least squares over restarts), ``floor`` (the error a
correct model still shows), ``diagnose`` (restarts, selection, verdict), ``report`` (the result, its report
and console text), ``model`` (the model to diagnose against, the improved model written), ``plots``, ``run``
(a recording diagnosed end to end, as ``ballbot diagnose`` runs it).
"""

from robot_sysid.diagnosis.diagnose import RobotDiagnosisOptions, diagnose_robot
from robot_sysid.diagnosis.effects import EFFECT_BY_NAME, ROBOT_EFFECTS, RobotDiagnosisError, RobotEffect
from robot_sysid.diagnosis.predict import CommandSensorPath, RestModel, make_windows, predict
from robot_sysid.diagnosis.report import RobotDiagnosis

__all__ = [
    "EFFECT_BY_NAME",
    "ROBOT_EFFECTS",
    "CommandSensorPath",
    "RestModel",
    "RobotDiagnosis",
    "RobotDiagnosisError",
    "RobotDiagnosisOptions",
    "RobotEffect",
    "diagnose_robot",
    "make_windows",
    "predict",
]
