"""Closed-loop analyses: plant + sensor + controller linearised at an operating point.

:mod:`~fbr_core.loops.loop_spectrum` gives the loop's eigenvalues (or the
multipliers of its one-period map when sampled);
:mod:`~fbr_core.loops.nyquist` counts its unstable eigenvalues by the
argument principle from the plant's frequency response, computed once per
plant.  Both need a controller, so they sit above :mod:`fbr_core.control`
and :mod:`fbr_core.analysis` (the plant's own analyses: steady states,
operating points, spectra, zero dynamics), which the controllers may use.
"""
