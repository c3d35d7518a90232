# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Plot a level misalignment's position error with earth rate on and off at 45 deg.

Writes ``earth_rate_45deg.png`` next to this script (matplotlib, Agg).
"""

import pathlib

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from navprop_ros.core.models.full_model import FullModel, FullModelConfig  # noqa: E402
from navprop_ros.core.models.model import Kinematics  # noqa: E402
from navprop_ros.core.frames.rotations import mat_lb_from_heading  # noqa: E402


def main():
    """Propagate 30 arcsec of roll misalignment for 24 h, earth rate on and off."""
    mat = mat_lb_from_heading(0.0)
    kin = Kinematics(heading_rad=0.0, speed_mps=0.0, mat_lb=mat)
    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for earth, style in ((False, '--'), (True, '-')):
        cfg = FullModelConfig(latitude_deg=45.0, misalignment_arcsec=(30, 0, 0),
                              earth_rate=earth, coriolis=earth)
        model = FullModel(cfg, np.eye(3), kin)
        t, err = [0.0], [np.zeros(2)]
        for i in range(24 * 60):
            model.propagate(60.0, kin)
            t.append((i + 1) * 60.0)
            err.append(model.position_error())
        t, err = np.array(t) / 3600.0, np.array(err) / 1852.0
        label = 'earth rate + Coriolis ' + ('on' if earth else 'off')
        axes[0].plot(t, err[:, 0], style, label=label)
        axes[1].plot(t, err[:, 1], style, label=label)
    axes[0].set_ylabel('east error, nmi')
    axes[1].set_ylabel('north error, nmi')
    axes[1].set_xlabel('time since alignment, h')
    axes[0].set_title('30 arcsec roll misalignment, 45 deg lat., stationary:\n'
                      'Schuler 84.4 min, Foucault and 24-h modulation')
    axes[0].legend(loc='upper right')
    for ax in axes:
        ax.grid(True, alpha=0.3)
    out = pathlib.Path(__file__).with_name('earth_rate_45deg.png')
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == '__main__':
    main()
