"""The closed-loop risk of an SB3 policy, for evaluation and for the shaping wrappers.

:func:`torch_policy_of` turns an SB3 actor-critic (PPO, PPOLagrangian) into the
:class:`analysis.risk.closed_loop.TorchPolicy` the closed-loop LSL linearizes (the pre-clip
mean action: features -> actor MLP -> action_net; SB3's deterministic action is its clip
to the action box).  :class:`PolicyRisk` is a risk callable obs -> P for
:class:`agents.shaping.RiskShapingVecEnv` (potential Phi = -kappa r: policy-invariant,
Ng, Harada & Russell 1999; or the penalty form) whose policy is attached after the model
exists -- the shaping wrapper is built before the learner, and the risk follows the
learner's current weights (the same torch module) while it trains.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["PolicyRisk", "analytic_policy_of", "torch_policy_of"]


def analytic_policy_of(pol: Any, n_mech: int = 4) -> Any:
    """The :class:`~analysis.risk.closed_loop_mlp.MLPPolicy` of an SB3 actor (observation
    scaling -> Linear / activation layers -> action head) over live views of its weights,
    or None if the actor has another structure (mixed activations, other layers, another
    features extractor)."""
    import torch

    from agents.ppo import ScaledObservation
    from analysis.risk.closed_loop_mlp import MLPPolicy

    fx = pol.pi_features_extractor
    if isinstance(fx, ScaledObservation):
        in_scale = 1.0 / fx.inv_scale.detach().double().numpy()
    elif type(fx).__name__ == "FlattenExtractor":
        in_scale = np.ones(int(np.prod(pol.observation_space.shape)))
    else:
        return None
    names = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu"}
    layers, acts = [], set()
    for mod in pol.mlp_extractor.policy_net:
        if isinstance(mod, torch.nn.Linear):
            layers.append(mod)
        elif type(mod) in names:
            acts.add(names[type(mod)])
        else:
            return None
    if len(acts) > 1 or not isinstance(pol.action_net, torch.nn.Linear):
        return None
    layers.append(pol.action_net)
    views = [(m.weight.detach(), m.bias.detach()) for m in layers]  # live, no autograd
    return MLPPolicy(views, acts.pop() if acts else "identity", in_scale, n_mech)


def torch_policy_of(model: Any, n_mech: int = 4, *, analytic: bool = True) -> Any:
    """The linearizable policy of an SB3 ``ActorCriticPolicy`` (a model with ``.policy``, or
    the policy itself): the analytic :class:`~analysis.risk.closed_loop_mlp.MLPPolicy`
    where the actor is a plain MLP (and ``analytic``), else the
    :class:`~analysis.risk.closed_loop.TorchPolicy` (``torch.func`` Jacobians)."""
    from analysis.risk.closed_loop import TorchPolicy

    pol = getattr(model, "policy", model)
    for attr in ("extract_features", "mlp_extractor", "action_net"):
        if not hasattr(pol, attr):
            raise TypeError(f"expected an SB3 actor-critic policy, {type(pol).__name__} has "
                            f"no {attr}")
    if analytic:
        mlp = analytic_policy_of(pol, n_mech)
        if mlp is not None:
            return mlp

    def mean_action(obs: Any) -> Any:
        features = pol.extract_features(obs, pol.pi_features_extractor)
        return pol.action_net(pol.mlp_extractor.forward_actor(features))

    return TorchPolicy(mean_action, n_mech)


class PolicyRisk:
    """obs -> closed-loop risk under an attached SB3 model (``attach(model)``).

    Parameters
    ----------
    env : offshore env or Task (white-noise sea)
    horizon : float
        Seconds, > 0.
    **lsl : keyword arguments of :class:`~analysis.risk.closed_loop.ClosedLoopLSL`
    """

    def __init__(self, env: Any, horizon: float, **lsl: Any) -> None:
        from offshore_gym.validators import check_real

        self.env = env
        self.horizon = check_real("horizon", horizon, 0.0, low_open=True)
        self.lsl = lsl
        self._est: Any = None

    def attach(self, model: Any) -> PolicyRisk:
        from analysis.risk.closed_loop import ClosedLoopLSL

        self._est = ClosedLoopLSL(self.env, torch_policy_of(model), self.horizon, **self.lsl)
        return self

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self._est is None:
            raise RuntimeError("PolicyRisk: attach(model) before the first call")
        return self._est(np.atleast_2d(np.asarray(obs, dtype=np.float64)))
