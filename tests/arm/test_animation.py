"""The arm drawings: artists land where the kinematics says."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from acmpc_lib.arm.animation import animate_arm, draw_arm, strobe_plot  # noqa: E402
from acmpc_lib.arm.robot import TwoLinkArm  # noqa: E402

ARM = TwoLinkArm()


def test_draw_arm_puts_the_sphere_at_the_end_effector():
    fig, ax = plt.subplots()
    q = np.array([0.6, 0.9])
    links, _, ee = draw_arm(ax, ARM, q)
    assert np.allclose(ee.center, ARM.forward_kinematics(q))
    assert np.allclose(np.column_stack(links.get_data())[1], ARM.elbow_position(q))
    plt.close(fig)


def test_strobe_and_animation_frames():
    q = np.linspace([np.pi / 2, 0.0], [-np.pi / 2, np.pi / 2], 51)
    ax = strobe_plot(ARM, q, table_y=-0.65, every=10)
    assert ax.get_xlabel() == "x [m]"
    plt.close(ax.figure)
    anim = animate_arm(ARM, np.arange(51) * 0.01, q, table_y=-0.65, max_frames=6)
    assert len(list(anim.new_frame_seq())) == 6
    anim.to_jshtml()  # renders (and marks the animation as used)
    # drawing the last frame puts the sphere at the last pose
    anim._func(5)
    ee = [p for p in anim._fig.axes[0].patches if hasattr(p, "center")][0]
    assert np.allclose(ee.center, ARM.forward_kinematics(q[-1]))
