"""Eq. 7 written the way a PyTorch user would: every face against every pixel centre, with
autograd. The tests compare the Rust op with it; the benchmark times it."""

import torch


def pixel_centres(height: int, width: int, dtype=torch.float64) -> torch.Tensor:
    ys = -1 + (2 * torch.arange(height, dtype=dtype) + 1) / height
    xs = -1 + (2 * torch.arange(width, dtype=dtype) + 1) / width
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([gx, gy], -1).reshape(-1, 2)


def soft_silhouette(vertices, faces, logits, height, width, sigma):
    """[B, V, 2], [F, 3], [B, F] → [B, H, W]: 1 − ∏_k (1 − sigmoid(logit_k)·sigmoid(−d_k/σ))."""
    p = pixel_centres(height, width, vertices.dtype)[None, :, None, :]  # 1, P, 1, 2
    tri = vertices[:, faces]  # B, F, 3, 2
    dists, crosses = [], []
    for i in range(3):
        a, b = tri[:, None, :, i], tri[:, None, :, (i + 1) % 3]  # B, 1, F, 2
        ab, ap = b - a, p - a
        t = ((ap * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-300)).clamp(0, 1)
        dists.append((ap - t[..., None] * ab).norm(dim=-1))
        crosses.append(ab[..., 0] * ap[..., 1] - ab[..., 1] * ap[..., 0])
    d = torch.stack(dists).min(0).values
    c = torch.stack(crosses)
    inside = (c > 0).all(0) | (c < 0).all(0)
    d = torch.where(inside, -d, d)
    alpha = torch.sigmoid(logits)[:, None, :] * torch.sigmoid(-d / sigma)
    return (1 - torch.prod(1 - alpha, -1)).reshape(-1, height, width)
