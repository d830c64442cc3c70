"""The backbone's fast forward (policies.networks.MLP, PointNet2.forward) computes the plain
layer-by-layer function: outputs, gradients and BatchNorm running statistics."""

import copy

import pytest
import torch
from torch import nn

from policies.networks import (
    NET_SIZES,
    PointNet2,
    _gather,
    _interpolate,
    compute_geometry,
    normalise_cloud,
)


def plain(seq: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """Each layer's own forward, in order (biases before BatchNorm included)."""
    for m in seq:
        x = m(x)
    return x


def plain_forward(net: PointNet2, pos, feats, geom):
    """The PointNet++ forward written out: concatenations built, amax pooling, plain layers."""
    pos, scale = normalise_cloud(pos)
    if net.vectors is not None:
        feats = feats.clone()
        feats[..., net.vectors] = feats[..., net.vectors] / scale
    c1 = _gather(pos, geom["fps1"])
    g1 = _gather(torch.cat([pos, feats], -1), geom["group1"])
    g1 = torch.cat([g1[..., :3] - c1[:, :, None], g1[..., 3:]], -1)
    f1 = plain(net.sa1, g1).amax(dim=2)
    c2 = _gather(c1, geom["fps2"])
    g2 = _gather(torch.cat([c1, f1], -1), geom["group2"])
    g2 = torch.cat([g2[..., :3] - c2[:, :, None], g2[..., 3:]], -1)
    f2 = plain(net.sa2, g2).amax(dim=2)
    glob = plain(net.glob, torch.cat([c2, f2], -1)).amax(dim=1)
    if not net.per_point:
        return None, glob
    up3 = plain(net.fp3, torch.cat([glob[:, None].expand(-1, f2.shape[1], -1), f2], -1))
    up2 = plain(net.fp2, torch.cat([_interpolate(up3, geom["nn21"], geom["w21"]), f1], -1))
    interp1 = _interpolate(up2, geom["nn10"], geom["w10"])
    return plain(net.fp1, torch.cat([interp1, feats], -1)), glob


@pytest.mark.parametrize("norm", ["batch", "cloud", "none"])
@pytest.mark.parametrize("per_point", [True, False])
@pytest.mark.parametrize("train", [True, False])
def test_fast_backbone_computes_the_plain_function(norm, per_point, train):
    torch.manual_seed(0)
    b, n_obj, n = 6, 24, 96
    pos = torch.rand(b, n, 3) * torch.tensor([0.8, 0.6, 0.1])
    pos[:, :n_obj] = 0.3 + 0.04 * torch.rand(b, n_obj, 3)  # a small object on a table
    is_obj = torch.zeros(b, n, dtype=torch.bool)
    is_obj[:, :n_obj] = True
    feats = torch.cat([is_obj[..., None].float(), 0.1 * torch.randn(b, n, 3)], -1)
    cfg = NET_SIZES["cpu"]
    geom = compute_geometry(pos, cfg, is_obj)
    fast = PointNet2(4, cfg, norm, slice(1, 4), per_point=per_point)
    # trained-looking parameters and statistics, not the initial ones (zero biases, unit stats)
    with torch.no_grad():
        for p in fast.parameters():
            p.add_(0.1 * torch.randn_like(p))
        for m in fast.modules():
            if isinstance(m, nn.BatchNorm1d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
    ref = copy.deepcopy(fast)
    fast.train(train)
    ref.train(train)
    outs = []
    for net, fwd in ((fast, PointNet2.forward), (ref, plain_forward)):
        pp, glob = fwd(net, pos, feats, geom)
        loss = glob.square().sum() + (
            0.0 if pp is None else (pp * torch.arange(pp.shape[-1])).sum()
        )
        loss.backward()
        outs.append((pp, glob, {k: p.grad for k, p in net.named_parameters()}, net.state_dict()))
    (pp_f, g_f, grad_f, sd_f), (pp_r, g_r, grad_r, sd_r) = outs
    torch.testing.assert_close(g_f, g_r, rtol=1e-4, atol=1e-5)
    if per_point:
        torch.testing.assert_close(pp_f, pp_r, rtol=1e-4, atol=1e-5)
    assert grad_f.keys() == grad_r.keys()
    for k in grad_r:
        # a bias right before BatchNorm has no gradient in train mode (the batch mean removes
        # it): the plain computation's is rounding noise, the fast one's is None
        gf = torch.zeros_like(grad_r[k]) if grad_f[k] is None else grad_f[k]
        # (and so is any bias before a normalisation): errors relative to the layer's weights
        w = k.replace(".bias", ".weight")
        scale = float(grad_r[w].abs().max()) + float(grad_r[k].abs().max()) + 1e-6
        assert float((gf - grad_r[k]).abs().max()) <= 1e-4 * scale, k
    for k in sd_r:  # running statistics (and their counters) as the plain layers leave them
        torch.testing.assert_close(sd_f[k], sd_r[k], rtol=1e-5, atol=1e-6, msg=k)
    if train and norm == "batch":
        moved = [k for k in sd_r if k.endswith("running_mean")]
        assert moved and all(
            int(sd_f[k.replace("running_mean", "num_batches_tracked")]) == 1 for k in moved
        )
