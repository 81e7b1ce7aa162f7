"""``aom report``: one self-contained HTML page of a mapping run.

Contents: a summary, the objects table, the top-down map on the occupancy grid (Fig. 5.6)
beside a camera view with the detections of its objects, and per object a crop of its best
view, its OAD bar plot (Fig. 4.2) and its attribute convergence (Fig. 5.9); per stairway the
side and top views of its model (Fig. 3.3) and its parameters. Images are PNG data URIs and the
style sheet is inline: the page loads nothing from anywhere.

Stages of :func:`write_report`:
    1. the map: ``DIR/map.db`` (:meth:`MapStore.load_map`, modeled objects with their points)
       and its observation histories; ``DIR/config.yaml`` for the up axis, the floor, the
       modelling period, the depth scale and the attribute model;
    2. the sequence (``--seq``, else ``DIR/run.json``'s ``"sequence"``, else ``DIR/sequence``,
       where ``aom demo`` writes it) with its poses (``groundtruth.txt``, or the odometry
       ``trajectory`` of ``run.json``): the occupancy grid (:mod:`aom_torch.viz.occupancy`, also
       written as ``occupancy.pgm`` + ``occupancy.yaml`` beside the page), the best-view crops
       and the camera view. Without a sequence the page has the rest and says what is missing;
    3. convergence: the store keeps the OAD of the last refit only, not one per observation;
       the per-observation probabilities are recomputed by the attribute model on each stored
       observation box of its frame (the scorer of the pipeline uses the full box, not the
       mask, so this repeats what the mapping run computed) and folded into the running mean
       (eq. 4.8). The page states how far the last running mean is from the stored OAD: the
       check that the reconstruction is the map's history.

Notes:
    The best view of an object is the observation with the largest ``score * sqrt(box area)``
    among those whose box does not touch the image border (a cut-off view shows less of the
    object), else among all.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, Sequence

import numpy as np

from aom_torch.core.errors import InputError, PathLike

if TYPE_CHECKING:  # pragma: no cover
    from aom_torch.mapping.objects import ObjectModel

log = logging.getLogger(__name__)

__all__ = ["find_sequence", "write_report", "best_view", "ReportResult"]


@dataclass
class ReportResult:
    """What :func:`write_report` wrote and what it had to leave out."""

    html: Path
    objects: int
    occupancy: Optional[tuple[Path, Path]] = None
    warnings: list[str] = field(default_factory=list)
    oad_check: dict[int, float] = field(default_factory=dict)
    """Per object: largest difference between the reconstructed final OAD and the stored one."""
    convergence: dict[int, np.ndarray] = field(default_factory=dict)
    """Per object: ``(N, K)`` the reconstructed OAD after each of its observations."""


def find_sequence(map_dir: PathLike, seq: Optional[PathLike] = None) -> Optional[Path]:
    """The sequence folder of a map: ``seq``, else ``DIR/run.json``'s ``sequence`` (relative to
    DIR if not absolute), else ``DIR/sequence``; None when there is none.

    An explicit ``seq`` or a ``run.json`` naming a missing folder is an :class:`InputError`.
    """
    d = Path(map_dir)
    if seq is not None:
        p = Path(seq)
        if not (p / "rgb.txt").is_file():
            raise InputError("not a sequence folder (no rgb.txt)", p)
        return p
    run = d / "run.json"
    if run.is_file():
        try:
            data = json.loads(run.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"run.json is not valid JSON ({exc})", run) from None
        s = data.get("sequence") if isinstance(data, dict) else None
        if s:
            p = Path(s) if os.path.isabs(str(s)) else d / str(s)
            if not (p / "rgb.txt").is_file():
                raise InputError(f"the sequence it names is not a sequence folder: {p} (pass --seq)", run)
            return p
    if (d / "sequence" / "rgb.txt").is_file():
        return d / "sequence"
    return None


def _run_trajectory(map_dir: Path) -> Optional[Path]:
    """The poses a run used when they were not the sequence's (``run.json`` ``"trajectory"``: odometry)."""
    run = map_dir / "run.json"
    if not run.is_file():
        return None
    try:
        data = json.loads(run.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None                            # find_sequence has said so
    t = data.get("trajectory") if isinstance(data, dict) else None
    if not t:
        return None
    p = Path(t) if os.path.isabs(str(t)) else map_dir / str(t)
    return p if p.is_file() else None


def best_view(history: Sequence[dict[str, Any]], width: int, height: int) -> Optional[dict[str, Any]]:
    """The observation of ``history`` to show (see the module Notes), or None if none has a box.

    >>> h = [{"box2d": (0, 0, 50, 50), "score": 1.0}, {"box2d": (10, 10, 40, 40), "score": 0.9}]
    >>> best_view(h, 100, 100)["box2d"]
    (10, 10, 40, 40)
    """
    best, key = None, None
    for rec in history:
        b = rec.get("box2d")
        if b is None or any(v is None for v in b):
            continue
        x0, y0, x1, y1 = b
        area = max(x1 - x0, 0) * max(y1 - y0, 0)
        if area <= 0:
            continue
        inside = x0 > 0 and y0 > 0 and x1 < width and y1 < height
        k = (inside, float(rec.get("score") or 1.0) * math.sqrt(area))
        if key is None or k > key:
            best, key = rec, k
    return best


# ---------------------------------------------------------------------- images

def _png_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _encode_rgb(rgb: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover
        raise InputError("could not encode a PNG")
    return buf.tobytes()


def _hex_rgb(colour: str) -> tuple[int, int, int]:
    c = colour.lstrip("#")
    r, g, b = int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)
    return (r, g, b)


def crop_view(rgb: np.ndarray, box: Sequence[int], colour: str = "#ff7f0e", margin: float = 0.15,
              max_side: int = 260) -> np.ndarray:
    """``(h, w, 3)`` uint8 crop of ``rgb`` ``(H, W, 3)`` around ``box`` with the box drawn on it."""
    import cv2

    h, w = rgb.shape[:2]
    x0, y0, x1, y1 = (int(v) for v in box)
    mx, my = int(margin * (x1 - x0)) + 4, int(margin * (y1 - y0)) + 4
    cx0, cy0, cx1, cy1 = max(x0 - mx, 0), max(y0 - my, 0), min(x1 + mx, w), min(y1 + my, h)
    crop = np.ascontiguousarray(rgb[cy0:cy1, cx0:cx1]).copy()
    scale = min(1.0 * max_side / max(crop.shape[:2]), 8.0)   # small objects (bottles) are enlarged
    if abs(scale - 1.0) > 1e-3:
        crop = cv2.resize(crop, (max(1, round(crop.shape[1] * scale)), max(1, round(crop.shape[0] * scale))),
                          interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    p0 = (round((x0 - cx0) * scale), round((y0 - cy0) * scale))
    p1 = (round((x1 - cx0) * scale) - 1, round((y1 - cy0) * scale) - 1)
    cv2.rectangle(crop, p0, p1, _hex_rgb(colour), 2)
    return crop


def camera_view(rgb: np.ndarray, boxes: Sequence[tuple[Sequence[int], str, str]], max_side: int = 640) -> np.ndarray:
    """The frame with ``(box, label, colour)`` drawn (the robot's view beside the map, Fig. 5.6)."""
    import cv2

    img = np.ascontiguousarray(rgb).copy()
    s = max_side / max(img.shape[:2])
    if s < 1:
        img = cv2.resize(img, (round(img.shape[1] * s), round(img.shape[0] * s)), interpolation=cv2.INTER_AREA)
    else:
        s = 1.0
    for box, label, colour in boxes:
        x0, y0, x1, y1 = (round(v * s) for v in box)
        col = _hex_rgb(colour)
        cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), col, 2)
        (tw, th), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
        ty = max(y0, th + 4)
        cv2.rectangle(img, (x0, ty - th - 4), (x0 + tw + 4, ty), col, -1)
        cv2.putText(img, label, (x0 + 2, ty - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return img


# ---------------------------------------------------------------------- convergence

def rescore_history(seq, histories: dict[int, list[dict[str, Any]]], scorer, progress: bool = False) -> dict[int, np.ndarray]:
    """Per object ``(N, K)`` attribute probabilities of its stored observations, recomputed by
    ``scorer`` (an :class:`~aom_torch.attributes.scorer.AttributeScorer`) on each observation's
    box in its frame; every frame is read and scored once for all its boxes. Rows of observations
    that are not of this sequence (no frame at their index with their time) stay NaN."""
    from tqdm import tqdm

    from aom_torch.core.types import Detection

    by_frame: dict[int, list[tuple[int, int, tuple[int, int, int, int]]]] = {}
    stamps = seq.timestamps
    for oid, hist in histories.items():
        for j, rec in enumerate(hist):
            b = rec.get("box2d")
            fi = rec.get("frame_index")
            if fi is None or b is None or any(v is None for v in b) or not 0 <= int(fi) < len(stamps):
                continue
            if abs(float(stamps[int(fi)]) - float(rec["time"])) > 0.02:
                continue          # an observation of another sequence (a map extended by several runs)
            by_frame.setdefault(int(fi), []).append((oid, j, tuple(int(v) for v in b)))
    out = {oid: np.full((len(h), len(scorer.names)), np.nan) for oid, h in histories.items()}
    for fi in tqdm(sorted(by_frame), desc="attributes", unit="frame", disable=not progress, leave=False):
        frame = seq[fi]
        items = by_frame[fi]
        probs = scorer(frame, [Detection("bottle", b) for _, _, b in items])
        for (oid, j, _), p in zip(items, probs):
            out[oid][j] = p
    return out


# ---------------------------------------------------------------------- page

_CSS = """
body{font-family:-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;margin:0;background:#f4f5f7;color:#1d2330}
header{background:#23324a;color:#fff;padding:18px 28px}
header h1{margin:0 0 4px 0;font-size:22px} header p{margin:2px 0;color:#c9d3e3;font-size:13px}
main{padding:10px 28px 40px 28px;max-width:1400px}
section{background:#fff;border:1px solid #dde1e8;border-radius:6px;padding:14px 18px;margin:16px 0}
h2{font-size:18px;margin:2px 0 10px 0} h3{font-size:15px;margin:4px 0 8px 0}
table{border-collapse:collapse;font-size:13px} th,td{border-bottom:1px solid #e3e6ec;padding:4px 10px;text-align:left}
th{background:#eef1f5} td.num{text-align:right;font-variant-numeric:tabular-nums}
.row{display:flex;flex-wrap:wrap;gap:14px;align-items:flex-start}
.crop img{border:1px solid #ccd;max-height:260px} img.fig{max-width:100%;height:auto}
.swatch{display:inline-block;width:10px;height:10px;border-radius:2px;margin-right:5px}
.warn{background:#fff6e0;border:1px solid #f0d48a;padding:6px 10px;border-radius:4px;font-size:13px}
.note{color:#5a6476;font-size:12px} .obj{border-left:4px solid #999}
"""


def _esc(x: Any) -> str:
    return html.escape(str(x))


def _img(uri: str, alt: str, cls: str = "fig") -> str:
    return f'<img class="{cls}" alt="{_esc(alt)}" src="{uri}">'


def _fmt3(v: Sequence[float]) -> str:
    return ", ".join(f"{float(x):.2f}" for x in v)


def _objects_table(objs: Sequence["ObjectModel"]) -> str:
    from aom_torch.viz.plots import CLASS_COLOURS

    rows = []
    for o in objs:
        b = o.current_box()
        col = CLASS_COLOURS.get(o.class_name, "#333")
        if o.parametric:
            p = o.model.parameters
            detail = ", ".join(f"{k} {float(p[k]):.3f}" if isinstance(p.get(k), float) else f"{k} {p[k]}"
                               for k in ("step_height", "step_depth", "width", "num_steps", "pitch_deg") if k in p)
            if o.model.traversable is not None:
                detail += "; " + ("traversable" if o.model.traversable else "not traversable")
                if o.model.traversable_reason:
                    detail += f" ({o.model.traversable_reason})"
        elif o.model.oad is not None:
            detail = ", ".join(f"{n} {v:.2f}" for n, v in o.model.oad.top(3))
        else:
            detail = ""
        rows.append(f"<tr><td class=num>{o.id}</td><td><span class=swatch style='background:{col}'></span>"
                    f"{_esc(o.class_name)}</td><td class=num>{_fmt3(b.center) if b else '-'}</td>"
                    f"<td class=num>{_fmt3(b.size) if b else '-'}</td>"
                    f"<td class=num>{'%.1f' % math.degrees(b.yaw) if b and b.yaw else ''}</td>"
                    f"<td class=num>{o.number_of_observations}</td><td>{_esc(detail)}</td></tr>")
    return ("<section><h2>Objects</h2><table><tr><th>id</th><th>class</th><th>centre x, y, z (m)</th>"
            "<th>size (m)</th><th>yaw (°)</th><th>observations</th><th>top attributes / stairway model</th></tr>"
            + "".join(rows) + "</table></section>")


def _camera_html(seq, objs: Sequence["ObjectModel"], seen: dict[int, list[dict[str, Any]]]) -> str:
    """The frame with the most observations, with their boxes (the robot's view of Fig. 5.6)."""
    from aom_torch.viz.plots import CLASS_COLOURS

    count: dict[int, int] = {}
    for o in objs:
        for rec in seen[o.id]:
            count[int(rec["frame_index"])] = count.get(int(rec["frame_index"]), 0) + 1
    if not count:
        return ""
    fi = max(sorted(count), key=lambda k: count[k])
    boxes = [(rec["box2d"], f"{o.class_name} #{o.id}", CLASS_COLOURS.get(o.class_name, "#333333"))
             for o in objs for rec in seen[o.id] if rec.get("frame_index") == fi]
    return (f"<div><h3>Camera view, frame {fi}</h3>"
            + _img(_png_uri(_encode_rgb(camera_view(seq[fi].rgb, boxes, 400))), f"frame {fi}", "fig")
            + f"<p class=note>{len(boxes)} observations in this frame (the most of any frame)</p></div>")


def _object_section(o: "ObjectModel", names: Sequence[str], crop: Optional[tuple[dict[str, Any], np.ndarray]],
                    conv: Optional[np.ndarray], oad_diff: Optional[float], refit_every: int) -> str:
    """One object: best-view crop, then OAD bars and convergence, or the stairway views and parameters."""
    from aom_torch.viz import plots

    col = plots.CLASS_COLOURS.get(o.class_name, "#333333")
    blocks = []
    if crop is not None:
        bv, rgb = crop
        blocks.append(f"<div class=crop>{_img(_png_uri(_encode_rgb(crop_view(rgb, bv['box2d'], col))), 'best view', 'crop')}"
                      f"<p class=note>best view: frame {bv['frame_index']}, box {list(bv['box2d'])}, "
                      f"score {float(bv.get('score') or 1.0):.2f}</p></div>")
    if o.parametric:
        if o.model.box is not None:
            blocks.append("<div style='flex:1 1 700px'>"
                          + _img(_png_uri(plots.figure_png(plots.plot_stairway(o), dpi=100)), "stairway views")
                          + "</div>")
        p, u = o.model.parameters, o.model.uncertainty
        prow = "".join(f"<tr><td>{_esc(k)}</td><td class=num>{v if isinstance(v, int) else f'{float(v):.3f}'}</td>"
                       f"<td class=num>{('± %.3f' % float(u[k])) if k in u else ''}</td></tr>"
                       for k, v in p.items() if isinstance(v, (int, float)))
        blocks.append(f"<div><h3>Parameters</h3><table><tr><th>parameter</th><th>value</th><th>sd</th></tr>{prow}"
                      "</table></div>")
    elif o.model.oad is not None:
        blocks.append("<div style='flex:1 1 620px'>" + _img(_png_uri(plots.figure_png(plots.plot_oad(
            names, o.model.oad.values, f"OAD of {o.class_name} #{o.id}", o.model.oad.count), dpi=100)), "OAD")
            + "</div>")
        if conv is not None:
            blocks.append("<div style='flex:1 1 620px'>" + _img(_png_uri(plots.figure_png(plots.plot_convergence(
                names, conv, f"Convergence of {o.class_name} #{o.id}", refit_every=refit_every), dpi=100)),
                "convergence")
                + f"<p class=note>Running mean of the per-view attribute probabilities of the {len(conv)} stored "
                f"observations; its end differs from the stored OAD ({o.model.oad.count} observations) by at most "
                f"{oad_diff:.2g}.</p></div>")
    b = o.current_box()
    span = ""
    if o.initial_observation == o.initial_observation:
        span = f"; seen from t = {o.initial_observation:.2f} s for {o.length_of_observation:.1f} s"
    return (f"<section class=obj style='border-left-color:{col}'><h2>{_esc(o.class_name)} #{o.id}</h2>"
            f"<p class=note>{o.number_of_observations} observations{span}; box centre "
            f"{_fmt3(b.center) if b else '-'} m, size {_fmt3(b.size) if b else '-'} m; "
            f"{len(o.model.points)} model points</p><div class=row>{''.join(blocks)}</div></section>")


def _reconstruct_convergence(cfg, seq, objs: Sequence["ObjectModel"], histories: dict[int, list[dict[str, Any]]],
                             names: Sequence[str], progress: bool, warnings: list[str]
                             ) -> tuple[dict[int, np.ndarray], dict[int, float]]:
    """Per object the running OAD of its observations and its largest difference to the stored OAD.

    The per-view probabilities stored with each observation (``map.db`` of this version) are used
    as they are; objects of older maps, whose rows have none, are rescored from the sequence."""
    from aom_torch.mapping.pipeline import load_scorer
    from aom_torch.viz.plots import running_oad

    conv, check = {}, {}
    rest = []
    for o in objs:
        rows = [r.get("attributes") for r in histories[o.id]]
        if rows and all(a is not None and len(a) == len(names) for a in rows) and o.model.oad is not None:
            conv[o.id] = running_oad(np.stack(rows).astype(np.float64))
            check[o.id] = float(np.abs(conv[o.id][-1] - o.model.oad.values).max())
        else:
            rest.append(o)
    if not rest:
        return conv, check
    objs = rest
    if seq is None:
        warnings.append("observations without stored attributes and no sequence: some convergence plots left out")
        return conv, check
    scorer = load_scorer(cfg)
    if scorer is None:
        warnings.append("no attribute model: no convergence plots")
        return conv, check
    if tuple(scorer.names) != tuple(names):
        warnings.append("the attribute model's names differ from the map's: no convergence plots")
        return conv, check
    if cfg.general.threads > 0:
        import torch

        torch.set_num_threads(cfg.general.threads)
    probs = rescore_history(seq, {o.id: histories[o.id] for o in objs}, scorer, progress)
    for o in objs:
        p = probs[o.id]
        p = p[np.all(np.isfinite(p), axis=1)]
        if len(p):
            conv[o.id] = running_oad(p)
            check[o.id] = float(np.abs(conv[o.id][-1] - o.model.oad.values).max())
    return conv, check


def write_report(map_dir: PathLike, out: Optional[PathLike] = None, seq: Optional[PathLike] = None,
                 convergence: bool = True, occupancy_cfg=None, progress: bool = False,
                 include_tentative: bool = False) -> ReportResult:
    """Write the HTML report of the mapping run in ``map_dir`` (stages in the module docstring).

    Args:
        map_dir: an ``aom map`` / ``aom demo`` output folder (``map.db``; ``config.yaml``).
        out: the page (default ``DIR/report.html``); written to a temporary file and renamed.
        seq: the sequence folder (default: :func:`find_sequence`).
        convergence: recompute per-observation attributes for the convergence plots.
        occupancy_cfg: :class:`~aom_torch.viz.occupancy.OccupancyConfig` (default: one with
            the map's up axis and floor, and a pixel stride for about 160 x 120 rays a frame).
        progress: progress bars.
        include_tentative: also list objects not modeled yet.
    """
    from aom_torch import __version__
    from aom_torch.config import load_config
    from aom_torch.mapping.store import MapStore
    from aom_torch.viz import plots
    from aom_torch.viz.occupancy import OccupancyConfig, grid_summary, occupancy_from_sequence, write_map_server

    d = Path(map_dir)
    if not d.is_dir():
        raise InputError("map folder is missing", d)
    db = d / "map.db"
    if not db.is_file():
        raise InputError("no map.db in the map folder (run `aom map SEQ --out DIR` first)", d)
    out_path = Path(out) if out is not None else d / "report.html"
    if out_path.is_dir():
        raise InputError("report output is a folder; give a file name like report.html", out_path)
    warnings: list[str] = []
    cfg_file = d / "config.yaml"
    if cfg_file.is_file():
        cfg = load_config(cfg_file)
    else:
        cfg = load_config(None)
        warnings.append("no config.yaml in the map folder: default settings assumed (up axis, floor, modelling period)")
    seq_warned = False
    try:
        seq_dir = find_sequence(d, seq)
    except InputError as exc:
        seq_warned = True
        if seq is not None:
            raise
        seq_dir = None                         # run.json names something else (a bag) or a moved folder
        warnings.append(f"{exc}; pass --seq SEQ (a TUM folder) for the grid, crops and convergence")
    trajectory = _run_trajectory(d)

    with MapStore(db, readonly=True) as store:
        amap = store.load_map(include_tentative=include_tentative)
        histories = {o.id: store.observation_history(o.id) for o in amap.objects}
        merges = store.merges()
        refits = store.refits
    objs = sorted(amap.objects, key=lambda o: o.id)
    names = tuple(amap.attribute_names) or tuple(cfg.general.attributes)

    seq_obj = None
    grid = None
    occ_files = None
    if seq_dir is None:
        if not seq_warned:
            warnings.append("no sequence found (give --seq SEQ, or run.json / DIR/sequence): the page has no "
                            "occupancy grid, no camera crops and no convergence plots")
    else:
        from aom_torch.io.tum import TumSequence

        seq_obj = TumSequence(seq_dir, depth_scale=cfg.general.depth_scale, max_dt=cfg.general.max_dt)
        k0 = seq_obj[0].intrinsics
        image_size = (k0.width, k0.height)
        if occupancy_cfg is None:
            occupancy_cfg = OccupancyConfig(up_axis=cfg.general.up_axis, floor_height=cfg.general.floor_height,
                                            pixel_stride=max(1, round(k0.width / 160)))
        try:
            grid = occupancy_from_sequence(seq_dir, occupancy_cfg, cfg.general.depth_scale, cfg.general.max_dt,
                                           progress, poses_file=trajectory)
        except InputError as exc:
            warnings.append(f"no occupancy grid: {exc}")
        else:
            occ_files = write_map_server(grid, out_path.parent / (out_path.stem + "_occupancy"))

    # observations made in this sequence (a map extended by several runs holds others too)
    seen: dict[int, list[dict[str, Any]]] = {o.id: [] for o in objs}
    if seq_obj is not None:
        stamps = seq_obj.timestamps
        for o in objs:
            seen[o.id] = [r for r in histories[o.id] if r.get("frame_index") is not None
                          and 0 <= int(r["frame_index"]) < len(stamps)
                          and abs(float(stamps[int(r["frame_index"])]) - float(r["time"])) <= 0.02]

    # ---- convergence (the stored per-observation attributes, or recomputed for older maps)
    conv: dict[int, np.ndarray] = {}
    oad_check: dict[int, float] = {}
    non_param = [o for o in objs if not o.parametric and o.model.oad is not None]
    if convergence and non_param:
        conv, oad_check = _reconstruct_convergence(cfg, seq_obj, non_param, histories, names, progress, warnings)

    # ---- page
    parts: list[str] = []
    n_obs = sum(len(h) for h in histories.values())
    by_class: dict[str, int] = {}
    for o in objs:
        by_class[o.class_name] = by_class.get(o.class_name, 0) + 1
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    parts.append(f"<header><h1>Attributed object map — {_esc(d.resolve().name)}</h1>"
                 f"<p>{len(objs)} objects ({_esc(', '.join(f'{n} {c}' for c, n in sorted(by_class.items())) or 'none')}); "
                 f"{n_obs} stored observations; {refits} refits; {len(merges)} merges; frame “{_esc(amap.frame)}”</p>"
                 f"<p>map: {_esc(db.resolve())} · sequence: {_esc(seq_dir.resolve() if seq_dir else 'none')} · "
                 f"aom_torch {_esc(__version__)} · {now}</p></header><main>")
    for w in warnings:
        parts.append(f'<p class="warn">{_esc(w)}</p>')

    parts.append(_objects_table(objs))

    # top-down map + camera view
    fig = plots.plot_top_down(amap, grid, up_axis=cfg.general.up_axis, width=7.4)
    top_uri = _png_uri(plots.figure_png(fig, dpi=100))
    cam_html = _camera_html(seq_obj, objs, seen) if seq_obj is not None else ""
    occ_note = ""
    if grid is not None and occ_files is not None:
        s = grid_summary(grid)
        occ_note = (f"<p class=note>Occupancy grid from depth and poses: {s['width_cells']}×{s['height_cells']} cells of "
                    f"{grid.resolution * 100:.0f} cm, {s['occupied']} occupied, {s['free']} free, {s['unknown']} unknown; "
                    f"obstacles between {occupancy_cfg.min_height:.2f} and {occupancy_cfg.max_height:.2f} m above the "
                    f"floor. ROS map_server files: {_esc(occ_files[0].name)}, {_esc(occ_files[1].name)}.</p>")
    parts.append("<section><h2>Map (top view)</h2><div class=row><div style='flex:0 1 740px'>"
                 + _img(top_uri, "top-down map") + occ_note + "</div>" + cam_html + "</div></section>")

    for o in objs:
        crop = None
        if seq_obj is not None and seen[o.id]:
            bv = best_view(seen[o.id], *image_size)
            if bv is not None:
                crop = (bv, seq_obj[int(bv["frame_index"])].rgb)
        parts.append(_object_section(o, names, crop, conv.get(o.id), oad_check.get(o.id),
                                     int(cfg.mapping.modeling_period)))
    parts.append("<p class=note>Figures after J. Delmerico, Attributed Object Maps (2013): top view Fig. 5.6, "
                 "OAD Fig. 4.2, convergence Fig. 5.9, stairway model Fig. 3.3.</p></main>")
    page = ("<!DOCTYPE html><html lang=en><head><meta charset=utf-8><title>Attributed object map report</title>"
            f"<style>{_CSS}</style></head><body>" + "".join(parts) + "</body></html>")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(out_path.name + ".tmp")
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, out_path)
    return ReportResult(out_path, len(objs), occ_files, warnings, oad_check, conv)
