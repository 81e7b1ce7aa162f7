"""3D object segmentation (Table 2.2, Fig. 2.6) and the map of a simulated sequence (chapter 5).

Part 1 — Table 2.2 analog. A held-out simulated sequence (other seed than the OSH training
set) is rendered; every true-positive detection box (jittered, as a detector gives them) of
every target object is segmented by HCS and by the raw box (DetOnly: every valid-depth
pixel), lifted to world points with the ground-truth pose, and each object is reconstructed
offline by Alg. 2.2 with the mode and with the mean outlier removal, then put on a 1 cm voxel
grid. Against the object's ground-truth surface (``gt/objects/<id>.ply``):

* precision = fraction of the reconstruction's 1 cm voxels whose centroid lies within
  ``--tol`` (2 cm) of the object's surface;
* recall = fraction of the *observed* surface (ground-truth samples within ``--tol`` of a
  point of the perfectly segmented views: the instance masks with the same depth) that has a
  reconstruction voxel within ``--tol``.

Beyond the text, the rows with "Clean" use the mapper's per-view mask cleaning
(``clean_view_mask``), "Views" its multi-view box vote and floor clearance; the rows with
"(Alg 5.3 weighted)" pool the cleaned views in the 5 mm voxel grid first (per-voxel weights =
the points it holds), take the mean k-NN distance over the voxel centroids and the mean / mode
and standard deviation from the weighted histogram of those distances (Alg. 5.3 lines 6-10 in
the mapper's order, ``mapping.refit_voxel_first``; ``--k-53`` neighbours, threshold
``--s-53``); "(Alg 2.2, K=30, s=...)" is Alg. 2.2 on the cleaned views with threshold ``--s-22``;
"(Alg 5.3 online)" (``--k-online``, ``--s-online``) runs the mapper's refit itself (``ReconstructionFitter.compute``:
views lifted as ``lift_observation`` lifts them, a refit every ``mapping.modeling_period``
views growing by ``mapping.refit_growth``, the last at the end, the box vote and floor
clearance inside each refit) over the object's views in order. The defaults of these
thresholds were chosen on other sequences (default scene seeds 21 and 22, kitchen seed 11;
docs/mapping/view_cleaning.md). The rows ending in "+Masks(f)" (``--mask-vote`` f) add the
multi-view mask vote (``mapping.objects.mask_votes``): a point seen by at least ``--mask-vote-min``
of the object's views (projected into the box onto a pixel of its own depth) stays only where at
least f of them hold it in their cleaned masks (f = 0.5 chosen on the same sequences; the views'
crops here at full resolution, the mapper's every ``mapping.view_mask_vote_step``-th pixel). The rows
of the text keep K = 30, s = 1.

Fig. 2.6 analog: precision and recall of HCS+Mode and HCS+Mean for a range of thresholds
``s`` (left), and of the cleaned views with the box vote, offline Alg. 2.2 and Alg. 5.3
weighted (right), saved as ``docs/reconstruction/fig_2_6_pr_vs_s.png``.

Part 2 — the map (``--map``): the same sequence through ``build_map`` (HCS, attributes if a
model is shipped, stairways), objects against the ground truth (count, duplicates, centre
errors) and the wall time per stage.

Usage::

    python benchmarks/bench_mapping.py                   # default scene seed 11, 80 frames, 640x480
    python benchmarks/bench_mapping.py --frames 40 --width 320 --height 240 --map
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
_CONFIG = None
"""``--config``: a YAML file of settings for every stage (None: the defaults)."""


def _views(seq_dir: Path, methods, depth_smoothing=None):
    """Per object id and method, the world points of each view; plus the ground-truth mask views.

    The cleaned HCS views ("hcsclean") are lifted as ``lift_observation`` lifts them: from the depth
    smoothed over the view where ``mapping.view_depth_smoothing`` (or ``depth_smoothing``, pixels at
    640x480, when given) is > 0, else from the raw depth; every other method from the raw depth."""
    from aom_torch.cli.demo_cmd import GroundTruthSegmenter
    from aom_torch.config import load_config
    from aom_torch.core.geometry import backproject, invert_rigid, transform_points
    from aom_torch.io.detections import DetectionIndex
    from aom_torch.io.images import read_depth
    from aom_torch.mapping.objects import ViewCrop, ViewDepth, ViewGeometry
    from aom_torch.io.tum import TumSequence
    from aom_torch.mapping.pipeline import clean_view_mask, frame_segments, make_segmenter, view_depth

    gt = json.loads((seq_dir / "groundtruth.json").read_text())
    cfg = load_config(_CONFIG)
    if depth_smoothing is not None:
        cfg = dataclasses.replace(cfg, mapping=dataclasses.replace(cfg.mapping, view_depth_smoothing=float(depth_smoothing)))
    seq = TumSequence(seq_dir)
    k = seq[0].intrinsics
    index = DetectionIndex.from_file(seq_dir / "detections.jsonl", seq.timestamps, k.width, k.height)
    gts = GroundTruthSegmenter(seq_dir, gt)
    segs = {m: make_segmenter(m, cfg) for m in methods}
    views: dict[int, dict[str, list]] = {}
    times = {m: 0.0 for m in methods}
    for frame in seq:
        _, owners = gts.by_time.get(round(frame.timestamp, 6), (None, {}))
        dets = [d for d in index.for_timestamp(frame.timestamp) if (d.class_name, d.box) in owners]
        if not dets or frame.T_world_cam is None:
            continue
        masks = {"gt": gts.segment(frame, dets)}
        clean = seq_dir / "gt" / "depth_clean" / f"{frame.timestamp:.6f}.png"
        if clean.is_file():
            # the noise-free depth under the ground-truth masks: what the camera sees of each object
            # (the "observed" surface of the recall); the noisy depth's shell would add surface
            # within the tolerance of it that no view shows (the far side of a chair's back)
            gt_clean = read_depth(clean)
        else:
            gt_clean = None
        for m, seg in segs.items():
            t = time.perf_counter()
            masks[m] = seg.segment(frame, dets)
            times[m] += time.perf_counter() - t
        if "hcs" in masks:   # the mapper's per-view cleaning of the HCS masks (aom map's lift_observation)
            hm = masks["hcs"]
            segments = frame_segments(frame, hm, cfg, [d.box for d in dets])
            masks["hcsclean"] = [clean_view_mask(frame, d, hm[i], [x for k, x in enumerate(hm) if k != i], cfg, segments)
                                 for i, d in enumerate(dets)]
        Kc = frame.intrinsics
        for i, d in enumerate(dets):
            oid = owners[(d.class_name, d.box)]
            # with what the view saw in its box (sensor depth, cleaned mask) for the mask vote
            crop = ViewCrop.from_view(frame.depth, masks["hcsclean"][i], d.box) if "hcsclean" in masks else None
            seen_depth = (ViewDepth.from_frame(frame.depth, cfg.mapping.view_consistency_depth_step)
                          if cfg.mapping.view_consistency_occlusion > 0 else None)
            views.setdefault(oid, {}).setdefault("geometry", []).append(
                ViewGeometry(invert_rigid(frame.T_world_cam), Kc.K, Kc.width, Kc.height, tuple(d.box), crop, seen_depth))
            for m, ms in masks.items():
                depth = view_depth(frame, ms[i], cfg) if m == "hcsclean" else frame.depth
                pc, _ = backproject(depth, frame.intrinsics.K, ms[i])
                views.setdefault(oid, {}).setdefault(m, []).append(
                    transform_points(frame.T_world_cam, pc) if len(pc) else np.zeros((0, 3)))
            if gt_clean is not None:
                pc, _ = backproject(gt_clean, frame.intrinsics.K, masks["gt"][i])
                views.setdefault(oid, {}).setdefault("gtclean", []).append(
                    transform_points(frame.T_world_cam, pc) if len(pc) else np.zeros((0, 3)))
    return gt, views, times


def _pr(points: np.ndarray, surface, observed, tol: float) -> tuple[float, float]:
    from scipy.spatial import cKDTree

    from aom_torch.reconstruction.voxel import voxel_downsample_weighted

    if len(points) == 0:
        return 0.0, 0.0
    vox, _, _ = voxel_downsample_weighted(points, 0.01, None, origin=np.zeros(3))
    d_s, _ = surface.query(vox, distance_upper_bound=tol)
    prec = float(np.mean(np.isfinite(d_s)))
    d_o, _ = cKDTree(vox).query(observed, distance_upper_bound=tol)
    rec = float(np.mean(np.isfinite(d_o))) if len(observed) else 0.0
    return prec, rec


def _online(lifted, geometry, cfg) -> np.ndarray:
    """The mapper's Alg. 5.3 over one object's views in order: its refit (``ReconstructionFitter.compute``)
    every ``modeling_period`` views (growing by ``refit_growth`` up to ``refit_max_period`` once fitted),
    the queued rest at the end (``Mapper.finish``); ``lifted``: per view (points, weights) as
    ``lift_observation`` makes them (empty: not lifted). Returns the model's points."""
    from aom_torch.mapping.mapper import ReconstructionFitter, RefitInput

    m = cfg.mapping
    fitter = ReconstructionFitter()
    mp, mw = np.zeros((0, 3)), np.zeros(0)
    queue, fused, modeled, nviews = [], 0, False, 0
    views = []

    def refit():
        nonlocal mp, mw, queue, fused, modeled
        r = fitter.compute(RefitInput(mp, mw, queue, views[-m.view_consistency_max_views:], nviews, False), cfg)
        if r is not None:
            mp, mw = r
        fused += len(queue)
        queue, modeled = [], True

    for (p, w), g in zip(lifted, geometry):
        if not len(p):
            continue
        queue.append((p, w))
        views.append(g)
        nviews += 1
        period = m.modeling_period if not modeled else max(
            m.modeling_period, min(m.refit_max_period, int(np.ceil(m.refit_growth * fused))))
        if len(queue) >= period:
            refit()
    if queue and (modeled or len(queue) >= m.modeling_period):
        refit()
    return mp


def table_2_2(seq_dir: Path, tol: float, s_values, min_views: int = 5, out_png=None,
              s_table: float = 1.0, max_views: int = 30, s_22: float = 1.0, s_53: float = 1.0, k_53: int = 30,
              s_online: float = 1.0, k_online: int = 30, online: bool = True, depth_smoothing=None,
              mask_vote: float = 0.5, mask_vote_min: int = 2):
    import torch
    from scipy.spatial import cKDTree

    from aom_torch.io.ply import read_ply
    from aom_torch.config import load_config
    from aom_torch.mapping.objects import box_consistency, mask_votes
    from aom_torch.mapping.pipeline import border_strip
    from aom_torch.reconstruction.clusters import main_component
    from aom_torch.reconstruction.knn import mean_knn_distance
    from aom_torch.reconstruction.outliers import select_inliers
    from aom_torch.reconstruction.voxel import voxel_downsample_weighted

    gt, views, times = _views(seq_dir, ["hcs", "box"], depth_smoothing)
    objs = {o["id"]: o for o in gt["objects"]}
    rows = []
    curves = {"mode": [], "mean": [], "clean mode": [], "clean mean": [], "5.3w mode": [], "5.3w mean": []}
    cfg53 = load_config(_CONFIG)
    cfg53 = dataclasses.replace(cfg53, reconstruction=dataclasses.replace(
        cfg53.reconstruction, outlier_std=s_online, outlier_k=k_online, outlier_method="mode"))
    for oid, per in sorted(views.items()):
        if sum(len(v) > 0 for v in per.get("gt", [])) < min_views:
            continue
        if len(per["gt"]) > max_views:      # evenly spaced views, the same for every method
            pick = np.linspace(0, len(per["gt"]) - 1, max_views).round().astype(int)
            per = {m: [v[i] for i in pick] if len(v) == len(per["gt"]) else v for m, v in per.items()}
        cls = objs[oid]["class"]
        surf_pts, _ = read_ply(seq_dir / "gt" / "objects" / f"{oid}.ply")
        surface = cKDTree(surf_pts)
        # observed: the ground-truth surface within the tolerance of what the ground-truth masks show,
        # from the noise-free depth where the sequence has it (aom sim --clean-depth), else the sensor's
        seen = np.concatenate(per["gtclean"] if per.get("gtclean") else per["gt"])
        d, _ = cKDTree(seen).query(surf_pts, distance_upper_bound=tol)
        observed = surf_pts[np.isfinite(d)]
        rec = {"id": oid, "class": cls, "views": len(per["gt"]), "observed_from": "clean" if per.get("gtclean") else "sensor"}
        # Alg. 2.2 per method: one k-NN pass, then the selection for every (outlier method, s)
        recon = {}
        for method in ("hcs", "hcsclean", "box"):
            pts = np.concatenate(per[method]) if per.get(method) else np.zeros((0, 3))
            md = mean_knn_distance(torch.from_numpy(pts), 30) if len(pts) else None
            recon[method] = (pts, md)

        def model(method, outlier, s):
            pts, md = recon[method]
            if outlier is None or md is None:
                return pts
            keep = select_inliers(md, s, method=outlier).numpy()
            return voxel_downsample_weighted(pts[keep], 0.005, None, origin=np.zeros(3))[0] if len(keep) else pts[:0]

        for name, method, outlier in (("HCS+Mode", "hcs", "mode"), ("HCS+Mean", "hcs", "mean"),
                                      ("HCS only", "hcs", None), ("DetOnly", "box", None)):
            rec[name] = _pr(model(method, outlier, s_table), surface, observed, tol)
        # ours beyond the text: the mapper's multi-view box consistency and floor clearance on top
        mcfg = cfg53.mapping            # the --config settings (the defaults without one)

        def views(pts):
            seen, inside = box_consistency(pts, per["geometry"], mcfg.view_consistency_margin,
                                           occlusion=mcfg.view_consistency_occlusion,
                                           occlusion_z2=mcfg.view_consistency_occlusion_z2)
            ok = (seen < mcfg.view_consistency_min_views) | (inside >= mcfg.view_consistency * seen)
            return pts[ok & (pts[:, 2] > mcfg.floor_clearance)]

        def voted(pts):
            # the multi-view mask vote on top: a point seen by >= mask_vote_min views of the object
            # stays where at least mask_vote of them hold it in their cleaned masks
            seen, inside = mask_votes(pts, per["geometry"], None, mcfg.view_mask_vote_tol, mcfg.view_mask_vote_tol_z2)
            return pts[(seen < mask_vote_min) | (inside >= mask_vote * seen)]

        rec["HCS+Mode+Views"] = _pr(views(model("hcs", "mode", s_table)), surface, observed, tol)
        # and with the mapper's per-view cleaning of the masks before (mapping.view_*: depth segments)
        rec["HCS+Clean+Mode+Views"] = _pr(views(model("hcsclean", "mode", s_table)), surface, observed, tol)
        rec["HCS+Clean+Mean+Views"] = _pr(views(model("hcsclean", "mean", s_table)), surface, observed, tol)
        rec["HCS+Clean+Views"] = _pr(views(model("hcsclean", None, s_table)), surface, observed, tol)
        rec["HCS+Clean"] = _pr(model("hcsclean", None, s_table), surface, observed, tol)
        # Alg. 5.3 in one pass from an empty model, as the mapper's refit orders it (voxel grid
        # first): the k-NN over the 5 mm voxel centroids of the cleaned views, weighted statistics
        cen, cw, _ = voxel_downsample_weighted(recon["hcsclean"][0], 0.005, None, origin=np.zeros(3))
        md53 = {}

        def model53(outlier, s, k=k_53):
            if not len(cen):
                return cen
            if k not in md53:
                md53[k] = mean_knn_distance(torch.from_numpy(cen), k)
            return cen[select_inliers(md53[k], s, torch.from_numpy(cw), method=outlier).numpy()]

        for outlier in ("Mode", "Mean"):
            rec[f"HCS+Clean+{outlier}(Alg 2.2, K=30, s={s_22:g})+Views"] = _pr(
                views(model("hcsclean", outlier.lower(), s_22)),
                surface, observed, tol)
        for outlier in ("Mode", "Mean"):
            rec[f"HCS+Clean+{outlier}(Alg 5.3 weighted, K={k_53}, s={s_53:g})+Views"] = _pr(
                views(model53(outlier.lower(), s_53)), surface, observed, tol)
        if mask_vote > 0:
            vm = f"+Masks({mask_vote:g})"
            rec["HCS+Clean+Views" + vm] = _pr(voted(views(model("hcsclean", None, s_table))), surface, observed, tol)
            for outlier in ("Mode", "Mean"):
                rec[f"HCS+Clean+{outlier}(Alg 5.3 weighted, K={k_53}, s={s_53:g})+Views" + vm] = _pr(
                    voted(views(model53(outlier.lower(), s_53))), surface, observed, tol)
                rec[f"HCS+Clean+{outlier}(Alg 2.2, K=30, s={s_22:g})+Views" + vm] = _pr(
                    voted(views(model("hcsclean", outlier.lower(), s_22))), surface, observed, tol)
        if online:
            # the mapper's own refits over the views, lifted as lift_observation lifts them
            lifted = []
            for g, v in zip(per["geometry"], per["hcsclean"]):
                if border_strip(g.box2d, g.width, g.height, mcfg.view_border_strip) or len(v) < max(1, mcfg.min_points):
                    lifted.append((np.zeros((0, 3)), np.zeros(0)))
                    continue
                v = v[main_component(v, mcfg.view_component_voxel, mcfg.view_component_min_points)]
                c, w, _ = voxel_downsample_weighted(v, mcfg.view_voxel, np.ones(len(v)), origin=np.zeros(3))
                lifted.append((c, w))
            for outlier in ("mode", "mean"):
                c53 = dataclasses.replace(cfg53, reconstruction=dataclasses.replace(cfg53.reconstruction, outlier_method=outlier))
                rec[f"HCS+Clean+{outlier.title()}(Alg 5.3 online, K={k_online}, s={s_online:g})+Views"] = _pr(
                    _online(lifted, per["geometry"], c53), surface, observed, tol)
        for outlier in ("mode", "mean"):
            curves[outlier].append([_pr(model("hcs", outlier, s), surface, observed, tol) for s in s_values])
            curves["clean " + outlier].append([_pr(views(model("hcsclean", outlier, s)), surface, observed, tol)
                                               for s in s_values])
            curves["5.3w " + outlier].append([_pr(views(model53(outlier, s)), surface, observed, tol) for s in s_values])
        rows.append(rec)
    new = [f"HCS+Clean+{o}(Alg {v})+Views" for v in (f"2.2, K=30, s={s_22:g}", f"5.3 weighted, K={k_53}, s={s_53:g}")
           + ((f"5.3 online, K={k_online}, s={s_online:g}",) if online else ()) for o in ("Mode", "Mean")]
    if mask_vote > 0:
        new = [f"HCS+Clean+Views+Masks({mask_vote:g})"] + [
            f"HCS+Clean+{o}(Alg {v})+Views+Masks({mask_vote:g})"
            for v in (f"2.2, K=30, s={s_22:g}", f"5.3 weighted, K={k_53}, s={s_53:g}") for o in ("Mode", "Mean")] + new
    methods = new + ["HCS+Clean+Mode+Views", "HCS+Clean+Mean+Views", "HCS+Clean+Views", "HCS+Clean", "HCS+Mode+Views", "HCS+Mode", "HCS+Mean", "HCS only", "DetOnly"]
    classes = sorted({r["class"] for r in rows})
    print(f"\nTable 2.2 analog: precision/recall (%) of 3D object segmentation, 1 cm voxels, tolerance "
          f"{100 * tol:.0f} cm, outlier removal K=30, s={s_table:g} unless the row says; "
          f"{len(rows)} objects with >= {min_views} views; observed surface from the "
          f"{'noise-free' if rows and all(r['observed_from'] == 'clean' for r in rows) else 'sensor'} depth")
    head = f"{'method':<66}" + "".join(f"{c:>16}" for c in classes) + f"{'overall':>16}"
    print(head)
    summary = {}
    for m in methods:
        line = f"{m:<66}"
        for c in classes:
            v = np.array([r[m] for r in rows if r["class"] == c])
            line += f"{100 * v[:, 0].mean():>9.1f}/{100 * v[:, 1].mean():<5.1f}"
        per_class = np.array([np.mean(np.array([r[m] for r in rows if r["class"] == c]), 0) for c in classes])
        overall = per_class.mean(0)
        summary[m] = [round(100 * float(overall[0]), 1), round(100 * float(overall[1]), 1)]
        line += f"{100 * overall[0]:>9.1f}/{100 * overall[1]:<5.1f}"
        print(line)
    ref = json.loads((ROOT.parent / "shared" / "reference" / "seed-tables.json").read_text()) if (
        ROOT.parent / "shared" / "reference" / "seed-tables.json").is_file() else None
    if ref:
        t = ref["table_2_2_3d_object_segmentation_precision_recall_percent_1cm_voxels"]
        print("published (RGB-D Object dataset, overall):",
              ", ".join(f"{k} {v[-1][0]}/{v[-1][1]}" for k, v in t.items() if isinstance(v, list) and k != "classes"))
    n_views = sum(r["views"] for r in rows)
    print(f"segmentation time: HCS {1000 * times['hcs'] / max(n_views, 1):.1f} ms per box, "
          f"box {1000 * times['box'] / max(n_views, 1):.2f} ms per box ({n_views} boxes)")
    if out_png and rows:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.patches
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(12, 6.6))
        ax = axes[0]
        for outlier, colour in (("mode", "tab:blue"), ("mean", "tab:orange")):
            arr = np.array(curves[outlier])            # (objects, s, 2)
            for inst in arr:
                ax.plot(inst[:, 1], inst[:, 0], color=colour, alpha=0.25, lw=0.8)
            mean = arr.mean(0)
            ax.plot(mean[:, 1], mean[:, 0], color=colour, lw=2.5, marker="o", label=f"HCS+{outlier.title()}")
            for s, (p, r) in zip(s_values, mean):
                if outlier == "mode":
                    ax.annotate(f"s={s:g}", (r, p), fontsize=7, xytext=(3, 3), textcoords="offset points")
        d = summary["DetOnly"]
        ax.plot([d[1] / 100], [d[0] / 100], "ks", label="DetOnly (raw box)")
        ax.set_title("Fig. 2.6 analog: precision/recall vs. outlier threshold s\n(thin: objects, thick: mean over objects)",
                     fontsize=9)
        ax = axes[1]
        styles = (("clean mode", "tab:blue", "-", "Clean+Mode(Alg 2.2, K=30)+Views"),
                  ("clean mean", "tab:orange", "-", "Clean+Mean(Alg 2.2, K=30)+Views"),
                  ("5.3w mode", "tab:blue", "--", f"Clean+Mode(Alg 5.3 weighted, K={k_53})+Views"),
                  ("5.3w mean", "tab:orange", "--", f"Clean+Mean(Alg 5.3 weighted, K={k_53})+Views"))
        for key, colour, ls, label in styles:
            # overall as in the table: mean over classes of the mean over the class's objects
            arr = np.array(curves[key])
            cls_of = [r["class"] for r in rows]
            mean = np.mean([arr[[i for i, c in enumerate(cls_of) if c == k]].mean(0) for k in classes], 0)
            ax.plot(mean[:, 1], mean[:, 0], color=colour, ls=ls, lw=2, marker="o", ms=4, label=label)
            if key in ("clean mode", "5.3w mode"):
                for s, (p, r) in zip(s_values, mean):
                    ax.annotate(f"{s:g}", (r, p), fontsize=7, xytext=(3, -9 if ls == "--" else 3),
                                textcoords="offset points")
        for name, marker in (("HCS+Clean+Views", "k^"), ("HCS+Clean", "kv"),
                             (f"HCS+Clean+Views+Masks({mask_vote:g})", "g^"),
                             (f"HCS+Clean+Mode(Alg 5.3 weighted, K={k_53}, s={s_53:g})+Views+Masks({mask_vote:g})", "gD")):
            if name not in summary:
                continue
            d = summary[name]
            label = name.replace(f"Alg 5.3 weighted, K={k_53}, s={s_53:g}", "5.3w").replace("HCS+Clean+", "Clean+")
            ax.plot([d[1] / 100], [d[0] / 100], marker, label=label + ("" if "Mode" in name else " (no outlier removal)"))
        for name in summary:
            if "online" in name:
                d = summary[name]
                ax.plot([d[1] / 100], [d[0] / 100], "*", ms=11, color="tab:blue" if "Mode" in name else "tab:orange",
                        label=name)
        ax.add_patch(matplotlib.patches.Rectangle((0.8, 0.9), 0.2, 0.1, color="tab:green", alpha=0.12, label="goal P>=0.9, R>=0.8"))
        ax.set_title("with the mapper's view cleaning and box vote (overall; labels: s)", fontsize=9)
        axes[0].legend(loc="lower left", fontsize=7)
        axes[1].legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=7)
        for ax in axes:
            ax.set_xlabel("recall")
            ax.set_ylabel("precision")
            ax.grid(alpha=0.3)
        fig.tight_layout()
        Path(out_png).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out_png, dpi=110)
        print(f"figure: {out_png}")
    return summary, rows


def run_map(seq_dir: Path):
    from aom_torch.cli.demo_cmd import compare_with_ground_truth
    from aom_torch.config import load_config
    from aom_torch.io.detections import DetectionIndex
    from aom_torch.io.tum import TumSequence
    from aom_torch.mapping.pipeline import StageTimer, build_map, format_map_table, load_scorer, make_segmenter

    gt = json.loads((seq_dir / "groundtruth.json").read_text())
    cfg = load_config(_CONFIG)
    seq = TumSequence(seq_dir)
    k = seq[0].intrinsics
    index = DetectionIndex.from_file(seq_dir / "detections.jsonl", seq.timestamps, k.width, k.height)
    timer = StageTimer()
    t = time.perf_counter()
    mapper, stats = build_map(seq, lambda f: index.for_timestamp(f.timestamp), make_segmenter("hcs", cfg), cfg,
                              scorer=load_scorer(cfg), progress=False, stairs=True, timer=timer)
    wall = time.perf_counter() - t
    print("\n" + format_map_table(mapper))
    print(compare_with_ground_truth(mapper.amap, gt))
    print(f"{stats.frames} frames in {wall:.1f} s = {stats.frames / wall:.2f} frames/s; "
          f"{stats.detections / max(stats.frames, 1):.1f} detections per frame; {timer.summary(stats.frames)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="default")
    ap.add_argument("--seed", type=int, default=11, help="held out: the shipped OSH model is trained on other seeds")
    ap.add_argument("--frames", type=int, default=80)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--tol", type=float, default=0.02, help="surface tolerance, metres")
    ap.add_argument("--s", default="0.1,0.25,0.5,1,1.5,2,3", help="thresholds s of Fig. 2.6")
    ap.add_argument("--max-views", type=int, default=30, help="views per object (evenly spaced) in Table 2.2")
    # defaults chosen on default-scene seeds 21, 22 and kitchen seed 11 (docs/mapping/view_cleaning.md)
    ap.add_argument("--s-22", type=float, default=3.0, help="s of the HCS+Clean+Mode/Mean(Alg 2.2, K=30) rows")
    ap.add_argument("--s-53", type=float, default=2.0, help="s of the Alg 5.3 weighted rows")
    ap.add_argument("--k-53", type=int, default=10, help="K of the Alg 5.3 weighted rows")
    ap.add_argument("--s-online", type=float, default=3.0, help="s of the Alg 5.3 online rows")
    ap.add_argument("--k-online", type=int, default=30, help="K of the Alg 5.3 online rows")
    ap.add_argument("--no-online", action="store_true", help="skip the Alg 5.3 online rows (the mapper's refits; slow)")
    ap.add_argument("--depth-smoothing", type=float, default=None,
                    help="radius (pixels at 640x480) of the cleaned views' depth smoothing; 0 = raw depth "
                         "(default: mapping.view_depth_smoothing)")
    ap.add_argument("--mask-vote", type=float, default=0.5,
                    help="the +Masks rows: keep a point seen by >= --mask-vote-min of the object's views where at least "
                         "this fraction of them hold it in their cleaned masks (mapping.objects.mask_votes); 0 = no such rows")
    ap.add_argument("--mask-vote-min", type=int, default=2, help="views that must see a point before the mask vote applies")
    ap.add_argument("--map", action="store_true", help="also build the map of the sequence (part 2)")
    ap.add_argument("--seq", help="use this simulated sequence instead of rendering one")
    ap.add_argument("--config", help="YAML configuration (any subset of configs/default.yaml) for the views and refits")
    ap.add_argument("--json", help="write the figures to this file")
    ap.add_argument("--png", default=str(ROOT / "docs" / "reconstruction" / "fig_2_6_pr_vs_s.png"))
    args = ap.parse_args(argv)
    global _CONFIG
    _CONFIG = args.config
    from aom_torch.sim import generate_sequence

    with tempfile.TemporaryDirectory() as tmp:
        seq_dir = Path(args.seq) if args.seq else generate_sequence(
            Path(tmp) / "seq", scene=args.scene, seed=args.seed, num_frames=args.frames, width=args.width,
            height=args.height, progress=False, clean_depth=True)
        s_values = [float(v) for v in args.s.split(",")]
        summary, rows = table_2_2(seq_dir, args.tol, s_values, out_png=args.png, max_views=args.max_views,
                                  s_22=args.s_22, s_53=args.s_53, k_53=args.k_53, s_online=args.s_online,
                                  k_online=args.k_online, online=not args.no_online,
                                  depth_smoothing=args.depth_smoothing, mask_vote=args.mask_vote,
                                  mask_vote_min=args.mask_vote_min)
        if args.map:
            run_map(seq_dir)
        if args.json:
            Path(args.json).write_text(json.dumps({
                "settings": {"scene": args.scene, "seed": args.seed, "frames": args.frames, "size": [args.width, args.height],
                             "seq": args.seq, "tol": args.tol, "max_views": args.max_views, "s_table": 1.0, "k_table": 30,
                             "s_22": args.s_22, "k_22": 30, "mask_vote": args.mask_vote, "mask_vote_min": args.mask_vote_min, "s_53": args.s_53, "k_53": args.k_53,
                             "s_online": args.s_online, "k_online": args.k_online, "s_curve": s_values,
                             "depth_smoothing": args.depth_smoothing},
                "table_2_2": summary, "objects": rows}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
