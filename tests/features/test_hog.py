"""HOG against scikit-image (cells and L2-Hys blocks), known answers, invariances, bad input."""

import numpy as np
import pytest
import torch
from skimage.feature import hog as sk_hog

from aom_torch.features.hog import HOG, hog_blocks, hog_cells, hog_gradients, hog_pyramid, orientation_bins


def _skimage_cells(img):
    """skimage's cell histograms: the blocks of hog() with 1x1-cell blocks and no normalisation
    are not exposed, so undo nothing and call the same internal routine skimage.feature.hog calls."""
    from skimage.feature import _hoghistogram
    from skimage.feature._hog import _hog_channel_gradient

    gr = np.empty_like(img)
    gc = np.empty_like(img)
    for c in range(img.shape[2]):
        gr[..., c], gc[..., c] = _hog_channel_gradient(img[..., c])
    best = np.hypot(gr, gc).argmax(2)
    rr, cc = np.meshgrid(np.arange(img.shape[0]), np.arange(img.shape[1]), indexing="ij", sparse=True)
    g_row, g_col = gr[rr, cc, best].astype(float), gc[rr, cc, best].astype(float)
    h, w = img.shape[:2]
    out = np.zeros((h // 8, w // 8, 9))
    _hoghistogram.hog_histograms(g_col, g_row, 8, 8, w, h, w // 8, h // 8, 9, out)
    return out


def _image(shape, dtype, seed):
    rng = np.random.default_rng(seed)
    if dtype == np.float32:  # camera-like: 8-bit values
        return (rng.integers(0, 256, shape + (3,)) / 255.0).astype(np.float32)
    return rng.random(shape + (3,))


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("shape,seed", [((37, 53), 0), ((64, 64), 1), ((17, 16), 2), ((120, 160), 3)])
def test_cell_histograms_equal_skimage_within_1e_4(dtype, shape, seed):
    img = _image(shape, dtype, seed)
    ours = hog_cells(torch.from_numpy(img).permute(2, 0, 1)[None], 8, 4)[0, :, ::2, ::2].permute(1, 2, 0)
    ref = _skimage_cells(img)
    assert ours.shape == ref.shape
    assert np.abs(ours.double().numpy() - ref).max() < 1e-4


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_l2hys_blocks_equal_skimage_hog_within_1e_4(dtype):
    img = _image((72, 96), dtype, 4)
    ref = sk_hog(img, orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2), block_norm="L2-Hys",
                 channel_axis=-1, feature_vector=False)
    blocks = hog_blocks(hog_cells(torch.from_numpy(img).permute(2, 0, 1)[None], 8, 4), 2)
    ours = blocks[0, :, ::2, ::2].permute(1, 2, 0).reshape(ref.shape)
    assert np.abs(ours.double().numpy() - ref).max() < 1e-4


def test_step_equal_to_cell_gives_skimage_grid_directly_for_grey_images():
    img = np.random.default_rng(5).random((40, 48))
    ref = sk_hog(img, orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2), block_norm="L2",
                 feature_vector=False)
    blocks = hog_blocks(hog_cells(torch.from_numpy(img)[None, None], 8, 8), 1, block_norm="L2")
    assert np.abs(blocks[0].permute(1, 2, 0).reshape(ref.shape).numpy() - ref).max() < 1e-6


def test_vertical_edge_votes_into_the_zero_degree_bin_with_its_mean_magnitude():
    img = torch.zeros(1, 1, 16, 16, dtype=torch.float64)
    img[..., 8:] = 1.0                     # step between columns 7 and 8: g_col = 1 at columns 7, 8
    cells = hog_cells(img, 8, 8)
    # cell (r, 0) holds column 7, cell (r, 1) column 8: 8 pixels of magnitude 1 of 64
    assert torch.allclose(cells[0, 0], torch.full((2, 2), 8 / 64, dtype=torch.float64))
    assert cells[0, 1:].abs().max() == 0


def test_orientation_bins_match_atan2_binning_on_random_gradients():
    g = torch.randn(2, 10000, dtype=torch.float64)
    o = torch.remainder(torch.rad2deg(torch.atan2(g[0], g[1])), 180.0)
    ref = torch.floor(o / 20).long().clamp(max=8)
    assert torch.equal(orientation_bins(g[0], g[1]), ref)


def test_cells_are_the_same_after_swapping_colour_channels():
    x = torch.rand(1, 3, 32, 32, dtype=torch.float64)
    assert torch.allclose(hog_cells(x), hog_cells(x[:, [2, 0, 1]]))


def test_gradients_choose_the_first_strongest_channel():
    x = torch.zeros(1, 3, 5, 5)
    x[0, 1, :, 3:] = 1.0
    x[0, 2, :, 3:] = 1.0   # tie with channel 1 -> channel 1
    x[0, 0, 3:, :] = 0.5   # weaker, other direction
    g_row, g_col, mag = hog_gradients(x)
    assert float(g_col[0, 0, 1, 2]) == 1.0 and float(g_row[0, 0, 1, 2]) == 0.0


def test_pyramid_levels_and_centres_in_input_pixels():
    levels = hog_pyramid(torch.rand(1, 3, 64, 80), 8, 4, [1.0, 0.5])
    assert [lv.descriptors.shape[1] for lv in levels] == [36, 36]
    lv0, lv1 = levels
    assert lv0.descriptors.shape[0] == ((64 - 16) // 4 + 1) * ((80 - 16) // 4 + 1)
    assert lv0.centres[0].tolist() == [8.0, 8.0] and lv0.centres[1].tolist() == [12.0, 8.0]
    assert lv1.centres[0].tolist() == [16.0, 16.0]
    assert torch.allclose(lv0.descriptors.norm(dim=1), torch.ones(lv0.descriptors.shape[0]), atol=1e-3)


def test_module_equals_function_and_skips_levels_smaller_than_a_block():
    x = torch.rand(1, 3, 20, 20)
    m = HOG(8, 4, 2, 2)
    got = m(x)
    ref = hog_pyramid(x, 8, 4, m.scales)
    assert len(got) == len(ref) == 1       # 20 * 0.707 < 16
    assert torch.equal(got[0].descriptors, ref[0].descriptors)
    assert m.dim == 36


def test_too_small_image_and_bad_step_raise():
    with pytest.raises(ValueError, match="at least 8x8"):
        hog_cells(torch.rand(1, 3, 7, 20))
    with pytest.raises(ValueError, match="must divide"):
        hog_cells(torch.rand(1, 3, 20, 20), 8, 3)


def test_channels_of_equal_magnitude_tie_as_in_skimage():
    # at pixel (5, 5): red gradient (rows, cols) = (4, 3) / 255, green (0, 5) / 255 -> equal magnitude
    img = np.zeros((16, 16, 3), np.uint8)
    img[6, 5, 0], img[4, 5, 0] = 4, 0          # red: g_row = 4
    img[5, 6, 0], img[5, 4, 0] = 3, 0          # red: g_col = 3
    img[5, 6, 1], img[5, 4, 1] = 5, 0          # green: g_col = 5
    x = (img / 255.0).astype(np.float32)
    ours = hog_cells(torch.from_numpy(x).permute(2, 0, 1)[None], 8, 8)[0].permute(1, 2, 0).double().numpy()
    assert np.abs(ours - _skimage_cells(x)).max() < 1e-6


def test_blocks_equal_skimage_on_a_real_8_bit_frame():
    from pathlib import Path

    root = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
    if not root.is_dir():
        root = Path("/work/shared/data/real")
    frames = sorted(root.glob("redwood/color/*.jpg"))
    if not frames:
        pytest.skip("no real frames in ../shared/data/real")
    from aom_torch.io.images import read_rgb

    img = read_rgb(frames[0])[:240, :320]
    for dtype in (np.float64, np.float32):
        x = (img / 255.0).astype(dtype)
        ref = sk_hog(x, orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2), block_norm="L2-Hys",
                     channel_axis=-1, feature_vector=False)
        ours = hog_blocks(hog_cells(torch.from_numpy(x).permute(2, 0, 1)[None], 8, 4), 2)[0, :, ::2, ::2]
        assert np.abs(ours.permute(1, 2, 0).reshape(ref.shape).double().numpy() - ref).max() < 1e-4


@pytest.mark.parametrize("shape,boxes", [((64, 80), [[20, 10, 50, 40]]),                   # interior window
                                         ((61, 83), [[60, 40, 83, 61], [0, 0, 9, 30]]),     # at the corners
                                         ((48, 52), [[0, 0, 52, 48]]),                      # whole image
                                         ((40, 90), [[3, 3, 5, 5]]),                        # no block centre inside
                                         # far-apart and overlapping boxes: one window per group
                                         ((120, 200), [[2, 3, 40, 50], [150, 70, 198, 118], [30, 40, 60, 80],
                                                       [120, 5, 140, 25]])])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_pyramid_restricted_to_boxes_gives_the_whole_levels_blocks(shape, boxes, dtype):
    # the whole levels' blocks are skimage's (tests above); the window must not change them
    from aom_torch.features.histograms import inside_boxes

    x = torch.from_numpy(_image(shape, np.float32 if dtype == torch.float32 else np.float64, 7)).permute(2, 0, 1)[None]
    b = torch.tensor(boxes, dtype=torch.float32)
    full = hog_pyramid(x, 8, 4, [1.0, 2 ** -0.5])
    win = hog_pyramid(x, 8, 4, [1.0, 2 ** -0.5], boxes=b)
    assert len(full) == len(win)
    for lf, lw in zip(full, win):
        kf, kw = inside_boxes(lf.centres, b).any(0), inside_boxes(lw.centres, b).any(0)
        assert torch.equal(lf.centres[kf], lw.centres[kw])
        assert lw.descriptors.shape[0] <= lf.descriptors.shape[0]
        if kf.any():
            assert (lf.descriptors[kf] - lw.descriptors[kw]).abs().max() < 1e-6


@pytest.mark.parametrize("layout", ["hwc_view", "contiguous"])
def test_float64_8_bit_image_ties_channels_as_skimage_in_any_memory_layout(layout):
    # 8-bit values in float64: many channels of equal magnitude; which one wins must not depend
    # on whether the tensor is a permuted numpy view or contiguous
    # (torch.hypot on this contiguous 640x480 image differs from numpy's in the last bit somewhere)
    from aom_torch.attributes.testing import random_image

    img = random_image(480, 640, 0) / 255.0
    ref = sk_hog(img, orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2), block_norm="L2-Hys",
                 channel_axis=-1, feature_vector=False)
    x = torch.from_numpy(img).permute(2, 0, 1)[None]
    if layout == "contiguous":
        x = x.contiguous()
    ours = hog_blocks(hog_cells(x, 8, 4), 2)[0, :, ::2, ::2].permute(1, 2, 0).reshape(ref.shape)
    assert np.abs(ours.numpy() - ref).max() < 1e-4


def test_box_groups_merge_overlapping_boxes_and_keep_far_ones_apart():
    from aom_torch.features.hog import box_groups

    boxes = [[2, 3, 40, 50], [150, 70, 198, 118], [30, 40, 60, 80], [120, 5, 140, 25]]
    groups = box_groups(boxes)                  # default overhead: 64 x 64 pixels a window
    assert groups == [[0, 2], [1], [3]]
    # without an overhead, two boxes share a window only where that costs no more pixels
    assert box_groups([[0, 0, 50, 50], [10, 10, 50, 52]], overhead=0) == [[0, 1]]
    assert box_groups(boxes, overhead=0) == [[0], [1], [2], [3]]
    assert sorted(i for g in groups for i in g) == [0, 1, 2, 3]
    # a large overhead per window puts everything into one window
    assert box_groups(boxes, overhead=1e9) == [[0, 1, 2, 3]]
    assert box_groups([]) == []


def test_windows_of_several_box_groups_return_each_block_once_in_grid_order():
    x = torch.from_numpy(_image((120, 200), np.float32, 3)).permute(2, 0, 1)[None]
    b = torch.tensor([[2, 3, 40, 50], [150, 70, 198, 118], [30, 40, 60, 80], [36, 45, 70, 90]], dtype=torch.float32)
    for lv in hog_pyramid(x, 8, 4, [1.0, 2 ** -0.5], boxes=b):
        assert lv.index is not None and lv.index.shape[0] == lv.descriptors.shape[0]
        assert torch.equal(lv.index, torch.unique(lv.index))          # sorted, no duplicates


def test_windowed_block_coordinates_equal_block_centres():
    """The windowed levels' block centres (numpy float32, any device) are block_centres' values."""
    from aom_torch.features.hog import _block_coords, block_centres

    for s in (1.0, 2 ** -0.5, 0.5):
        c = block_centres(torch.zeros(1, 36, 30, 40), 4, 16, s)
        assert np.array_equal(c[:, 0].reshape(30, 40)[0].numpy(), _block_coords(40, 4, 16, s))
        assert np.array_equal(c[:, 1].reshape(30, 40)[:, 0].numpy(), _block_coords(30, 4, 16, s))
