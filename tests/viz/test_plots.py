"""Figures of a map (aom_torch.viz.plots): what is drawn is where the map says."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from aom_torch.attributes.oad import ObjectAttributeDescriptor  # noqa: E402
from aom_torch.core.errors import InputError  # noqa: E402
from aom_torch.mapping.objects import AttributedObjectMap, Box3D  # noqa: E402
from aom_torch.viz import plots  # noqa: E402
from aom_torch.viz.occupancy import OccupancyGrid  # noqa: E402

NAMES = ("metal", "wood", "red", "shiny")


def _png_pixels(png: bytes) -> np.ndarray:
    import cv2

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None
    return img


def _map() -> AttributedObjectMap:
    amap = AttributedObjectMap(attribute_names=NAMES)
    chair = amap.new_object("chair")
    chair.model.box = Box3D((1.0, 2.0, 0.4), (0.6, 0.5, 0.8))
    chair.model.oad = ObjectAttributeDescriptor(NAMES, np.array([0.1, 0.8, 0.3, 0.5]), 12)
    chair.modeled, chair.number_of_observations = True, 12
    st = amap.new_object("stairway")
    st.model.box = Box3D((3.0, 1.0, 0.5), (1.5, 1.0, 1.0), math.radians(30))
    st.model.parameters = {"step_height": 0.2, "step_depth": 0.3, "width": 1.0, "height": 1.0, "depth": 1.5,
                           "pitch_deg": math.degrees(math.atan2(0.2, 0.3)), "num_steps": 5}
    st.modeled, st.number_of_observations = True, 40
    st.model.traversable = True
    return amap


def test_running_oad_equals_the_descriptors_own_update_loop():
    rng = np.random.default_rng(0)
    p = rng.random((23, 5))
    oad = ObjectAttributeDescriptor(tuple("abcde"))
    ref = []
    for row in p:                             # eq. 4.8, one observation at a time
        oad.update(row)
        ref.append(oad.values.copy())
    np.testing.assert_allclose(plots.running_oad(p), np.array(ref), rtol=1e-12, atol=1e-12)
    with pytest.raises(InputError, match=r"\(N, K\)"):
        plots.running_oad(np.zeros(3))


def test_top_down_boxes_are_drawn_at_the_objects_boxes_and_labelled():
    from matplotlib.patches import Polygon

    amap = _map()
    grid = OccupancyGrid(np.zeros((60, 80)), np.ones((60, 80)), 0.05, (-0.5, -0.5))
    fig = plots.plot_top_down(amap, grid)
    ax = fig.axes[0]
    outlines = [p for p in ax.patches if isinstance(p, Polygon) and not p.get_fill()]
    assert len(outlines) == 2
    for o, poly in zip(amap.objects, outlines):
        xy = poly.get_xy()[:4]
        lo, hi = o.model.box.aabb()           # the box's own axis-aligned hull (yaw included)
        np.testing.assert_allclose(xy.min(0), lo[:2], atol=1e-9)
        np.testing.assert_allclose(xy.max(0), hi[:2], atol=1e-9)
        # the centre of the outline is the centre of the box
        np.testing.assert_allclose(xy.mean(0), o.model.box.center[:2], atol=1e-9)
    labels = {t.get_text() for t in ax.texts}
    assert {"chair #0", "stairway #1"} <= labels
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    assert ax.get_xlim() == pytest.approx(grid.extent()[:2])
    img = _png_pixels(plots.figure_png(fig))
    assert img.std() > 10                     # not a blank page


def test_top_down_yawed_box_edges_follow_the_yaw():
    amap = _map()
    fig = plots.plot_top_down(amap, None)
    from matplotlib.patches import Polygon

    poly = [p for p in fig.axes[0].patches if isinstance(p, Polygon) and not p.get_fill()][1]
    xy = poly.get_xy()[:4]
    edge = xy[1] - xy[0]                       # the edge along the box's local x (its depth)
    assert math.atan2(edge[1], edge[0]) == pytest.approx(math.radians(30))
    assert np.linalg.norm(edge) == pytest.approx(1.5)


def test_oad_bar_plot_has_one_bar_per_attribute_at_its_value():
    vals = [0.1, 0.8, 0.3, 0.5]
    fig = plots.plot_oad(NAMES, vals, "OAD of chair #0", count=12)
    ax = fig.axes[0]
    heights = [b.get_height() for b in ax.patches]
    assert heights == pytest.approx(vals)
    assert [t.get_text() for t in ax.get_xticklabels()] == list(NAMES)
    assert ax.get_ylim() == (0.0, 1.0)
    assert "12 observations" in ax.get_title()
    with pytest.raises(InputError, match="4 names but 3 values"):
        plots.plot_oad(NAMES, vals[:3])


def test_convergence_plot_draws_each_attributes_running_mean():
    rng = np.random.default_rng(3)
    hist = plots.running_oad(rng.random((25, 4)))
    fig = plots.plot_convergence(NAMES, hist, refit_every=10, label_top=2)
    ax = fig.axes[0]
    lines = [ln for ln in ax.lines if ln.get_linestyle() != "None"]
    assert len(lines) == 4
    drawn = sorted(tuple(np.round(ln.get_ydata(), 12)) for ln in lines)
    want = sorted(tuple(np.round(hist[:, j], 12)) for j in range(4))
    assert drawn == want
    marks = [ln for ln in ax.lines if ln.get_linestyle() == "None"]
    assert all(list(m.get_xdata()) == [10, 20] for m in marks)
    assert len(ax.get_legend().get_texts()) == 2
    with pytest.raises(InputError, match="expected"):
        plots.plot_convergence(NAMES, np.zeros((3, 2)))


def test_stair_profile_and_side_view_match_the_parameters():
    amap = _map()
    st = amap.objects[1]
    prof = plots.stair_profile(st.model.parameters)
    assert prof[-1, 0] == pytest.approx(5 * 0.3) and prof[:, 1].max() == pytest.approx(5 * 0.2)
    fig = plots.plot_stairway(st)
    side = fig.axes[0]
    edges = [ln for ln in side.lines if ln.get_label() == "step edges"][0]
    s, z = np.asarray(edges.get_xdata()), np.asarray(edges.get_ydata())
    # nosings: one per step, from the first riser (box front, -depth/2) up by step_height each
    np.testing.assert_allclose(np.diff(s), 0.3)
    np.testing.assert_allclose(z, 0.2 * np.arange(1, 6))
    assert s[0] == pytest.approx(-0.75)
    plane = [ln for ln in side.lines if ln.get_label().startswith("plane")][0]
    px, pz = plane.get_xdata(), plane.get_ydata()
    assert math.degrees(math.atan2(pz[1] - pz[0], px[1] - px[0])) == pytest.approx(st.model.parameters["pitch_deg"])
    with pytest.raises(InputError, match="num_steps"):
        plots.stair_profile({"step_height": 0.2})


def test_figure_png_has_the_figure_size():
    fig = plots.plot_oad(NAMES, [0.2] * 4)
    png = plots.figure_png(fig, dpi=50)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    img = _png_pixels(png)
    w, h = fig.get_size_inches() * 50
    assert img.shape[:2] == (round(h), round(w))
    assert io.BytesIO(png).getbuffer().nbytes > 1000
