"""Multi-view object reconstruction: offline (Alg. 2.2) and online with weights (Alg. 5.3).

Alg. 2.2 (§2.2.4), from the foreground points of each view already in the world frame
(lines 3-7: segmentation and transformation happen upstream):

1. concatenate the views into one cloud ``P_r`` (line 6);
2. statistical outlier removal on ``P_r``, mean or mode method (line 8);
3. voxel-grid downsampling (line 9).

Alg. 5.3 (§5.1.3), at each refit of a model, from the previous model (voxel centroids with
their populations ``m_i``) and the queued observations:

1. ``P_r`` = the queued observation points (weight 1) plus the model points (weight ``m_i``)
   (line 6);
2. mean distance to the ``k`` nearest neighbours of every point of ``P_r`` (line 7);
3. the weighted statistics of those distances (line 8) and the outlier removal (line 9);
4. voxel grid keeping the summed weight of each voxel (line 10): the new model.

Notes:
    The voxel grid is anchored at the world origin (not at the cloud's minimum, Open3D's
    choice): a voxel centroid lies inside its voxel, so refits keep the surviving model
    points in their voxels instead of re-gridding the whole model against a shifting origin
    at every refit. Alg. 2.2 returns the populations too (an offline reconstruction can seed
    an online model).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Optional, Sequence, Union

import numpy as np

from aom_torch.config import ReconstructionConfig
from aom_torch.core.errors import InputError
from aom_torch.core.optional import require
from aom_torch.reconstruction.outliers_numpy import cpu_knn_backend, remove_statistical_outliers
from aom_torch.reconstruction.voxel import voxel_downsample_weighted

if TYPE_CHECKING:
    import torch

__all__ = ["ObjectCloud", "reconstruct_offline", "reconstruct_online", "remove_outliers_weighted"]

ArrayLike = Union[np.ndarray, "torch.Tensor"]


class ObjectCloud(NamedTuple):
    """A reconstructed model: ``points`` ``(M, 3)`` float64 and their voxel populations ``weights`` ``(M,)``."""

    points: np.ndarray
    weights: np.ndarray


def _numpy(a) -> np.ndarray:
    """An array of ``a``; a tensor is copied to the CPU (no torch import for arrays)."""
    return a.detach().cpu().numpy() if hasattr(a, "detach") else np.asarray(a)


def _as_points(a: ArrayLike, what: str) -> np.ndarray:
    arr = _numpy(a)
    try:
        arr = arr.astype(np.float64).reshape(-1, 3)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be (N, 3) points, got shape {np.shape(a)}") from None
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{what} has non-finite points")
    return arr


def remove_outliers_weighted(points: np.ndarray, weights: np.ndarray, cfg: ReconstructionConfig,
                             device: Union[str, "torch.device"] = "cpu") -> np.ndarray:
    """Indices kept by the outlier removal of ``cfg`` (Alg. 5.3 lines 7-9) on weighted points.

    ``reconstruction.knn_backend``: ``auto`` is the compiled grid search on the CPU (numba; else
    Open3D's k-NN, else SciPy's) and the tensor k-NN on CUDA. With a CPU k-NN (``grid``, ``open3d``, ``scipy``) the
    statistics run in numpy (:mod:`.outliers_numpy`, no torch), with ``torch`` in tensor ops
    (:mod:`.outliers`).
    """
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    on_cpu = str(getattr(device, "type", device)).split(":")[0] == "cpu"
    backend = cfg.knn_backend
    if backend == "auto":
        backend = cpu_knn_backend("auto") if on_cpu else "torch"
    if on_cpu and backend in ("open3d", "scipy", "grid"):
        return remove_statistical_outliers(
            points, cfg.outlier_k, cfg.outlier_std, np.ascontiguousarray(weights, dtype=np.float64),
            method=cfg.outlier_method, two_sided=cfg.outlier_two_sided,
            bins=cfg.outlier_bins if cfg.outlier_bins > 0 else None, backend=backend)
    torch = require("torch", f"reconstruction.knn_backend: {cfg.knn_backend}" + ("" if on_cpu else f" on {device}"),
                    instead="reconstruction.knn_backend: scipy")
    from aom_torch.reconstruction.outliers import statistical_outlier_removal

    p = torch.from_numpy(np.ascontiguousarray(points)).to(device)
    w = torch.from_numpy(np.ascontiguousarray(weights, dtype=np.float64)).to(device)
    keep = statistical_outlier_removal(p, cfg.outlier_k, cfg.outlier_std, w, method=cfg.outlier_method,
                                       two_sided=cfg.outlier_two_sided,
                                       bins=cfg.outlier_bins if cfg.outlier_bins > 0 else None, backend=backend)
    return keep.cpu().numpy()


def _voxels(points: np.ndarray, weights: np.ndarray, voxel: float) -> ObjectCloud:
    if len(points) == 0:
        return ObjectCloud(np.zeros((0, 3)), np.zeros(0))
    cen, wsum, _ = voxel_downsample_weighted(points, voxel, weights, origin=np.zeros(3))
    return ObjectCloud(cen, wsum)


def reconstruct_offline(observation_clouds: Sequence[ArrayLike], cfg: ReconstructionConfig,
                        device: Union[str, "torch.device"] = "cpu") -> ObjectCloud:
    """Alg. 2.2: all views together, outlier removal, voxel grid.

    Args:
        observation_clouds: the object's world points of each view, each ``(N_v, 3)``.
        cfg: ``voxel_size``, ``outlier_method``, ``outlier_k``, ``outlier_std`` (and the
            histogram options) of the ``reconstruction`` section.
        device: where the k-NN runs.
    Returns:
        the reconstruction and its voxel populations.

    >>> from aom_torch.config import ReconstructionConfig
    >>> rng = np.random.default_rng(0)
    >>> views = [rng.normal(scale=0.05, size=(400, 3)) for _ in range(3)]
    >>> model = reconstruct_offline(views, ReconstructionConfig(voxel_size=0.02))
    >>> model.points.shape[1], bool(0 < model.weights.sum() <= 1200)
    (3, True)
    """
    pts = [_as_points(c, f"observation cloud {i}") for i, c in enumerate(observation_clouds)]
    allp = np.concatenate(pts) if pts else np.zeros((0, 3))
    w = np.ones(len(allp))
    keep = remove_outliers_weighted(allp, w, cfg, device)
    return _voxels(allp[keep], w[keep], cfg.voxel_size)


def reconstruct_online(model_points: Optional[ArrayLike], model_weights: Optional[ArrayLike],
                       observation_clouds: Sequence[ArrayLike], cfg: ReconstructionConfig,
                       device: Union[str, "torch.device"] = "cpu",
                       observation_weights: Optional[Sequence[Optional[ArrayLike]]] = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Alg. 5.3, one refit: the previous model plus the queued observations -> the new model.

    Args:
        model_points: ``(M, 3)`` voxel centroids of the previous model (``None`` or empty
            before the first fit).
        model_weights: ``(M,)`` their populations ``m_i`` (``None``: 1 each).
        observation_clouds: the queued observations' world points, each ``(N_v, 3)``.
        cfg: the ``reconstruction`` section (``voxel_size``, ``outlier_method``,
            ``outlier_k``, ``outlier_std``, ``outlier_two_sided``, ``outlier_bins``).
        device: where the k-NN runs.
        observation_weights: per cloud, ``(N_v,)`` weights of its points (a view already
            voxel-downsampled: how many raw points each stands for) or None (1 each).
    Returns:
        ``(points (M', 3), weights (M',))`` float64: the new model. The weights add up to
        the weight that survived the outlier removal (observation points count 1, model
        points ``m_i``).

    >>> from aom_torch.config import ReconstructionConfig
    >>> cfg = ReconstructionConfig(voxel_size=0.01, outlier_method="mean")
    >>> rng = np.random.default_rng(1)
    >>> obs = [rng.uniform(0, 0.1, size=(300, 3)) for _ in range(2)]
    >>> pts, w = reconstruct_online(None, None, obs, cfg)
    >>> pts2, w2 = reconstruct_online(pts, w, [rng.uniform(0, 0.1, size=(300, 3))], cfg)
    >>> bool(w2.sum() > w.sum())
    True
    """
    mp = np.zeros((0, 3)) if model_points is None else _as_points(model_points, "model points")
    if model_weights is None:
        mw = np.ones(len(mp))
    else:
        mw = _numpy(model_weights).astype(np.float64).reshape(-1)
        if len(mw) != len(mp):
            raise InputError(f"{len(mp)} model points but {len(mw)} model weights")
        if not np.all(np.isfinite(mw)) or np.any(mw < 0):
            raise InputError("model weights must be finite and >= 0")
    obs = [_as_points(c, f"observation cloud {i}") for i, c in enumerate(observation_clouds)]
    allp = np.concatenate([mp] + obs)
    ow = list(observation_weights) if observation_weights is not None else [None] * len(obs)
    if len(ow) != len(obs):
        raise InputError(f"{len(obs)} observation clouds but {len(ow)} weight arrays")
    wl = []
    for i, (o, wo) in enumerate(zip(obs, ow)):
        if wo is None:
            wl.append(np.ones(len(o)))
            continue
        wo = np.asarray(_numpy(wo), dtype=np.float64).reshape(-1)
        if len(wo) != len(o) or not np.all(np.isfinite(wo)) or np.any(wo < 0):
            raise InputError(f"observation cloud {i}: weights must be {len(o)} finite values >= 0")
        wl.append(wo)
    w = np.concatenate([mw] + wl)
    keep = remove_outliers_weighted(allp, w, cfg, device)
    model = _voxels(allp[keep], w[keep], cfg.voxel_size)
    return model.points, model.weights
