"""Rendered depth lies on the ground-truth surfaces; masks agree with projected geometry."""

import numpy as np
import open3d as o3d
import pytest

from aom_torch.core.geometry import invert_rigid, transform_points
from aom_torch.sim.groundtruth import boxes_from_mask
from aom_torch.sim.noise import axial_sigma
from aom_torch.sim.world import sample_surface

from .conftest import world_points


def _dist(scene, pts):
    return scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()


def test_clean_depth_back_projects_onto_the_meshes(small_sim, small_frames, mesh_scene):
    K = small_sim.K.K
    for f in small_frames:
        pts = world_points(f.depth_clean, K, f.T_world_cam)
        assert len(pts) > 0.5 * f.depth_clean.size
        d = _dist(mesh_scene, pts)
        assert np.median(d) < 1e-4 and np.percentile(d, 99) < 2e-3


def test_noisy_depth_lies_within_the_kinect_noise_of_the_surfaces(small_sim, small_frames, mesh_scene):
    K = small_sim.K.K
    ratios = []
    for f in small_frames:
        m = (f.depth > 0) & ~f.render.clear
        pts = world_points(np.where(m, f.depth, 0), K, f.T_world_cam)
        d = _dist(mesh_scene, pts)
        sig = axial_sigma(f.depth[m])
        ratios.append(np.median(d / sig))
        assert np.median(d) < 0.03
    # a point-to-surface distance of a Gaussian depth error is |e| cos(theta): median about 0.67 sigma or less
    assert 0.25 < float(np.median(ratios)) < 0.8


def test_sensor_depth_is_zero_or_inside_the_range(small_frames):
    for f in small_frames:
        v = f.depth[f.depth > 0]
        assert v.min() >= 0.5 and v.max() <= 4.5 and f.depth.dtype == np.float32


def test_projected_surface_points_of_visible_objects_fall_in_their_masks(small_sim, small_frames):
    K = small_sim.K
    rng = np.random.default_rng(0)
    checked = 0
    for f in small_frames:
        Tcw = invert_rigid(f.T_world_cam)
        for v in f.views:
            if v.box is None or v.pixels < 40:
                continue
            pts, _, _, _ = sample_surface(small_sim.world, v.id, 3000, rng)
            pc = transform_points(Tcw, pts)
            z = pc[:, 2]
            ok = z > 0.1
            u = np.floor(K.fx * pc[ok, 0] / z[ok] + K.cx + 0.5).astype(int)
            vv = np.floor(K.fy * pc[ok, 1] / z[ok] + K.cy + 0.5).astype(int)
            inside = (u >= 0) & (u < K.width) & (vv >= 0) & (vv < K.height)
            u, vv, zz = u[inside], vv[inside], z[ok][inside]
            # points not hidden by something nearer: the clean depth there matches the point
            seen = np.abs(f.depth_clean[vv, u] - zz) < 0.01
            if seen.sum() < 20:
                continue
            hit = f.instance[vv[seen], u[seen]] == v.id
            assert hit.mean() > 0.9, (v.category, hit.mean())
            x0, y0, x1, y1 = v.box
            # one pixel of slack: a surface sample on the silhouette rounds to either side of it
            inb = (u[seen] >= x0 - 1) & (u[seen] < x1 + 1) & (vv[seen] >= y0 - 1) & (vv[seen] < y1 + 1)
            assert inb.mean() > 0.97
            checked += 1
    assert checked >= 3


def test_view_boxes_equal_the_tight_boxes_of_the_mask(small_frames):
    for f in small_frames:
        boxes = boxes_from_mask(f.instance)
        for v in f.views:
            if v.box is not None:
                assert boxes[v.id][0] == v.box and boxes[v.id][1] == v.pixels
                m = f.instance == v.id
                ys, xs = np.nonzero(m)
                assert v.box == [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]


def test_visible_fraction_measures_occlusion(small_frames):
    fr = [v.visible_fraction for f in small_frames for v in f.views if v.box is not None]
    assert all(0.0 <= x <= 1.0 for x in fr)
    assert max(fr) > 0.8


def test_instance_and_part_images_agree(small_sim, small_frames):
    w = small_sim.world
    for f in small_frames:
        hit = f.parts >= 0
        assert np.array_equal(w.part_object[f.parts[hit]], f.instance[hit])
        assert (f.instance[~hit] == -1).all()
        assert f.mask.dtype == np.uint16 and np.array_equal(f.mask.astype(int) - 1, f.instance)
