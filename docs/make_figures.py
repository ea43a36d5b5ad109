"""Draw one figure per KAT stage into docs/img/ from a run on a bundled scene.

    python docs/make_figures.py [--scene scenes/two_walls_50.toml] [--seed 1]

Writes docs/img/stage1_holonomic.png ... stage6_connection.png (used by docs/algorithm.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from ompl import util as ou  # noqa: E402

from kat_ompl.io.trajectory import Trajectory  # noqa: E402
from kat_ompl.planners.kat import KAT  # noqa: E402
from kat_ompl.setup import control_setup  # noqa: E402
from kat_ompl.stages.escape_velocity import escape_direction  # noqa: E402
from kat_ompl.stages.max_margin import max_margin_pose  # noqa: E402
from kat_ompl.stages.narrow_points import cluster, find_narrow_points  # noqa: E402
from kat_ompl.toolkit.view import ProblemView  # noqa: E402
from kat_ompl.viz.plot import draw_robot, draw_scene, save  # noqa: E402
from kat_ompl.world.scene import load_scene  # noqa: E402

IMG = Path(__file__).resolve().parent / "img"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="scenes/two_walls_50.toml")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(a.seed)
    scene = load_scene(a.scene)
    ss = control_setup(scene)
    kat = KAT(ss.getSpaceInformation(), seed=a.seed)
    ss.setPlanner(kat)
    if not (ss.solve(60.0) and ss.haveExactSolutionPath()):
        raise SystemExit("KAT did not solve the scene")
    o = kat.options
    view = ProblemView(ss.getSpaceInformation(), o.resolution, o.body_radius)
    view.probe_clearance(np.concatenate([scene.start.position, scene.start.quaternion]))
    path = kat.holonomic_path
    rng = np.random.default_rng(a.seed)
    passages = cluster(path, find_narrow_points(path, view, o.narrow_offset, o.narrow_count), o.cluster_gap)
    margins = [
        max_margin_pose(
            view,
            p,
            rng,
            samples=o.margin_samples,
            radius=o.delta,
            rotation=o.margin_rotation,
            tilt_weight=o.tilt_weight,
        )
        for p in passages
    ]
    traj = Trajectory.from_path(ss.getSolutionPath())
    IMG.mkdir(exist_ok=True)

    def figure(title: str):
        fig = plt.figure(figsize=(10, 4.5))
        ax = fig.add_subplot(projection="3d")
        draw_scene(ax, scene)
        ax.set_box_aspect(scene.bounds_high - scene.bounds_low, zoom=1.8)
        fig.subplots_adjust(left=0, right=1, bottom=0, top=0.93)
        ax.set_title(title, fontsize=10)
        return fig, ax

    fig, ax = figure("1. holonomic path in SE(3) (lead path lifted), robot every 0.8 m")
    ax.plot(*path[:, :3].T, color="tab:blue", lw=1)
    for k in range(0, len(path), 40):
        draw_robot(ax, scene, path[k], "tab:blue", 0.5)
    save(fig, IMG / "stage1_holonomic.png")

    fig, ax = figure("2. narrow points (orange) and passage centres (red)")
    ax.plot(*path[:, :3].T, color="0.5", lw=0.8)
    for p in passages:
        ax.scatter(*path[p.members, :3].T, color="tab:orange", s=4)
        ax.scatter(*p.centre[:3], color="tab:red", s=30)
    save(fig, IMG / "stage2_narrow_points.png")

    fig, ax = figure("3. cluster centre (grey) and maximum-margin pose (green)")
    for p, m in zip(passages, margins, strict=True):
        draw_robot(ax, scene, p.centre, "0.3", 0.5)
        if m is not None:
            draw_robot(ax, scene, m.pose, "tab:green", 0.8)
    save(fig, IMG / "stage3_max_margin.png")

    fig, ax = figure("4. escape-velocity directions (arrows) at the margin poses")
    for p, m in zip(passages, margins, strict=True):
        if m is None:
            continue
        esc = escape_direction(
            view, m.pose, p.tangent, rng, directions=o.escape_directions, mu=o.mu_nar, sigma=o.sigma_nar
        )
        draw_robot(ax, scene, m.pose, "tab:green", 0.8)
        ax.quiver(*m.pose[:3], *(1.5 * esc.direction), color="tab:red", lw=2)
    save(fig, IMG / "stage4_escape.png")

    fig, ax = figure("5. dual-direction local paths: backward (purple) and forward (orange) of the narrow state")
    for lp in kat.local_paths:
        s = lp.rollout.states
        ax.plot(*s[: lp.narrow_index + 1, :3].T, color="tab:purple")
        ax.plot(*s[lp.narrow_index :, :3].T, color="tab:orange")
        for k in range(0, len(s), 12):
            draw_robot(ax, scene, s[k], "tab:blue", 0.3)
    save(fig, IMG / "stage5_dual_direction.png")

    fig, ax = figure("6. one forward flight through the local paths (polynomial connections), colour = speed")
    p = traj.states[:, :3]
    sc = ax.scatter(*p.T, c=np.linalg.norm(traj.states[:, 7:10], axis=1), cmap="viridis", s=2)
    fig.colorbar(sc, ax=ax, shrink=0.6, label="speed [m/s]")
    save(fig, IMG / "stage6_connection.png")


if __name__ == "__main__":
    main()
