"""An interactive page of a planned flight: one self-contained HTML file (``kat view``).

The page is a plotly figure with plotly.js inlined, so it opens from disk with
no network. Left, the scene in 3D: the obstacle meshes (walls with their
windows cut out and outlined in red), the path coloured by speed, start, goal
and the window passages, and the robot's collision body at the current time.
Right, the rotor thrusts, the speed and the tilt over time with the window
passages marked and a time cursor. A slider and play/pause buttons move the
robot and the cursors together (plotly animation frames at CSV rows spread
evenly in time, plus the rows of the window passages); clicking a point in a
time plot jumps there, and ``page.html#t=27.5`` opens at the frame nearest
27.5 s.

Page state for tests and scripts: after every redraw the page writes what the
robot trace actually holds into ``<div id="kat-state">``: ``data-t`` (time of
the shown frame [s]), ``data-x``/``data-y``/``data-z`` (the body origin of that
frame [m]), ``data-mean`` (mean of the drawn robot vertices, "x,y,z"),
``data-frame`` (frame index), ``data-frames`` (frame count), ``data-traces``
(JSON list of ``[type, name]`` of every trace) and ``data-gl`` (1 when the 3D
scene has a WebGL canvas).

Executed trials (``kat view traj.json --trials DIR``, ``DIR`` written by
``kat fly --out``): the executed paths of ``DIR/paths.npz`` drawn over the
plan in 3D, one trace for the trials that passed (green) and one for those
that touched an obstacle (red, each ending in a cross at its last recorded
position), hover naming the trial and where it failed (:func:`load_trials`).
"""

from __future__ import annotations

import dataclasses
import html
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import plotly.graph_objects as go
import trimesh
from plotly.subplots import make_subplots

from ..dynamics.model import QUATERNION, VELOCITY
from ..dynamics.rotations import quat_to_matrix, tilt_angle
from ..errors import KATError
from ..files import write_atomic
from ..io.trajectory import Plan, read_object, read_plan
from ..world.scene import Scene, WallObstacle

__all__ = [
    "ExecutedTrials",
    "build_figure",
    "frame_rows",
    "load_trials",
    "nearest_rows",
    "page_html",
    "write_view",
]

MAX_FRAMES = 300
"""Most animation frames on a page (window passages come on top)."""
FRAME_VERTEX_BUDGET = 40_000
"""Most robot vertices over all frames; a detailed robot mesh gets fewer frames."""
MAX_PATH_POINTS = 2000
"""Most points of the speed-coloured 3D path."""
MAX_PLOT_POINTS = 4000
"""Most points per curve of the time plots."""

_ROBOT_NAME = "robot"
_FIGURE_DIV = "kat-plot"


@dataclasses.dataclass(frozen=True)
class ExecutedTrials:
    """Executed flights of a plan as ``kat fly --out`` wrote them.

    Attributes
    ----------
    folder : Path
        The ``kat fly`` output folder.
    disturbance : str
        The disturbance model's name.
    trials : (k,) int
        Trial numbers.
    passed : (k,) bool
        No contact over the whole flight.
    failed_at : list of str
        ``""`` or where each trial first touched (``window i``, ``obstacle j``).
    paths : list of (n_i, 3) float
        Executed positions of each trial, about every 20 ms [m].
    """

    folder: Path
    disturbance: str
    trials: np.ndarray
    passed: np.ndarray
    failed_at: list[str]
    paths: list[np.ndarray]


def load_trials(folder: str | Path, plan: Plan) -> ExecutedTrials:
    """Read ``fly.json`` and ``paths.npz`` of a ``kat fly`` output folder, for ``plan``.

    Raises
    ------
    KATError
        A missing or malformed file, or trials flown in another scene than the plan's.
    """
    folder = Path(folder)
    json_path, npz_path = folder / "fly.json", folder / "paths.npz"
    doc = read_object(json_path, "as written by kat fly --out")
    records = doc.get("trials")
    if not isinstance(records, list) or not records:
        raise KATError(f"{json_path}: trials: expected a non-empty list (is this a fly.json written by kat fly?)")
    if doc.get("scene") != plan.scene.name:
        raise KATError(
            f"{json_path}: scene: the trials were flown in {doc.get('scene')!r}, the plan is in {plan.scene.name!r}"
        )
    trials, passed, failed_at = [], [], []
    for n, rec in enumerate(records):
        ok = isinstance(rec, dict) and isinstance(rec.get("trial"), int) and isinstance(rec.get("passed"), bool)
        if not ok or not isinstance(rec.get("failed_at"), str):
            raise KATError(f"{json_path}: trials[{n}]: expected trial (int), passed (bool) and failed_at (text)")
        trials.append(rec["trial"])
        passed.append(rec["passed"])
        failed_at.append(rec["failed_at"])
    try:
        with np.load(npz_path) as npz:
            arrays = {name: np.asarray(npz[name], dtype=float) for name in npz.files}
    except OSError as exc:
        raise KATError(f"{npz_path}: cannot read: {exc.strerror or exc}") from None
    except (ValueError, EOFError) as exc:
        raise KATError(f"{npz_path}: not a paths.npz written by kat fly: {exc}") from None
    paths = []
    for t in trials:
        path = arrays.get(f"trial{t}")
        if path is None or path.ndim != 2 or path.shape[1] != 3 or not np.isfinite(path).all():
            raise KATError(f"{npz_path}: trial{t}: expected a finite (n, 3) array of executed positions")
        paths.append(path)
    name = doc.get("disturbance_name")
    return ExecutedTrials(
        folder, name if isinstance(name, str) else "?", np.array(trials), np.array(passed), failed_at, paths
    )


def frame_rows(times: np.ndarray, passages: np.ndarray, n_frames: int) -> np.ndarray:
    """CSV rows shown as animation frames.

    Parameters
    ----------
    times : (n,) float
        Increasing row times [s].
    passages : (m,) float
        Window passage times [s]; their nearest rows are always included.
    n_frames : int
        Rows spread evenly in time (at least 2).

    Returns
    -------
    (k,) int
        Sorted unique row indices, ``k <= n_frames + m``, first and last row included.
    """
    wanted = np.concatenate([np.linspace(times[0], times[-1], max(2, n_frames)), passages])
    return np.unique(nearest_rows(times, wanted))


def nearest_rows(times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(m,) int: for each of ``values`` [s], the index of the nearest of the increasing ``times`` (n >= 2)."""
    right = np.clip(np.searchsorted(times, values), 1, len(times) - 1)
    return np.where(values - times[right - 1] < times[right] - values, right - 1, right)


def _stride(n: int, most: int) -> np.ndarray:
    """About ``most`` evenly spread indices of ``range(n)``, first and last included."""
    return np.unique(np.round(np.linspace(0, n - 1, min(n, most))).astype(int))


def _robot_vertices(body: trimesh.Trimesh, state: np.ndarray) -> dict[str, list[float]]:
    """World vertices of the body mesh at ``state`` (position and quaternion) as plotly's ``x, y, z`` lists.

    Plain lists (not numpy arrays, which plotly sends base64-encoded) so that
    the page script reads the drawn vertices directly from the trace.
    """
    v = np.round(body.vertices @ quat_to_matrix(state[QUATERNION]).T + state[:3], 4)
    return {"x": v[:, 0].tolist(), "y": v[:, 1].tolist(), "z": v[:, 2].tolist()}


def _window_outlines(scene: Scene) -> np.ndarray:
    """(p, 3) float: both faces' rectangles of every wall's window, NaN rows between them."""
    points = []
    for wall in (ob for ob in scene.obstacles if isinstance(ob, WallObstacle)):
        w = wall.window
        for side in (-0.5, 0.5):
            c = w.center + side * w.thickness * w.normal
            for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1)):
                points.append(c + sa * w.width / 2 * w.long_axis + sb * w.height / 2 * w.short_axis)
            points.append(np.full(3, np.nan))
    return np.array(points).reshape(-1, 3)


_OVERVIEW = {
    "eye": {"x": -0.5, "y": -1.6, "z": 0.7},
    "center": {"x": 0, "y": 0, "z": 0},
    "up": {"x": 0, "y": 0, "z": 1},
}
"""The 3D camera on load: the whole scene from the start's side, a little from above."""


def _camera_buttons(scene: Scene) -> list[dict[str, Any]]:
    """Buttons setting the 3D camera: the overview, and a close look at each wall's window from its front."""
    lo, hi = scene.bounds_low, scene.bounds_high
    scale = 2.0 / (hi - lo).max()  # plotly's camera coordinates: the scene box centred, longest side 2

    def at(p: np.ndarray) -> dict[str, float]:
        return dict(zip("xyz", ((p - (lo + hi) / 2) * scale).tolist(), strict=True))

    buttons = [{"label": "overview", "method": "relayout", "args": [{"scene.camera": _OVERVIEW}]}]
    walls = [ob for ob in scene.obstacles if isinstance(ob, WallObstacle)]
    for i, wall in enumerate(walls, start=1):
        w = wall.window
        toward_start = np.sign(np.dot(scene.start.position - w.center, w.normal)) or -1.0
        eye = w.center + 3.0 * toward_start * w.normal - 1.6 * wall.u_axis + 1.0 * wall.v_axis
        camera = {"center": at(w.center), "eye": at(eye), "up": {"x": 0, "y": 0, "z": 1}}
        buttons.append({"label": f"close-up {i}", "method": "relayout", "args": [{"scene.camera": camera}]})
    return buttons


def _executed_traces(executed: ExecutedTrials) -> list[go.Scatter3d]:
    """The passed and the failed trials' paths (each one trace, paths NaN-separated) and the failed ones' ends."""
    traces = []
    for ok, name, color in ((True, "executed: passed", "#2ca02c"), (False, "executed: touched", "#d62728")):
        points: list[np.ndarray] = []
        text: list[str] = []
        for t, passed, where, path in zip(
            executed.trials, executed.passed, executed.failed_at, executed.paths, strict=True
        ):
            if bool(passed) != ok:
                continue
            label = f"trial {t}: " + ("passed" if ok else f"failed at {where}")
            points += [path, np.full((1, 3), np.nan)]
            text += [label] * (len(path) + 1)
        if not points:
            continue
        xyz = np.round(np.concatenate(points), 4)
        traces.append(
            go.Scatter3d(
                x=xyz[:, 0],
                y=xyz[:, 1],
                z=xyz[:, 2],
                mode="lines",
                name=name,
                line={"color": color, "width": 2},
                opacity=0.6,
                text=text,
                hoverinfo="text",
            )
        )
    ends = [p[-1] for p, ok in zip(executed.paths, executed.passed, strict=True) if not ok and len(p)]
    if ends:
        e = np.round(np.array(ends), 4)
        traces.append(
            go.Scatter3d(
                x=e[:, 0],
                y=e[:, 1],
                z=e[:, 2],
                mode="markers",
                name="executed: contact",
                marker={"size": 4, "color": "#d62728", "symbol": "x"},
                hoverinfo="skip",
            )
        )
    return traces


@dataclasses.dataclass(frozen=True)
class _Series:
    """What the figure shows of a plan, row by row, and which rows it animates.

    Attributes
    ----------
    times : (n,) float
        Row times [s].
    speed : (n,) float
        [m/s]
    tilt : (n,) float
        Angle of the thrust axis from upright [deg].
    rows : (k,) int
        The animation frames' rows (:func:`frame_rows`).
    pass_rows : (m,) int
        The rows nearest to the window passages.
    """

    times: np.ndarray
    speed: np.ndarray
    tilt: np.ndarray
    rows: np.ndarray
    pass_rows: np.ndarray


def _series(plan: Plan, body: trimesh.Trimesh) -> _Series:
    """The rows of ``plan`` the figure shows; fewer frames for a robot mesh of many vertices."""
    states, times = plan.trajectory.states, plan.trajectory.times
    n_frames = min(MAX_FRAMES, max(2, FRAME_VERTEX_BUDGET // len(body.vertices)))
    return _Series(
        times=times,
        speed=np.linalg.norm(states[:, VELOCITY], axis=1),
        tilt=np.degrees([tilt_angle(q) for q in states[:, QUATERNION]]),
        rows=frame_rows(times, plan.passage_times, n_frames),
        pass_rows=nearest_rows(times, plan.passage_times),
    )


def _scene_traces(plan: Plan, s: _Series) -> list[go.Mesh3d | go.Scatter3d]:
    """The 3D traces that stay put: obstacles, window outlines, path, start and goal."""
    scene, states = plan.scene, plan.trajectory.states
    traces: list[go.Mesh3d | go.Scatter3d] = []
    mesh = scene.mesh()
    if len(mesh.faces):
        v, f = mesh.vertices, mesh.faces
        traces.append(
            go.Mesh3d(
                x=v[:, 0],
                y=v[:, 1],
                z=v[:, 2],
                i=f[:, 0],
                j=f[:, 1],
                k=f[:, 2],
                name="obstacles",
                color="#9aa0a6",
                opacity=0.45,
                flatshading=True,
                hoverinfo="skip",
            )
        )
    outline = _window_outlines(scene)
    if len(outline):
        traces.append(
            go.Scatter3d(
                x=outline[:, 0],
                y=outline[:, 1],
                z=outline[:, 2],
                mode="lines",
                name="windows",
                line={"color": "#d62728", "width": 6},
                hoverinfo="skip",
            )
        )
    k = _stride(len(s.times), MAX_PATH_POINTS)
    traces.append(
        go.Scatter3d(
            x=states[k, 0],
            y=states[k, 1],
            z=states[k, 2],
            mode="lines",
            name="path",
            showlegend=False,
            line={
                "color": np.round(s.speed[k], 3).tolist(),
                "colorscale": "Viridis",
                "width": 5,
                "colorbar": {"title": {"text": "speed<br>[m/s]"}, "x": 0.53, "len": 0.5, "thickness": 14},
            },
            customdata=np.column_stack([s.times[k], s.speed[k]]),
            hovertemplate="t %{customdata[0]:.2f} s<br>speed %{customdata[1]:.2f} m/s<extra></extra>",
        )
    )
    ends = np.array([scene.start.position, scene.goal.position])
    traces.append(
        go.Scatter3d(
            x=ends[:, 0],
            y=ends[:, 1],
            z=ends[:, 2],
            mode="markers+text",
            name="start, goal",
            text=["start", "goal"],
            marker={"size": 4, "color": "black"},
            hoverinfo="text",
        )
    )
    return traces


def _passage_traces(plan: Plan, s: _Series) -> list[go.Scatter3d]:
    """The window passages' markers (none without passages), hover naming time, speed and escape speed."""
    if not len(s.pass_rows):
        return []
    states = plan.trajectory.states
    escapes = plan.details.get("escape_speeds")
    labels = [f"window {i + 1}: t {s.times[r]:.2f} s, speed {s.speed[r]:.2f} m/s" for i, r in enumerate(s.pass_rows)]
    if isinstance(escapes, list) and len(escapes) == len(labels):
        labels = [f"{text} (escape speed {v} m/s)" for text, v in zip(labels, escapes, strict=True)]
    marker = {"size": 5, "color": "#d62728", "symbol": "diamond"}
    return [
        go.Scatter3d(
            x=states[s.pass_rows, 0],
            y=states[s.pass_rows, 1],
            z=states[s.pass_rows, 2],
            mode="markers",
            name="window passages",
            text=labels,
            hoverinfo="text",
            marker=marker,
        )
    ]


def _robot_frame(body: trimesh.Trimesh, state: np.ndarray, t: float, frame: int) -> go.Mesh3d:
    """The robot's vertices at ``state`` and the ``meta`` the page reads: time ``t`` [s], position [m], ``frame``."""
    return go.Mesh3d(**_robot_vertices(body, state), meta=[t, *map(float, state[:3]), frame])


def _robot_trace(body: trimesh.Trimesh, state: np.ndarray, t: float) -> go.Mesh3d:
    """The robot trace as first drawn (frame 0): its vertices, faces and look."""
    return _robot_frame(body, state, t, 0).update(
        i=body.faces[:, 0],
        j=body.faces[:, 1],
        k=body.faces[:, 2],
        name=_ROBOT_NAME,
        color="#1f77b4",
        flatshading=True,
        hoverinfo="name",
    )


def _time_traces(plan: Plan, s: _Series) -> list[tuple[go.Scatter, int]]:
    """The time plots' curves, each with its subplot row: four thrusts (row 1), speed (2), tilt (3)."""
    traj = plan.trajectory
    k = _stride(len(traj.durations), MAX_PLOT_POINTS)
    traces = [
        (
            go.Scatter(
                x=s.times[k],
                y=traj.controls[k, i],
                name=f"f{i + 1}",
                mode="lines",
                legend="legend2",
                line={"width": 1, "shape": "hv"},
            ),
            1,
        )
        for i in range(4)
    ]
    k = _stride(len(s.times), MAX_PLOT_POINTS)
    plain = {"mode": "lines", "showlegend": False}
    traces.append((go.Scatter(x=s.times[k], y=s.speed[k], name="speed", line={"color": "#2ca02c"}, **plain), 2))
    traces.append((go.Scatter(x=s.times[k], y=s.tilt[k], name="tilt", line={"color": "#9467bd"}, **plain), 3))
    return traces


def _time_spans(plan: Plan, s: _Series) -> list[tuple[float, float]]:
    """The y ranges of the three time plots: thrust [N], speed [m/s], tilt [deg]."""
    model = plan.scene.model
    return [
        (model.min_thrust - 0.3, model.max_thrust + 0.3),
        (0.0, 1.1 * max(float(s.speed.max()), 0.1)),
        (0.0, max(95.0, float(s.tilt.max()) + 5.0)),
    ]


def _add_time_axes(fig: go.Figure, plan: Plan, s: _Series) -> list[int]:
    """Add a time cursor to each time plot, set their ranges and titles, mark the passages; the cursors' indices."""
    t0 = float(s.times[s.rows[0]])
    cursor_indices = []
    for row, (lo, hi) in enumerate(_time_spans(plan, s), start=1):
        cursor_indices.append(len(fig.data))
        fig.add_trace(
            go.Scatter(
                x=[t0, t0],
                y=[lo, hi],
                mode="lines",
                name="now",
                showlegend=False,
                line={"color": "black", "width": 1.5},
                hoverinfo="skip",
            ),
            row,
            2,
        )
        fig.update_yaxes(range=[lo, hi], row=row, col=2)
        for t in plan.passage_times:
            fig.add_vline(x=float(t), line={"color": "#d62728", "dash": "dash", "width": 1}, row=row, col=2)
    fig.update_yaxes(title_text="thrust [N]", row=1, col=2)
    fig.update_yaxes(title_text="speed [m/s]", row=2, col=2)
    fig.update_yaxes(title_text="tilt [deg]", row=3, col=2)
    fig.update_xaxes(title_text="t [s]", range=[float(s.times[0]), float(s.times[-1])], row=3, col=2)
    return cursor_indices


def _frames(
    plan: Plan, body: trimesh.Trimesh, s: _Series, robot_index: int, cursor_indices: list[int]
) -> list[go.Frame]:
    """One animation frame per row of ``s.rows``: the robot moved there, the time cursors at its time."""
    states = plan.trajectory.states
    frames = []
    for n, r in enumerate(s.rows):
        t = float(s.times[r])
        data = [_robot_frame(body, states[r], t, n)]
        data += [go.Scatter(x=[t, t]) for _ in cursor_indices]
        frames.append(go.Frame(name=str(n), data=data, traces=[robot_index, *cursor_indices]))
    return frames


_JUMP = {"mode": "immediate", "frame": {"duration": 0, "redraw": True}, "transition": {"duration": 0}}
"""Animation arguments that show a frame at once."""


def _play_buttons(s: _Series) -> list[dict[str, Any]]:
    """Play at 1x and 4x the flight's time, pause, and a jump to each window passage."""
    real_time_ms = 1000.0 * float(s.times[-1] - s.times[0]) / max(1, len(s.rows) - 1)
    buttons: list[dict[str, Any]] = [
        {
            "label": f"▶ {speed_up}×",
            "method": "animate",
            "args": [
                None,
                {
                    "mode": "immediate",
                    "fromcurrent": True,
                    "transition": {"duration": 0},
                    "frame": {"duration": max(30.0, real_time_ms / speed_up), "redraw": True},
                },
            ],
        }
        for speed_up in (1, 4)
    ]
    buttons.append({"label": "❚❚", "method": "animate", "args": [[None], _JUMP]})
    buttons += [
        {"label": f"window {i + 1}", "method": "animate", "args": [[str(int(np.searchsorted(s.rows, r)))], _JUMP]}
        for i, r in enumerate(s.pass_rows)
    ]
    return buttons


def _controls(scene: Scene, s: _Series) -> dict[str, Any]:
    """The layout's ``updatemenus`` (play buttons, camera buttons) and ``sliders`` (the time slider)."""
    return {
        "updatemenus": [
            {
                "type": "buttons",
                "direction": "left",
                "buttons": _play_buttons(s),
                "showactive": False,
                "x": 0.0,
                "y": 0.0,
                "xanchor": "left",
                "yanchor": "top",
                "pad": {"t": 8},
            },
            {
                "type": "buttons",
                "direction": "left",
                "buttons": _camera_buttons(scene),
                "showactive": False,
                "x": 0.56,
                "y": 1.0,
                "xanchor": "right",
                "yanchor": "bottom",
            },
        ],
        "sliders": [
            {
                "active": 0,
                "x": 0.0,
                "len": 0.58,
                "y": -0.02,
                "yanchor": "top",
                "pad": {"t": 40},
                "currentvalue": {"prefix": "t = ", "suffix": " s"},
                "steps": [
                    {"label": f"{s.times[r]:.2f}", "method": "animate", "args": [[str(n)], _JUMP]}
                    for n, r in enumerate(s.rows)
                ],
            }
        ],
    }


def _layout(scene: Scene) -> dict[str, Any]:
    """The page's size, margins, legends and the 3D scene's axes (the scene's bounds, true to scale) and camera."""
    low, high = scene.bounds_low, scene.bounds_high
    extent = np.asarray(high - low)
    return {
        "height": 760,
        "margin": {"l": 10, "r": 10, "t": 30, "b": 10},
        "legend": {"x": 0.0, "y": 1.0, "bgcolor": "rgba(255,255,255,0.7)"},
        "legend2": {"orientation": "h", "x": 1.0, "xanchor": "right", "y": 1.0, "yanchor": "bottom"},
        "scene": {
            "xaxis": {"range": [low[0], high[0]], "title": {"text": "x [m]"}},
            "yaxis": {"range": [low[1], high[1]], "title": {"text": "y [m]"}},
            "zaxis": {"range": [low[2], high[2]], "title": {"text": "z [m]"}},
            "aspectmode": "manual",
            "aspectratio": dict(zip("xyz", (extent / extent.max() * 2.0).tolist(), strict=True)),
            "camera": _OVERVIEW,
        },
    }


def build_figure(plan: Plan, executed: ExecutedTrials | None = None) -> go.Figure:
    """The page's figure: the 3D scene and the time plots, with one animation frame per :func:`frame_rows` row.

    Trace order: obstacles, window outlines, path, start and goal, window
    passages, the executed trials if given (passed, touched, contact
    points; see :func:`load_trials`), robot (the only trace frames change in
    3D), four thrusts, speed, tilt, three time cursors.
    """
    body = plan.scene.robot.mesh()
    s = _series(plan, body)
    fig = make_subplots(
        rows=3,
        cols=2,
        column_widths=[0.6, 0.4],
        specs=[[{"type": "scene", "rowspan": 3}, {"type": "xy"}], [None, {"type": "xy"}], [None, {"type": "xy"}]],
        shared_xaxes=True,
        vertical_spacing=0.06,
        horizontal_spacing=0.07,
    )
    fixed = _scene_traces(plan, s) + _passage_traces(plan, s)
    for trace in fixed + (_executed_traces(executed) if executed is not None else []):
        fig.add_trace(trace, 1, 1)
    robot_index = len(fig.data)
    first = int(s.rows[0])
    fig.add_trace(_robot_trace(body, plan.trajectory.states[first], float(s.times[first])), 1, 1)
    for curve, row in _time_traces(plan, s):
        fig.add_trace(curve, row, 2)
    cursor_indices = _add_time_axes(fig, plan, s)
    fig.frames = _frames(plan, body, s, robot_index, cursor_indices)
    fig.update_layout(**_layout(plan.scene), **_controls(plan.scene, s))
    return fig


_STATE_SCRIPT = """
var gd = document.getElementById('{plot_id}');
var state = document.getElementById('kat-state');
var robot = gd.data.findIndex(function (d) { return d.name === %(robot)s; });
var times = %(times)s;
var initialHash = location.hash;
var jump = {mode: 'immediate', frame: {duration: 0, redraw: true}, transition: {duration: 0}};
function nearest(t) {
  var best = 0;
  for (var i = 1; i < times.length; i++) if (Math.abs(times[i] - t) < Math.abs(times[best] - t)) best = i;
  return best;
}
function show(t) { Plotly.animate(gd, [String(nearest(t))], jump); }
function write() {
  var tr = gd.data[robot], m = tr.meta, sum = [0, 0, 0], n = tr.x.length;
  for (var i = 0; i < n; i++) { sum[0] += tr.x[i]; sum[1] += tr.y[i]; sum[2] += tr.z[i]; }
  state.dataset.t = m[0]; state.dataset.x = m[1]; state.dataset.y = m[2]; state.dataset.z = m[3];
  state.dataset.frame = m[4];
  state.dataset.frames = times.length;
  state.dataset.mean = sum.map(function (s) { return s / n; }).join(',');
  state.dataset.traces = JSON.stringify(gd.data.map(function (d) { return [d.type, d.name]; }));
  state.dataset.gl = gd.querySelector('.gl-container canvas') ? '1' : '0';
  state.textContent = 't = ' + m[0].toFixed(2) + ' s, robot at (' +
    [m[1], m[2], m[3]].map(function (v) { return v.toFixed(2); }).join(', ') + ') m';
  history.replaceState(null, '', '#t=' + m[0].toFixed(3));
}
function fromHash(hash) {
  var match = /t=([-+0-9.eE]+)/.exec(hash);
  if (match) show(parseFloat(match[1]));
}
gd.on('plotly_afterplot', write);
gd.on('plotly_animated', write);
gd.on('plotly_click', function (ev) {
  var p = ev.points[0];
  if (p && p.xaxis) show(p.x);
});
window.addEventListener('hashchange', function () { fromHash(location.hash); });
write();
fromHash(initialHash);
"""

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>%(title)s</title>
<style>
body { font-family: sans-serif; margin: 0.5em 1em; }
h1 { font-size: 1.2em; margin: 0.2em 0; }
p { margin: 0.2em 0; font-size: 0.9em; color: #333; }
#kat-state { font-family: monospace; font-size: 0.9em; }
</style>
</head>
<body>
<h1>%(title)s</h1>
<p>%(summary)s</p>
<p>Drag to turn the scene; the slider and the buttons below it move the robot and the black time cursors;
click a point of a time plot to jump there; the address <code>#t=SECONDS</code> opens at that time.
Red: the windows and their passages.</p>
<div id="kat-state"></div>
%(figure)s
</body>
</html>
"""


def page_html(plan: Plan, executed: ExecutedTrials | None = None) -> str:
    """The whole self-contained HTML page of ``plan`` (plotly.js inlined), with its executed trials if given."""
    fig = build_figure(plan, executed)
    times = [float(f.data[0].meta[0]) for f in fig.frames]
    script = _STATE_SCRIPT % {"robot": json.dumps(_ROBOT_NAME), "times": json.dumps(times)}
    figure = fig.to_html(
        full_html=False,
        include_plotlyjs=True,
        div_id=_FIGURE_DIV,
        auto_play=False,
        post_script=script,
        config={"responsive": True, "displaylogo": False},
    )
    traj = plan.trajectory
    speed = np.linalg.norm(traj.states[:, VELOCITY], axis=1)
    tilt = max(math.degrees(tilt_angle(q)) for q in traj.states[:, QUATERNION])
    parts = [
        f"duration {traj.times[-1]:.2f} s",
        f"max speed {speed.max():.2f} m/s",
        f"max tilt {tilt:.1f} deg",
        f"{traj.states.shape[0]} states, {len(times)} frames",
    ]
    parts += [f"window {i + 1} at t {t:.2f} s" for i, t in enumerate(plan.passage_times)]
    if executed is not None:
        ok = int(executed.passed.sum())
        parts.append(f"executed ({executed.disturbance}): {ok} of {len(executed.trials)} trials passed")
    title = f"KAT flight: {plan.scene.name}, seed {'?' if plan.seed is None else plan.seed}"
    return _PAGE % {"title": html.escape(title), "summary": html.escape("; ".join(parts)), "figure": figure}


def write_view(
    json_path: str | Path,
    html_path: str | Path | None = None,
    scene_path: str | Path | None = None,
    trials: str | Path | None = None,
) -> Path:
    """Write the page of the flight in ``json_path``; return its path.

    Parameters
    ----------
    json_path : str or Path
        A JSON written by ``kat plan --out``, with its CSV beside it.
    html_path : str or Path, optional
        Default: ``json_path`` with the suffix ``.html``. Written atomically.
    scene_path : str or Path, optional
        See :func:`kat_ompl.io.trajectory.read_plan`.
    trials : str or Path, optional
        A ``kat fly --out`` folder: its executed trials are drawn over the plan.

    Raises
    ------
    KATError
        Bad input (see :func:`kat_ompl.io.trajectory.read_plan` and :func:`load_trials`) or a missing output folder.
    """
    json_path = Path(json_path)
    out = Path(html_path) if html_path is not None else json_path.with_suffix(".html")
    if not out.parent.resolve().is_dir():
        raise KATError(f"{out}: the folder {out.parent} does not exist")
    plan = read_plan(json_path, scene_path)
    executed = load_trials(trials, plan) if trials is not None else None
    write_atomic(out, page_html(plan, executed))
    return out
