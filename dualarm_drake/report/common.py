"""What the report modules share, at the bottom of them: the log.npz key
prefix META and the geometry a run's log carries (log_metadata), atomic
file writing (atomic_path, save_figure) and the box's outline
(box_corners).

The report modules import one way: common <- plots, animate <- files
(files.write_run draws plots' figures; plots and animate do not import
each other or files).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dualarm_drake.controller.laws.arm_actuation import rotate  # noqa: E402
from dualarm_drake.robot.description import MODEL_FILE  # noqa: E402

#: Prefix of log.npz's keys that are not time series (common.log_metadata,
#: and the distributor's run statistics at the end, metrics.collect_logs);
#: log.csv skips them.
META = "meta_"


@contextlib.contextmanager
def atomic_path(path: Path):
    """Yields a temporary path beside ``path``; renames it onto ``path`` on
    success, removes it on failure."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 is not what a results file wants
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def save_figure(fig, path: Path):
    """A matplotlib figure written atomically as PNG (110 dpi), then closed."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def box_corners(center, size, theta=0.0):
    """(4, 2) corners of the box of `size` centred at `center`, rotated theta."""
    half = 0.5 * np.asarray(size) * [[-1, -1], [1, -1], [1, 1], [-1, 1]]
    return np.asarray(center) + rotate(theta, half.T)[0].T


def log_metadata(scenario, design) -> dict:
    """log.npz's geometry keys (prefixed META), so that a run can be drawn
    from log.npz alone (animate.py):
        meta_arm_base_x (2,) [m]: x of each arm's joint-1 axis (its fingertip at q = 0,
            the design's LinearKinematics b)
        meta_link1_size (2,) [m]: the joint-1 carriage's visual box, x by y (models/dual_arm.sdf)
        meta_fingertip_radius (2,) [m]: arm0, arm1 fingertip radii
        meta_box_size (2,) [m]: the box's width (x) and height (y), object.size
        meta_mu () : the plant's Coulomb friction coefficient contact.mu (eqs 23-24)
        meta_joint_names{i} (n,), meta_position_limits{i} (n, 2), meta_velocity_limits{i}
            (n, 2), meta_effort_limits{i} (n,): arm i's joints and their limits
            (design.joint_limits: the scenario's or its model file's; +-inf where there
            is none), which joints.png draws
    """
    link1 = ET.parse(MODEL_FILE).getroot().find(".//link[@name='arm0_link1']/visual/geometry/box/size")
    extra = {}
    if not all(k.linear for k in design.kinematics):
        # revolute arms (robot/planar_chain.PlanarChain): where their links are
        #   meta_arm_base (2, 2) [m]: each arm's first joint axis
        #   meta_base_angle (2,) [rad]: each chain's direction at q = 0
        #   meta_link_lengths (2, n) [m]
        #   meta_link_offsets (2, n) [rad]: each link's direction at q = 0
        #     relative to base_angle (0 for a generated arm)
        #   meta_joint_signs (2, n): +1 for a joint about +z, -1 about -z
        n = design.kinematics[0].num_joints
        extra = {f"{META}arm_base": np.array([k.base for k in design.kinematics], float),
                 f"{META}base_angle": np.array([k.angle for k in design.kinematics], float),
                 f"{META}link_lengths": np.array([k.lengths for k in design.kinematics], float),
                 f"{META}link_offsets": np.array([k.offsets or (0.0,) * n
                                                  for k in design.kinematics], float),
                 f"{META}joint_signs": np.array([k.signs or (1.0,) * n
                                                 for k in design.kinematics], float)}
    bases = [k.base[0] if not k.linear else k.b[0] for k in design.kinematics]
    for i, lim in enumerate(design.joint_limits):
        extra[f"{META}joint_names{i}"] = np.array(lim.names)
        extra[f"{META}position_limits{i}"] = np.array(lim.position, float)
        extra[f"{META}velocity_limits{i}"] = np.array(
            [(-np.inf, np.inf) if v is None else v for v in lim.velocity], float)
        extra[f"{META}effort_limits{i}"] = np.array(
            [np.inf if e is None else e for e in lim.effort], float)
    return {**extra, f"{META}arm_base_x": np.array(bases, float),
            f"{META}link1_size": np.array(link1.text.split()[:2], float),
            f"{META}fingertip_radius": np.array([scenario.arm0.fingertip_radius,
                                                 scenario.arm1.fingertip_radius], float),
            f"{META}box_size": np.array(scenario.object.size, float),
            f"{META}mu": np.array(scenario.contact.mu, float)}
