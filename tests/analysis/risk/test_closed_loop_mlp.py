"""MLPPolicy's torch path (float32, fused operations) against its NumPy path (float64)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.risk.closed_loop_mlp import MLPPolicy

torch = pytest.importorskip("torch")


def _layers(widths, seed):
    rng = np.random.default_rng(seed)
    return [(rng.normal(size=(o, i)) / math.sqrt(i), 0.1 * rng.normal(size=o))
            for i, o in zip(widths[:-1], widths[1:], strict=True)]


@pytest.mark.parametrize("activation", ["tanh", "relu", "identity"])
@pytest.mark.parametrize("widths", [[6, 2], [6, 32, 2], [6, 64, 64, 2], [6, 16, 24, 8, 1]])
def test_torch_path_equals_float64_to_float32_rounding(activation, widths):
    layers = _layers(widths, seed=len(widths))
    scale = np.array([5.0, 1.0, 0.1, 0.05, 1.0, 1.0])
    ref = MLPPolicy(layers, activation, scale, n_mech=4)
    fast = MLPPolicy([(torch.tensor(w, dtype=torch.float32), torch.tensor(b, dtype=torch.float32))
                      for w, b in layers], activation, scale, n_mech=4)
    obs = np.random.default_rng(1).normal(size=(37, 6)) * scale
    (v0, j0), (v1, j1) = ref.linearize(obs), fast.linearize(obs)
    assert v1.dtype == j1.dtype == np.float64 and j1.shape == (37, widths[-1], 4)
    # float32 weights and arithmetic: relative rounding 6e-8 per operation, the sums over
    # <= 64 terms of O(1) products and the float32 rounding of the weights themselves
    # (1 / sqrt(width) scaled) stay below 1e-5 of the largest entry
    np.testing.assert_allclose(v1, v0, rtol=0, atol=1e-5 * np.max(np.abs(v0)))
    np.testing.assert_allclose(j1, j0, rtol=0, atol=1e-5 * np.max(np.abs(j0)))
    np.testing.assert_allclose(fast.pre_clip(obs), v1, rtol=0, atol=1e-6 * np.max(np.abs(v1)))


def test_torch_path_reads_live_weights_and_a_fixed_scale():
    layers = [(torch.tensor(w, dtype=torch.float32), torch.tensor(b, dtype=torch.float32))
              for w, b in _layers([6, 16, 16, 2], seed=3)]
    pol = MLPPolicy(layers, "tanh", np.ones(6), n_mech=4)
    obs = np.random.default_rng(4).normal(size=(5, 6))
    v, jac = pol.linearize(obs)
    with torch.no_grad():  # a training step in place: the next call sees it
        layers[0][0].mul_(0.5)
        layers[0][1].zero_()
    v2, jac2 = pol.linearize(obs)
    ref = MLPPolicy([(w.double().numpy(), b.double().numpy()) for w, b in layers], "tanh",
                    np.ones(6), n_mech=4)
    v3, jac3 = ref.linearize(obs)
    assert not np.allclose(jac2, jac)
    np.testing.assert_allclose(jac2, jac3, rtol=0, atol=1e-5 * np.max(np.abs(jac3)))
    np.testing.assert_allclose(v2, v3, rtol=0, atol=1e-5 * np.max(np.abs(v3)))


def test_torch_path_follows_a_replaced_layer_and_a_swapped_storage():
    # the cached views (W^T, the first layer's column cut) belong to the tensors given:
    # an entry of ``layers`` replaced, or a tensor's storage swapped (``set_``), must show
    # at the next call as it does in a policy built afresh from the same layers
    layers = [(torch.tensor(w, dtype=torch.float32), torch.tensor(b, dtype=torch.float32))
              for w, b in _layers([6, 16, 16, 2], seed=9)]
    scale = np.array([5.0, 1.0, 0.1, 0.05, 1.0, 1.0])
    pol = MLPPolicy(list(layers), "tanh", scale, n_mech=4)
    obs = np.random.default_rng(2).normal(size=(9, 6)) * scale
    pol.linearize(obs)  # builds the cache
    for change in ("replace first", "replace head", "swap storage"):
        if change == "replace first":
            pol.layers[0] = (2.0 * pol.layers[0][0], pol.layers[0][1])
        elif change == "replace head":
            pol.layers[-1] = (pol.layers[-1][0], pol.layers[-1][1] + 0.5)
        else:
            w = pol.layers[1][0]
            w.set_(-w.clone())
        want = MLPPolicy(list(pol.layers), "tanh", scale, n_mech=4).linearize(obs)
        got = pol.linearize(obs)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a, b, err_msg=change)
