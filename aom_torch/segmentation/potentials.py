"""MRF potentials of chapter 2 as batched tensor ops (CPU or CUDA, ONNX-exportable).

All detections of a frame travel together as padded crops: ``(N, C, Hm, Wm)`` with the box
sizes ``(N, 2)`` (``w, h``) saying which part of each crop is real. Pairwise weights are given
per lattice site for its right and its lower neighbour, ``(N, Hm, Wm)`` each, with zeros on the
last column / row of each box and in the padding: the layout PyMaxflow's ``add_grid_edges``
takes directly (see :mod:`aom_torch.segmentation.graphcut`).

Ops (each a plain function; :class:`MRFPotentials` is the module that holds the settings):

- :func:`rgb_to_hsv`: hue in radians, saturation and value in [0, 1].
- :func:`hsv_distance`: the cylindrical HSV distance of eq. 2.6.
- :func:`crop_xyz`: camera-frame points of depth crops.
- :func:`lattice_distances`: XYZ and HSV distances to the right and lower neighbours.
- :func:`pairwise_weights`: ``D_XYZ + D_color + kappa`` of eq. 2.4 per lattice edge.
- :func:`surface_normals`, :func:`convexity_weights`: the normal term of Lai et al. (HCSN).
- :func:`osh_unary`: ``alpha * (-ln OSH)`` of eq. 2.3 by histogram backprojection.
- :func:`gaussian_unary`: the centred Gaussian prior of the GCS variant.
"""

from __future__ import annotations

import math
from typing import Optional

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from aom_torch.core.errors import InputError
from aom_torch.segmentation.methods import GAUSSIAN_SIGMA_FRACTION, METHOD_TERMS, METHODS, Method  # noqa: F401


def check_shape(x: Tensor, spec: str, name: str) -> None:
    """Check ``x`` against a shape spec such as ``"N,3,H,W"`` (digits are exact sizes).

    >>> check_shape(torch.zeros(2, 3, 4, 5), "N,3,H,W", "rgb")
    """
    dims = spec.split(",")
    if not isinstance(x, Tensor):
        raise InputError(f"{name} must be a tensor of shape ({spec}), got {type(x).__name__}")
    if x.dim() != len(dims):
        raise InputError(f"{name} must have shape ({spec}), got {tuple(x.shape)}")
    for d, s in zip(dims, x.shape):
        if d.isdigit() and int(d) != s:
            raise InputError(f"{name} must have shape ({spec}), got {tuple(x.shape)}")


def float_dtype(x: Tensor) -> torch.dtype:
    """The one dtype policy: float64 stays float64, everything else computes in float32."""
    return torch.float64 if x.dtype == torch.float64 else torch.float32


# --------------------------------------------------------------------------- colour


def rgb_to_hsv(rgb: Tensor) -> Tensor:
    """HSV of an RGB image, hue in radians.

    Args:
        rgb: ``(..., 3, H, W)`` in [0, 1].
    Returns:
        ``(..., 3, H, W)``: hue in [0, 2*pi), saturation and value in [0, 1]. Grey pixels get
        hue 0; black pixels saturation 0 (as OpenCV and scikit-image).

    >>> rgb_to_hsv(torch.tensor([1.0, 0.5, 0.0]).view(3, 1, 1)).flatten()
    tensor([0.5236, 1.0000, 1.0000])
    """
    if rgb.dim() < 3 or rgb.shape[-3] != 3:
        raise InputError(f"rgb must have shape (..., 3, H, W), got {tuple(rgb.shape)}")
    rgb = rgb.to(float_dtype(rgb))
    h, s, maxc = _hsv_parts(rgb)
    return torch.stack([h, s, maxc], dim=-3)


def _hsv_parts(rgb: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Hue (radians), saturation and value of ``(..., 3, H, W)`` RGB, with few tensor ops.

    Grey pixels (``delta = 0``) give 0 / tiny = 0 in the hue formulas, so no mask is needed.
    """
    r, g, b = rgb.unbind(-3)
    maxc = torch.maximum(torch.maximum(r, g), b)
    minc = torch.minimum(torch.minimum(r, g), b)
    delta = maxc - minc
    inv = 1.0 / torch.clamp(delta, min=1e-12)
    s = delta / torch.clamp(maxc, min=1e-12)
    h = torch.where(maxc == r, (g - b) * inv, torch.where(maxc == g, (b - r) * inv + 2.0, (r - g) * inv + 4.0))
    h = torch.remainder(h, 6.0) * (math.pi / 3.0)
    return h, s, maxc


def hsv_cone(rgb: Tensor, scale: float = 255.0) -> Tensor:
    """Cartesian coordinates ``(s cos h, s sin h, v) * scale`` of the HSV cylinder of eq. 2.6.

    The Euclidean distance of two of these is exactly :func:`hsv_distance` of their HSV
    colours, so the lattice needs one ``cos`` and one ``sin`` per pixel instead of one ``cos``
    per edge.

    Args:
        rgb: ``(N, 3, H, W)`` in [0, 1].
    Returns:
        ``(N, 3, H, W)``.
    """
    h, s, v = _hsv_parts(rgb.to(float_dtype(rgb)))
    s = s * scale
    return torch.stack([s * torch.cos(h), s * torch.sin(h), v * scale], dim=1)


def hsv_distance(hsv_a: Tensor, hsv_b: Tensor, scale: float = 255.0) -> Tensor:
    """Distance of two HSV colours in the HSV cylinder (denominator of eq. 2.6).

    ``sqrt(s_a^2 + s_b^2 - 2 s_a s_b cos(h_a - h_b) + (v_a - v_b)^2)`` with ``s`` and ``v``
    multiplied by ``scale`` first (255: the 8-bit units of OpenCV's HSV).

    Args:
        hsv_a, hsv_b: ``(..., 3, H, W)`` as :func:`rgb_to_hsv` gives (hue in radians).
    Returns:
        ``(..., H, W)``, >= 0 and finite (the squared distance is clamped at 0 before the root).
    """
    ha, sa, va = hsv_a.unbind(-3)
    hb, sb, vb = hsv_b.unbind(-3)
    sa, sb, va, vb = sa * scale, sb * scale, va * scale, vb * scale
    d2 = sa * sa + sb * sb - 2.0 * sa * sb * torch.cos(ha - hb) + (va - vb) ** 2
    return torch.sqrt(torch.clamp(d2, min=0.0))


# --------------------------------------------------------------------------- geometry


def box_sizes(boxes: Tensor) -> Tensor:
    """``(N, 2)`` widths and heights of ``(N, 4)`` boxes ``[x0, y0, x1, y1]``."""
    return torch.stack([boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]], dim=1)


def inside_mask(sizes: Tensor, height: int, width: int) -> Tensor:
    """``(N, Hm, Wm)`` bool: the lattice sites of each padded crop that lie inside its box.

    Args:
        sizes: ``(N, 2)`` box widths and heights.
    """
    rows = torch.arange(height, device=sizes.device).view(1, -1, 1)
    cols = torch.arange(width, device=sizes.device).view(1, 1, -1)
    return (cols < sizes[:, 0].view(-1, 1, 1)) & (rows < sizes[:, 1].view(-1, 1, 1))


def crop_xyz(depth: Tensor, boxes: Tensor, intrinsics: Tensor) -> Tensor:
    """Camera-frame points (OpenCV axes) of padded depth crops.

    Args:
        depth: ``(N, 1, Hm, Wm)`` metres, 0 = invalid.
        boxes: ``(N, 4)`` the crops' boxes in the image, ``[x0, y0, x1, y1]`` pixels.
        intrinsics: ``(4,)`` ``fx, fy, cx, cy``.
    Returns:
        ``(N, 3, Hm, Wm)``; invalid pixels give ``(0, 0, 0)``.
    """
    check_shape(depth, "N,1,H,W", "depth")
    dt = float_dtype(depth)
    z = depth.to(dt)[:, 0]
    _, hm, wm = z.shape
    k = intrinsics.to(device=z.device, dtype=dt)
    b = boxes.to(device=z.device, dtype=dt)
    u = b[:, 0].view(-1, 1, 1) + torch.arange(wm, device=z.device, dtype=dt).view(1, 1, -1)
    v = b[:, 1].view(-1, 1, 1) + torch.arange(hm, device=z.device, dtype=dt).view(1, -1, 1)
    x = (u - k[2]) * z / k[0]
    y = (v - k[3]) * z / k[1]
    return torch.stack([x, y, z], dim=1)


def _right(x: Tensor) -> Tensor:
    """Right neighbour of each column (the last column repeats itself)."""
    return torch.cat([x[..., 1:], x[..., -1:]], dim=-1)


def _down(x: Tensor) -> Tensor:
    """Lower neighbour of each row (the last row repeats itself)."""
    return torch.cat([x[..., 1:, :], x[..., -1:, :]], dim=-2)


def _norm(x: Tensor) -> Tensor:
    """Euclidean norm over the channel axis of ``(N, 3, H, W)`` (faster than a strided reduction)."""
    a, b, c = x.unbind(1)
    return torch.sqrt(a * a + b * b + c * c)


def edge_masks(sizes: Tensor, height: int, width: int) -> tuple[Tensor, Tensor]:
    """``(N, Hm, Wm)`` bool each: sites whose right / lower neighbour exists inside the box."""
    rows = torch.arange(height, device=sizes.device).view(1, -1, 1)
    cols = torch.arange(width, device=sizes.device).view(1, 1, -1)
    w = sizes[:, 0].view(-1, 1, 1)
    h = sizes[:, 1].view(-1, 1, 1)
    right = (cols < w - 1) & (rows < h)
    down = (cols < w) & (rows < h - 1)
    return right, down


def lattice_distances(xyz: Tensor, hsv: Tensor, valid: Tensor, hsv_scale: float = 255.0
                      ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
    """3D and colour distances of every site to its right and lower neighbour.

    Args:
        xyz: ``(N, 3, Hm, Wm)`` camera-frame points.
        hsv: ``(N, 3, Hm, Wm)`` from :func:`rgb_to_hsv`.
        valid: ``(N, Hm, Wm)`` bool, valid depth.
    Returns:
        ``d_xyz_right, d_xyz_down, d_col_right, d_col_down`` ``(N, Hm, Wm)`` each, and the
        bool masks ``both_valid_right, both_valid_down`` (both ends have depth). Distances at the
        last column / row compare a site with itself (0); callers mask them out.
    """
    dxr = _norm(_right(xyz) - xyz)
    dxd = _norm(_down(xyz) - xyz)
    dcr = hsv_distance(hsv, _right(hsv), hsv_scale)
    dcd = hsv_distance(hsv, _down(hsv), hsv_scale)
    return dxr, dxd, dcr, dcd, valid & _right(valid), valid & _down(valid)


def surface_normals(xyz: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
    """Unit normals of an organised point cloud, pointing towards the camera.

    Central differences along the lattice rows and columns, normal = their cross product,
    flipped so that ``n . p < 0``. Sites on the lattice border (and next to a pixel without
    depth) have no normal, so a box's normals do not depend on what lies outside it.

    Args:
        xyz: ``(N, 3, Hm, Wm)``.
        valid: ``(N, Hm, Wm)`` bool.
    Returns:
        normals ``(N, 3, Hm, Wm)`` (0 where undefined) and ``(N, Hm, Wm)`` bool where defined
        (the site and its four neighbours exist and have depth).
    """
    p = F.pad(xyz, (1, 1, 1, 1), mode="replicate")
    m = F.pad(valid.to(xyz.dtype)[:, None], (1, 1, 1, 1))[:, 0] > 0.5  # outside = invalid
    du = p[:, :, 1:-1, 2:] - p[:, :, 1:-1, :-2]
    dv = p[:, :, 2:, 1:-1] - p[:, :, :-2, 1:-1]
    n = -torch.linalg.cross(du, dv, dim=1)
    norm = _norm(n)[:, None]
    ok = valid & m[:, 1:-1, 2:] & m[:, 1:-1, :-2] & m[:, 2:, 1:-1] & m[:, :-2, 1:-1] & (norm[:, 0] > 0)
    n = n / torch.where(norm > 0, norm, torch.ones_like(norm))
    flip = (n * xyz).sum(dim=1, keepdim=True) > 0
    n = torch.where(flip, -n, n)
    return n * ok[:, None].to(n.dtype), ok


def convexity_weights(xyz: Tensor, normals: Tensor, normal_ok: Tensor, lam: float = 1.0,
                      eps: float = 0.1) -> tuple[Tensor, Tensor]:
    """The normal (convexity) potential of Lai et al. [52] on right and lower lattice edges.

    ``lam / (d_ij + eps)`` with ``d_ij = |n_i - n_j|^2`` where the surface between the two
    points is concave (``(n_i - n_j) . (p_i - p_j) < 0`` for normals facing the camera) and
    ``d_ij = 0`` where it is flat or convex: cutting is cheap across concave creases (where
    objects meet their support or each other) and expensive across convex ones.

    Returns:
        ``(N, Hm, Wm)`` right and lower weights; 0 where a normal is undefined.
    """
    out = []
    for shift in (_right, _down):
        dn = normals - shift(normals)
        dp = xyz - shift(xyz)
        concave = (dn * dp).sum(dim=1) < 0
        d = torch.where(concave, (dn * dn).sum(dim=1), torch.zeros_like(dp[:, 0]))
        ok = normal_ok & shift(normal_ok)
        out.append(torch.where(ok, lam / (d + eps), torch.zeros_like(d)))
    return out[0], out[1]


def pairwise_weights(xyz: Tensor, hsv: Tensor, valid: Tensor, sizes: Tensor, *, beta: float,
                     gamma: float, kappa: float, colour: bool = True, spatial: bool = True,
                     normal: bool = False, hsv_scale: float = 255.0, xyz_floor: float = 1e-3,
                     colour_floor: float = 1.0, lam: float = 1.0, eps: float = 0.1
                     ) -> tuple[Tensor, Tensor]:
    """Pairwise weights ``Phi = D_XYZ + D_color + kappa`` (eqs. 2.4-2.6) on the 4-lattice.

    ``D_XYZ = beta / max(|p_i - p_j|, xyz_floor)`` where both pixels have depth, 0 otherwise;
    ``D_color = gamma / max(d_HSV, colour_floor)``; with ``normal``, the convexity term of
    :func:`convexity_weights` is added (HCSN).

    Args:
        xyz: ``(N, 3, Hm, Wm)``; hsv: ``(N, 3, Hm, Wm)``; valid: ``(N, Hm, Wm)`` bool;
        sizes: ``(N, 2)`` box widths and heights (the real part of each padded crop).
    Returns:
        ``w_right, w_down`` ``(N, Hm, Wm)``: the weight of the edge from each site to its right
        / lower neighbour; 0 on the last column / row of each box and in the padding. Finite
        and >= 0 for any input (no inf for equal points or colours, no NaN for missing depth).
    """
    h, sat, v = hsv.unbind(-3)
    sat = sat * hsv_scale
    cone = torch.stack([sat * torch.cos(h), sat * torch.sin(h), v * hsv_scale], dim=1)
    return _pairwise_from_cone(xyz, cone, valid, sizes, beta=beta, gamma=gamma, kappa=kappa, colour=colour,
                               spatial=spatial, normal=normal, xyz_floor=xyz_floor,
                               colour_floor=colour_floor, lam=lam, eps=eps)


def _pairwise_from_cone(xyz: Tensor, cone: Tensor, valid: Tensor, sizes: Tensor, *, beta: float,
                        gamma: float, kappa: float, colour: bool, spatial: bool, normal: bool,
                        xyz_floor: float, colour_floor: float, lam: float, eps: float
                        ) -> tuple[Tensor, Tensor]:
    """:func:`pairwise_weights` with the colours given as :func:`hsv_cone` coordinates.

    Differences are taken between the ``W - 1`` (``H - 1``) real neighbour pairs of each row
    (column) and padded with one zero column (row), so no site is compared with itself.
    """
    n, _, hm, wm = xyz.shape
    er, ed = edge_masks(sizes, hm, wm)
    out = []
    for axis, pad in ((3, (0, 1)), (2, (0, 0, 0, 1))):
        length = xyz.shape[axis]
        w: Optional[Tensor] = None
        if colour and gamma > 0:
            dc = cone.narrow(axis, 1, length - 1) - cone.narrow(axis, 0, length - 1)
            w = gamma / torch.clamp(_norm(dc), min=colour_floor)
        if spatial and beta > 0:
            dx = xyz.narrow(axis, 1, length - 1) - xyz.narrow(axis, 0, length - 1)
            both = valid.narrow(axis - 1, 1, length - 1) & valid.narrow(axis - 1, 0, length - 1)
            ds = torch.where(both, beta / torch.clamp(_norm(dx), min=xyz_floor), torch.zeros_like(dx[:, 0]))
            w = ds if w is None else w + ds
        if w is None:
            w = torch.zeros_like(xyz[:, 0].narrow(axis - 1, 0, length - 1))
        out.append(F.pad(w + kappa, pad))
    wr, wd = out
    if normal and lam > 0:
        nrm, ok = surface_normals(xyz, valid)
        cr, cd = convexity_weights(xyz, nrm, ok, lam, eps)
        wr, wd = wr + cr, wd + cd
    zero = torch.zeros_like(wr)
    return torch.where(er, wr, zero), torch.where(ed, wd, zero)


# --------------------------------------------------------------------------- unary


def osh_coordinates(depth: Tensor, sizes: Tensor, image_size: Tensor) -> Tensor:
    """Normalised box coordinates and object scale ``(u_n, v_n, d_n)`` of eq. 2.1.

    ``u_n = (c + 0.5) / w``, ``v_n = (r + 0.5) / h`` for the pixel centre at column ``c``, row
    ``r`` of a ``w x h`` box, and ``d_n = d * sqrt(w^2 + h^2) / sqrt(W^2 + H^2)`` for an image of
    ``W x H``.

    Args:
        depth: ``(N, 1, Hm, Wm)`` metres.
        sizes: ``(N, 2)`` box widths and heights.
        image_size: ``(2,)`` image width and height.
    Returns:
        ``(N, 3, Hm, Wm)``.
    """
    check_shape(depth, "N,1,H,W", "depth")
    dt = float_dtype(depth)
    _, _, hm, wm = depth.shape
    s = sizes.to(device=depth.device, dtype=dt)
    im = image_size.to(device=depth.device, dtype=dt)
    w, h = s[:, 0].view(-1, 1, 1), s[:, 1].view(-1, 1, 1)
    cols = torch.arange(wm, device=depth.device, dtype=dt).view(1, 1, -1) + 0.5
    rows = torch.arange(hm, device=depth.device, dtype=dt).view(1, -1, 1) + 0.5
    un = (cols / w).expand(-1, hm, -1)
    vn = (rows / h).expand(-1, -1, wm)
    diag = torch.sqrt(w * w + h * h) / torch.sqrt(im[0] * im[0] + im[1] * im[1])
    dn = depth.to(dt)[:, 0] * diag
    return torch.stack([un, vn, dn], dim=1)


def osh_bin_index(coords: Tensor, bins: int, scale_max: float) -> tuple[Tensor, Tensor]:
    """Bin indices of ``(u_n, v_n, d_n)`` in a ``bins^3`` histogram over ``[0,1]^2 x [0, scale_max]``.

    Values outside the range go to the first / last bin.

    Args:
        coords: ``(N, 3, Hm, Wm)`` from :func:`osh_coordinates`.
    Returns:
        flat 3D index ``((iu * B) + iv) * B + id`` and flat 2D index ``iu * B + iv``,
        ``(N, Hm, Wm)`` int64 each.
    """
    scale = torch.tensor([1.0, 1.0, 1.0 / scale_max], device=coords.device, dtype=coords.dtype).view(1, 3, 1, 1)
    idx = torch.clamp(torch.floor(coords * scale * bins), 0, bins - 1).to(torch.int64)
    iu, iv, idd = idx.unbind(1)
    flat2 = iu * bins + iv
    return flat2 * bins + idd, flat2


def osh_unary(depth: Tensor, sizes: Tensor, image_size: Tensor, class_index: Tensor,
              neglog3: Tensor, neglog2: Tensor, scale_max: float, alpha: float) -> Tensor:
    """Unary term ``Psi = alpha * (-ln OSH_c(u_n, v_n, d_n))`` (eq. 2.3) for both labels.

    Backprojection of every pixel of every crop into the foreground and background histograms
    of its detection's class, in one gather. Pixels without depth are looked up in the
    ``(u_n, v_n)`` marginals of the histograms instead (the documented fallback: their scale is
    unknown).

    Args:
        depth: ``(N, 1, Hm, Wm)`` metres, 0 = invalid.
        sizes: ``(N, 2)`` box widths and heights; image_size: ``(2,)`` ``W, H``.
        class_index: ``(N,)`` int64, row of each detection's class in the tables.
        neglog3: ``(C, 2, B^3)`` ``-ln`` of the floored, normalised histograms (label 0 =
            foreground, 1 = background).
        neglog2: ``(C, 2, B^2)`` the same for the ``(u_n, v_n)`` marginals.
    Returns:
        ``(N, 2, Hm, Wm)``: cost of labelling each site foreground (channel 0) / background (1).
    """
    b2, b3 = int(neglog2.shape[-1]), int(neglog3.shape[-1])
    bins = math.isqrt(b2)
    check_shape(depth, "N,1,H,W", "depth")
    dt = float_dtype(depth)
    n, _, hm, wm = depth.shape
    dev = depth.device
    # The (u_n, v_n) bins depend on the column / row only: two small vectors, then one broadcast
    # (the same float operations as osh_coordinates + osh_bin_index, so the same bins).
    s = sizes.to(device=dev, dtype=dt)
    im = image_size.to(device=dev, dtype=dt)
    w, h = s[:, 0].view(-1, 1, 1), s[:, 1].view(-1, 1, 1)
    cols = torch.arange(wm, device=dev, dtype=dt).view(1, 1, -1) + 0.5
    rows = torch.arange(hm, device=dev, dtype=dt).view(1, -1, 1) + 0.5
    iu = torch.clamp(torch.floor(cols / w * bins), 0, bins - 1).to(torch.int64)  # (N, 1, Wm)
    iv = torch.clamp(torch.floor(rows / h * bins), 0, bins - 1).to(torch.int64)  # (N, Hm, 1)
    i2 = iu * bins + iv  # (N, Hm, Wm)
    diag = torch.sqrt(w * w + h * h) / torch.sqrt(im[0] * im[0] + im[1] * im[1])
    inv_scale = torch.tensor(1.0 / scale_max, device=dev, dtype=dt)
    idd = torch.clamp(torch.floor(depth.to(dt)[:, 0] * diag * inv_scale * bins), 0, bins - 1).to(torch.int64)
    i3 = i2 * bins + idd
    # one flat gather: row (class, label) of the table, then the bin
    c = class_index.to(device=dev, dtype=torch.int64).view(-1, 1, 1) * 2
    lab = torch.arange(2, device=dev, dtype=torch.int64).view(1, 2, 1)
    rows2 = c + lab  # (N, 2, 1)
    f3 = (rows2 * b3 + i3.reshape(n, 1, hm * wm)).reshape(-1)
    f2 = (rows2 * b2 + i2.reshape(n, 1, hm * wm)).reshape(-1)
    g3 = torch.index_select(neglog3.reshape(-1), 0, f3).reshape(n, 2, hm * wm)
    g2 = torch.index_select(neglog2.reshape(-1), 0, f2).reshape(n, 2, hm * wm)
    valid = (depth.reshape(n, 1, hm * wm) > 0)
    return (alpha * torch.where(valid, g3, g2).to(dt)).reshape(n, 2, hm, wm)


def gaussian_unary(sizes: Tensor, height: int, width: int, alpha: float, floor: float = 1e-6,
                   dtype: torch.dtype = torch.float32) -> Tensor:
    """Unary term of the centred Gaussian prior (GCS, §2.3.2), same layout as :func:`osh_unary`.

    Foreground likelihood ``p_f = exp(-((x - w/2)^2 / (2 sx^2) + (y - h/2)^2 / (2 sy^2)))`` with
    ``sx = w / 3``, ``sy = h / 3``; background ``p_b = 1 - p_f``; both floored at ``floor``.

    Returns:
        ``(N, 2, Hm, Wm)``.
    """
    s = sizes.to(dtype)
    w, h = s[:, 0].view(-1, 1, 1), s[:, 1].view(-1, 1, 1)
    cols = torch.arange(width, device=sizes.device, dtype=dtype).view(1, 1, -1) + 0.5
    rows = torch.arange(height, device=sizes.device, dtype=dtype).view(1, -1, 1) + 0.5
    sx, sy = w * GAUSSIAN_SIGMA_FRACTION, h * GAUSSIAN_SIGMA_FRACTION
    pf = torch.exp(-0.5 * (((cols - w / 2) / sx) ** 2 + ((rows - h / 2) / sy) ** 2))
    pb = 1.0 - pf
    return alpha * -torch.log(torch.clamp(torch.stack([pf, pb], dim=1), min=floor))


# --------------------------------------------------------------------------- all terms


def mrf_potentials(rgb: Tensor, depth: Tensor, boxes: Tensor, class_index: Tensor, intrinsics: Tensor,
                   image_size: Tensor, *, method: Method = "hcs", neglog3: Optional[Tensor] = None,
                   neglog2: Optional[Tensor] = None, scale_max: float = 3.0, alpha: float = 500.0,
                   beta: float = 0.5, gamma: float = 2000.0, kappa: float = 250.0,
                   hsv_scale: float = 255.0, xyz_floor: float = 1e-3, colour_floor: float = 1.0,
                   lam: float = 1.0, eps: float = 0.1, empty_bin_probability: float = 1e-6
                   ) -> tuple[Tensor, Tensor, Tensor]:
    """Unary and pairwise terms of one variant of Table 2.1 (Alg. 2.1, lines 2-5) for a batch.

    Stages: validity (inside the box, depth > 0) -> unary by OSH backprojection (eq. 2.3; the
    Gaussian prior for GCS and for detections with ``class_index < 0``) -> camera points and
    HSV -> pairwise weights (eqs. 2.4-2.6, plus the normal term for HCSN).

    Args:
        rgb: ``(N, 3, Hm, Wm)`` in [0, 1]; depth: ``(N, 1, Hm, Wm)`` metres, 0 = invalid;
        boxes: ``(N, 4)`` image pixels of the crops; class_index: ``(N,)`` int64, row in the
        tables, -1 for none; intrinsics: ``(4,)`` ``fx, fy, cx, cy``; image_size: ``(2,)``
        ``W, H``; neglog3 ``(C, 2, B^3)`` / neglog2 ``(C, 2, B^2)``: ``-ln OSH`` tables (None:
        Gaussian prior for all).
    Returns:
        unary ``(N, 2, Hm, Wm)`` (foreground, background cost; 0 in the padding),
        w_right ``(N, Hm, Wm)``, w_down ``(N, Hm, Wm)``.

    Notes:
        The dissertation's eq. 2.1 reads ``(u/h, v/w, ...)``; the column is divided by the box
        width and the row by its height here, which is what "normalised by bounding box size"
        means. The GCS prior is centred in the box with ``sigma = w/3, h/3`` of the *box*
        (§2.3.2 writes ``W/3, H/3``). Both come out the same for the square boxes the
        dissertation's figures show.
    """
    if method not in METHODS:
        raise InputError(f"method must be one of {list(METHODS)}, got {method!r}")
    check_shape(rgb, "N,3,H,W", "rgb")
    check_shape(depth, "N,1,H,W", "depth")
    check_shape(boxes, "N,4", "boxes")
    n, _, hm, wm = depth.shape
    if rgb.shape[0] != n or rgb.shape[2:] != depth.shape[2:] or boxes.shape[0] != n:
        raise InputError(f"rgb {tuple(rgb.shape)}, depth {tuple(depth.shape)} and boxes "
                         f"{tuple(boxes.shape)} must agree on N, Hm, Wm")
    colour, spatial, normal = METHOD_TERMS[method]
    dt = float_dtype(depth)
    sizes = box_sizes(boxes.to(depth.device))
    inside = inside_mask(sizes, hm, wm)
    valid = (depth[:, 0] > 0) & inside
    vdepth = depth.to(dt) * valid[:, None].to(dt)
    if method != "gcs" and neglog3 is not None and neglog2 is not None:
        ci = class_index.to(device=depth.device, dtype=torch.int64)
        unary = osh_unary(vdepth, sizes, image_size, torch.clamp(ci, min=0), neglog3, neglog2,
                          scale_max, alpha)
        # the Gaussian prior for classes without OSH (always in a traced / exported graph)
        if torch.jit.is_tracing() or torch.onnx.is_in_onnx_export() or bool((ci < 0).any()):
            gauss = gaussian_unary(sizes, hm, wm, alpha, empty_bin_probability, dt)
            unary = torch.where((ci >= 0).view(-1, 1, 1, 1), unary, gauss)
    else:
        unary = gaussian_unary(sizes, hm, wm, alpha, empty_bin_probability, dt)
    unary = unary * inside[:, None].to(dt)
    xyz = crop_xyz(vdepth, boxes, intrinsics)
    cone = hsv_cone(rgb.to(dt), hsv_scale)
    wr, wd = _pairwise_from_cone(xyz, cone, valid, sizes, beta=beta, gamma=gamma, kappa=kappa,
                                 colour=colour, spatial=spatial, normal=normal, xyz_floor=xyz_floor,
                                 colour_floor=colour_floor, lam=lam, eps=eps)
    return unary, wr, wd


# --------------------------------------------------------------------------- module


class MRFPotentials(nn.Module):
    """Module form of :func:`mrf_potentials`: holds the settings and the ``-ln OSH`` tables.

    The tables are buffers, so the module moves to CUDA with ``.to()`` and exports to ONNX as
    one graph (see :func:`export_potentials_onnx`).

    Args:
        method: ``"hcs"`` (default), ``"hc"``, ``"hs"``, ``"gcs"`` or ``"hcsn"``.
        neglog3, neglog2: tables of :meth:`ObjectScaleHistograms.neg_log_tables`, or None (then
            every detection uses the Gaussian prior, as GCS).
        scale_max: upper edge of the ``d_n`` axis of the tables.
        Other keywords: the weights of :func:`mrf_potentials`.

    Forward:
        ``rgb, depth, boxes, class_index, intrinsics, image_size`` as :func:`mrf_potentials` ->
        ``unary (N, 2, Hm, Wm), w_right (N, Hm, Wm), w_down (N, Hm, Wm)``.
    """

    def __init__(self, method: Method = "hcs", neglog3: Optional[Tensor] = None,
                 neglog2: Optional[Tensor] = None, scale_max: float = 3.0, *, alpha: float = 500.0,
                 beta: float = 0.5, gamma: float = 2000.0, kappa: float = 250.0,
                 hsv_scale: float = 255.0, xyz_floor: float = 1e-3, colour_floor: float = 1.0,
                 lam: float = 1.0, eps: float = 0.1, empty_bin_probability: float = 1e-6):
        super().__init__()
        if method not in METHODS:
            raise InputError(f"method must be one of {list(METHODS)}, got {method!r}")
        self.method = method
        self.has_tables = method != "gcs" and neglog3 is not None and neglog2 is not None
        if self.has_tables:
            self.register_buffer("neglog3", torch.as_tensor(neglog3, dtype=torch.float32))
            self.register_buffer("neglog2", torch.as_tensor(neglog2, dtype=torch.float32))
        self.settings = dict(scale_max=float(scale_max), alpha=float(alpha), beta=float(beta),
                             gamma=float(gamma), kappa=float(kappa), hsv_scale=float(hsv_scale),
                             xyz_floor=float(xyz_floor), colour_floor=float(colour_floor),
                             lam=float(lam), eps=float(eps),
                             empty_bin_probability=float(empty_bin_probability))

    def forward(self, rgb: Tensor, depth: Tensor, boxes: Tensor, class_index: Tensor,
                intrinsics: Tensor, image_size: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        tables = (self.neglog3, self.neglog2) if self.has_tables else (None, None)
        return mrf_potentials(rgb, depth, boxes, class_index, intrinsics, image_size,
                              method=self.method, neglog3=tables[0], neglog2=tables[1], **self.settings)


def export_potentials_onnx(module: MRFPotentials, path: str, opset: int = 17) -> None:
    """Export :class:`MRFPotentials` to ONNX with dynamic ``N, Hm, Wm``.

    Inputs (names): ``rgb, depth, boxes, class_index, intrinsics, image_size``; outputs:
    ``unary, w_right, w_down``. The ``-ln OSH`` tables are stored in the graph as initializers.
    """
    n, hm, wm = 2, 9, 11
    example = (torch.rand(n, 3, hm, wm), torch.rand(n, 1, hm, wm) + 0.5,
               torch.tensor([[0.0, 0.0, 11.0, 9.0], [3.0, 2.0, 10.0, 8.0]]),
               torch.zeros(n, dtype=torch.int64), torch.tensor([525.0, 525.0, 319.5, 239.5]),
               torch.tensor([640.0, 480.0]))
    dyn = {"rgb": {0: "N", 2: "Hm", 3: "Wm"}, "depth": {0: "N", 2: "Hm", 3: "Wm"}, "boxes": {0: "N"},
           "class_index": {0: "N"}, "unary": {0: "N", 2: "Hm", 3: "Wm"},
           "w_right": {0: "N", 1: "Hm", 2: "Wm"}, "w_down": {0: "N", 1: "Hm", 2: "Wm"}}
    import warnings

    with warnings.catch_warnings():  # the shape checks and table sizes are constants of the graph
        warnings.simplefilter("ignore")
        torch.onnx.export(module.eval(), example, path, input_names=list(dyn)[:4] + ["intrinsics", "image_size"],
                          output_names=["unary", "w_right", "w_down"], dynamic_axes=dyn, opset_version=opset,
                          dynamo=False)
