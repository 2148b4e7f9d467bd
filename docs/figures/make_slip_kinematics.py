"""Regenerate docs/figures/slip_kinematics.png (python docs/figures/make_slip_kinematics.py)."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, FancyArrowPatch  # noqa: E402


def arrow(ax, xy0, xy1, color, label, dx=0.0, dy=0.0):
    ax.add_patch(FancyArrowPatch(xy0, xy1, arrowstyle="-|>", mutation_scale=12, color=color, lw=1.6))
    ax.text(xy1[0] + dx, xy1[1] + dy, label, color=color, fontsize=9)


def main():
    f, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.4))
    # side view: quarter car wheel
    a1.add_patch(Circle((0, 1), 1, fill=False, lw=1.5))
    a1.plot([-1.6, 1.8], [0, 0], "k", lw=1)
    arrow(a1, (0, 1), (1.4, 1), "C0", r"$V_{cx} = v$", dy=0.08)
    arrow(a1, (0, 0), (-0.9, 0), "C1", r"$-\Omega R_e$: contact moves back, $V_r = \Omega R_e$",
          dx=-0.9, dy=-0.25)
    arrow(a1, (0, 0), (0.5, 0), "C3", r"$V_{sx} = V_{cx} - V_r$", dx=0.05, dy=0.1)
    a1.annotate("", xy=(0.6, 1.8), xytext=(-0.6, 1.8),
                arrowprops=dict(arrowstyle="->", connectionstyle="arc3,rad=-0.4", color="C2"))
    a1.text(-0.2, 2.1, r"$\Omega$", color="C2")
    a1.text(-1.5, -0.55, r"braking: $V_{sx} > 0$, $\sigma_x = -V_{sx}/V_r < 0$, $F_x < 0$", fontsize=8)
    a1.set_aspect("equal")
    a1.set_xlim(-1.8, 2.0)
    a1.set_ylim(-0.8, 2.4)
    a1.axis("off")
    a1.set_title("side view (x forward, z up)", fontsize=9)
    # top view: contact patch with lateral sliding
    a2.plot([-1, 1, 1, -1, -1], [-0.25, -0.25, 0.25, 0.25, -0.25], "k", lw=1)
    a2.text(0.95, 0.32, r"leading edge $\xi = 0$", fontsize=7, ha="right")
    a2.text(-0.95, 0.32, r"trailing edge $\xi = 2a$", fontsize=7)
    arrow(a2, (0, 0), (1.3, 0), "C0", r"$x$, $V_{cx}$", dy=0.05)
    arrow(a2, (0, 0), (0, 0.9), "C3", r"$V_{sy} > 0$ (sliding left)", dx=0.05)
    arrow(a2, (-0.4, -0.1), (-0.4, -0.8), "C1", r"$F_y < 0$ (restoring)", dx=0.05)
    a2.text(-1.0, -1.05, r"$\sigma_y = -V_{sy}/V_r$, $\varphi = \psi / V_r$, $\psi = -\dot\psi_{wheel}$;"
            "\n" r"$M_z = \int (a - \xi)\, q_y\, d\xi > 0$ (aligning)", fontsize=8)
    a2.set_aspect("equal")
    a2.set_xlim(-1.2, 1.8)
    a2.set_ylim(-1.3, 1.1)
    a2.axis("off")
    a2.set_title("top view (y left)", fontsize=9)
    f.tight_layout()
    f.savefig(Path(__file__).with_name("slip_kinematics.png"), dpi=150)


if __name__ == "__main__":
    main()
