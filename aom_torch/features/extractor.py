"""The 9688-d attribute feature vector of every box of a frame (Alg. 4.1, lines 1-10).

Stages (each computed once per frame, shared by all its boxes, and only where a box needs it):
    1. the pixel grid: every pixel (``pixel_stride = 1``) or the 2x2 means (``2``); the samples
       inside the union of the boxes are kept;
    2. colour: LAB of the kept samples (:mod:`~aom_torch.features.colour`);
    3. texture: MR8 responses (:mod:`~aom_torch.features.texton`) on the grey image cropped to
       the union's bounding rectangle plus the filters' reach (the same values as on the whole
       image), read at the kept samples;
    4. HOG blocks on the pyramid (:mod:`~aom_torch.features.hog`), computed per level only on
       the window of blocks whose centres can lie in the boxes' bounding rectangle (the same
       values as on the whole level), kept when their centre lies in a box;
    5. nearest-centre quantisation to the three codebooks;
    6. 7 region histograms per feature type and box (:mod:`~aom_torch.features.histograms`),
       concatenated as ``[colour 7 x Kc | texture 7 x Kt | HOG 7 x Kh]``.

Notes:
    With ``pixel_stride = 2`` colour and texture are sampled on the 2x2-mean image (a quarter
    of the pixels; the filters' sigmas are halved so that they keep their size in input
    pixels). The histograms are normalised, so this changes them only by sampling; it takes
    the quantisation of colour and texture, the costliest part after HOG's, down 4x.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from typing import Iterator, Optional

import torch
import torch.nn.functional as F
from kornia.color import rgb_to_grayscale
from torch import nn

from aom_torch.core.errors import ModelFileError
from aom_torch.features import _fast
from aom_torch.features._checks import BoxesLike, ImageLike, as_boxes, as_image, check_shape
from aom_torch.features.colour import lab_pixels
from aom_torch.features.histograms import (GRID_COLS, GRID_ROWS, NUM_REGIONS, inside_boxes, region_histograms,
                                              region_histograms_shared)
from aom_torch.features.hog import HOG_ORIENTATIONS, hog_pyramid, pyramid_scales
from aom_torch.features.quantize import nearest_centre
from aom_torch.features.texton import MR8_ISO_SIGMA, MR8_SIGMAS, gaussian_derivative_kernels, mr8_responses


@dataclass(frozen=True)
class FeatureSettings:
    """Everything that shapes the raw descriptors; stored in every model file."""

    pixel_stride: int = 2
    """1: colour and texture on every pixel; 2: on the 2x2 means."""
    texton_sigmas: tuple[float, ...] = MR8_SIGMAS
    """Scales of MR8's edge and bar filters, input pixels."""
    texton_iso_sigma: float = MR8_ISO_SIGMA
    """Scale of MR8's Gaussian and LoG, input pixels."""
    hog_cell: int = 8
    hog_step: int = 4
    hog_scales_per_octave: int = 2
    hog_octaves: int = 1
    hog_orientations: int = HOG_ORIENTATIONS

    def __post_init__(self) -> None:
        if self.pixel_stride not in (1, 2):
            raise ValueError(f"pixel_stride: must be 1 or 2, got {self.pixel_stride}")
        if self.hog_cell % self.hog_step:
            raise ValueError(f"hog_step: must divide hog_cell ({self.hog_cell}), got {self.hog_step}")
        object.__setattr__(self, "texton_sigmas", tuple(float(s) for s in self.texton_sigmas))

    @property
    def texton_dim(self) -> int:
        return 2 * len(self.texton_sigmas) + 2

    @property
    def hog_dim(self) -> int:
        return 4 * self.hog_orientations

    @property
    def hog_scales(self) -> list[float]:
        return pyramid_scales(self.hog_scales_per_octave, self.hog_octaves)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["texton_sigmas"] = list(self.texton_sigmas)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "FeatureSettings":
        known = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        if "texton_sigmas" in known:
            known["texton_sigmas"] = tuple(known["texton_sigmas"])
        return cls(**known)

    @classmethod
    def from_config(cls, cfg) -> "FeatureSettings":
        """From an :class:`~aom_torch.config.AttributesConfig`."""
        return cls(pixel_stride=cfg.pixel_stride, hog_cell=cfg.hog_cell, hog_step=cfg.hog_step,
                   hog_scales_per_octave=cfg.hog_scales_per_octave, hog_octaves=cfg.hog_octaves)


@dataclass
class FrameSamples:
    """Raw descriptors of one frame inside the union of its boxes.

    Attributes:
        lab: ``(N, 3)`` LAB of the pixel samples.
        texton: ``(N, T)`` MR8 responses of the same samples.
        pixel_xy: ``(N, 2)`` their centres ``(x, y)``, input pixels.
        hog: ``(M, 36)`` HOG blocks (all pyramid levels).
        hog_xy: ``(M, 2)`` block centres, input pixels.
    """

    lab: torch.Tensor
    texton: torch.Tensor
    pixel_xy: torch.Tensor
    hog: torch.Tensor
    hog_xy: torch.Tensor


class _Stopwatch:
    """Adds the wall time of named stages to a dict (synchronising CUDA first)."""

    def __init__(self, out: Optional[dict], device: torch.device) -> None:
        self.out, self.cuda = out, device.type == "cuda"

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        if self.out is None:
            yield
            return
        if self.cuda:
            torch.cuda.synchronize()
        t = time.perf_counter()
        yield
        if self.cuda:
            torch.cuda.synchronize()
        self.out[name] = self.out.get(name, 0.0) + time.perf_counter() - t


def _pixel_grid(rgb: torch.Tensor, stride: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The sampled image ``(1, 3, h, w)`` and the centres of its columns ``(w,)`` and rows ``(h,)``."""
    if stride == 2:
        if rgb.shape[-2] < 2 or rgb.shape[-1] < 2:
            raise ValueError(f"image: pixel_stride 2 needs at least 2x2 pixels, got {tuple(rgb.shape[-2:])}")
        grid = _fast.avg_pool2(rgb) if _fast.usable(rgb) else F.avg_pool2d(rgb, 2)
    else:
        grid = rgb
    xs = (torch.ones_like(grid[0, 0, 0, :]).cumsum(0) - 0.5) * stride
    ys = (torch.ones_like(grid[0, 0, :, 0]).cumsum(0) - 0.5) * stride
    return grid, xs.float(), ys.float()


def frame_samples(rgb: torch.Tensor, boxes: torch.Tensor, settings: FeatureSettings = FeatureSettings(),
                  profile: Optional[dict] = None) -> FrameSamples:
    """Raw colour, texture and HOG descriptors of the samples inside the union of ``boxes``.

    Args:
        rgb: ``(1, 3, H, W)`` float in [0, 1] (see :func:`~aom_torch.features._checks.as_image`).
        boxes: ``(D, 4)`` float, clamped, non-empty (see :func:`~aom_torch.features._checks.as_boxes`).
        settings: the descriptor settings.
        profile: optional dict that receives seconds per stage.
    """
    check_shape(rgb, "1,3,H,W", "rgb")
    check_shape(boxes, "D,4", "boxes")
    clock = _Stopwatch(profile, rgb.device)
    return FrameSamples(*_colour_texture_samples(rgb, boxes, settings, clock), *_hog_samples(rgb, boxes, settings, clock))


def _colour_texture_samples(rgb: torch.Tensor, boxes: torch.Tensor, settings: FeatureSettings,
                            clock: "_Stopwatch") -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Stages 1-3: ``lab (N, 3)``, ``texton (N, T)`` and ``pixel_xy (N, 2)`` of the kept samples."""
    tracing = torch.jit.is_tracing()
    stride = settings.pixel_stride
    with clock("grid"):
        grid, xs, ys = _pixel_grid(rgb, stride)
        in_x = (xs[None] >= boxes[:, 0:1]) & (xs[None] < boxes[:, 2:3])      # (D, w)
        in_y = (ys[None] >= boxes[:, 1:2]) & (ys[None] < boxes[:, 3:4])      # (D, h)
        mask = (in_y[:, :, None] & in_x[:, None, :]).any(0)                  # (h, w)
        keep = mask.reshape(-1).nonzero()[:, 0]
        wg = torch.ones_like(xs, dtype=torch.int64).sum() if tracing else grid.shape[-1]   # symbolic when traced
        pixel_xy = torch.stack([xs[keep % wg], ys[torch.div(keep, wg, rounding_mode="floor")]], 1)
    with clock("lab"):
        lab = lab_pixels(grid.reshape(3, -1)[:, keep].t())
    with clock("texton"):
        sig = tuple(s / stride for s in settings.texton_sigmas)
        iso = settings.texton_iso_sigma / stride
        gray = rgb_to_grayscale(grid)
        if tracing:
            texton = _texton_cropped_graph(gray, mask, keep, sig, iso)
        elif keep.numel() == 0:
            resp = mr8_responses(gray, sig, iso)
            texton = resp.reshape(resp.shape[1], -1)[:, keep].t()
        else:
            texton = _texton_cropped(gray, mask, keep, sig, iso)
    return lab, texton, pixel_xy


def _hog_samples(rgb: torch.Tensor, boxes: torch.Tensor, settings: FeatureSettings,
                 clock: "_Stopwatch") -> tuple[torch.Tensor, torch.Tensor]:
    """Stage 4: HOG blocks ``(M, 36)`` whose centres lie in a box, and the centres ``(M, 2)``."""
    with clock("hog"):
        levels = hog_pyramid(rgb, settings.hog_cell, settings.hog_step, settings.hog_scales,
                             settings.hog_orientations, boxes)
        descs, centres = [], []
        for lv in levels:
            k = inside_boxes(lv.centres, boxes).any(0).nonzero()[:, 0]
            descs.append(lv.descriptors[k])
            centres.append(lv.centres[k])
        dim = settings.hog_dim
        hog = torch.cat(descs) if descs else rgb.new_zeros(0, dim)
        hog_xy = torch.cat(centres) if centres else rgb.new_zeros(0, 2)
    return hog, hog_xy


def _texton_cropped(gray: torch.Tensor, mask: torch.Tensor, keep: torch.Tensor, sigmas, iso: float) -> torch.Tensor:
    """MR8 at the kept samples, filtering only the union's bounding rectangle plus the filters'
    reach: inside it the responses equal those on the whole image."""
    h, w = mask.shape
    if _fast.usable(gray):
        texton = _fast.mr8_at(gray, keep // w, keep % w, sigmas, iso)
        if texton is not None:
            return texton
    reach = max((gaussian_derivative_kernels(s).shape[1] - 1) // 2 for s in (*sigmas, iso))
    rows = mask.any(1).nonzero()[:, 0]
    cols = mask.any(0).nonzero()[:, 0]
    r0, r1 = max(0, int(rows[0]) - reach), min(h, int(rows[-1]) + 1 + reach)
    c0, c1 = max(0, int(cols[0]) - reach), min(w, int(cols[-1]) + 1 + reach)
    # reflect padding needs a crop larger than the reach; else use the whole image
    if min(r1 - r0, c1 - c0) <= reach:
        r0, r1, c0, c1 = 0, h, 0, w
    resp = mr8_responses(gray[..., r0:r1, c0:c1], sigmas, iso)
    kr, kc = keep // w - r0, keep % w - c0
    return resp[0][:, kr, kc].t()


def _texton_cropped_graph(gray: torch.Tensor, mask: torch.Tensor, keep: torch.Tensor, sigmas,
                          iso: float) -> torch.Tensor:
    """:func:`_texton_cropped` with tensor bounds, for the traced (ONNX) graph: the rectangle
    is widened to more than the filters' reach where the image allows (reflect padding needs it)."""
    from aom_torch.features.hog import _crop, _first_last

    reach = max((gaussian_derivative_kernels(s).shape[1] - 1) // 2 for s in (*sigmas, iso))
    ones_r, ones_c = torch.ones_like(mask[:, 0], dtype=torch.int64), torch.ones_like(mask[0, :], dtype=torch.int64)
    h, w = ones_r.sum(), ones_c.sum()

    def bounds(any_: torch.Tensor, n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        first, end = _first_last(any_)
        lo = torch.clamp(first - reach, min=0)
        hi = torch.minimum(end + reach, n)
        size = torch.maximum(hi - lo, torch.minimum(n, torch.full_like(n, reach + 1)))
        lo = torch.minimum(lo, n - size)
        return lo, lo + size

    r0, r1 = bounds(mask.any(1), h)
    c0, c1 = bounds(mask.any(0), w)
    crop = _crop(_crop(gray, 2, r0, r1), 3, c0, c1)
    resp = mr8_responses(crop, sigmas, iso)
    kr, kc = torch.div(keep, w, rounding_mode="floor") - r0, keep % w - c0
    return resp[0][:, kr, kc].t()


class AttributeFeatures(nn.Module):
    """(image, boxes) -> ``(D, 7 (Kc + Kt + Kh))`` features: codebooks as buffers, settings fixed.

    Args:
        colour_centres: ``(Kc, 3)`` LAB codebook.
        texton_centres: ``(Kt, T)`` texture codebook (T = ``settings.texton_dim``).
        hog_centres: ``(Kh, 36)`` HOG codebook.
        settings: descriptor settings the codebooks were trained with.
    """

    def __init__(self, colour_centres: torch.Tensor, texton_centres: torch.Tensor, hog_centres: torch.Tensor,
                 settings: FeatureSettings = FeatureSettings()) -> None:
        super().__init__()
        self.settings = settings
        for name, c, dim in (("colour", colour_centres, 3), ("texton", texton_centres, settings.texton_dim),
                             ("hog", hog_centres, settings.hog_dim)):
            if c.dim() != 2 or c.shape[1] != dim:
                raise ModelFileError(f"{name} codebook: expected (K, {dim}) centres for these feature "
                                     f"settings, got {tuple(c.shape)}")
            self.register_buffer(f"{name}_centres", c.detach().float().clone())

    @property
    def sizes(self) -> tuple[int, int, int]:
        """Codebook sizes ``(Kc, Kt, Kh)``."""
        return (int(self.colour_centres.shape[0]), int(self.texton_centres.shape[0]),
                int(self.hog_centres.shape[0]))

    @property
    def feature_size(self) -> int:
        """``7 (Kc + Kt + Kh)``; 9688 for 128, 256 and 1000 centres."""
        return NUM_REGIONS * sum(self.sizes)

    def forward(self, rgb: torch.Tensor, boxes: torch.Tensor, profile: Optional[dict] = None) -> torch.Tensor:
        """Features of prepared inputs: ``rgb (1, 3, H, W)`` in [0, 1], ``boxes (D, 4)`` clamped.

        Returns:
            ``(D, feature_size)`` float32.
        """
        s, codes = self.samples_and_codes(rgb, boxes, profile)
        return self.histograms(s, codes, boxes, profile)

    def samples_and_codes(self, rgb: torch.Tensor, boxes: torch.Tensor,
                          profile: Optional[dict] = None) -> tuple[FrameSamples, tuple[torch.Tensor, ...]]:
        """Stages 1-5: the :class:`FrameSamples` and their ``(colour, texton, hog)`` codes."""
        s = frame_samples(rgb, boxes, self.settings, profile)
        return s, self.codes(s, profile)

    def codes(self, s: FrameSamples, profile: Optional[dict] = None) -> tuple[torch.Tensor, ...]:
        """Stage 5: the ``(colour, texton, hog)`` nearest-centre codes of :class:`FrameSamples`."""
        chunk = None if torch.jit.is_tracing() else 2048
        with _Stopwatch(profile, s.lab.device)("quantise"):
            # the samples come in image order (pixels row by row, HOG blocks level by level)
            return (nearest_centre(s.lab.float(), self.colour_centres, chunk, coherent=True),
                    nearest_centre(s.texton.float(), self.texton_centres, chunk, coherent=True),
                    nearest_centre(s.hog.float(), self.hog_centres, chunk, coherent=True))

    def histograms(self, s: FrameSamples, codes: tuple[torch.Tensor, ...], boxes: torch.Tensor,
                   profile: Optional[dict] = None) -> torch.Tensor:
        """Stage 6: ``(D, feature_size)`` region histograms of the ``(colour, texton, hog)`` codes."""
        kc, kt, kh = self.sizes
        with _Stopwatch(profile, boxes.device)("histograms"):
            b = boxes.float()
            if _fast.usable(s.pixel_xy, s.hog_xy, b):
                parts = _fast.region_histograms(codes[:2], s.pixel_xy, b, (kc, kt), GRID_COLS, GRID_ROWS)
                parts += _fast.region_histograms(codes[2:], s.hog_xy, b, (kh,), GRID_COLS, GRID_ROWS)
            else:
                parts = region_histograms_shared(codes[:2], s.pixel_xy, b, (kc, kt))
                parts.append(region_histograms(codes[2], s.hog_xy, b, kh))
            return torch.cat([p.reshape(p.shape[0], -1) for p in parts], 1)

    def from_samples(self, s: FrameSamples, boxes: torch.Tensor, profile: Optional[dict] = None) -> torch.Tensor:
        """Quantise and histogram :class:`FrameSamples` (stages 5 and 6)."""
        return self.histograms(s, self.codes(s, profile), boxes, profile)

    def extract(self, image: ImageLike, boxes: BoxesLike, profile: Optional[dict] = None) -> torch.Tensor:
        """Checked entry point: any accepted image (uint8/float, HWC array or CHW tensor) and
        pixel boxes (clamped as DESIGN.md); ``(D, feature_size)`` on the codebooks' device."""
        dev = self.colour_centres.device
        rgb = as_image(image, device=dev)
        b = as_boxes(boxes, rgb.shape[-1], rgb.shape[-2], device=dev)
        if b.shape[0] == 0:
            return torch.zeros(0, self.feature_size, device=dev)
        with torch.no_grad():
            return self.forward(rgb, b, profile)
