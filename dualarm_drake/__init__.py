"""Robust control of a planar dual-arm cooperative manipulator, as a Drake
systems-framework diagram. See README.md.

The public API, after Drake's hardware_sim and RussTedrake/manipulation's
station (``from dualarm_drake import simulate``):

    load_scenario(name_or_file, overrides, duration)  the scenario (scenario/config.py)
    make_station(scenario)                  the simulated robot, its ports by name
    design_controller(scenario, measured)   the controller's design (controller/design.py)
    make_controller(scenario, design)       the controller, reading only measured ports
    build_diagram(scenario, design=None)    station + controller + monitors + logger
    simulate(scenario=..., out_dir=...)     build, run and log one scenario

They are imported on first use, so that ``dualarm-sim --help`` starts
without loading Drake.
"""

import importlib

__version__ = "0.1.0"

#: Each public name and the module that defines it.
_API = {
    "load_scenario": "dualarm_drake.scenario.config",
    "make_station": "dualarm_drake.station.station",
    "design_controller": "dualarm_drake.controller.design",
    "make_controller": "dualarm_drake.controller.controller",
    "build_diagram": "dualarm_drake.simulation.diagram",
    "simulate": "dualarm_drake.simulation.simulate",
}
__all__ = sorted(_API)


def __getattr__(name):
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'dualarm_drake' has no attribute {name!r}")
