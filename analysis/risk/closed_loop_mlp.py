"""An MLP policy linearized analytically, batched, for the closed-loop LSL.

For v(o) = W_L s_{L-1}(W_{L-1} ... s_1(W_1 D o + b_1) ... + b_{L-1}) + b_L, with D =
diag(1 / scale) the fixed input scaling and s_l an elementwise activation, the chain rule
gives the Jacobian in one backward sweep over the layer widths,

.. math::

    J(o) = W_L \\,\\mathrm{diag}(s'_{L-1}(z_{L-1}))\\, W_{L-1} \\cdots
           \\mathrm{diag}(s'_1(z_1))\\, W_1 D,

with tanh' = 1 - tanh^2 and relu' = 1{z > 0}.  Batched over N observations it is N
(n_act x width) matrix products per layer -- one batched matmul -- instead of ``torch.func``'s
vmap of reverse-mode passes (the same numbers to float rounding: the tests compare both).

Weights given as torch tensors are computed with torch (float32, as the policy acts, no
autograd); NumPy arrays in float64.  The torch path is the fast one on a shared machine:
OpenBLAS's threads, woken for each of these small products, cost ~15x the arithmetic when
the cores are busy (measured: 5 ms against 0.3 ms per 256-state forward pass at load ~2.5),
while torch runs them on its own thread setting (``offshore_gym.parallel.set_torch_threads``).
The torch path fuses what it can (``addmm`` for W h + b, one ``addcmul`` for 1 - tanh^2,
each backward product one 2-D GEMM over the N n_act rows) and converts the fixed input
scale once, keeps views of float32 weights (live: W^T and the column cut are views): 150
against 230 us per call of 16 states, 430 against 505 us for 256
(Irregular PPO s2, [64, 64] tanh, one thread, load ~2.6; the Jacobian agrees with the
earlier operations to 1e-7 of its largest entry, float32 rounding).

The weights are read at every call from the arrays given (for an SB3 policy: views of the
torch parameters, :func:`agents.learners.closed_loop_risk.torch_policy_of`), so a policy
being trained is linearized with its current weights.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from offshore_gym.validators import check_choice, check_int

__all__ = ["ACTIVATIONS", "MLPPolicy"]

#: The hidden-layer activations.
ACTIVATIONS = ("tanh", "relu", "identity")


def _activate(name: str, z: Any, torch: Any) -> tuple[Any, Any]:
    """(s(z), s'(z)) in the array library of z (NumPy, or torch if ``torch`` is given)."""
    if name == "tanh":
        h = torch.tanh(z) if torch is not None else np.tanh(z)
        return h, 1.0 - h * h
    if name == "relu":
        pos = z > 0
        return z * pos, pos.to(z.dtype) if torch is not None else pos.astype(z.dtype)
    return z, z * 0.0 + 1.0


class MLPPolicy:
    """Pre-clip action v(o) of an MLP and its Jacobian, analytically (module docstring).

    Parameters
    ----------
    layers : sequence of (W, b)
        W (out, in), b (out,) per layer, the last one the action head (no activation).
        Arrays are read at each call (views of live weights stay current).
    activation : {"tanh", "relu", "identity"}
        Of every hidden layer.
    in_scale : array (obs_dim,)
        Observation scale: the first layer sees o / in_scale (fixed: the torch path
        converts it once).
    n_mech : int
        Mechanical entries at the front of the observation (4 for the crane): the Jacobian
        columns returned.
    """

    def __init__(self, layers: Sequence[tuple[Any, Any]], activation: str, in_scale: Any,
                 n_mech: int) -> None:
        if len(layers) < 1:
            raise ValueError("layers must hold at least the action head, got none")
        self.layers = [(w, b) for w, b in layers]
        width = np.asarray(in_scale).shape[0]
        for i, (w, b) in enumerate(self.layers):
            ws, bs = np.shape(w), np.shape(b)
            if len(ws) != 2 or ws[1] != width or bs != (ws[0],):
                raise ValueError(f"layers[{i}]: expected W (out, {width}) and b (out,), got "
                                 f"W {ws} and b {bs}")
            width = ws[0]
        self.activation = check_choice("activation", activation, ACTIVATIONS)
        self.in_scale = in_scale
        self.n_mech = check_int("n_mech", n_mech, 1)
        self.n_act = width
        self._scale_t: Any = None  # the torch path's float32 input scale, converted once
        self._plan: Any = None  # and its views of float32 tensor weights (_torch_plan)

    def _torch(self) -> Any:
        """The torch module if the weights are torch tensors (computed in torch, float32,
        under ``no_grad``), else None (NumPy, float64)."""
        w = self.layers[0][0]
        if type(w).__module__.startswith("torch"):
            import torch

            return torch
        return None

    def _forward(self, obs: np.ndarray, keep: bool) -> tuple[Any, list[Any], Any]:
        torch = self._torch()
        o = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        if torch is None:
            def arr(x: Any) -> Any:
                return np.asarray(x, dtype=np.float64)
        else:
            def arr(x: Any) -> Any:
                return torch.as_tensor(x, dtype=torch.float32)
        h = arr(o) / arr(self.in_scale)
        slopes = []
        for w, b in self.layers[:-1]:
            h, d = _activate(self.activation, h @ arr(w).T + arr(b), torch)
            if keep:
                slopes.append(d)
        w, b = self.layers[-1]
        return h @ arr(w).T + arr(b), slopes, arr

    @staticmethod
    def _numpy(x: Any) -> np.ndarray:
        return x.double().numpy() if hasattr(x, "double") else np.asarray(x, np.float64)

    def pre_clip(self, obs: np.ndarray) -> np.ndarray:
        """v (N, n_act)."""
        torch = self._torch()
        if torch is None:
            return self._forward(obs, False)[0]
        with torch.no_grad():
            return self._numpy(self._forward(obs, False)[0])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(self.pre_clip(obs), -1.0, 1.0)

    def linearize(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(v (N, n_act), J (N, n_act, n_mech)) = the pre-clip action and dv/do[:n_mech]."""
        torch = self._torch()
        if torch is None:
            return self._linearize(obs)
        with torch.no_grad():
            return self._linearize_torch(torch, obs)

    def _linearize(self, obs: np.ndarray) -> tuple[Any, Any]:
        v, slopes, arr = self._forward(obs, True)
        w1 = arr(self.layers[0][0])[:, : self.n_mech]
        inv = 1.0 / arr(self.in_scale)[: self.n_mech]
        if len(self.layers) == 1:
            return v, np.broadcast_to(w1 * inv, (v.shape[0], *w1.shape))
        jac = arr(self.layers[-1][0])[None]  # (1, n_act, width)
        for (w, _), d in zip(reversed(self.layers[1:-1]), reversed(slopes[1:]), strict=True):
            jac = (jac * d[:, None, :]) @ arr(w)
        return v, ((jac * slopes[0][:, None, :]) @ w1) * inv

    def _torch_plan(self, torch: Any) -> tuple[Any, Any, Any, list[tuple[Any, Any, Any]]]:
        """(scale, 1 / scale[:n_mech], 1, [(W, W^T, b)] with the first W cut to its n_mech
        columns), float32 tensors.  Weights that are float32 tensors are used as given --
        the cached W^T and column cut are views of them, so a weight updated in place (a
        policy being trained) shows at the next call, and the views are made again when
        ``layers`` holds other tensors or a tensor other memory; other weights are converted
        at each call.  The input scale is fixed (not a trained weight) and converted once."""
        def arr(x: Any) -> Any:
            if isinstance(x, torch.Tensor) and x.dtype == torch.float32:
                return x
            return torch.as_tensor(x, dtype=torch.float32)

        if self._scale_t is None:
            scale = arr(self.in_scale)
            self._scale_t = (scale, 1.0 / scale[: self.n_mech], torch.ones(()))
        given = [x for layer in self.layers for x in layer]
        if self._plan is not None and len(given) == len(self._plan[1]) and all(
                x is y and x.data_ptr() == ptr
                for x, (y, ptr) in zip(given, self._plan[1], strict=True)):
            return (*self._scale_t, self._plan[0])
        plan = [(w, w.T, b) for w, b in ((arr(w), arr(b)) for w, b in self.layers)]
        plan[0] = (plan[0][0][:, : self.n_mech], plan[0][1], plan[0][2])
        if all(isinstance(x, torch.Tensor) and x.dtype == torch.float32 for x in given):
            # kept while the same tensors over the same memory are given (an entry of
            # ``layers`` replaced, or a tensor's storage swapped, builds it again)
            self._plan = (plan, [(x, x.data_ptr()) for x in given])
        return (*self._scale_t, plan)

    def _linearize_torch(self, torch: Any, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_linearize` in torch with fewer, fused operations (addmm for W h + b, one
        addcmul for tanh' = 1 - h^2, each backward product one 2-D GEMM), the weights read
        live (:meth:`_torch_plan`); float64 NumPy results."""
        scale, inv, one, plan = self._torch_plan(torch)
        h = torch.as_tensor(np.atleast_2d(obs), dtype=torch.float32) / scale
        slopes = []
        for _, w_t, b in plan[:-1]:
            z = torch.addmm(b, h, w_t)
            if self.activation == "tanh":
                h = torch.tanh(z)
                slopes.append(torch.addcmul(one, h, h, value=-1.0))  # 1 - h^2
            elif self.activation == "relu":
                pos = z > 0
                h = z * pos
                slopes.append(pos.to(z.dtype))
            else:
                h = z
                slopes.append(None)
        w_last, w_last_t, b_last = plan[-1]
        v = torch.addmm(b_last, h, w_last_t)
        big, n_act = v.shape
        if len(plan) == 1:
            jac = (w_last * inv)[None].expand(big, n_act, self.n_mech)
        else:
            jac = w_last.expand(big, n_act, w_last.shape[1])  # (N, n_act, width)
            for (w, _, _), d in zip(reversed(plan[:-1]), reversed(slopes), strict=True):
                g = jac if d is None else jac * d[:, None, :]
                jac = torch.mm(g.reshape(big * n_act, w.shape[0]), w).view(big, n_act, -1)
            jac = jac.mul_(inv)
        return (np.asarray(v.numpy(), dtype=np.float64),
                np.asarray(jac.numpy(), dtype=np.float64))

    def __repr__(self) -> str:
        widths = [np.shape(w)[0] for w, _ in self.layers]
        return f"MLPPolicy(widths={widths}, activation={self.activation!r}, n_mech={self.n_mech})"
