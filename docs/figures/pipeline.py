"""Draw the pipeline picture of the README (docs/readme/pipeline.png).

Run: `python docs/figures/pipeline.py` (also run by `make docs`).
"""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyBboxPatch  # noqa: E402

BOXES = {  # name: (x, y, text, colour)
    "gen": (0.0, 0.9, "trajectory_generator\nplatform path P(t)", "#dbe9f6"),
    "ik": (3.4, 0.9, "inverse_kinematics\nq(t), q̇(t), q̈(t)", "#dbe9f6"),
    "ctl": (6.2, 1.8, "controller\nPD · PID · SMC · RBF-SMC", "#fde2c8"),
    "sim": (9.4, 1.8, "simulator\nmodel-1 plant", "#e3f1d8"),
    "br": (6.2, 0.0, "stepper_bridge\n(lifecycle node)", "#fde2c8"),
    "board": (9.4, 0.0, "Main board\nfirmware · emulator", "#e3f1d8"),
}
ARROWS = [("gen", "ik", "platform_trajectory"), ("ik", "ctl", "joint_trajectory"),
          ("ctl", "sim", "effort_commands"), ("sim", "ctl", "joint_states"),
          ("ik", "br", "joint_trajectory"), ("br", "board", "serial link v2")]
W, H = 2.1, 0.8


def centre(name):
    x, y, *_ = BOXES[name]
    return x + W / 2, y + H / 2


def main(out=Path(__file__).resolve().parents[1] / "readme" / "pipeline.png"):
    fig, ax = plt.subplots(figsize=(11, 3.2))
    for x, y, text, colour in BOXES.values():
        ax.add_patch(FancyBboxPatch((x, y), W, H, boxstyle="round,pad=0.05", fc=colour, ec="#555"))
        ax.text(x + W / 2, y + H / 2, text, ha="center", va="center", fontsize=8.5)
    for a, b, label in ARROWS:
        (x0, y0), (x1, y1) = centre(a), centre(b)
        back = (a, b) == ("sim", "ctl")
        dy = -0.18 if back else (0.18 if (b, a) in [(p, q) for p, q, _ in ARROWS] else 0.0)
        sx = W / 2 if x1 > x0 else -W / 2
        ax.annotate("", xy=(x1 - sx, y1 + dy), xytext=(x0 + sx, y0 + dy),
                    arrowprops=dict(arrowstyle="-|>", color="#333", lw=1.1))
        mx = (x0 + sx + x1 - sx) / 2
        my = (y0 + y1) / 2 + dy + (0.1 if not back else -0.22)
        ax.text(mx, my, label, ha="center", fontsize=7.5, color="#333", style="italic",
                rotation=0 if abs(y1 - y0) < 0.1 else (28 if y1 > y0 else -28))
    ax.text(0.0, 2.85, "ROS 2 topics (common_interfaces messages), sim clock or wall clock",
            fontsize=8.5, color="#555")
    ax.set_xlim(-0.2, 11.7)
    ax.set_ylim(-0.2, 3.0)
    ax.axis("off")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130, bbox_inches="tight")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
