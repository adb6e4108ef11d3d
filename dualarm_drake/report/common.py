"""What the report modules share, at the bottom of them: the log.npz key
prefix META, atomic file writing (atomic_path, save_figure) and the box's
outline (box_corners).

The report modules import one way: common <- plots, animate <- files
(files.write_run draws plots' figures; plots and animate do not import
each other or files).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dualarm_drake.controller.laws.arm_actuation import rotate  # noqa: E402

#: Prefix of log.npz's keys that are not time series (files.log_metadata,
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
