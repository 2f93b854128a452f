"""Robot-level identification: a whole ballbot balancing, against its roller-level MuJoCo model.

Data flow: a robot recording (:mod:`robot_sysid.recording`: the recording type, its CSV/MCAP formats and the
column map for foreign logs) -> the diagnosis (:mod:`robot_sysid.diagnosis`: prediction from measured states,
the robot effect vocabulary ``ROBOT_EFFECTS``, the fit over restarts, the consistency floor, the verdict and
the improved MJCF). The emulated twin that makes such recordings with concealed physics is :mod:`rl.twin`: it
closes the loop with the LQR, so it lives with the controllers. One motor on a bench is :mod:`sysid`.

Layer: ``tribology <- sysid <- model_gen <- robot_sysid <- rl <- ballbot``.
"""
