"""Regenerate docs/figures/model.png and print the numbers quoted in docs/model.md.

Usage (from the repository root)::

    MUJOCO_GL=egl .venv/bin/python docs/make_model_figure.py

Left: MuJoCo's offscreen render of the hand at the initial grasp (falls back to a text note if
no OpenGL context can be made). Right: finger 0's vertical (r, z) plane, drawn from the model's
body and geom poses, with the layout's numbers.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from reorient.model.hand_model import HandModel, check_grasp  # noqa: E402

OUT = Path(__file__).resolve().parent / "figures" / "model.png"


def render(
    hand: HandModel,
    azimuth: float,
    elevation: float,
    distance: float,
    width: int = 640,
    height: int = 480,
) -> np.ndarray | None:
    """Offscreen RGB image of the current state, or None without an OpenGL context.

    Args:
        azimuth, elevation: MuJoCo free-camera angles [deg].
        distance: camera distance from the look-at point [m].
    """
    camera = mujoco.MjvCamera()
    camera.lookat[:] = (0.0, 0.0, 0.17)
    camera.distance = distance
    camera.azimuth = azimuth
    camera.elevation = elevation
    try:
        with mujoco.Renderer(hand.model, height, width) as renderer:
            renderer.update_scene(hand.data, camera)
            return renderer.render().copy()
    except Exception as exc:  # no EGL/OSMesa on this machine
        print(f"offscreen render unavailable ({exc}); drawing the side view only")
        return None


def static_torques(hand: HandModel) -> np.ndarray:
    """Joint torques [N m] holding the sphere by frictionless normal forces, current state."""
    grasp = hand.initial_grasp()
    normals = grasp.contact_normals_in_base
    f_normal = hand.object_mass * 9.81 / float(np.sum(normals[:, 2]))
    tau = hand.hand_bias_forces().copy()
    for i in range(hand.n_fingers):
        jacp, _ = hand.point_jacobian(i, grasp.contact_points_in_base[i])
        tau += jacp.T @ (f_normal * normals[i])
    return tau


def side_view(ax: plt.Axes, hand: HandModel) -> None:
    """Finger 0's (r, z) plane (the base x-z plane) with the layout's numbers."""
    grasp = hand.initial_grasp()
    d, m = hand.data, hand.model
    anchors = [d.xanchor[m.joint(f"f0_j{k}").id][[0, 2]] for k in (1, 2, 3)]
    R_plate, p_plate = hand.contact_geom_pose(0)
    hx, _, hz = hand.plate_half_size
    corners = [
        p_plate + R_plate @ np.array([sx * hx, 0.0, sz * hz])
        for sx, sz in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    ]
    centre = grasp.p_base_object[[0, 2]]
    contact = grasp.contact_points_in_base[0][[0, 2]]
    normal = grasp.contact_normals_in_base[0][[0, 2]]

    ax.add_patch(Circle(tuple(centre), hand.object_radius, fc="#f3e6a0", ec="#8a7a20", lw=1.5))
    ax.plot([-0.02, 0.2], [-0.012, -0.012], color="0.5", lw=6, solid_capstyle="butt")
    ax.plot(*np.array([anchors[0], anchors[1]]).T, color="#b03030", lw=5)
    ax.plot(*np.array([anchors[1], anchors[2]]).T, color="#b03030", lw=5)
    ax.add_patch(Polygon([c[[0, 2]] for c in corners], fc="#f08c70", ec="#803020"))
    for a in anchors:
        ax.plot(*a, "o", ms=8, mfc="white", mec="k")
    ax.plot(*centre, "k+", ms=10)
    ax.plot(*contact, "o", ms=5, color="k")
    ax.annotate("", xy=tuple(contact + 0.05 * normal), xytext=tuple(contact),
                arrowprops={"arrowstyle": "->", "color": "k"})
    ax.plot([0, 0], [-0.03, 0.42], "k:", lw=0.8)
    ax.plot([centre[0], contact[0]], [centre[1], contact[1]], "k--", lw=0.8)
    ax.plot([centre[0], centre[0] + 0.11], [centre[1], centre[1]], "k--", lw=0.8)

    q = np.degrees(grasp.q[:3])
    clearance = {frozenset(p[:2]): p[2] for p in hand.unexpected_contacts(0.05)}
    gap = clearance[frozenset(("f0_link2", "object_geom"))]
    notes = [
        (anchors[0], (0.012, -0.045), "joint 1 (vertical) at the palm origin"),
        (anchors[1], (0.005, -0.03),
         f"joint 2  r = {anchors[1][0]:.3f}, z = 0\nq2 = {q[1]:.3f} deg"),
        (anchors[2], (0.02, -0.04),
         f"joint 3  r = {anchors[2][0]:.4f}, z = {anchors[2][1]:.4f}\nq3 = {q[2]:.3f} deg"),
        (contact, (0.03, 0.005),
         f"contact at the plate centre\nr = {contact[0]:.4f}, z = {contact[1]:.4f}\n"
         "normal elevation -30 deg"),
        (centre, (-0.09, 0.05), f"sphere centre z = {centre[1]:.5f}\nradius 0.1, 1 kg"),
    ]
    for xy, offset, text in notes:
        ax.annotate(text, xy=tuple(xy), xytext=(xy[0] + offset[0], xy[1] + offset[1]),
                    fontsize=7.5, arrowprops={"arrowstyle": "-", "color": "0.4", "lw": 0.6})
    mid2 = 0.5 * (anchors[1] + anchors[2])
    ax.text(mid2[0] + 0.012, mid2[1], f"link 2, 0.2 m\n{1000 * gap:.1f} mm clear\nof the sphere",
            fontsize=7.5)
    ax.text(0.035, 0.012, "link 1, 0.14 m", fontsize=7.5)
    ax.text(p_plate[0] - 0.005, p_plate[2] + 0.09, "plate 0.15 x 0.07 x 0.01 m", fontsize=7.5)
    ax.text(centre[0] + 0.065, centre[1] - 0.03, "30 deg", fontsize=7.5)
    ax.set_xlim(-0.12, 0.26)
    ax.set_ylim(-0.05, 0.42)
    ax.set_aspect("equal")
    ax.set_xlabel("r (radial, finger 0 = base x) [m]")
    ax.set_ylabel("z [m]")
    ax.set_title("finger 0, vertical plane, initial grasp", fontsize=10)
    ax.grid(True, lw=0.3)


def main() -> None:
    hand = HandModel.default()
    grasp = hand.initial_grasp()
    fig = plt.figure(figsize=(12.5, 8.0))
    grid = fig.add_gridspec(2, 2, width_ratios=[0.8, 1])
    views = [
        (215.0, -28.0, 0.72, "oblique view"),
        (90.0, -89.0, 0.5, "from above (base x to the right, y up)"),
    ]
    for row, (azimuth, elevation, distance, label) in enumerate(views):
        ax = fig.add_subplot(grid[row, 0])
        image = render(hand, azimuth, elevation, distance)
        if image is not None:
            ax.imshow(image)
        ax.set_title(f"MuJoCo render, initial grasp, {label}\nfingers 0 red, 1 green, 2 blue",
                     fontsize=9)
        ax.axis("off")
    side_view(fig.add_subplot(grid[:, 1]), hand)
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=130)
    print(f"wrote {OUT}")

    checks = check_grasp(hand, grasp)
    tau = static_torques(hand)
    print("q_init [deg]:", np.round(np.degrees(grasp.q), 6).tolist())
    print("q_init [rad]:", grasp.q.tolist())
    print("x_init [m]:", grasp.p_base_object.tolist())
    print("contact points in base [m]:", grasp.contact_points_in_base.round(6).tolist())
    print("contact normals in base:", grasp.contact_normals_in_base.round(6).tolist())
    for name, value in checks.items():
        print(f"{name}: {value:.6g}")
    print("frictionless normal force [N]:",
          hand.object_mass * 9.81 / float(np.sum(grasp.contact_normals_in_base[:, 2])))
    print("static torques [N m]:", tau.round(4).tolist())
    print("gravity torques [N m]:", hand.hand_bias_forces().round(4).tolist())
    print("torque limits [N m]:", hand.torque_limit.tolist())
    print("joint ranges [deg]:", np.degrees(hand.joint_range).round(3).tolist())
    print("masses [kg]:", {m: float(hand.model.body(m).mass[0]) for m in
                           ("f0_link1", "f0_link2", "f0_link3", "object")})
    print("link-2 / plate clearances [m]:",
          [(a, b, round(c, 6)) for a, b, c in hand.unexpected_contacts(0.05)])
    print("hand mass matrix, finger 0 block:", hand.hand_mass_matrix()[:3, :3].round(6).tolist())
    print("mean torque for 1 rad/s^2 on all joints (inertia) [N m]:",
          float(np.mean(np.abs(hand.hand_mass_matrix() @ np.ones(9)))))
    print("cone half-angle atan(mu) [deg]:", math.degrees(math.atan(hand.friction)))


if __name__ == "__main__":
    main()
