"""Figures of an attributed object map (matplotlib, Agg; the ``viz`` extra).

- :func:`plot_top_down`: the occupancy grid with every object's box and label (Fig. 5.6);
- :func:`plot_oad`: one object's Object Attribute Descriptor as a bar plot (Fig. 4.2);
- :func:`plot_convergence`: OAD values against the number of observations (Fig. 5.9);
- :func:`plot_stairway`: side and top view of a fitted stairway model: box (green), the
  inclined plane through the step edges (blue), the step edges (red) and, when the model's edge
  points are at hand, their support coloured by height (Fig. 3.3);
- :func:`running_oad`: the OAD after each observation, from per-observation probabilities
  (eq. 4.8), which is what Fig. 5.9 plots.

Every function returns a :class:`matplotlib.figure.Figure` (no pyplot state is left behind);
:func:`figure_png` turns one into PNG bytes.

Notes:
    Fig. 5.9 samples the OAD at the refits (every k = 10 observations), because the
    dissertation's OAD was only updated then. Here the OAD is updated at every observation
    (mapping/mapper.py), so :func:`plot_convergence` draws the whole running mean and marks
    the refits.
"""

from __future__ import annotations

import io
import math
from typing import TYPE_CHECKING, Mapping, Optional, Sequence

import numpy as np

from aom_torch.core.errors import AomError, InputError
from aom_torch.viz.occupancy import OccupancyGrid, plane_axes

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from aom_torch.mapping.objects import AttributedObjectMap, ObjectModel

__all__ = ["CLASS_COLOURS", "plot_top_down", "plot_oad", "plot_convergence", "plot_stairway", "running_oad",
           "stair_profile", "figure_png", "new_figure"]

CLASS_COLOURS = {"bottle": "#1f77b4", "chair": "#ff7f0e", "sofa": "#2ca02c", "diningtable": "#8c564b",
                 "tvmonitor": "#9467bd", "stairway": "#d62728"}
"""Colour of each class's boxes and labels."""

_ATTRIBUTE_COLOURS = {"red": "#d62728", "yellow": "#e6c700", "green": "#2ca02c", "cyan": "#17becf",
                      "blue": "#1f3fbf", "magenta": "#c71585", "black": "#222222", "gray": "#8c8c8c",
                      "light": "#d9d9a0", "bright": "#ffb000"}


def new_figure(width: float, height: float) -> "Figure":
    """A figure on the Agg canvas, independent of pyplot (safe in threads and tests)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:  # pragma: no cover
        raise AomError("the pictures need matplotlib: pip install 'aom_torch[viz]'") from None

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def figure_png(fig: "Figure", dpi: int = 100) -> bytes:
    """PNG bytes of a figure."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, facecolor="white")
    return buf.getvalue()


def _box_corners(center: np.ndarray, size: np.ndarray, yaw: float, u: int, v: int) -> np.ndarray:
    """``(4, 2)`` map-plane corners of a (yawed) box, counter-clockwise."""
    half = np.array([size[u], size[v]]) / 2
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([center[u], center[v]])


def grid_image(grid: OccupancyGrid) -> np.ndarray:
    """``(H, W, 3)`` float RGB of the grid: free white, occupied black, unknown grey; row 0 at the bottom."""
    tri = grid.trinary()
    img = np.full(tri.shape + (3,), 0.78)
    img[tri == 0] = 1.0
    img[tri == 100] = 0.0
    return img


def plot_top_down(amap: "AttributedObjectMap", grid: Optional[OccupancyGrid] = None, title: Optional[str] = None,
                  up_axis: str = "z", trajectory: bool = True, width: float = 8.0) -> "Figure":
    """Top view of the map: occupancy grid, object boxes and ``class #id`` labels (Fig. 5.6).

    Args:
        amap: the map; every object with a box is drawn (stairways with their yaw).
        grid: the occupancy grid, or None (boxes on a blank floor).
        title: figure title (default: counts of objects).
        up_axis: the world's up axis (the view looks down it).
        trajectory: draw the camera path of ``grid``.
        width: figure width, inches.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon

    u, v, _, _ = plane_axes(up_axis)
    objs = [(o, o.current_box()) for o in amap.objects]
    objs = [(o, b) for o, b in objs if b is not None]
    corners = [_box_corners(b.center, b.size, b.yaw if up_axis == "z" else 0.0, u, v) for _, b in objs]
    if grid is not None:
        x0, x1, y0, y1 = grid.extent()
    elif corners:
        allc = np.concatenate(corners)
        (x0, y0), (x1, y1) = allc.min(0) - 0.5, allc.max(0) + 0.5
    else:
        x0, x1, y0, y1 = -1.0, 1.0, -1.0, 1.0
    aspect = (y1 - y0) / max(x1 - x0, 1e-6)
    # the legend takes about 1.9 in. on the right, the labels and title about 0.9 in. in height
    fig = new_figure(width, min(max((width - 2.4) * aspect + 0.9, 3.0), 14.0))
    ax = fig.add_subplot()
    if grid is not None:
        ax.imshow(grid_image(grid), origin="lower", extent=grid.extent(), interpolation="nearest")
        if trajectory and len(grid.trajectory):
            ax.plot(grid.trajectory[:, 0], grid.trajectory[:, 1], color="#3b78c2", lw=0.8, ls="--", alpha=0.7)
    seen = []
    for (o, b), c in zip(objs, corners):
        col = CLASS_COLOURS.get(o.class_name, "#333333")
        ax.add_patch(Polygon(c, closed=True, fill=True, facecolor=col, alpha=0.18, edgecolor="none"))
        ax.add_patch(Polygon(c, closed=True, fill=False, edgecolor=col, lw=2.0))
        if o.parametric and up_axis == "z":     # the ascent direction of a stairway
            cx, cy = b.center[u], b.center[v]
            r = 0.35 * b.size[0]
            ax.annotate("", xy=(cx + r * math.cos(b.yaw), cy + r * math.sin(b.yaw)), xytext=(cx, cy),
                        arrowprops=dict(arrowstyle="->", color=col, lw=1.5))
        top = c[np.argmax(c[:, 1])]
        ax.text(top[0], top[1] + 0.05, f"{o.class_name} #{o.id}", color=col, fontsize=9, ha="center", va="bottom",
                fontweight="bold", bbox=dict(boxstyle="round,pad=0.15", facecolor="white", edgecolor=col, alpha=0.85))
        if o.class_name not in seen:
            seen.append(o.class_name)
    handles = [Line2D([], [], color=CLASS_COLOURS.get(c, "#333333"), lw=3, label=c) for c in seen]
    if grid is not None:
        handles += [Line2D([], [], marker="s", ls="", color="k", label="occupied"),
                    Line2D([], [], marker="s", ls="", color="white", markeredgecolor="0.5", label="free"),
                    Line2D([], [], marker="s", ls="", color="0.78", label="unknown")]
        if trajectory and len(grid.trajectory):
            handles.append(Line2D([], [], color="#3b78c2", ls="--", label="camera path"))
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    names = "xyz"
    ax.set_xlabel(f"{names[u]} (m)")
    ax.set_ylabel(f"{names[v]} (m)")
    ax.set_title(title or f"Attributed object map, top view: {len(objs)} objects"
                 + (f", occupancy grid {grid.resolution * 100:.0f} cm" if grid is not None else ""))
    return fig


def plot_oad(names: Sequence[str], values: Sequence[float], title: str = "Object Attribute Descriptor",
             count: Optional[int] = None, width: float = 8.0) -> "Figure":
    """Bar plot of one OAD: one bar per attribute, probability in [0, 1] (Fig. 4.2).

    Colour attributes (appendix A) are drawn in their colour, the others in grey-blue.
    """
    vals = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(vals) != len(names):
        raise InputError(f"plot_oad: {len(names)} names but {len(vals)} values")
    fig = new_figure(width, 3.4)
    ax = fig.add_subplot()
    x = np.arange(len(vals))
    cols = [_ATTRIBUTE_COLOURS.get(n, "#4c72b0") for n in names]
    ax.bar(x, vals, color=cols, edgecolor="#333333", linewidth=0.5)
    ax.set_xticks(x, [n.replace("_", " ") for n in names], rotation=65, ha="right", fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_xlim(-0.6, len(vals) - 0.4)
    ax.set_ylabel("attribute probability")
    ax.axhline(0.5, color="0.6", lw=0.6, ls=":")
    ax.grid(axis="y", color="0.9", lw=0.5)
    ax.set_axisbelow(True)
    ax.set_title(title + (f" ({count} observations)" if count is not None else ""), fontsize=10)
    return fig


def running_oad(probabilities: np.ndarray) -> np.ndarray:
    """``(N, K)`` OAD after each of ``N`` observations ``(N, K)``: the cumulative mean (eq. 4.8).

    >>> running_oad(np.array([[1.0], [0.0], [0.5]])).ravel().tolist()
    [1.0, 0.5, 0.5]
    """
    p = np.asarray(probabilities, dtype=np.float64)
    if p.ndim != 2:
        raise InputError(f"running_oad: expected (N, K) probabilities, got shape {p.shape}")
    return np.cumsum(p, axis=0) / np.arange(1, len(p) + 1)[:, None]


def plot_convergence(names: Sequence[str], oad_history: np.ndarray, title: str = "Attribute convergence",
                     refit_every: Optional[int] = 10, label_top: int = 6, counts: Optional[np.ndarray] = None,
                     width: float = 8.0) -> "Figure":
    """OAD values against the observation count (Fig. 5.9).

    Args:
        names: ``K`` attribute names.
        oad_history: ``(N, K)`` the OAD after each observation (see :func:`running_oad`).
        title: figure title.
        refit_every: mark the OAD at every this many observations (the refits; None: no marks).
        label_top: name the attributes of the highest final values in the legend (the others
            are drawn thin and unnamed, as the dissertation omits names "for clarity").
        counts: ``(N,)`` observation count of each row (default 1..N).
    """
    h = np.asarray(oad_history, dtype=np.float64)
    if h.ndim != 2 or h.shape[1] != len(names) or len(h) == 0:
        raise InputError(f"plot_convergence: expected (N >= 1, {len(names)}) values, got shape {h.shape}")
    n = np.arange(1, len(h) + 1) if counts is None else np.asarray(counts)
    fig = new_figure(width, 3.6)
    ax = fig.add_subplot()
    order = np.argsort(-h[-1], kind="stable")
    top = set(order[:label_top].tolist())
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    for rank, j in enumerate(order):
        col = cmap(rank % 10) if j in top else "0.72"
        kw = dict(lw=1.6, label=names[j].replace("_", " "), zorder=3) if j in top else dict(lw=0.7, zorder=2)
        ax.plot(n, h[:, j], color=col, **kw)
        if refit_every and refit_every > 0:
            idx = np.flatnonzero(n % refit_every == 0)
            ax.plot(n[idx], h[idx, j], ls="", marker="o", ms=3 if j in top else 2, color=col, zorder=kw["zorder"])
    ax.set_ylim(0, 1)
    ax.set_xlim(1, max(int(n[-1]), 2))
    ax.set_xlabel("number of observations")
    ax.set_ylabel("attribute probability (OAD)")
    ax.grid(color="0.92", lw=0.5)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False,
              title=f"top {len(top)} of {len(names)}", title_fontsize=8)
    ax.set_title(title + (f"; dots: refits every {refit_every}" if refit_every else ""), fontsize=10)
    return fig


def stair_profile(params: Mapping[str, float]) -> np.ndarray:
    """``(2 n + 2, 2)`` side-view outline of ``n`` steps: ``(s, z)`` from the first riser's foot,
    ``s`` along the ascent, ``z`` up; the top step ends at ``n * step_depth``.

    >>> stair_profile({"step_height": 0.2, "step_depth": 0.3, "num_steps": 2}).round(2).tolist()
    [[0.0, 0.0], [0.0, 0.2], [0.3, 0.2], [0.3, 0.4], [0.6, 0.4], [0.6, 0.0]]
    """
    try:
        h, d, n = float(params["step_height"]), float(params["step_depth"]), int(params["num_steps"])
    except (KeyError, TypeError, ValueError):
        raise InputError("a stair profile needs step_height, step_depth and num_steps") from None
    if n < 1 or not (h > 0 and d > 0):
        raise InputError(f"a stair profile needs num_steps >= 1 and positive step sizes, got {n}, {h}, {d}")
    pts = [(0.0, 0.0)]
    for i in range(n):
        pts += [(i * d, (i + 1) * h), ((i + 1) * d, (i + 1) * h)]
    pts.append((n * d, 0.0))
    return np.array(pts)


def plot_stairway(obj: "ObjectModel", title: Optional[str] = None, width: float = 10.0) -> "Figure":
    """Side and top view of a fitted stairway model (Fig. 3.3).

    The model is the ground-aligned box yawed to the ascent direction (``box.size`` =
    depth along the ascent, width across it, height), the steps of ``parameters`` from the first
    riser, the plane through the nosings (pitch ``pitch_deg``) and, when the object carries its
    edge points, those points projected into both views and coloured by height.
    """
    from matplotlib.patches import Rectangle

    box = obj.model.box
    p = obj.model.parameters
    if box is None:
        raise InputError(f"stairway #{obj.id} has no box to draw")
    yaw = float(box.yaw)
    r = np.array([math.cos(yaw), math.sin(yaw)])
    t = np.array([-math.sin(yaw), math.cos(yaw)])
    depth, wid, height = (float(v) for v in box.size)
    lo_s, lo_z = -depth / 2, float(box.center[2] - height / 2)
    fig = new_figure(width, 4.2)
    ax_side, ax_top = fig.subplots(1, 2, width_ratios=[1.25, 1])
    pts = np.asarray(obj.model.points, dtype=np.float64).reshape(-1, 3)
    if len(pts):
        rel = pts[:, :2] - box.center[:2]
        ps, pt = rel @ r, rel @ t
        sc = ax_side.scatter(ps, pts[:, 2], c=pts[:, 2], cmap="rainbow", s=4, lw=0, alpha=0.8, zorder=2)
        ax_top.scatter(ps, pt, c=pts[:, 2], cmap="rainbow", s=3, lw=0, alpha=0.8, zorder=2)
        fig.colorbar(sc, ax=ax_top, label="edge point height (m)", shrink=0.8)
    # box (green)
    ax_side.add_patch(Rectangle(
        (lo_s, lo_z), depth, height, fill=False, edgecolor="#2ca02c", lw=2, label="box", zorder=3))
    ax_top.add_patch(Rectangle(
        (-depth / 2, -wid / 2), depth, wid, fill=False, edgecolor="#2ca02c", lw=2, zorder=3))
    complete = all(k in p for k in ("step_height", "step_depth", "num_steps")) and int(p.get("num_steps", 0)) >= 1
    if complete:
        prof = stair_profile(p)
        h, d, n = float(p["step_height"]), float(p["step_depth"]), int(p["num_steps"])
        ax_side.plot(prof[:, 0] + lo_s, prof[:, 1] + lo_z, color="0.35", lw=1.0, label="steps", zorder=3)
        nos_s = lo_s + np.arange(n) * d
        nos_z = lo_z + (np.arange(n) + 1) * h
        ax_side.plot(nos_s, nos_z, ls="", marker="o", color="#d62728", ms=5, label="step edges", zorder=4)
        pitch = math.radians(float(p.get("pitch_deg", math.degrees(math.atan2(h, d)))))
        s_line = np.array([lo_s - 0.05, lo_s + (n - 1) * d + 0.05])
        ax_side.plot(s_line, nos_z[0] + (s_line - nos_s[0]) * math.tan(pitch), color="#1f3fbf", lw=1.5,
                     label=f"plane, pitch {math.degrees(pitch):.1f}°", zorder=4)
        for s_e in nos_s:
            ax_top.plot([s_e, s_e], [-wid / 2, wid / 2], color="#d62728", lw=1.6, zorder=4)
        ax_side.text(0.02, 0.97, f"{n} steps, h = {h * 100:.1f} cm, d = {d * 100:.1f} cm\n"
                     f"width {wid:.2f} m, rise {height:.2f} m, run {depth:.2f} m",
                     transform=ax_side.transAxes, va="top", fontsize=8,
                     bbox=dict(facecolor="white", edgecolor="0.7", alpha=0.9))
    ax_top.annotate("", xy=(depth / 2 - 0.05, 0), xytext=(-depth / 2 + 0.05, 0),
                    arrowprops=dict(arrowstyle="->", color="#1f3fbf", lw=1.5))
    ax_top.text(0, 0.03, "up", color="#1f3fbf", ha="center", va="bottom", fontsize=8)
    ax_side.set_xlabel("along the ascent from the box centre (m)")
    ax_side.set_ylabel("height above the floor (m)")
    ax_side.set_aspect("equal")
    ax_side.set_title("side view")
    ax_side.legend(loc="lower right", fontsize=7)
    ax_side.set_xlim(lo_s - 0.25, -lo_s + 0.25)
    ax_side.set_ylim(min(lo_z, 0.0) - 0.1, lo_z + height + 0.3)
    ax_top.set_xlabel("along the ascent (m)")
    ax_top.set_ylabel("across the flight (m)")
    ax_top.set_aspect("equal")
    ax_top.set_xlim(-depth / 2 - 0.25, depth / 2 + 0.25)
    ax_top.set_ylim(-wid / 2 - 0.25, wid / 2 + 0.25)
    ax_top.set_title(f"top view (yaw {math.degrees(yaw):.1f}°)")
    trav = obj.model.traversable
    fig.suptitle(title or f"stairway #{obj.id}: {obj.number_of_observations} observations"
                 + ("" if trav is None else (", traversable" if trav else ", not traversable")), fontsize=11)
    return fig
