"""CUDA paths (``-m cuda``; skipped without a CUDA device): the torch point ops, a training step and
bf16 autocast on the GPU against the CPU. ``bash benchmarks/gpu_check.sh`` runs these."""

from __future__ import annotations

import copy

import pytest
import torch
from helpers import network_inputs, tiny

from jpseg.points import ops
from jpseg.points.network import JointNet
from jpseg.train import points as tp

pytestmark = pytest.mark.cuda


def test_point_ops_on_cuda_equal_the_native_cpu_ops():
    cfg = tiny("global")
    xyz, _, sxyz, _ = network_inputs(cfg)
    centres = ops.gather(xyz, ops.farthest_point_sample(xyz, 64))
    cuda = xyz.cuda()
    assert torch.equal(
        ops.ball_query(cuda, centres.cuda(), 0.3, 8).cpu(), ops.ball_query(xyz, centres, 0.3, 8)
    )
    idx, w = ops.three_nn_weights(xyz, sxyz)
    idx_c, w_c = ops.three_nn_weights(cuda, sxyz.cuda())
    assert torch.equal(idx_c.cpu(), idx)
    torch.testing.assert_close(w_c.cpu(), w)


@pytest.mark.parametrize("bf16", [False, True])
def test_training_step_on_cuda_matches_the_cpu(bf16):
    cfg = tiny("global", dropout=0.0)
    xyz, feats, sxyz, sfeats = network_inputs(cfg)
    labels = torch.randint(0, 20, xyz.shape[:2])
    weights = torch.ones(xyz.shape[:2])
    torch.manual_seed(0)
    net = JointNet(cfg).train()
    plan = net.plan(xyz, sxyz)  # the same index work on both devices (as training prepares it)

    def step(device):
        model = copy.deepcopy(net).to(device)
        args = [t.to(device) for t in (xyz, feats, sxyz, sfeats)]
        with torch.autocast(device_type=device, dtype=torch.bfloat16, enabled=bf16):
            logits = model(*args, plan.to(device))
        loss = tp.weighted_loss(logits, labels.to(device), weights.to(device))
        loss.backward()
        return float(loss.detach()), {k: p.grad.cpu() for k, p in model.named_parameters()}

    loss_gpu, g_gpu = step("cuda")
    loss_cpu, g_cpu = step("cpu")
    assert loss_gpu == pytest.approx(loss_cpu, rel=2e-2 if bf16 else 1e-4)
    if not bf16:
        for k, g in g_cpu.items():
            torch.testing.assert_close(g_gpu[k], g, rtol=1e-3, atol=1e-3 * float(g.abs().max()) + 1e-7, msg=k)
