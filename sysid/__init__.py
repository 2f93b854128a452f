"""System identification of one motor: CAN stack, recordings, experiments, the friction fit and the diagnosis.

Subpackages in data-flow order (each may import the ones before it, never after):

* :mod:`sysid.can` - RobStride CAN protocol codec and emulated motors (frames, no files).
* :mod:`sysid.recording` - the ``Recording`` type and its file formats (CSV, MCAP, foreign CAN logs).
* :mod:`sysid.experiment` - excitation profiles and running them on motors over CAN or on the bench simulator.
* :mod:`sysid.fit` - the output-error fit of inertia and friction, its report and plots.
* :mod:`sysid.diagnosis` - locating a sim-vs-real mismatch and naming the missing physics.

``tribology.errors`` and ``sysid.provenance`` are shared by every layer above.
"""
