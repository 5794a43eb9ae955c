"""The closed-loop risk of an SB3 policy, for evaluation and for the shaping wrappers.

:func:`torch_policy_of` turns an SB3 actor-critic (PPO, PPOLagrangian) into the
:class:`analysis.risk.closed_loop.TorchPolicy` the closed-loop LSL linearizes (the pre-clip
mean action: features -> actor MLP -> action_net; SB3's deterministic action is its clip
to the action box).  :class:`PolicyRisk` is a risk callable obs -> P for
:class:`agents.shaping.RiskShapingVecEnv` (potential Phi = -kappa r: policy-invariant,
Ng, Harada & Russell 1999; or the penalty form) whose policy is attached after the model
exists -- the shaping wrapper is built before the learner, and the risk follows the
learner's current weights (the same torch module) while it trains.
:class:`FixedPolicyRisk` is the same risk under a fixed controller (the task's tuned LQR or
LQR+ff: a fixed potential, so the shaping is exactly policy-invariant), and
:func:`closed_loop_risk` builds either from the names of ``offshore-gym train --risk
closed_loop --risk-policy {lqr_ff,lqr,self} --risk-horizon H``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["DEFAULT_RISK_HORIZON", "RISK_POLICIES", "FixedPolicyRisk", "PolicyRisk",
           "analytic_policy_of", "closed_loop_risk", "torch_policy_of"]

#: The policies whose closed loop defines the shaping risk: the task's tuned LQR+ff or LQR
#: (fixed), or the learner itself ("self", attached once the model exists).
RISK_POLICIES = ("lqr_ff", "lqr", "self")
#: Default horizon of the shaping risk, s: 30 s is ~2.7 pendulum periods (11 s) and ~4 wave
#: periods (8 s), inside the 50 s that gamma = 0.99 discounts over at 0.5 s steps; it is
#: the horizon the closed-loop LSL is calibrated at against Monte Carlo clones (README,
#: issue 12), at 0.6-0.8 ms per state for the LQR+ff in calls of 256 or of 16 states (the
#: one-kernel control loop, README "Closed-loop risk calibration").
DEFAULT_RISK_HORIZON = 30.0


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
    env : offshore env or Task (any sea: white, filtered or JONSWAP)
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
        #: Wall time spent in the risk (s), its calls and the observations they held.
        self.seconds, self.calls, self.states = 0.0, 0, 0
        #: What the run record shows (policy "self": the learner's current weights), with
        #: the sea model the LSL uses (checked now: a probe with a zero feedback).
        from analysis.risk.closed_loop import ClosedLoopLSL, LinearFeedback
        from analysis.risk.observations import event_task

        task = event_task(env)
        probe = ClosedLoopLSL(env, LinearFeedback(np.zeros((task.n_act, task.n_mech))),
                              self.horizon, **lsl)
        self.settings: dict[str, Any] = {"risk": "closed_loop", "policy": "self",
                                         "horizon": self.horizon, "sea": sea_model(probe),
                                         **lsl}

    def __repr__(self) -> str:
        return f"PolicyRisk(policy='self', horizon={self.horizon:g})"

    def attach(self, model: Any) -> PolicyRisk:
        from analysis.risk.closed_loop import ClosedLoopLSL

        self._est = ClosedLoopLSL(self.env, torch_policy_of(model), self.horizon, **self.lsl)
        return self

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self._est is None:
            raise RuntimeError("PolicyRisk: attach(model) before the first call")
        return _timed(self, self._est, obs)


class FixedPolicyRisk:
    """obs -> closed-loop risk (:class:`~analysis.risk.closed_loop.ClosedLoopLSL`) under a
    fixed linear feedback: with it the potential Phi = -kappa r is a fixed function of the
    observation, so the shaping is exactly policy-invariant (Ng, Harada & Russell 1999).

    Parameters
    ----------
    env : offshore env or Task (any sea: white, filtered or JONSWAP)
    policy : :class:`~analysis.risk.closed_loop.LinearFeedback`
    horizon : float
        Seconds, > 0.
    settings : mapping, optional
        What the run record shows of this risk (name of the policy, its tuning).
    **lsl : keyword arguments of :class:`~analysis.risk.closed_loop.ClosedLoopLSL`
    """

    def __init__(self, env: Any, policy: Any, horizon: float,
                 settings: dict[str, Any] | None = None, **lsl: Any) -> None:
        from analysis.risk.closed_loop import ClosedLoopLSL

        self._est = ClosedLoopLSL(env, policy, horizon, **lsl)
        self.horizon = self._est.horizon
        #: Wall time spent in the risk (s), its calls and the observations they held.
        self.seconds, self.calls, self.states = 0.0, 0, 0
        self.settings: dict[str, Any] = {"risk": "closed_loop", "horizon": self.horizon,
                                         "sea": sea_model(self._est), **(settings or {}),
                                         **lsl}

    def __repr__(self) -> str:
        return (f"FixedPolicyRisk(policy={self.settings.get('policy')!r}, "
                f"horizon={self.horizon:g})")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return _timed(self, self._est, obs)


def sea_model(est: Any) -> str:
    """The sea model of a :class:`~analysis.risk.closed_loop.ClosedLoopLSL` as the run
    record shows it: the forcing's noise ("none", "white"), or the appended filter's kind
    ("filtered", "jonswap-2", "jonswap-4")."""
    return est.task.forcing.noise if est.sea is None else est.sea.kind


def _timed(owner: Any, est: Any, obs: np.ndarray) -> np.ndarray:
    """est(obs) as float64 (N,), its wall time added to ``owner.seconds``."""
    import time

    obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
    t0 = time.perf_counter()
    try:
        return est(obs)
    finally:
        owner.seconds += time.perf_counter() - t0
        owner.calls += 1
        owner.states += obs.shape[0]


def closed_loop_risk(env_id: str, risk_policy: str = "lqr_ff",
                     horizon: float = DEFAULT_RISK_HORIZON,
                     env_kwargs: dict[str, Any] | None = None) -> FixedPolicyRisk | PolicyRisk:
    """The closed-loop shaping risk of ``offshore-gym train --risk closed_loop``.

    Parameters
    ----------
    env_id : str
        The training env id; the risk is propagated under its physics (``env_kwargs``).
    risk_policy : {"lqr_ff", "lqr", "self"}
        The tuned LQR+ff / LQR of the suite task of ``env_id`` (a fixed potential:
        :class:`FixedPolicyRisk`), or the learner's own current weights
        (:class:`PolicyRisk`, to be attached to the model once it exists).
    horizon : float
        Seconds, > 0 (default :data:`DEFAULT_RISK_HORIZON`).
    env_kwargs : mapping, optional
        Constructor arguments of the training env.

    Raises
    ------
    ValueError
        For a horizon <= 0, an unknown ``risk_policy``, a fixed ``risk_policy`` on an env
        that is not a suite task with a tuned baseline, or an env the closed-loop LSL
        cannot build on; each message names the argument and its value.  Every sea is
        modelled: white noise directly, the shaping filter exactly, a JONSWAP sea by its
        fitted filter (:mod:`analysis.risk.sea_filter`, e.g. Irregular and Swell).
    """
    import gymnasium as gym

    from analysis.risk.closed_loop import LinearFeedback
    from offshore_gym.validators import check_choice, check_real

    check_choice("risk_policy", risk_policy, RISK_POLICIES)
    if isinstance(horizon, bool) or not isinstance(horizon, (int, float, np.floating,
                                                            np.integer)):
        raise ValueError(f"risk_horizon must be a number of seconds > 0, got {horizon!r}")
    horizon = check_real("risk_horizon", horizon, 0.0, low_open=True)
    env = gym.make(env_id, **(env_kwargs or {}))
    try:
        task = env.unwrapped.task
        if risk_policy != "self":
            from agents.learners.residual import base_controller

            try:
                ctrl, info = base_controller(env_id, risk_policy)
            except ValueError as exc:
                raise ValueError(f"risk_policy={risk_policy!r} needs a suite task with a tuned "
                                 f"baseline; env_id {env_id!r} has none ({exc})") from None
            policy = LinearFeedback(ctrl.K, ctrl.K_w if ctrl.feedforward else None)
            settings = {"policy": risk_policy, "env_id": env_id,
                        **{k: v for k, v in info.items() if k != "kind"}}
        try:
            if risk_policy == "self":  # the learner's weights come later (PolicyRisk checks
                return PolicyRisk(task, horizon)  # the env and its sea now)
            return FixedPolicyRisk(task, policy, horizon, settings)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"risk='closed_loop' on env_id {env_id!r}: {exc}") from None
    finally:
        env.close()
