"""Typed configuration: one dataclass per component, validated on load.

``configs/default.yaml`` holds every tunable with its default; a user config may give any
subset of keys and the rest keep their defaults. Unknown keys and bad values raise
:class:`~aom_torch.core.errors.ConfigError` naming the key (``segmentation.alpha``), what was
expected and what came. YAML is always read with the safe loader.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional, Union, get_args, get_origin

import yaml

from aom_torch.core.classes import CLASSES
from aom_torch.core.errors import ConfigError, PathLike

ATTRIBUTES_TABLE_1_1: tuple[str, ...] = (
    "metal", "plastic", "cloth", "glass", "wood", "wool", "leather",
    "2d_boxy", "3d_boxy", "round", "vertical_cylinder", "horizontal_cylinder",
    "clear", "shiny", "text",
    "furniture_arm", "furniture_leg", "furniture_back", "furniture_seat", "screen",
)
COLOUR_ATTRIBUTES: tuple[str, ...] = (
    "red", "yellow", "green", "cyan", "blue", "magenta", "black", "gray", "light", "bright",
)
UP_AXES = ("z", "-z", "y", "-y", "x", "-x")


def _positive(key: str, value: float) -> None:
    if not value > 0:
        raise ConfigError(f"{key}: must be > 0, got {value}")


def _non_negative(key: str, value: float) -> None:
    if not value >= 0:
        raise ConfigError(f"{key}: must be >= 0, got {value}")


@dataclass
class GeneralConfig:
    classes: list[str] = field(default_factory=lambda: list(CLASSES))
    """Object classes the map knows (PASCAL VOC names); stairway is the parametric one."""
    attributes: list[str] = field(default_factory=lambda: list(ATTRIBUTES_TABLE_1_1 + COLOUR_ATTRIBUTES))
    """Attribute names and their order (Table 1.1 plus the colour attributes of appendix A)."""
    up_axis: Literal["z", "-z", "y", "-y", "x", "-x"] = "z"
    """World axis that points up (against gravity)."""
    floor_height: float = 0.0
    """Height of the floor along the up axis, metres."""
    depth_scale: float = 5000.0
    """Raw depth value per metre in 16-bit depth images (TUM: 5000)."""
    max_dt: float = 0.02
    """Largest time difference, seconds, for associating rgb, depth, poses and detections."""
    threads: int = 0
    """Torch CPU threads of the tensor stages (0 = one per core, less one for the refit worker when mapping.refit_in_background); 1 is faster when other processes share the cores."""
    release_memory_every: int = 500
    """Frames between returns of freed heap memory to the system in the mapping loop (glibc malloc_trim; keeps RSS flat over long runs, aom_torch.core.memory; 0 = never)."""

    def validate(self, prefix: str) -> None:
        unknown = [c for c in self.classes if c not in CLASSES]
        if unknown or not self.classes:
            raise ConfigError(f"{prefix}.classes: unknown class(es) {unknown}; choose from {list(CLASSES)}")
        if len(set(self.attributes)) != len(self.attributes) or not self.attributes:
            raise ConfigError(f"{prefix}.attributes: must be a non-empty list of distinct names")
        _positive(f"{prefix}.depth_scale", self.depth_scale)
        _positive(f"{prefix}.max_dt", self.max_dt)
        _non_negative(f"{prefix}.threads", self.threads)
        _non_negative(f"{prefix}.release_memory_every", self.release_memory_every)


@dataclass
class SegmentationConfig:
    method: Literal["hcs", "hc", "hs", "gcs", "hcsn"] = "hcs"
    """MRF variant of Table 2.1 (default HCS: histogram + colour + spatial + smoothness)."""
    alpha: float = 500.0
    """Weight of the OSH unary term, eq. 2.3 (§2.3.2)."""
    beta: float = 0.5
    """Weight of the XYZ pairwise distance, eq. 2.5, distances in metres (16 did ~0.01 F1 better on validation seeds)."""
    gamma: float = 2000.0
    """Weight of the HSV colour pairwise distance, eq. 2.6."""
    kappa: float = 250.0
    """Constant smoothness penalty, eq. 2.4."""
    osh_bins: int = 100
    """Bins per axis of the Object Scale Histograms (u_n, v_n, d_n), eq. 2.1."""
    empty_bin_probability: float = 1e-6
    """Floor for empty histogram bins instead of -inf in -ln OSH."""
    hcsn_lambda: float = 1.0
    """Weight of the convexity/normal potential (Lai et al.) in HCSN."""
    hcsn_epsilon: float = 0.1
    """Epsilon of the convexity/normal potential in HCSN."""
    osh_file: str = ""
    """OSH model (.npz with its .yaml beside it); empty = the model shipped in aom_torch/models/osh.npz."""
    osh_scale_max: float = 3.0
    """Upper edge of the d_n (object scale) axis of newly trained OSHs; a model file keeps its own."""
    osh_smoothing: float = 1.0
    """Gaussian blur of the OSH counts at load time, in bins (0 = raw counts as the dissertation; 1 tuned on validation seeds)."""
    hsv_scale: float = 255.0
    """Units of saturation and value in D_color, eq. 2.6 (255 = OpenCV's 8-bit HSV)."""
    xyz_distance_floor: float = 0.001
    """Smallest 3D distance in D_XYZ, metres (equal points give beta / floor, not inf)."""
    colour_distance_floor: float = 1.0
    """Smallest HSV distance in D_color, in hsv_scale units (equal colours give gamma / floor)."""
    min_box_size: int = 2
    """Boxes narrower or lower than this many pixels after clamping get an empty mask."""
    missing_osh: Literal["gaussian", "error"] = "gaussian"
    """A class without OSH: use the centred Gaussian prior of GCS (with a warning), or fail."""
    refine_iterations: int = 1
    """Appearance refinements after the first cut (per-box colour + depth histograms learnt from the cut, then cut again; 0 = chapter 2 as published; 1 tuned on validation seeds)."""
    refine_min_pixels: int = 12000
    """Boxes with fewer pixels skip the refinement (their cut is already good and the second cut would cost a third more; 0: every box is refined)."""
    refine_weight: float = 600.0
    """Weight of the refinement's -ln p(colour, depth | label) unary term (same units as alpha)."""
    refine_levels: int = 8
    """Levels per RGB channel of the refinement's colour code."""
    refine_depth_bins: int = 4
    """Bins over the box's depth range in the refinement's code (0 = colour only)."""
    refine_ring: float = 1.0
    """Band around the box, as a fraction of its longer side, whose pixels join the refinement's background samples (0 = none)."""

    def validate(self, prefix: str) -> None:
        for name in ("alpha", "kappa", "empty_bin_probability", "osh_scale_max", "xyz_distance_floor",
                     "colour_distance_floor", "hsv_scale"):
            _positive(f"{prefix}.{name}", getattr(self, name))
        for name in ("beta", "gamma", "hcsn_lambda", "hcsn_epsilon", "osh_smoothing"):
            _non_negative(f"{prefix}.{name}", getattr(self, name))
        if not 2 <= self.osh_bins <= 1000:
            raise ConfigError(f"{prefix}.osh_bins: must lie in [2, 1000], got {self.osh_bins}")
        if not self.empty_bin_probability < 1:
            raise ConfigError(f"{prefix}.empty_bin_probability: must lie in (0, 1), got {self.empty_bin_probability}")
        for name in ("refine_weight", "refine_ring"):
            _non_negative(f"{prefix}.{name}", getattr(self, name))
        _non_negative(f"{prefix}.refine_min_pixels", self.refine_min_pixels)
        if self.refine_iterations < 0:
            raise ConfigError(f"{prefix}.refine_iterations: must be >= 0, got {self.refine_iterations}")
        if not 1 <= self.refine_levels <= 64:
            raise ConfigError(f"{prefix}.refine_levels: must lie in [1, 64], got {self.refine_levels}")
        if not 0 <= self.refine_depth_bins <= 256:
            raise ConfigError(f"{prefix}.refine_depth_bins: must lie in [0, 256], got {self.refine_depth_bins}")
        if self.min_box_size < 1:
            raise ConfigError(f"{prefix}.min_box_size: must be >= 1, got {self.min_box_size}")


@dataclass
class AttributesConfig:
    colour_centres: int = 128
    """k-means centres of the LAB colour codebook (Alg. 4.1)."""
    texton_centres: int = 256
    """k-means centres of the texton codebook."""
    hog_centres: int = 1000
    """k-means centres of the HOG codebook."""
    hog_cell: int = 8
    """HOG cell size in pixels (Dalal-Triggs)."""
    hog_step: int = 4
    """HOG block step in pixels."""
    hog_scales_per_octave: int = 2
    """HOG scales per octave."""
    hog_octaves: int = 1
    """Octaves of the HOG pyramid (scales 2^(-i/scales_per_octave)); 1 = scales 1 and 1/sqrt(2)."""
    pixel_stride: int = 2
    """Colour and texton features on every pixel (1) or on 2x2-mean pixels (2, faster)."""
    l1_strength: float = 3e-4
    """L1 regularisation weight of the attribute logistic regressions (eq. 4.3)."""
    model: Optional[str] = None
    """Attribute model folder (safetensors + YAML); None = the simulator model shipped with aom_torch."""
    device: str = "cpu"
    """Torch device of the attribute stage (cpu, cuda, cuda:1, ...)."""
    hue_attributes: Literal["hsv", "learned"] = "hsv"
    """The six hue attributes (red ... magenta): appendix A's HSV histogram thresholds on the segmentation mask (hsv), or the learned box classifiers (learned); black/gray/light/bright stay learned (shading)."""
    mask_head: Literal["auto", "off"] = "auto"
    """Mask head of the attribute model (features pooled over the segmentation mask): auto = used for detections with a mask when the model folder has one; off = box model only (quote 'off' in YAML)."""
    backend: Literal["torch", "onnxruntime"] = "torch"
    """Runtime of the attribute stage: torch, or onnxruntime + numpy (no torch; needs the graph of attributes.onnx, same probabilities)."""
    onnx: Optional[str] = None
    """Box-stage ONNX graph of the model for backend onnxruntime (written by `aom export attributes`); None = attributes_box_stage.onnx in the model folder."""
    trace_box_stage: bool = True
    """Backend torch on the CPU without numba: run the box stage (features, codes, box histograms) as a TorchScript trace of the graph `aom export attributes` exports, traced once per image size (same codes, features to float32 rounding); it holds Python's GIL for none of its ops, so the frame loop's other threads run beside it (false = eager PyTorch). With numba installed (extra 'fast') the eager stage runs compiled kernels, is faster than the trace, and this is not used."""

    def validate(self, prefix: str) -> None:
        if self.hue_attributes not in ("hsv", "learned"):
            raise ConfigError(f"{prefix}.hue_attributes must be 'hsv' or 'learned', got {self.hue_attributes!r}")
        if not (isinstance(self.mask_head, str) and self.mask_head in ("auto", "off")):
            hint = " (in YAML write 'off' in quotes: unquoted off reads as false)" if self.mask_head is False else ""
            raise ConfigError(f"{prefix}.mask_head: must be 'auto' or 'off', got {self.mask_head!r}{hint}")
        if self.backend not in ("torch", "onnxruntime"):
            raise ConfigError(f"{prefix}.backend: must be 'torch' or 'onnxruntime', got {self.backend!r}")
        if self.backend == "onnxruntime" and self.device != "cpu":
            raise ConfigError(f"{prefix}.device: the onnxruntime backend runs on the CPU, got {self.device!r}; "
                              f"set {prefix}.device: cpu or {prefix}.backend: torch")
        if self.onnx is not None and not isinstance(self.onnx, str):
            raise ConfigError(f"{prefix}.onnx: must be a path or null, got {self.onnx!r}")
        for name in ("colour_centres", "texton_centres", "hog_centres", "hog_cell", "hog_step",
                     "hog_scales_per_octave", "hog_octaves"):
            _positive(f"{prefix}.{name}", getattr(self, name))
        _non_negative(f"{prefix}.l1_strength", self.l1_strength)
        if self.pixel_stride not in (1, 2):
            raise ConfigError(f"{prefix}.pixel_stride: must be 1 or 2, got {self.pixel_stride}")
        if self.hog_cell % self.hog_step:
            raise ConfigError(f"{prefix}.hog_step: must divide hog_cell ({self.hog_cell}), got {self.hog_step}")
        if not (self.device == "cpu" or self.device.startswith("cuda")):
            raise ConfigError(f"{prefix}.device: must be 'cpu' or 'cuda[:N]', got {self.device!r}")


@dataclass
class ReconstructionConfig:
    voxel_size: float = 0.005
    """Voxel grid size during model fitting, metres (0.5 cm, §5.2)."""
    outlier_method: Literal["mode", "mean"] = "mode"
    """Statistical outlier removal: mode (§2.2.4) or mean (Rusu et al.)."""
    outlier_k: int = 30
    """Neighbours K for the mean k-NN distance."""
    outlier_std: float = 1.0
    """Points farther than this many standard deviations from the mean/mode are removed."""
    outlier_two_sided: bool = False
    """Also remove points denser than mean/mode minus outlier_std deviations (Fig. 2.4's ±s)."""
    outlier_bins: int = 0
    """Histogram bins of the mode method; 0 = Freedman-Diaconis rule."""
    knn_backend: Literal["auto", "torch", "open3d", "scipy", "grid"] = "auto"
    """k-NN of the reconstruction's outlier removal: torch (the tensor grid index, CPU/CUDA), open3d (Open3D's nns, CPU), scipy (SciPy's cKDTree, CPU; releases the GIL), grid (a compiled uniform-grid search, CPU, needs numba: the same distances as scipy's, faster; releases the GIL), auto = grid on CPU when numba is installed, else open3d (scipy for refits in a worker thread, mapping.refit_in_background, and when Open3D is not installed), torch on CUDA; open3d, scipy and grid need no torch (docs/robot.md)."""

    def validate(self, prefix: str) -> None:
        _positive(f"{prefix}.voxel_size", self.voxel_size)
        _positive(f"{prefix}.outlier_k", self.outlier_k)
        _positive(f"{prefix}.outlier_std", self.outlier_std)
        _non_negative(f"{prefix}.outlier_bins", self.outlier_bins)


@dataclass
class MappingConfig:
    modeling_period: int = 10
    """k: observations accumulated between refits (§5.1.3); a model is 'modeled' after k."""
    refit_growth: float = 0.5
    """After its first fit a model refits when its queue holds max(k, refit_growth x the observations already fused into it) observations, at most refit_max_period (0 = every k, as the text; with 0.5 the period grows by half with each refit up to the cap, so a long run's refit cost stops growing; 1 kept less of the iterated outlier removal: demo table precision 0.945 -> 0.743)."""
    refit_max_period: int = 40
    """Largest period of refit_growth, in observations (a mature model still takes new views in this often)."""
    stair_join_distance: float = 2.0
    """Stair observations join a model within this distance of its centroid, metres (§3.2.3)."""
    min_points: int = 50
    """Observations with fewer 3D points are dropped; for object detections the bound is per 640x480 pixels and scales with the frame's pixel count (12 at 320x240: the same object covers a quarter of the points; aom_torch.mapping.pipeline.scaled_min_points); stairway detections: edge points, as is."""
    tentative_timeout: float = 30.0
    """A model not yet fitted (fewer than k observations) is dropped when not observed for this many seconds (false positives; 0 = never)."""
    plausible_size: float = 1 / 3
    """A non-parametric model is confirmed (modeled, exported) only once its box reaches this fraction of its class's smallest instance on every side (aom_torch.core.classes.MIN_CLASS_SIZE: a chair 0.38 x 0.40 m, 0.75 m high; a third of it: 13 cm, 25 cm high); a smaller model is a piece of something (a chair's leg, a strip of wall beside one) and stays tentative: it takes the observations that intersect its box, is refit every k of them, and is dropped like any tentative model when no longer observed (0 = off)."""
    view_coverage: float = 0.2
    """A non-parametric model (not a bottle) is confirmed only when, in the median of its latest views (view_consistency_max_views), its points cover at least this fraction of the detection box (the rectangle around their projection, inside the box; aom_torch.mapping.objects.box_coverage): a chair's leg seen alone in a hidden chair's box, or a plant in front of a TV in the TV's box, covers a tenth of it, a real object's model most of it. Bottles are exempt (a clear bottle's model holds only the pixels with depth). Until then the model stays tentative as with plausible_size (0 = off)."""
    fitter: Literal["reconstruction", "voxel"] = "reconstruction"
    """Refit of non-parametric models: Alg. 5.3 (outlier removal + weighted voxel grid) or the voxel grid alone."""
    refit_voxel_first: bool = True
    """Pool model and queued views in the voxel grid before the outlier removal of a refit (k-NN over the model's voxels, not every view point)."""
    view_consistency: float = 0.9
    """A refit keeps a model point only if it projects inside the object's detection box in at least this fraction of the views that see it (0 = off)."""
    view_consistency_min_views: int = 4
    """Points seen by fewer views (and models with fewer views) are not judged."""
    view_consistency_max_views: int = 60
    """Only the latest this many views vote."""
    view_consistency_margin: float = 0.05
    """Boxes are grown by this fraction of their size (detector jitter) for the vote."""
    view_consistency_occlusion: float = 0.03
    """A view does not vote on a model point that lies more than this (metres) + view_consistency_occlusion_z2 d^2 behind its sensor depth d at the point's pixel: the point is hidden there (a chair's leg behind the table falls outside that view's box without being wrong). Each view then keeps its depth, every view_consistency_depth_step-th pixel (38 kB at 640 x 480 and step 4). 0 = off: every view in whose image the point lies votes. With view_part_fraction 0 (the defaults together) Table 2.2's Mode+Views+Masks row went from 94.3/65.3 to 91.2/74.2 on seed 11; the vote costs about 1-2 ms a frame on 2 cores (docs/mapping/view_cleaning.md)."""
    view_consistency_occlusion_z2: float = 0.01
    """Quadratic part of that tolerance, 1/metres (times d^2: the sensor's noise)."""
    view_consistency_depth_step: int = 4
    """The views' depth for the occlusion test keeps every this-th pixel in both directions."""
    view_mask_vote: float = 0.5
    """A refit keeps a model point only if at least this fraction of the latest views (view_consistency_max_views) that *see* it (it projects into the view's box onto a pixel whose sensor depth is its own, within view_mask_vote_tol + view_mask_vote_tol_z2 z^2) hold that pixel in their cleaned mask (aom_torch.mapping.objects.mask_votes): the multi-view choice of each view's depth segments, against a wall, floor or neighbour that the cleaning gave the object in a minority of views. Each view then keeps its box's depth and mask crop (5 bytes a sample, every view_mask_vote_step-th pixel; the latest views only). 0 = off."""
    view_mask_vote_step: int = 2
    """The views' crops for the mask vote keep every this-th pixel of the box in both directions (2: a quarter of the memory)."""
    view_mask_vote_min_views: int = 2
    """Points seen by fewer views are not judged by the mask vote."""
    view_mask_vote_tol: float = 0.02
    """Depth tolerance of 'seen' in the mask vote, metres (plus view_mask_vote_tol_z2 z^2)."""
    view_mask_vote_tol_z2: float = 0.01
    """Depth tolerance growing with the squared depth (the sensor's noise), 1/m."""
    refit_in_background: bool = True
    """Run the refits (Alg. 5.3) of `aom map` in a worker thread while the next frame is segmented; their results go into the map, in order, before that frame's observations (deterministic; false = refit in the frame loop)."""
    refit_install_delay: int = 4
    """Frames a background refit may take before the frame loop waits for it: a refit started at frame t goes into the map before frame t + 1 + this many (deterministic; 0 = before the next frame; the model keeps its previous fit meanwhile)."""
    prefetch_attributes: bool = True
    """Compute the next frame's attribute descriptors, codes and box features in a worker thread while this frame is segmented and mapped (the mask-pooled part waits for the masks; the same probabilities as without; false = all in the frame loop)."""
    prefetch_segmentation: bool = True
    """Segment the next frame's detections in a worker thread while this frame is mapped (the graph cuts hold no GIL where numba is installed; the same masks and map as without: the segmenter is a function of the frame and its detections; false = in the frame loop). With prefetch_attributes too, one pool of two workers takes the next frame's box stage, its cuts (in two parts of about equal box area) and its stair detection, whichever worker is free (dining room, 600 frames, 2 cores, 3 interleaved runs: 96.9 -> 94.0 ms a frame). On 2 cores (interleaved runs, noisy host) the dining room's frame loop took 118-152 against 128-143 ms a frame (medians 126 and 137), the demo's 66-89 against 73-91 (80 and 87); docs/mapping/README.md."""
    refit_stats_voxel: float = 0.0
    """Edge of a coarser grid on which refits judge their model voxels: the k-NN outlier statistics and the multi-view box vote run once per cell and hold for the model voxels inside it (metres; faster, but 0.01 lowered the precision of the demo's table; 0 = judge every model voxel, reconstruction.voxel_size)."""
    floor_clearance: float = 0.015
    """Model points closer than this to the floor plane (0 along general.up_axis) are dropped at refits (the floor between legs and under a table is inside every view's box; 0 = off)."""
    view_voxel: float = 0.005
    """Each view's points are voxel-downsampled with weights on arrival (metres; 0 = keep every point)."""
    view_depth_smoothing: float = 0.0
    """Before lifting, each pixel of the cleaned view takes the mean depth of the view's pixels in its window of this radius (pixels at 640x480, scaled with the width, at least 1) that lie within view_depth_smoothing_rel of its own depth, against the sensor's noise shell (aom_torch.reconstruction.depth_smoothing; 2 = a 5x5 window: views 5-20 points more precise, models 3-12 points more precise and 4-8 points less complete in Table 2.2, docs/mapping/view_cleaning.md; 0 = off, the default)."""
    view_depth_smoothing_rel: float = 0.03
    """Neighbours whose depth differs from the pixel's by more than this fraction of it take no part in its mean (edges inside the view stay sharp)."""
    view_component_voxel: float = 0.04
    """Each view keeps its main 26-connected component on a grid of this edge (drops flying pixels before Alg. 5.1's box test; 0 = off)."""
    view_component_min_points: int = 2
    """Points a voxel of that grid needs to count as occupied."""
    view_depth_jump: float = 0.01
    """Each view's mask is first split where neighbouring depths differ by more than view_depth_jump + view_depth_jump_z2 * z^2 (metres; occluders, background and flying pixels become separate segments) and its main segment(s) kept; both 0 = off."""
    view_depth_jump_z2: float = 0.01
    """Quadratic part of that step, 1/metres (Kinect noise and disparity quantisation grow with z^2: a 1/8 px disparity step is 0.0029 z^2)."""
    view_floor_clearance: float = 0.03
    """Pixels of a view less than this above the floor (general.floor_height along general.up_axis) belong to no object and are dropped before that split (the floor joins a chair's legs to the next chair's); only while floor_clearance > 0 (the floor is known; 0 = off)."""
    view_box_margin: float = 0.1
    """Band around a view's detection box, as a fraction of its longer side, into which a segment's surface may not run on (see view_box_spill)."""
    view_box_spill: float = 0.3
    """A segment whose surface runs on without a depth step into that band over more than this times its own pixels is background or an occluder cut by the box, not the object (0 = off)."""
    view_depth_spread: float = 1.0
    """Segments besides a view's main (nearest large) one are kept only within this many times the box's metric size (longer side x depth / focal) of its depth."""
    view_through_spill: float = 1.0
    """Seen through or past the object: a view's main segment that runs on into the box's band over more than this times its own pixels, and lies more than view_depth_spread box sizes behind a segment in front of it that does not run on (the label of a glass bottle and the wall seen through its glass), is background and dropped with the other such segments (0 = off)."""
    view_main_extent: float = 0.0
    """A view's main segment (the nearest large one) is taken only among the large segments whose bounding rectangle is at least this fraction of the largest of theirs: the object spans its box, a piece of an undetected occluder in front of it (the far part of a table before a chair) fills a corner (0 = off, the default: 0.5 gave better views on the tuning sequences but 0.2-2.8 points less precise Table 2.2 models; docs/mapping/view_cleaning.md)."""
    view_part_fraction: float = 0.0
    """Besides a view's main segment, its other depth segments within view_depth_spread are kept when they have at least this fraction of the main one's pixels (an object seen in parts past an occluder); 0, the default = every segment within that depth, however small: a table top seen at a grazing angle keeps only scattered valid pixels, each its own small segment (0.25, the share of rule 2 and the earlier default, dropped them; Table 2.2 recall +5 to +10 points, docs/mapping/view_cleaning.md)."""
    view_claim: float = 0.5
    """A segment of a view more than this fraction inside another detection's mask of the frame, where that detection's segment of it is larger, is left to that detection (a half-hidden chair's box holds mostly the chair in front of it; >= 1 = off)."""
    view_depth_slope: bool = False
    """Depth segments also join neighbours that a depth step parts where the inverse depth runs on linearly through them (a plane seen at a grazing angle: a table top far from the camera steps by several centimetres a row); an occluding edge breaks the linearity (aom_torch.reconstruction.clusters.depth_segments)."""
    view_claim_kept: bool = False
    """view_claim only where the other detection's own cleaning keeps the segment it holds: a chair's mask that also holds the table top behind it, and drops it, leaves the top to the table instead of taking it from it (off by default: on the Table 2.2 sequences it made the views about as good and the fused models no better; docs/mapping/view_cleaning.md)."""
    view_border_strip: float = 0.25
    """A detection box that touches the image border and whose in-image part is, across that border, narrower than this fraction of its other side is not lifted: the object lies mostly outside the image, and the strip holds a slice of it beside whatever stands next to it (the wall), which nothing in the view tells apart (0 = off)."""
    max_camera_speed: float = 5.0
    """A frame whose pose moved faster than this (m/s) from the last accepted pose is skipped as a pose jump (0 = no check)."""
    max_camera_turn_deg: float = 540.0
    """Same for rotation, degrees per second (0 = no check)."""
    pose_jump_reset: int = 5
    """After this many consecutive jumps the new pose is accepted (the pose source relocalised)."""
    min_valid_depth: float = 0.01
    """A frame with a smaller fraction of valid depth pixels (all-zero depth, sensor fault) gets no detections mapped."""
    min_rgb_std: float = 2.0
    """A frame whose RGB has a smaller standard deviation (black, saturated or frozen-uniform image) gets no detections mapped."""

    def validate(self, prefix: str) -> None:
        _non_negative(f"{prefix}.max_camera_speed", self.max_camera_speed)
        _non_negative(f"{prefix}.max_camera_turn_deg", self.max_camera_turn_deg)
        _positive(f"{prefix}.pose_jump_reset", self.pose_jump_reset)
        if not 0.0 <= self.min_valid_depth <= 1.0:
            raise ConfigError(f"{prefix}.min_valid_depth: must be in [0, 1], got {self.min_valid_depth}")
        _non_negative(f"{prefix}.min_rgb_std", self.min_rgb_std)
        if self.fitter not in ("reconstruction", "voxel"):
            raise ConfigError(f"{prefix}.fitter must be 'reconstruction' or 'voxel', got {self.fitter!r}")
        _non_negative(f"{prefix}.view_voxel", self.view_voxel)
        _non_negative(f"{prefix}.view_depth_smoothing", self.view_depth_smoothing)
        _positive(f"{prefix}.view_depth_smoothing_rel", self.view_depth_smoothing_rel)
        _non_negative(f"{prefix}.tentative_timeout", self.tentative_timeout)
        _non_negative(f"{prefix}.plausible_size", self.plausible_size)
        if not 0 <= self.view_coverage <= 1:
            raise ConfigError(f"{prefix}.view_coverage: must be in [0, 1], got {self.view_coverage}")
        if not 0.0 <= self.view_consistency <= 1.0:
            raise ConfigError(f"{prefix}.view_consistency: must be in [0, 1], got {self.view_consistency}")
        _positive(f"{prefix}.view_consistency_min_views", self.view_consistency_min_views)
        _positive(f"{prefix}.view_consistency_max_views", self.view_consistency_max_views)
        _non_negative(f"{prefix}.view_consistency_margin", self.view_consistency_margin)
        _non_negative(f"{prefix}.view_consistency_occlusion", self.view_consistency_occlusion)
        _non_negative(f"{prefix}.view_consistency_occlusion_z2", self.view_consistency_occlusion_z2)
        _positive(f"{prefix}.view_consistency_depth_step", self.view_consistency_depth_step)
        if not 0.0 <= self.view_mask_vote <= 1.0:
            raise ConfigError(f"{prefix}.view_mask_vote: must be in [0, 1], got {self.view_mask_vote}")
        _positive(f"{prefix}.view_mask_vote_min_views", self.view_mask_vote_min_views)
        _positive(f"{prefix}.view_mask_vote_step", self.view_mask_vote_step)
        _non_negative(f"{prefix}.view_mask_vote_tol", self.view_mask_vote_tol)
        _non_negative(f"{prefix}.view_mask_vote_tol_z2", self.view_mask_vote_tol_z2)
        _non_negative(f"{prefix}.refit_stats_voxel", self.refit_stats_voxel)
        if not self.refit_stats_voxel < float("inf"):
            raise ConfigError(f"{prefix}.refit_stats_voxel: must be a finite edge in metres (0 = off), "
                              f"got {self.refit_stats_voxel}")
        _non_negative(f"{prefix}.floor_clearance", self.floor_clearance)
        _non_negative(f"{prefix}.view_component_voxel", self.view_component_voxel)
        _positive(f"{prefix}.view_component_min_points", self.view_component_min_points)
        _non_negative(f"{prefix}.view_depth_jump", self.view_depth_jump)
        _non_negative(f"{prefix}.view_depth_jump_z2", self.view_depth_jump_z2)
        _non_negative(f"{prefix}.view_claim", self.view_claim)
        _non_negative(f"{prefix}.view_border_strip", self.view_border_strip)
        _non_negative(f"{prefix}.view_floor_clearance", self.view_floor_clearance)
        _non_negative(f"{prefix}.view_box_margin", self.view_box_margin)
        _non_negative(f"{prefix}.view_box_spill", self.view_box_spill)
        _non_negative(f"{prefix}.view_depth_spread", self.view_depth_spread)
        _non_negative(f"{prefix}.view_through_spill", self.view_through_spill)
        _non_negative(f"{prefix}.view_main_extent", self.view_main_extent)
        if self.view_main_extent > 1:
            raise ConfigError(f"{prefix}.view_main_extent must be in [0, 1], got {self.view_main_extent}")
        if not 0.0 <= self.view_part_fraction <= 1.0:
            raise ConfigError(f"{prefix}.view_part_fraction: must be in [0, 1], got {self.view_part_fraction}")
        _positive(f"{prefix}.modeling_period", self.modeling_period)
        _non_negative(f"{prefix}.refit_growth", self.refit_growth)
        if not self.refit_growth < float("inf"):
            raise ConfigError(f"{prefix}.refit_growth: must be finite, got {self.refit_growth}")
        _positive(f"{prefix}.refit_max_period", self.refit_max_period)
        _non_negative(f"{prefix}.refit_install_delay", self.refit_install_delay)
        _positive(f"{prefix}.stair_join_distance", self.stair_join_distance)
        _non_negative(f"{prefix}.min_points", self.min_points)


@dataclass
class StairsConfig:
    min_depth: float = 0.4
    """Nearest usable depth, metres; nearer pixels count as invalid (Kinect: about 0.4 m)."""
    max_depth: float = 5.0
    """Farthest usable depth, metres; farther pixels count as invalid."""
    canny_low: float = 20.0
    """Lower Canny threshold on the Sobel gradient of inverse depth 1000/z (units of 1e-3 per metre; a jump from z to z + dz gives about 4000 dz / (z (z + dz)), a plane at distance c about 8000 / (f c)), after the excess step."""
    canny_high: float = 40.0
    """Upper Canny threshold, same units."""
    gradient_excess: float = 1.5
    """Canny sees the gradient in excess of this many times its local mean (a discontinuity is a thin ridge, an oblique surface a plateau); 0: the plain gradient."""
    excess_window: int = 9
    """Side of the square of that local mean, pixels."""
    fill_holes: int = 3
    """Invalid pixels up to this many pixels from valid depth are filled with the farthest depth around them before Canny (Kinect dropouts along edges, projector shadows)."""
    boundary_margin: int = 2
    """Edges within this many pixels of invalid depth are boundary edges and removed (Alg. 3.1 l. 3)."""
    hough_threshold: int = 30
    """Accumulator votes for probabilistic Hough lines."""
    hough_min_length: int = 30
    """Shortest Hough line, pixels."""
    hough_max_gap: int = 10
    """Largest gap inside one Hough line, pixels."""
    merge_angle_deg: float = 3.0
    """Collinear merging: largest direction difference, degrees (Alg. 3.1 l. 5)."""
    merge_distance: float = 3.0
    """Collinear merging: largest distance of an end point to the other line, pixels."""
    merge_gap: float = 40.0
    """Collinear merging: largest gap between the two segments along the line, pixels."""
    min_jump: float = 0.04
    """Occlusion test: a line must separate depths z and z + dz with dz / (z + dz) at least this (median along the line); 0 turns the test off."""
    slope_bin_deg: float = 10.0
    """Width of a bin of the slope histogram, degrees (Alg. 3.1 l. 5-6)."""
    min_lines: int = 3
    """Fewest vertically overlapping lines for a detection (Alg. 3.1 l. 9)."""
    extent: Literal["full", "overlap"] = "full"
    """Edge points of each line over its full length, or only in the column window where all lines overlap (the dissertation, which underestimates the width, §3.3.1)."""
    edge_band: int = 1
    """Edge pixels up to this many pixels from a line belong to it."""
    near_radius: int = 3
    """An edge pixel takes the nearest valid depth within this many rows (the nosing, not the riser behind it)."""
    snap_to_lines: bool = True
    """Project each line's edge points onto the 3D line fitted to them (removes per-pixel depth noise; the dissertation keeps the raw points)."""
    max_plane_residual: float = 0.04
    """Detections with a line whose centroid lies farther than this from the edge plane are rejected (metres; nosings are collinear in the cross-section)."""
    min_pitch_deg: float = 15.0
    """Detections whose edge plane is flatter than this are rejected (no flight is flatter)."""
    max_pitch_deg: Optional[float] = None
    """Detections whose edge plane is steeper are rejected (Alg. 3.1 l. 12); null: robot.max_pitch_deg, as the dissertation. Set it higher to map stairways the robot cannot climb."""
    voxel_size: float = 0.01
    """Voxel grid of the aggregated edge points, metres (1 cm, §3.2.3)."""
    outlier_k: int = 30
    """Neighbours for statistical outlier removal of edge points."""
    outlier_std: float = 1.0
    """Standard deviations for statistical outlier removal of edge points."""
    ransac_distance: float = 0.02
    """RANSAC plane inlier distance, metres."""
    ransac_iterations: int = 400
    """RANSAC plane hypotheses."""
    cluster_tolerance: float = 0.03
    """Euclidean clustering of the cross-section: largest distance inside a cluster, metres."""
    cluster_support: int = 250
    """Fewest edge points of a step-edge cluster (n in §3.2.3); counted as observed, i.e. voxel weights."""
    riser_tolerance: float = 0.25
    """A stairway model is confirmed (modeled, exported) only when it has at least min_lines supported step edges and each pair of adjacent edges rises by the mean step height per step within this fraction of it (even risers; :func:`aom_torch.stairs.model.flight_implausibility`)."""
    seed: int = 0
    """Seed of the RANSAC sampler (fits are repeatable)."""

    def validate(self, prefix: str) -> None:
        if not 0 <= self.canny_low <= self.canny_high:
            raise ConfigError(f"{prefix}.canny_low/canny_high: need 0 <= low <= high, got "
                              f"{self.canny_low}, {self.canny_high}")
        if not 0 <= self.min_depth < self.max_depth:
            raise ConfigError(f"{prefix}.min_depth/max_depth: need 0 <= min < max, got "
                              f"{self.min_depth}, {self.max_depth}")
        for name in ("hough_threshold", "hough_min_length", "min_lines", "voxel_size", "merge_distance",
                     "slope_bin_deg", "cluster_support", "outlier_k", "outlier_std", "ransac_distance",
                     "ransac_iterations", "cluster_tolerance", "max_plane_residual", "riser_tolerance"):
            _positive(f"{prefix}.{name}", getattr(self, name))
        if self.excess_window < 1 or self.excess_window % 2 == 0:
            raise ConfigError(f"{prefix}.excess_window: must be an odd number >= 1, got {self.excess_window}")
        if self.min_depth < 0.25:
            raise ConfigError(f"{prefix}.min_depth: must be >= 0.25 m (inverse depth must fit the int16 gradients), "
                              f"got {self.min_depth}")
        for name in ("hough_max_gap", "fill_holes", "gradient_excess", "boundary_margin", "merge_angle_deg", "merge_gap", "edge_band",
                     "near_radius", "min_pitch_deg", "seed"):
            _non_negative(f"{prefix}.{name}", getattr(self, name))
        if not 0 <= self.min_jump < 1:
            raise ConfigError(f"{prefix}.min_jump: must lie in [0, 1), got {self.min_jump}")
        if self.slope_bin_deg > 90:
            raise ConfigError(f"{prefix}.slope_bin_deg: must be <= 90, got {self.slope_bin_deg}")
        if self.max_pitch_deg is not None and not self.min_pitch_deg < self.max_pitch_deg < 90:
            raise ConfigError(f"{prefix}.max_pitch_deg: must be null or lie in (min_pitch_deg, 90), "
                              f"got {self.max_pitch_deg}")


@dataclass
class RobotConfig:
    max_step_height: float = 0.20
    """Highest step the robot climbs, metres."""
    max_pitch_deg: float = 40.0
    """Steepest stairway the robot climbs, degrees (also rejects detections, Alg. 3.1 l. 12)."""
    min_width: float = 0.55
    """Narrowest stairway the robot fits on, metres."""
    safety_sigma: float = 0.0
    """Judge traversability on the estimate plus this many standard deviations (0: the estimate)."""

    def validate(self, prefix: str) -> None:
        _positive(f"{prefix}.max_step_height", self.max_step_height)
        if not 0 < self.max_pitch_deg < 90:
            raise ConfigError(f"{prefix}.max_pitch_deg: must lie in (0, 90), got {self.max_pitch_deg}")
        _positive(f"{prefix}.min_width", self.min_width)
        _non_negative(f"{prefix}.safety_sigma", self.safety_sigma)


@dataclass
class Config:
    """The whole resolved configuration of a run."""

    general: GeneralConfig = field(default_factory=GeneralConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    attributes: AttributesConfig = field(default_factory=AttributesConfig)
    reconstruction: ReconstructionConfig = field(default_factory=ReconstructionConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    stairs: StairsConfig = field(default_factory=StairsConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            getattr(self, f.name).validate(f.name)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)


def _coerce(key: str, tp: Any, value: Any) -> Any:
    origin = get_origin(tp)
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(f"{key}: must be one of {list(choices)}, got {value!r}")
        return value
    if origin is list:
        (item_tp,) = get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"{key}: must be a list, got {type(value).__name__}")
        return [_coerce(f"{key}[{i}]", item_tp, v) for i, v in enumerate(value)]
    if origin is Union:
        args = [a for a in get_args(tp) if a is not type(None)]
        return None if value is None else _coerce(key, args[0], value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: must be a number, got {value!r}")
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigError(f"{key}: must be finite, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: must be a string, got {value!r}")
        return value
    raise ConfigError(f"{key}: unsupported type {tp}")  # pragma: no cover


def _build(cls: type, data: Any, prefix: str) -> Any:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix or 'config'}: must be a mapping of keys, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        full = f"{prefix}.{key}" if prefix else str(key)
        if key not in fields:
            near = difflib.get_close_matches(str(key), list(fields), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else f"; known keys: {', '.join(fields)}"
            raise ConfigError(f"{full}: unknown key{hint}")
        tp = hints[key]
        if dataclasses.is_dataclass(tp):
            kwargs[key] = _build(tp, value, full)
        else:
            kwargs[key] = _coerce(full, tp, value)
    return cls(**kwargs)


def config_from_dict(data: Optional[dict[str, Any]]) -> Config:
    """A validated :class:`Config` from a (partial) nested mapping."""
    cfg = _build(Config, data, "")
    cfg.validate()
    return cfg


def load_config(path: Optional[PathLike] = None) -> Config:
    """Load and validate a YAML configuration; ``None`` gives the defaults.

    Errors name the file and the key, e.g. ``my.yaml: segmentation.alpha: must be > 0, got -1``.
    """
    if path is None:
        return config_from_dict({})
    p = Path(path)
    if not p.is_file():
        raise ConfigError("configuration file is missing", p)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"not valid YAML ({first})", p) from None
    try:
        return config_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(str(exc), p) from None


def save_config(cfg: Config, path: PathLike) -> None:
    """Write the resolved configuration as plain YAML beside an output."""
    Path(path).write_text(cfg.to_yaml(), encoding="utf-8")


def field_docs(cls: type) -> dict[str, str]:
    """The one-line docstrings under each field of a config dataclass (read from the source)."""
    import ast
    import inspect
    import textwrap

    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def default_yaml() -> str:
    """``configs/default.yaml``: every tunable with its default and its docstring as a comment."""
    cfg = Config()
    lines = ["# aom_torch default configuration: every tunable, with its default.",
             "# A config file passed with --config may hold any subset of these keys.", ""]
    hints = typing.get_type_hints(Config)
    for f in dataclasses.fields(cfg):
        section = getattr(cfg, f.name)
        lines.append(f"{f.name}:")
        docs = field_docs(hints[f.name])
        for key, value in dataclasses.asdict(section).items():
            if key in docs:
                lines.append(f"  # {docs[key]}")
            dumped = yaml.safe_dump({key: value}, default_flow_style=True, width=10_000).strip()
            lines.append(f"  {dumped[1:-1]}")
        lines.append("")
    return "\n".join(lines)
