"""The papers' closed loops, one module per loop, each beside its plain-numpy twin:

    two_mass        paper 000: reference -> repetitive / PD / LQ controller -> two-mass plant
    two_mass_numpy  the same repetitive loop written directly in numpy (tests, benchmarks)
    shaped_pid      paper 001: shaped reference -> root-locus PID with feedforward -> benchmark plant
    contour         paper 002: contour reference -> cross-coupled (or uncoupled) PIDs -> x and y axes
    contour_numpy   the cross-coupled circle loop in numpy (tests, benchmarks)

A loop is a function returning a System (cosim.system); swapping a controller is choosing another
entry of ``two_mass.TWO_MASS_CONTROLLERS`` or another FMU in ``System.replace``.
"""
from .two_mass import TWO_MASS_CONTROLLERS, fmu, fmu_dir, two_mass_loop

__all__ = ["TWO_MASS_CONTROLLERS", "fmu", "fmu_dir", "two_mass_loop"]
