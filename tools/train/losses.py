"""Depth losses: masked L1, SSIM, gradient (DA3-style), 3D back-projection. No LPIPS (no
pretrained network is available offline)."""
import torch
import torch.nn.functional as F

from models import MAX_DEPTH_M


def _fill(pred, gt):
    m = torch.isfinite(gt)
    return torch.where(m, gt, pred.detach()), m.float()


def l1(pred, gt):
    g, m = _fill(pred, gt)
    return ((pred - g).abs() * m).sum() / m.sum().clamp(min=1)


def ssim_map(x, y, c1=0.01 ** 2, c2=0.03 ** 2):
    pad = lambda t: F.pad(t, (1, 1, 1, 1), mode="reflect")
    x, y = pad(x), pad(y)
    mx, my = F.avg_pool2d(x, 3, 1), F.avg_pool2d(y, 3, 1)
    sx = F.avg_pool2d(x * x, 3, 1) - mx * mx
    sy = F.avg_pool2d(y * y, 3, 1) - my * my
    sxy = F.avg_pool2d(x * y, 3, 1) - mx * my
    return ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sx + sy + c2))


def ssim_loss(pred, gt):
    """(1 - SSIM) / 2 on depth / 11.18, 3x3 windows; invalid gt pixels take the (detached)
    prediction's value and are excluded from the mean."""
    g, m = _fill(pred, gt)
    s = ssim_map(pred / MAX_DEPTH_M, g / MAX_DEPTH_M)
    return (((1 - s) / 2).clamp(0, 1) * m).sum() / m.sum().clamp(min=1)


def grad_loss(pred, gt):
    """|dx pred - dx gt|_1 + |dy pred - dy gt|_1 over pixel pairs whose two gt values are valid."""
    g, m = _fill(pred, gt)
    dxp, dxg = pred[..., :, 1:] - pred[..., :, :-1], g[..., :, 1:] - g[..., :, :-1]
    dyp, dyg = pred[..., 1:, :] - pred[..., :-1, :], g[..., 1:, :] - g[..., :-1, :]
    mx, my = m[..., :, 1:] * m[..., :, :-1], m[..., 1:, :] * m[..., :-1, :]
    return (((dxp - dxg).abs() * mx).sum() / mx.sum().clamp(min=1)
            + ((dyp - dyg).abs() * my).sum() / my.sum().clamp(min=1))


def backproject(z, intr):
    """z [B,1,H,W] metres, intr [B,4] (fx, fy, cx, cy) -> X, Y, Z [B,1,H,W] (pixel centres)."""
    B, _, H, W = z.shape
    v, u = torch.meshgrid(torch.arange(H, dtype=z.dtype) + 0.5, torch.arange(W, dtype=z.dtype) + 0.5,
                          indexing="ij")
    fx, fy, cx, cy = (intr[:, i].reshape(B, 1, 1, 1) for i in range(4))
    return (u - cx) / fx * z, (v - cy) / fy * z, z


def loss_3d(pred, gt, intr):
    g, m = _fill(pred, gt)
    P, G = backproject(pred, intr), backproject(g, intr)
    e = sum((a - b).abs() for a, b in zip(P, G))
    return (e * m).sum() / m.sum().clamp(min=1)


W_L1, W_SSIM, W_GRAD, W_3D = 1.0, 1.0, 1.0, 0.5


def depth_loss(pred, gt, intr=None):
    """Stage-1 / RGB-baseline objective (paper eq. radar loss without LPIPS); with intr, adds
    the 3D back-projection term (Stage 2/3 pixel-space part)."""
    parts = {"l1": l1(pred, gt), "ssim": ssim_loss(pred, gt), "grad": grad_loss(pred, gt)}
    tot = W_L1 * parts["l1"] + W_SSIM * parts["ssim"] + W_GRAD * parts["grad"]
    if intr is not None:
        parts["3d"] = loss_3d(pred, gt, intr)
        tot = tot + W_3D * parts["3d"]
    return tot, {k: float(v.detach()) for k, v in parts.items()}
