"""A picture of a planned flight, like the paper's Fig. 5: the scene with the path and
the robot drawn at intervals, and rotor thrusts, speed and tilt over time with the
window passages marked. Uses matplotlib's Agg backend (no screen needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from mpl_toolkits.mplot3d import Axes3D  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from ..dynamics.model import QUATERNION, VELOCITY
from ..dynamics.rotations import quat_to_matrix, tilt_angle  # noqa: E402
from ..files import replacing  # noqa: E402
from ..io.trajectory import Trajectory  # noqa: E402
from ..typed import Vector
from ..world.scene import Scene  # noqa: E402

__all__ = ["PLOT_FORMATS", "draw_robot", "draw_scene", "flight_figure", "plot_flight", "save"]


PLOT_FORMATS = tuple(sorted(FigureCanvasAgg.get_supported_filetypes()))
"""Extensions :func:`plot_flight` can write (matplotlib's Agg canvas: png, pdf, svg, ...)."""


def draw_scene(ax: Axes3D, scene: Scene) -> None:
    """Obstacles (translucent), window outlines (red) and the scene's bounds on a 3D axes."""
    mesh = scene.mesh()
    ax.add_collection3d(Poly3DCollection(mesh.vertices[mesh.faces], facecolor="0.7", edgecolor="none", alpha=0.25))
    for w in scene.windows:
        c = [
            w.center + sa * w.width / 2 * w.long_axis + sb * w.height / 2 * w.short_axis
            for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))
        ]
        ax.plot(*np.array(c).T, color="tab:red", lw=1.5)
    lo, hi = scene.bounds_low, scene.bounds_high
    ax.set(
        xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]), xlabel="x [m]", ylabel="y [m]", zlabel="z [m]"
    )
    ax.set_box_aspect(hi - lo)
    ax.view_init(elev=22, azim=-70)


def draw_robot(ax: Axes3D, scene: Scene, pose: Vector, color: str, alpha: float = 0.6) -> None:
    """The robot's collision body at a pose ``[x y z qw qx qy qz]``."""
    body = scene.robot.mesh()
    verts = body.vertices @ quat_to_matrix(pose[QUATERNION]).T + np.asarray(pose[:3])
    ax.add_collection3d(Poly3DCollection(verts[body.faces], facecolor=color, edgecolor="none", alpha=alpha))


def save(fig: plt.Figure, out: Path) -> None:
    """Save and close a figure, through a temporary file so no half-written PNG is left."""
    try:
        with replacing(out) as tmp:
            fig.savefig(tmp, dpi=110)
    finally:
        plt.close(fig)


def flight_figure(scene: Scene, traj: Trajectory, passages: Vector, robots: int = 14) -> plt.Figure:
    """The two-panel figure of ``traj`` in ``scene``; ``passages`` are the window passage times [s].

    Left, the scene in 3D with the path coloured by speed (colour bar below it)
    and the robot at intervals; right, the rotor thrusts, the speed and the tilt
    from upright over time. Matplotlib's constrained layout keeps the title, the
    axis labels and the colour bar from overlapping or leaving the figure.
    """
    fig = plt.figure(figsize=(15, 7), layout="constrained")
    left, right = fig.subfigures(1, 2, width_ratios=(1.0, 1.0))  # type: ignore[misc]
    ax = left.add_subplot(projection="3d")
    draw_scene(ax, scene)
    ax.set_xlabel("x [m]", labelpad=12)
    ax.set_ylabel("y [m]", labelpad=8)
    ax.set_zlabel("z [m]", labelpad=6)
    p = traj.states[:, :3]
    speed = np.linalg.norm(traj.states[:, VELOCITY], axis=1)
    sc = ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=speed, cmap="viridis", s=2)
    left.colorbar(sc, ax=ax, orientation="horizontal", shrink=0.5, aspect=40, pad=0.02, label="speed [m/s]")
    times = traj.times
    marks = set(np.linspace(0, len(p) - 1, robots).astype(int))
    marks |= {int(np.argmin(np.abs(times - t))) for t in passages}
    for k in sorted(marks):
        red = any(abs(times[k] - t) < 1e-6 for t in passages)
        draw_robot(ax, scene, traj.states[k, :7], "tab:red" if red else "tab:blue")
    left.suptitle(f"{scene.name}: path by speed; robot at intervals, red at the windows")

    thrust, vel, tilt = right.subplots(3, 1, sharex=True)
    for i in range(4):
        thrust.plot(times[:-1], traj.controls[:, i], lw=0.8, label=f"f{i + 1}")
    thrust.set_ylabel("thrust [N]")
    thrust.axhline(scene.model.max_thrust, color="k", ls=":", lw=0.8)
    thrust.legend(ncol=4, fontsize=8)
    vel.plot(times, speed, color="tab:green")
    vel.set_ylabel("speed [m/s]")
    tilt.plot(times, [np.degrees(tilt_angle(q)) for q in traj.states[:, QUATERNION]], color="tab:purple")
    tilt.set_ylabel("tilt from upright [deg]")
    tilt.set_xlabel("t [s]")
    for a in (thrust, vel, tilt):
        for t in passages:
            a.axvline(t, color="tab:red", ls="--", lw=0.8)
    return fig


def plot_flight(scene: Scene, traj: Trajectory, passages: Vector, out: Path, robots: int = 14) -> None:
    """Write :func:`flight_figure` to ``out`` (format by extension, :data:`PLOT_FORMATS`)."""
    save(flight_figure(scene, traj, passages, robots), out)
