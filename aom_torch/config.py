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

    def validate(self, prefix: str) -> None:
        unknown = [c for c in self.classes if c not in CLASSES]
        if unknown or not self.classes:
            raise ConfigError(f"{prefix}.classes: unknown class(es) {unknown}; choose from {list(CLASSES)}")
        if len(set(self.attributes)) != len(self.attributes) or not self.attributes:
            raise ConfigError(f"{prefix}.attributes: must be a non-empty list of distinct names")
        _positive(f"{prefix}.depth_scale", self.depth_scale)
        _positive(f"{prefix}.max_dt", self.max_dt)


@dataclass
class SegmentationConfig:
    method: Literal["hcs", "hc", "hs", "gcs", "hcsn"] = "hcs"
    """MRF variant of Table 2.1 (default HCS: histogram + colour + spatial + smoothness)."""
    alpha: float = 500.0
    """Weight of the OSH unary term, eq. 2.3 (§2.3.2)."""
    beta: float = 0.5
    """Weight of the XYZ pairwise distance, eq. 2.5."""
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

    def validate(self, prefix: str) -> None:
        for name in ("alpha", "kappa", "empty_bin_probability"):
            _positive(f"{prefix}.{name}", getattr(self, name))
        for name in ("beta", "gamma", "hcsn_lambda", "hcsn_epsilon"):
            _non_negative(f"{prefix}.{name}", getattr(self, name))
        if not 2 <= self.osh_bins <= 1000:
            raise ConfigError(f"{prefix}.osh_bins: must lie in [2, 1000], got {self.osh_bins}")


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
    l1_strength: float = 1e-3
    """L1 regularisation weight of the attribute logistic regressions (eq. 4.3)."""

    def validate(self, prefix: str) -> None:
        for name in ("colour_centres", "texton_centres", "hog_centres", "hog_cell", "hog_step",
                     "hog_scales_per_octave"):
            _positive(f"{prefix}.{name}", getattr(self, name))
        _non_negative(f"{prefix}.l1_strength", self.l1_strength)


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

    def validate(self, prefix: str) -> None:
        _positive(f"{prefix}.voxel_size", self.voxel_size)
        _positive(f"{prefix}.outlier_k", self.outlier_k)
        _positive(f"{prefix}.outlier_std", self.outlier_std)


@dataclass
class MappingConfig:
    modeling_period: int = 10
    """k: observations accumulated between refits (§5.1.3); a model is 'modeled' after k."""
    stair_join_distance: float = 2.0
    """Stair observations join a model within this distance of its centroid, metres (§3.2.3)."""
    min_points: int = 50
    """Observations with fewer 3D points are dropped."""

    def validate(self, prefix: str) -> None:
        _positive(f"{prefix}.modeling_period", self.modeling_period)
        _positive(f"{prefix}.stair_join_distance", self.stair_join_distance)
        _non_negative(f"{prefix}.min_points", self.min_points)


@dataclass
class StairsConfig:
    canny_low: float = 50.0
    """Lower Canny threshold on the 8-bit scaled depth image."""
    canny_high: float = 150.0
    """Upper Canny threshold."""
    hough_threshold: int = 40
    """Accumulator votes for probabilistic Hough lines."""
    hough_min_length: int = 40
    """Shortest Hough line, pixels."""
    hough_max_gap: int = 10
    """Largest gap inside one Hough line, pixels."""
    min_lines: int = 3
    """Fewest vertically overlapping lines for a detection (Alg. 3.1)."""
    voxel_size: float = 0.01
    """Voxel grid of the aggregated edge points, metres (1 cm)."""
    cluster_support: int = 250
    """Fewest points of a step-edge cluster (§3.2.2)."""
    outlier_k: int = 30
    """Neighbours for statistical outlier removal of edge points."""
    outlier_std: float = 1.0
    """Standard deviations for statistical outlier removal of edge points."""
    ransac_distance: float = 0.02
    """RANSAC plane inlier distance, metres."""

    def validate(self, prefix: str) -> None:
        if not 0 <= self.canny_low <= self.canny_high:
            raise ConfigError(f"{prefix}.canny_low/canny_high: need 0 <= low <= high, got "
                              f"{self.canny_low}, {self.canny_high}")
        for name in ("hough_threshold", "hough_min_length", "min_lines", "voxel_size",
                     "cluster_support", "outlier_k", "outlier_std", "ransac_distance"):
            _positive(f"{prefix}.{name}", getattr(self, name))
        _non_negative(f"{prefix}.hough_max_gap", self.hough_max_gap)


@dataclass
class RobotConfig:
    max_step_height: float = 0.20
    """Highest step the robot climbs, metres."""
    max_pitch_deg: float = 40.0
    """Steepest stairway the robot climbs, degrees (also rejects detections, Alg. 3.1 l. 12)."""
    min_width: float = 0.55
    """Narrowest stairway the robot fits on, metres."""

    def validate(self, prefix: str) -> None:
        _positive(f"{prefix}.max_step_height", self.max_step_height)
        if not 0 < self.max_pitch_deg < 90:
            raise ConfigError(f"{prefix}.max_pitch_deg: must lie in (0, 90), got {self.max_pitch_deg}")
        _positive(f"{prefix}.min_width", self.min_width)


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
