"""Robust control of a planar dual-arm cooperative manipulator, as a Drake
systems-framework diagram. See README.md; the entry points are
:func:`dualarm_drake.simulation.simulate.simulate` and the ``dualarm-sim`` command."""

__version__ = "0.1.0"
