"""Training runs of the command line: rl_zoo3's experiment manager, timing, risk shaping,
shipping.

rl-baselines3-zoo is the engine (:func:`train_algorithm`): its ExperimentManager reads the
YAML of ``agents/hyperparams/<algo>.yml`` and the overrides, builds schedules, action noise,
the evaluation callback, checkpoints and the saved config/args/command, and creates the
model; :class:`OffshoreExperiment` (a subclass, built on first use) changes only what is
specific to this project: the native batched vector env instead of a DummyVecEnv of single
envs, risk shaping on the training env, the observation scaling as the policy's first
layer, the project's learners in the zoo's ALGOS (:func:`register_algorithms`), and a
resume that restores weights without unpickling.

:func:`run_training` is what ``offshore-gym train`` (:mod:`offshore_gym.cli.train`) calls:
it resolves the risk shaping, sets the thread counts, runs :func:`train_algorithm` under a
:class:`StepTimer` and appends the timing to ``timing.json`` in the output folder.
:func:`ship` / :func:`regression_figures` put a trained model into ``agents/policies`` with
the JSON beside it that ``tests/agents/test_shipped_policies.py`` checks.

The physics of the training and evaluation envs is the env's own unless
:attr:`TrainingConfig.params` / :attr:`TrainingConfig.forcing` are given
(``offshore-gym train --set ...``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from offshore_gym.forcing import WaveForcing
from offshore_gym.parallel import set_torch_threads
from offshore_gym.params import BargeParams
from offshore_gym.validators import check_choice, check_int, check_real

__all__ = ["PROJECT_ALGOS", "REGRESSION_SETTINGS", "RESIDUAL_ALGOS", "RISKS", "SHAPING_KEYS",
           "ScaledInputPolicy",
           "StepTimer", "TrainingConfig", "TrainingResult", "algo_hyperparams",
           "register_algorithms",
           "regression_figures", "risk_shaping_options", "run_training", "ship",
           "train_algorithm", "zoo_policy"]

#: The risks of the shaping (:attr:`TrainingConfig.risk`).
RISKS = ("lsl", "table", "closed_loop")
#: Keys of the ``risk_shaping:`` mapping of a hyperparameter-file entry (or of
#: ``--hyperparams``): the shaping settings of :class:`TrainingConfig` without ``risk_``.
SHAPING_KEYS = ("risk", "kappa", "mode", "policy", "horizon")
#: Default horizon of the closed-loop shaping risk, s (see
#: :data:`agents.learners.closed_loop_risk.DEFAULT_RISK_HORIZON`).
DEFAULT_RISK_HORIZON = 30.0
#: Learners whose own closed loop ``risk_policy="self"`` can linearize (SB3 actor-critics
#: acting directly on the env).
SELF_RISK_ALGOS = ("ppo", "ppo_lagrangian")


@dataclass(frozen=True)
class TrainingConfig:
    """What :func:`run_training` runs.

    Parameters
    ----------
    algo : str
        ``ppo`` (default), any algorithm of rl_zoo3's ALGOS with a file
        ``agents/hyperparams/<algo>.yml`` (``sac``, ``td3``), or a project learner of
        :data:`PROJECT_ALGOS` (``ppo_lagrangian``, ``residual_ppo_lagrangian``).
    env_id : str
        A registered offshore env id with an entry in ``agents/hyperparams/<algo>.yml``.
    out : path
        Output folder (resumed from if it holds checkpoints).
    timesteps : int, optional
        Total environment steps (default: the file's ``n_timesteps``).
    seed : int
        Seed of PPO, torch and the training env.
    params, forcing : optional
        The physics of the training and evaluation envs (default: the env's own).
    sigma : float, optional
        Noise level of the env's own forcing (only without ``forcing``).
    hyperparams : mapping, optional
        Overrides of the hyperparameter file.
    risk : {None, "lsl", "table", "closed_loop"}
        Risk shaping: the uncontrolled LSL estimate, the Monte Carlo risk table
        ``risk_table`` (default: the shipped table, checked against the env), or the
        closed-loop LSL risk (:func:`agents.learners.closed_loop_risk.closed_loop_risk`:
        P(exceedance within ``risk_horizon`` | obs, ``risk_policy`` in the loop)).  None:
        no shaping, unless the hyperparameter entry has a ``risk_shaping:`` mapping
        (keys :data:`SHAPING_KEYS`; giving both is an error).
    kappa : float
        Weight of the risk (reward units), >= 0.
    risk_mode : {"potential", "penalty"}
        Phi = -kappa risk (r + gamma Phi(s') - Phi(s), policy-invariant for a fixed risk
        function) or r - kappa risk(s).
    risk_policy : {"lqr_ff", "lqr", "self"}
        For ``risk="closed_loop"``: the tuned LQR+ff / LQR of the suite task (a fixed
        potential) or the learner's own current weights (PPO and PPO-Lagrangian only).
    risk_horizon : float
        For ``risk="closed_loop"``: seconds, > 0 (default 30 s, the calibrated horizon).
    eval_freq, checkpoint_freq : int
        Periods in timesteps.
    numba_threads : int
        Threads of the env's numba kernels (results do not depend on it).
    progress : bool
        tqdm progress bar.
    """

    algo: str = "ppo"
    env_id: str = "OffshoreCrane-v0"
    out: Path = Path("runs/ppo")
    timesteps: int | None = None
    seed: int = 0
    params: BargeParams | None = None
    forcing: WaveForcing | None = None
    sigma: float | None = None
    hyperparams: Mapping[str, Any] | None = None
    risk: str | None = None
    risk_table: Path | None = None
    kappa: float = 1.0
    risk_mode: str = "potential"
    risk_policy: str = "lqr_ff"
    risk_horizon: float = DEFAULT_RISK_HORIZON
    eval_freq: int = 20_000
    checkpoint_freq: int = 50_000
    numba_threads: int = 1
    progress: bool = False

    def env_kwargs(self) -> dict[str, Any]:
        """Constructor arguments of the training and evaluation envs."""
        if self.forcing is not None and self.sigma is not None:
            raise ValueError(f"give forcing or sigma, not both (sigma={self.sigma!r})")
        kwargs: dict[str, Any] = {}
        if self.params is not None:
            kwargs["params"] = self.params
        if self.forcing is not None:
            kwargs["forcing"] = self.forcing
        if self.sigma is not None:
            kwargs["sigma"] = self.sigma
        return kwargs


@dataclass
class TrainingResult:
    """What :func:`run_training` returns: where everything went and how long it took."""

    completed: bool
    algo: str
    env_id: str
    seed: int
    timesteps: int | None
    out: str
    files: list[str]
    timing: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return dict(self.__dict__)


def _risk_function(config: TrainingConfig, env_kwargs: dict[str, Any]) -> Any:
    """``"lsl"`` (resolved by agents.shaping), the risk table checked against the env, or
    the closed-loop risk of ``risk_policy`` over ``risk_horizon``."""
    if config.risk == "lsl":
        return "lsl"
    if config.risk == "closed_loop":
        from agents.learners.closed_loop_risk import closed_loop_risk

        if config.risk_policy == "self" and config.algo not in SELF_RISK_ALGOS:
            raise ValueError(f"risk_policy='self' needs an actor-critic acting on the env "
                             f"({', '.join(SELF_RISK_ALGOS)}), got algo {config.algo!r}")
        return closed_loop_risk(config.env_id, config.risk_policy, config.risk_horizon,
                                env_kwargs)
    from analysis.risk.estimators import RiskTable

    env = gym.make(config.env_id, **env_kwargs)
    try:
        return RiskTable.for_env(env, config.risk_table)
    except OSError as exc:
        raise ValueError(f"risk_table: {exc}") from None
    finally:
        env.close()


def risk_shaping_options(config: TrainingConfig,
                         env_kwargs: dict[str, Any] | None = None) -> dict[str, Any] | None:
    """The keyword arguments of :class:`agents.shaping.RiskShapingVecEnv` for ``config``'s
    shaping settings (None without ``risk``), checked before anything is built.

    Raises
    ------
    ValueError
        For an unknown ``risk``, ``risk_mode`` or ``risk_policy``, a ``kappa`` < 0, a
        ``risk_horizon`` <= 0, a fixed ``risk_policy`` on an env without a tuned baseline,
        or ``risk_policy="self"`` for a learner that cannot be linearized.
    """
    from agents.shaping import MODES

    if config.risk is None:
        return None
    check_choice("risk", config.risk, RISKS)
    check_choice("risk_mode", config.risk_mode, MODES)
    kappa = check_real("kappa", config.kappa, 0.0)
    kwargs = config.env_kwargs() if env_kwargs is None else env_kwargs
    return {"risk": _risk_function(config, kwargs), "kappa": kappa, "mode": config.risk_mode}


def _shaping_config(config: TrainingConfig, spec: Any) -> TrainingConfig:
    """``config`` with the shaping settings of a ``risk_shaping:`` hyperparameter mapping."""
    import dataclasses

    if not isinstance(spec, Mapping):
        raise ValueError(f"risk_shaping must be a mapping with keys {list(SHAPING_KEYS)}, "
                         f"got {spec!r}")
    unknown = set(spec) - set(SHAPING_KEYS)
    if unknown:
        raise ValueError(f"risk_shaping: unknown keys {sorted(unknown)} (allowed "
                         f"{list(SHAPING_KEYS)})")
    if "risk" not in spec:
        raise ValueError(f"risk_shaping needs a 'risk' ({list(RISKS)}), got {dict(spec)!r}")
    names = {"risk": "risk", "kappa": "kappa", "mode": "risk_mode", "policy": "risk_policy",
             "horizon": "risk_horizon"}
    return dataclasses.replace(config, **{names[k]: v for k, v in spec.items()})


def _set_threads(numba_threads: int) -> None:
    """numba's kernel threads, then torch's single thread (numba's pool start resets it)."""
    import numba

    numba.set_num_threads(min(numba_threads, numba.config.NUMBA_NUM_THREADS))
    set_torch_threads(1)


def run_training(config: TrainingConfig) -> TrainingResult:
    """Train as configured (:func:`train_algorithm`: rl_zoo3's experiment manager on the
    native vector env); append this invocation's timing to ``out/timing.json``.

    Raises
    ------
    ValueError
        For an unregistered env, invalid hyperparameters or shaping settings (the message
        names the setting).  A Ctrl-C ends the run with ``completed=False`` (the model and
        the curve reached so far are saved).
    """
    try:
        gym.spec(config.env_id)
    except gym.error.Error:
        raise ValueError(f"env: {config.env_id!r} is not a registered environment") from None
    env_kwargs = config.env_kwargs()
    try:
        spec = algo_hyperparams(config.algo, config.env_id,
                                config.hyperparams).get("risk_shaping")
    except TypeError as exc:
        raise ValueError(str(exc)) from None
    if spec is not None:
        if config.risk is not None:
            raise ValueError(f"risk: give --risk ({config.risk!r}) or a risk_shaping "
                             f"hyperparameter ({spec!r}), not both")
        config = _shaping_config(config, spec)
    shaping = risk_shaping_options(config, env_kwargs)
    _set_threads(check_int("numba_threads", config.numba_threads, 1))
    out = Path(config.out)
    completed = True
    timer = StepTimer()
    try:
        with timer.measure():
            model = train_algorithm(
                config.algo, config.env_id, config.timesteps, config.seed, out, shaping,
                hyperparams=None if config.hyperparams is None else dict(config.hyperparams),
                env_kwargs=env_kwargs, eval_freq=config.eval_freq,
                checkpoint_freq=config.checkpoint_freq, progress=config.progress)
        steps = int(model.num_timesteps)
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (offshore_gym.cli.app raises it for both)
        from agents.ppo import _latest_checkpoint

        latest = _latest_checkpoint(out / "checkpoints", config.algo)  # the interrupt's
        completed, steps = False, None if latest is None else latest[1]
    except TypeError as exc:
        raise ValueError(str(exc)) from None
    # the timing of this invocation (a resumed run appends a new entry)
    timing_file = out / "timing.json"
    history = json.loads(timing_file.read_text()) if timing_file.exists() else []
    entry = {**timer.to_dict(), "completed": completed, "timesteps": steps}
    risk = (shaping or {}).get("risk")
    if hasattr(risk, "seconds"):  # the shaping risk's own cost (outside the env's step)
        entry.update(risk_seconds=risk.seconds, risk_calls=risk.calls, risk_states=risk.states,
                     risk_share=risk.seconds / timer.total_seconds
                     if timer.total_seconds > 0 else 0.0)
    history.append(entry)
    from offshore_gym.cli.output import atomic_write_text

    atomic_write_text(timing_file, json.dumps(history, indent=1) + "\n")
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*")
                   if p.is_file() and p.name != ".lock")
    return TrainingResult(completed=completed, algo=config.algo, env_id=config.env_id,
                          seed=config.seed, timesteps=steps, out=str(out), files=files,
                          timing=timer.to_dict())


# --- rl-zoo3 as the engine ---------------------------------------------------------------
#: Seed offset of the evaluation env (its episodes differ from the training env's).
EVAL_SEED_OFFSET = 1_000_000
#: Keys of a zoo YAML entry that are not keywords of the algorithm (rl_zoo3.exp_manager).
ZOO_META_KEYS = frozenset({"n_envs", "n_timesteps", "policy", "policy_kwargs", "env_wrapper",
                           "normalize", "frame_stack", "vec_env_wrapper", "callback",
                           "noise_type", "noise_std", "monitor_kwargs", "env_kwargs"})
#: The project's learners, added to rl_zoo3's ALGOS by :func:`register_algorithms`.
PROJECT_ALGOS = {"ppo_lagrangian": "agents.learners.lagrangian:PPOLagrangian",
                 "residual_ppo_lagrangian": "agents.learners.lagrangian:PPOLagrangian"}
#: Learners acting through :class:`agents.learners.residual.ResidualVecEnv` on the task's
#: tuned controller: their YAML keys ``residual_scale`` (s of the correction, > 0) and
#: ``residual_base`` (``"lqr_ff"`` or ``"lqr"``) and ``residual_gains`` (``{R_scale: ..,
#: Qv_scale: ..}`` of the base; default the task's tuned gains in ``lqr.yml``) become the
#: zoo's ``vec_env_wrapper`` :func:`agents.learners.residual.residual_wrapper` (training and
#: evaluation env alike).
RESIDUAL_ALGOS = frozenset({"residual_ppo_lagrangian"})
RESIDUAL_KEYS = ("residual_scale", "residual_base", "residual_gains")


def register_algorithms() -> dict[str, type]:
    """rl_zoo3's ``ALGOS`` mapping with the project's learners added (idempotent): what
    ``--algo`` may name, here and in ``python -m rl_zoo3.train`` after this call."""
    import importlib

    from rl_zoo3.utils import ALGOS

    for name, dotted in PROJECT_ALGOS.items():
        if name not in ALGOS:
            module, attr = dotted.split(":")
            ALGOS[name] = getattr(importlib.import_module(module), attr)
    return ALGOS


def hyperparams_file(algo: str) -> Path:
    """``agents/hyperparams/<algo>.yml``."""
    return Path(__file__).parent / "hyperparams" / f"{algo}.yml"


def _algorithm_keywords(cls: type) -> set[str]:
    """Keyword arguments of an SB3 algorithm class and its bases (the constructor's own
    arguments, env/seed/verbosity/device left out: the experiment sets them)."""
    import inspect

    names: set[str] = set()
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        for p in inspect.signature(init).parameters.values():
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY):
                names.add(p.name)
    return names - {"self", "env", "seed", "verbose", "device", "tensorboard_log",
                    "_init_setup_model", "supported_action_spaces"}


def algo_hyperparams(algo: str, env_id: str, overrides: Mapping[str, Any] | None = None,
                     path: str | Path | None = None) -> dict[str, Any]:
    """The YAML entry of ``env_id`` for ``algo`` updated by ``overrides``, checked.

    PPO goes through :func:`agents.ppo.resolve_hyperparams` (ranges of its keys); any
    other algorithm of rl_zoo3's ALGOS (the project's learners included) is checked
    against its constructor's keywords.

    Raises
    ------
    TypeError
        For an override that is not a key of the algorithm or of the zoo.
    ValueError
        For an unknown algorithm, a missing entry or an unknown key in the file, or a
        ``policy_kwargs`` outside the whitelist of :func:`agents.loading.parse_policy_kwargs`
        (the zoo would ``eval`` it), or a ``risk_shaping`` that is not a mapping of
        :data:`SHAPING_KEYS` with a ``risk``.

    Notes
    -----
    Any entry (and the overrides) may hold ``risk_shaping: {risk: closed_loop, kappa: 10,
    mode: potential, policy: lqr_ff, horizon: 30}``: the shaping of the training env
    (:class:`TrainingConfig`'s settings without ``risk_``; an override replaces the file's
    mapping as a whole).  It is returned as given and popped by the experiment before
    the algorithm sees its keywords.
    """
    from agents.ppo import _check_env_wrapper, _policy_kwargs, resolve_hyperparams

    algos = register_algorithms()
    check_choice("algo", algo, sorted(algos))
    file = hyperparams_file(algo) if path is None else Path(path)
    overrides = dict(overrides or {})
    spec = overrides.pop("risk_shaping", None)
    if algo == "ppo":
        # the shaping key is not a PPO keyword: dropped before resolve_hyperparams' checks
        from agents.ppo import load_hyperparams

        file_spec = load_hyperparams(env_id, file).get("risk_shaping")
        hp = resolve_hyperparams(env_id, overrides or None, file, ignore=("risk_shaping",))
        spec = file_spec if spec is None else spec
        _policy_kwargs(hp.get("policy_kwargs"))  # the whitelist, before anything is built
        return _with_shaping(hp, spec, algo, env_id)
    if not file.is_file():
        raise ValueError(f"algo: no hyperparameter file {file} for {algo!r}")
    import yaml

    table = yaml.safe_load(file.read_text())
    if env_id not in table:
        raise ValueError(f"no hyperparameters for env_id {env_id!r} in {file} "
                         f"(has {sorted(table)})")
    allowed = _algorithm_keywords(algos[algo]) | ZOO_META_KEYS
    if algo in RESIDUAL_ALGOS:
        allowed |= set(RESIDUAL_KEYS)
    hp = dict(table[env_id])
    file_spec = hp.pop("risk_shaping", None)
    spec = file_spec if spec is None else spec
    unknown = set(overrides) - allowed
    if unknown:
        raise TypeError(f"unknown hyperparameters {sorted(unknown)} for {algo}")
    hp.update(overrides)
    unknown = set(hp) - allowed
    if unknown:
        raise ValueError(f"unknown keys {sorted(unknown)} for {algo} / {env_id!r} in {file}")
    _check_env_wrapper(hp.get("env_wrapper"))
    _policy_kwargs(hp.get("policy_kwargs"))
    for key in ("n_envs", "n_timesteps", "batch_size", "buffer_size", "learning_starts"):
        if key in hp:
            hp[key] = check_int(key, hp[key], 1 if key != "learning_starts" else 0)
    if "residual_scale" in hp:
        hp["residual_scale"] = check_real("residual_scale", hp["residual_scale"], 0.0,
                                          low_open=True)
    if "residual_base" in hp:
        check_choice("residual_base", hp["residual_base"], ("lqr", "lqr_ff"))
    if "residual_gains" in hp:
        from agents.learners.residual import check_gains

        hp["residual_gains"] = check_gains("residual_gains", hp["residual_gains"])
    if "budget" in hp:  # before any folder is written (the learner checks it again)
        from agents.learners.lagrangian import check_budget

        check_budget(hp["budget"])
    return _with_shaping(hp, spec, algo, env_id)


def _with_shaping(hp: dict[str, Any], spec: Any, algo: str, env_id: str) -> dict[str, Any]:
    """``hp`` with a checked ``risk_shaping`` mapping (keys only; the values are checked
    when the shaping is built), or as is without one."""
    if spec is None:
        return hp
    _shaping_config(TrainingConfig(algo=algo, env_id=env_id), spec)
    return {**hp, "risk_shaping": dict(spec)}


def _experiment_class() -> type:
    """:class:`OffshoreExperiment`, defined on first use (rl_zoo3 imports optuna, torch)."""
    global _EXPERIMENT
    if _EXPERIMENT is not None:
        return _EXPERIMENT
    from rl_zoo3.exp_manager import ExperimentManager
    from rl_zoo3.utils import ALGOS
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.vec_env import VecFrameStack

    from agents.ppo import ScaledObservation, _policy_kwargs, make_env

    class OffshoreExperiment(ExperimentManager):
        """rl_zoo3's ExperimentManager on the native batched vector env of offshore-gym.

        What the zoo does is kept (reading the YAML and the overrides, schedules, action
        noise, VecNormalize / frame stacking when a YAML asks, the evaluation callback and
        its best model, checkpoints every ``save_freq`` steps, the saved config, args and
        command); five methods differ:

        * ``create_envs``: ``gymnasium.make_vec(env_id, n, vectorization_mode=
          "vector_entry_point")`` behind :class:`~offshore_gym.envs.SB3VecEnvAdapter`
          (one batched numba step for all sub-envs, episode statistics as VecMonitor
          records them) instead of a DummyVecEnv of single envs, risk shaping on the
          training env, the evaluation env seeded apart (seed + EVAL_SEED_OFFSET);
        * ``_preprocess_hyperparams``: ``policy_kwargs`` parsed by the whitelist of
          :func:`agents.loading.parse_policy_kwargs` (the zoo would ``eval`` it), and the
          ``ScaleObservation`` env_wrapper realised as the policy's first layer
          (:class:`agents.ppo.ScaledObservation`, same scales): the saved model takes raw
          observations, as every other controller of the project;
        * ``create_callbacks``: the checkpoints go to ``<out>/checkpoints/<algo>_<n>_steps
          .zip``; the project's progress bar replaces the zoo's rich one;
        * ``_load_pretrained_agent`` (``trained_agent``, the resume): the weights only
          (``set_parameters``, torch tensors), never unpickling the checkpoint;
        * the folders: ``save_path`` is ``out`` itself, the zoo's config/args/command in
          ``out/<env_id>/`` (its ``params_path`` layout).

        A residual learner (:data:`RESIDUAL_ALGOS`) has its ``residual_scale`` /
        ``residual_base`` / ``residual_gains`` turned into the zoo's ``vec_env_wrapper``
        (:func:`agents.learners.residual.residual_wrapper`, innermost), so the training and
        the evaluation env both act as clip(u_base + s r); ``self.residual`` records it.
        """

        def __init__(self, *args: Any, out: Path, risk_shaping: dict[str, Any] | None,
                     resumed_steps: int = 0, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.save_path = str(out)
            self.params_path = str(out / self.env_name)
            self.risk_shaping = risk_shaping
            self.resumed_steps = resumed_steps
            self.gamma = 0.99
            self.residual: dict[str, Any] | None = None

        def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> Any:
            hyperparams = dict(hyperparams)
            spec = hyperparams.pop("risk_shaping", None)  # the file's shaping, not a keyword
            if spec is not None and self.risk_shaping is None:  # (run_training resolved it)
                cfg = _shaping_config(TrainingConfig(algo=self.algo,
                                                     env_id=self.env_name.gym_id), spec)
                self.risk_shaping = risk_shaping_options(cfg, dict(self.env_kwargs))
            self.gamma = float(hyperparams.get("gamma", 0.99))
            policy_kwargs = _policy_kwargs(hyperparams.get("policy_kwargs"))
            if hyperparams.pop("env_wrapper", None):  # ScaleObservation (checked before)
                from offshore_gym.integrations.wrappers import observation_scale

                env = gym.make(self.env_name.gym_id, **self.env_kwargs)
                try:
                    scale = [float(v) for v in observation_scale(env.unwrapped.task)]
                finally:
                    env.close()
                policy_kwargs.setdefault("features_extractor_class", ScaledObservation)
                policy_kwargs.setdefault("features_extractor_kwargs", {"scale": scale})
            hyperparams["policy_kwargs"] = policy_kwargs
            if self.algo in RESIDUAL_ALGOS:
                from agents.learners.residual import base_controller

                scale = float(hyperparams.pop("residual_scale", 1.0))
                kind = hyperparams.pop("residual_base", "lqr_ff")
                gains = hyperparams.pop("residual_gains", None)
                _, info = base_controller(self.env_name.gym_id, kind, gains)
                self.residual = {"scale": scale, "base": info}
                extra = hyperparams.get("vec_env_wrapper") or []
                extra = extra if isinstance(extra, list) else [extra]
                wrap = {"task": self.env_name.gym_id, "scale": scale, "base": kind}
                if gains is not None:
                    wrap["gains"] = dict(gains)
                hyperparams["vec_env_wrapper"] = [
                    {"agents.learners.residual.residual_wrapper": wrap}, *extra]
            return super()._preprocess_hyperparams(hyperparams)

        def setup_experiment(self) -> Any:
            """The zoo's setup; then a shaping risk of the learner's own closed loop
            (``risk_policy="self"``: :class:`agents.learners.closed_loop_risk.PolicyRisk`)
            is attached to the model just created (the same torch module: it follows the
            weights as they train)."""
            result = super().setup_experiment()
            risk = (self.risk_shaping or {}).get("risk")
            if result is not None and hasattr(risk, "attach"):
                risk.attach(result[0])
            return result

        def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> Any:
            kwargs = self.eval_env_kwargs if eval_env else self.env_kwargs
            env = make_env(self.env_name.gym_id, n_envs, kwargs,
                           None if eval_env else self.risk_shaping, self.gamma)
            env.seed(self.seed + (EVAL_SEED_OFFSET if eval_env else 0))
            if self.vec_env_wrapper is not None:
                env = self.vec_env_wrapper(env)
            env = self._maybe_normalize(env, eval_env)
            if self.frame_stack is not None:
                env = VecFrameStack(env, self.frame_stack)
            return env

        def create_callbacks(self) -> None:
            self.show_progress = False
            super().create_callbacks()
            for cb in self.callbacks:
                if isinstance(cb, CheckpointCallback):
                    cb.save_path = str(Path(self.save_path) / "checkpoints")
                    cb.name_prefix = self.algo
                    cb.verbose = 0

        def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: Any) -> Any:
            model = ALGOS[self.algo](env=env, seed=self.seed, verbose=self.verbose,
                                     device=self.device, **hyperparams)
            model.set_parameters(self.trained_agent, exact_match=True, device=self.device)
            model.num_timesteps = self.resumed_steps
            if hasattr(model, "lagrangian_trace"):  # the multiplier goes on from where it was
                _restore_multiplier(model, Path(self.trained_agent))
            model.set_random_seed(self.seed + self.resumed_steps)
            return model

    _EXPERIMENT = OffshoreExperiment
    return OffshoreExperiment


_EXPERIMENT: type | None = None


def _restore_multiplier(model: Any, checkpoint: Path) -> None:
    """A PPO-Lagrangian's ``lagrangian_trace`` and multiplier from a checkpoint's plain JSON
    ``data`` (SB3 stores the list of floats there as JSON; nothing is unpickled)."""
    import zipfile

    with zipfile.ZipFile(checkpoint) as z:
        trace = json.loads(z.read("data")).get("lagrangian_trace")
    if isinstance(trace, list) and trace and all(isinstance(r, dict) for r in trace):
        # every multiplier of the last row (lambda, the extra constraints' lambda_i, nu)
        model.restore_trace([{k: float(v) for k, v in r.items()} for r in trace])


def train_algorithm(
    algo: str = "ppo",
    env_id: str = "OffshoreCrane-v0",
    timesteps: int | None = None,
    seed: int = 0,
    out_dir: str | Path = "runs/ppo",
    risk_shaping: dict[str, Any] | None = None,
    *,
    hyperparams: Mapping[str, Any] | None = None,
    hyperparams_path: str | Path | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    eval_freq: int = 20_000,
    n_eval_episodes: int = 8,
    checkpoint_freq: int = 50_000,
    progress: bool = True,
    verbose: int = 0,
) -> Any:
    """Train ``algo`` through rl_zoo3's experiment manager; write the run to ``out_dir``.

    Parameters
    ----------
    algo : str
        A key of rl_zoo3's ALGOS (``ppo``, ``sac``, ``td3``, ...) or of
        :data:`PROJECT_ALGOS` (``ppo_lagrangian``, ``residual_ppo_lagrangian``); its YAML is
        ``agents/hyperparams/<algo>.yml`` unless ``hyperparams_path``.
    env_id : str
        A registered offshore env id with an entry in that file.
    timesteps : int, optional
        Total environment steps (default: the file's ``n_timesteps``).  A run that resumes
        from ``out_dir/checkpoints`` goes on to this total (none if already past it).
    seed : int
        Seed of the algorithm, torch and the training env (the evaluation env uses
        ``seed + EVAL_SEED_OFFSET``).
    risk_shaping : dict, optional
        Keyword arguments of :class:`agents.shaping.RiskShapingVecEnv` on the training env
        (``gamma`` defaults to the algorithm's); the evaluation env is not shaped.
    hyperparams : mapping, optional
        Overrides of the file's entry (the zoo's ``--hyperparams``).
    env_kwargs : mapping, optional
        Constructor arguments of the training and evaluation envs.
    eval_freq, checkpoint_freq : int
        Periods in total timesteps (the zoo's ``--eval-freq`` / ``--save-freq``).
    n_eval_episodes : int
        Episodes per evaluation (on ``min(n_eval_episodes, 8)`` batched envs).
    progress : bool
        tqdm bar; the zoo's console notes go to stderr (dropped without a bar).
    verbose : int
        SB3 verbosity.

    Returns
    -------
    The trained model (its ``num_timesteps`` is the total reached).

    Files
    -----
    ``model.zip``, ``best_model.zip`` and ``evaluations.npz`` (the zoo's EvalCallback),
    ``checkpoints/<algo>_<n>_steps.zip`` and ``identity.json``, ``<env_id>/config.yml``,
    ``args.yml``, ``command.txt`` (the zoo's record), ``config.yml`` (the resolved
    configuration: env kwargs, risk shaping, policy kwargs, versions, the checkpoint
    resumed from), ``seed.txt``, ``command.txt`` (the command line and the equivalent
    call), ``learning_curve.csv/png``.
    """
    import argparse
    import contextlib
    import io
    import sys
    import warnings

    from stable_baselines3.common.callbacks import CallbackList, EvalCallback

    from agents.ppo import (
        _check_identity,
        _Curve,
        _final_evaluation,
        _identity,
        _latest_checkpoint,
        _Progress,
        _read_curve,
        _write_curve,
        _write_identity,
    )
    from offshore_gym.cli.output import atomic_path

    seed = check_int("seed", seed, 0)
    eval_freq = check_int("eval_freq", eval_freq, 1)
    checkpoint_freq = check_int("checkpoint_freq", checkpoint_freq, 1)
    n_eval_episodes = check_int("n_eval_episodes", n_eval_episodes, 1)
    overrides = dict(hyperparams or {})
    hp = algo_hyperparams(algo, env_id, overrides, hyperparams_path)
    overrides = {k: hp[k] for k in overrides}  # as checked (1e5 -> 100000)
    total = check_int("timesteps", hp["n_timesteps"] if timesteps is None else timesteps, 1)
    file = hyperparams_file(algo) if hyperparams_path is None else Path(hyperparams_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_dir = out / "checkpoints"
    env_kwargs = dict(env_kwargs or {})
    set_torch_threads(1)  # after numba's pool has started: its start resets torch's count

    identity = _identity(env_id, seed, hp, env_kwargs, risk_shaping, algo=algo)
    resumed = _latest_checkpoint(ckpt_dir, algo) if ckpt_dir.is_dir() else None
    if resumed is not None:
        _check_identity(ckpt_dir, identity)
    start = 0 if resumed is None else resumed[1]
    remaining = total - start
    # what the zoo's own train.py would have parsed (saved as <env_id>/args.yml)
    args = argparse.Namespace(
        algo=algo, env=env_id, seed=seed, n_timesteps=total, conf_file=str(file),
        hyperparams=overrides or None, env_kwargs={k: repr(v) for k, v in env_kwargs.items()},
        eval_freq=eval_freq, eval_episodes=n_eval_episodes, save_freq=checkpoint_freq,
        trained_agent="" if resumed is None else str(resumed[0]), log_folder=str(out),
        device="cpu", vec_env="offshore_gym native vector env (SB3VecEnvAdapter)",
        risk_shaping=None if not risk_shaping else {k: repr(v) for k, v in
                                                   risk_shaping.items()})
    exp = _experiment_class()(
        args, algo, env_id, str(out), out=out, risk_shaping=risk_shaping,
        resumed_steps=start, n_timesteps=max(remaining, 1), eval_freq=eval_freq,
        n_eval_episodes=n_eval_episodes, save_freq=checkpoint_freq,
        hyperparams=overrides or None, env_kwargs=env_kwargs,
        trained_agent=args.trained_agent, seed=seed, verbose=verbose,
        n_eval_envs=min(n_eval_episodes, 8), device="cpu", config=str(file))
    notes = sys.stderr if progress else io.StringIO()  # the zoo prints; stdout stays ours
    with contextlib.redirect_stdout(notes):
        model, _ = exp.setup_experiment()
    _write_identity(ckpt_dir, identity)
    eval_cb = next(cb for cb in exp.callbacks if isinstance(cb, EvalCallback))
    _write_run_record(out, _run_config(algo, env_id, seed, total, hp, model, env_kwargs,
                                       exp.risk_shaping, exp, resumed), overrides or None)

    rows = _read_curve(out / "learning_curve.csv") if resumed is not None else []
    rows = [r for r in rows if float(r["timesteps"]) <= start]
    callbacks = [*exp.callbacks, _Curve(rows, eval_cb)]
    if progress:
        callbacks.append(_Progress(total, start, algo.upper()))
    try:
        if remaining > 0:
            with warnings.catch_warnings(), contextlib.redirect_stdout(notes):
                # the eval env is deliberately not shaped (it reports the task's return)
                warnings.filterwarnings("ignore", "Training and eval env are not of the same type")
                model.learn(total_timesteps=remaining, callback=CallbackList(callbacks),
                            reset_num_timesteps=resumed is None)
            _final_evaluation(model, eval_cb.eval_env, rows, n_eval_episodes)
    finally:
        # also on Ctrl-C / SIGTERM: a checkpoint at the steps reached (at the end too, so
        # that a later --resume with more --timesteps continues from there), the model and
        # the curve
        final = ckpt_dir / f"{algo}_{model.num_timesteps}_steps.zip"
        if model.num_timesteps > start and not final.exists():
            with atomic_path(final) as tmp:
                model.save(tmp)
        with atomic_path(out / "model.zip") as tmp:
            model.save(tmp)
        _write_curve(rows, out, f"{algo.upper()} on {env_id}, seed {seed}")
        model.get_env().close()
        eval_cb.eval_env.close()
    return model


def _run_config(algo: str, env_id: str, seed: int, total: int, hp: dict[str, Any],
                model: Any, env_kwargs: dict[str, Any], risk_shaping: dict[str, Any] | None,
                exp: Any, resumed: tuple[Path, int] | None) -> dict[str, Any]:
    """The resolved configuration written to ``config.yml`` (safe YAML; the zoo's own,
    unprocessed record is ``<env_id>/config.yml``)."""
    import numpy as np
    import stable_baselines3
    import torch

    import offshore_gym

    return {
        "algo": algo, "env_id": env_id, "seed": seed, "timesteps": total,
        "hyperparams": dict(hp),
        "resolved_policy_kwargs": repr(model.policy_kwargs),
        "env_kwargs": {k: repr(v) for k, v in env_kwargs.items()},
        "risk_shaping": _shaping_record(risk_shaping, exp.gamma),
        "engine": f"rl_zoo3 {__import__('rl_zoo3').__version__} ExperimentManager "
                  "(OffshoreExperiment: native batched vector env)",
        "eval_freq": exp.eval_freq * exp.n_envs, "n_eval_episodes": exp.n_eval_episodes,
        "checkpoint_freq": exp.save_freq * exp.n_envs if exp.save_freq > 0 else None,
        "resumed_from": None if resumed is None else str(resumed[0]),
        "residual": exp.residual,
        "versions": {"offshore_gym": offshore_gym.__version__,
                     "stable_baselines3": stable_baselines3.__version__,
                     "rl_zoo3": __import__("rl_zoo3").__version__,
                     "torch": str(torch.__version__), "gymnasium": gym.__version__,
                     "numpy": np.__version__},
    }


def _shaping_record(risk_shaping: dict[str, Any] | None, gamma: float) -> dict[str, Any] | None:
    """The shaping of a run as plain data: kappa, mode, gamma, the risk's name and, for the
    closed-loop risk, its ``settings`` (policy, horizon, the baseline's tuning)."""
    if not risk_shaping:
        return None
    rec = {k: (getattr(v, "__qualname__", repr(v)) if callable(v) else v)
           for k, v in risk_shaping.items()}
    rec.setdefault("gamma", gamma)
    settings = getattr(risk_shaping.get("risk"), "settings", None)
    if isinstance(settings, Mapping):
        rec["closed_loop"] = {k: (float(v) if isinstance(v, (int, float)) and
                                  not isinstance(v, bool) else v) for k, v in settings.items()}
    return rec


def _write_run_record(out: Path, config: dict[str, Any],
                      overrides: dict[str, Any] | None) -> None:
    """config.yml, seed.txt and command.txt (the command line and the equivalent call)."""
    import shlex
    import sys

    import yaml

    from offshore_gym.cli.output import atomic_write_text

    atomic_write_text(out / "config.yml", yaml.safe_dump(config, sort_keys=False))
    atomic_write_text(out / "seed.txt", f"{config['seed']}\n")
    call = (f"agents.training.train_algorithm(algo={config['algo']!r}, "
            f"env_id={config['env_id']!r}, timesteps={config['timesteps']}, "
            f"seed={config['seed']}, out_dir={str(out)!r}, "
            f"risk_shaping={config['risk_shaping']!r}, hyperparams={overrides!r}, "
            f"env_kwargs={config['env_kwargs']!r})")
    atomic_write_text(out / "command.txt",
                      shlex.join([sys.executable, *sys.argv]) + "\n" + call + "\n")


class StepTimer:
    """Wall time spent in the env's ``SB3VecEnvAdapter.step_wait`` versus the whole run.

    Used as a context manager, it wraps the adapter class's ``step_wait`` (the native
    vector env's step plus the adapter's autoreset) for the duration of the block and
    restores it afterwards; ``env_seconds`` accumulates the time inside, ``total_seconds``
    is the block's wall time, ``env_share`` their ratio.  ``by_num_envs`` splits the
    env time by the adapters' ``num_envs`` (PPO's training env and the evaluation env
    of :func:`agents.ppo.train` differ in it).
    """

    def __init__(self) -> None:
        self.env_seconds = 0.0
        self.total_seconds = 0.0
        self.n_calls = 0
        self.by_num_envs: dict[int, float] = {}

    @property
    def env_share(self) -> float:
        """env_seconds / total_seconds (0 before the block ran)."""
        return self.env_seconds / self.total_seconds if self.total_seconds > 0 else 0.0

    @contextmanager
    def measure(self) -> Iterator[StepTimer]:
        """Time the block (see the class docstring)."""
        from offshore_gym.integrations.sb3 import SB3VecEnvAdapter

        original = SB3VecEnvAdapter.step_wait
        timer = self

        def timed_step_wait(adapter: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return original(adapter)
            finally:
                dt = time.perf_counter() - t0
                timer.env_seconds += dt
                timer.n_calls += 1
                k = int(adapter.num_envs)
                timer.by_num_envs[k] = timer.by_num_envs.get(k, 0.0) + dt

        SB3VecEnvAdapter.step_wait = timed_step_wait
        t_start = time.perf_counter()
        try:
            yield self
        finally:
            self.total_seconds += time.perf_counter() - t_start
            SB3VecEnvAdapter.step_wait = original

    def to_dict(self) -> dict[str, Any]:
        """wall_seconds, env_step_seconds, env_share, step_wait_calls and the split by
        num_envs."""
        return {"wall_seconds": self.total_seconds, "env_step_seconds": self.env_seconds,
                "env_share": self.env_share, "step_wait_calls": self.n_calls,
                "env_step_seconds_by_num_envs": {str(k): v for k, v in
                                                 sorted(self.by_num_envs.items())}}


# --- shipping a trained policy -------------------------------------------------------------
#: The fixed evaluation of a shipped policy (its JSON's "evaluation"; the regression test
#: tests/agents/test_shipped_policies.py repeats it): 16 paired episodes x 200 control intervals.
REGRESSION_SETTINGS = {"env_id": "OffshoreCrane-v0", "n_episodes": 16, "horizon_steps": 200,
                       "seed": 10_000, "sigma": 0.0005}


def regression_figures(model: Any, settings: dict[str, Any] | None = None) -> dict[str, Any]:
    """Deterministic figures of a policy on the fixed seed set (REGRESSION_SETTINGS).

    ``model``: a PPO zip path or a loaded model.  Returns per-episode returns and maxima,
    and the aggregate figures of :func:`agents.evaluate.evaluate`.
    """
    from agents.evaluate import evaluate

    s = dict(REGRESSION_SETTINGS if settings is None else settings)
    set_torch_threads(1)
    rep = evaluate(str(model) if isinstance(model, (str, Path)) else model, s["env_id"],
                   n_episodes=s["n_episodes"], seed=s["seed"], sigma=s["sigma"],
                   horizon_steps=s["horizon_steps"], batch_size=s["n_episodes"])
    ep = rep.episodes
    return {
        "settings": s,
        "episode_return": ep.ret.tolist(),
        "episode_max_abs_alpha": ep.max_abs_alpha.tolist(),
        "episode_max_abs_x": ep.max_abs_x.tolist(),
        "mean_return": rep.mean_return,
        "rms_alpha": rep.rms_alpha,
        "p99_abs_alpha": rep.p99_abs_alpha,
        "rms_force": rep.rms_force,
        "exceed_alpha": rep.exceed_alpha,
        "exceed_x": rep.exceed_x,
        "p_terminated": rep.terminated["estimate"],
    }


def _risk_table_record(config: dict[str, Any], command: str) -> dict[str, Any] | None:
    """File and SHA-256 of the risk table a shaped run used (None if unshaped): the
    ``--risk-table`` of its command, else the default of :mod:`analysis.risk`."""
    import hashlib
    import shlex

    shaping = config.get("risk_shaping")
    if not shaping or not str(shaping.get("risk", "")).startswith("RiskTable"):
        return None
    from analysis.risk import TABLE_PATH

    argv = shlex.split(command)
    path = Path(argv[argv.index("--risk-table") + 1]) if "--risk-table" in argv else TABLE_PATH
    return {"file": str(path), "repr": shaping["risk"],
            "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}


def ship(run_dir: str | Path, dest: str | Path, description: str) -> dict[str, Any]:
    """Copy ``run_dir/model.zip`` to ``dest`` and write ``dest`` with suffix .json beside it.

    The JSON holds the reproducing command (``run_dir/command.txt``), the seed, the
    resolved configuration (``config.yml``), the training timing (``timing.json``: wall
    time, env share), the zip's size and SHA-256, and :func:`regression_figures`.
    """
    import hashlib
    import shutil

    import yaml

    run_dir, dest = Path(run_dir), Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(run_dir / "model.zip", dest)
    data = dest.read_bytes()
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    timing = json.loads((run_dir / "timing.json").read_text()) \
        if (run_dir / "timing.json").exists() else []
    meta = {
        "name": dest.stem,
        "description": description,
        "file": dest.name,
        "command": (run_dir / "command.txt").read_text().splitlines()[0],
        "train_call": (run_dir / "command.txt").read_text().splitlines()[1:],
        "seed": config["seed"],
        "config": config,
        "training": {
            "timesteps": config["timesteps"],
            "wall_seconds": sum(t["wall_seconds"] for t in timing) if timing else None,
            "env_step_seconds": sum(t["env_step_seconds"] for t in timing) if timing else None,
            "env_share": (sum(t["env_step_seconds"] for t in timing)
                          / sum(t["wall_seconds"] for t in timing)) if timing else None,
            "invocations": timing,
        },
        "risk_table": _risk_table_record(
            config, (run_dir / "command.txt").read_text().splitlines()[0]),
        "zip_bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
        "evaluation": regression_figures(dest),
    }
    from offshore_gym.cli.app import to_json

    dest.with_suffix(".json").write_text(to_json(meta) + "\n")
    return meta


# --- models trained by rl-zoo3 ---------------------------------------------------------------
class ScaledInputPolicy:
    """A policy trained on ``ScaleObservation``-wrapped observations, seen from the raw env:
    ``predict(obs)`` divides by the env's reference scales first (what the zoo's env_wrapper
    did during training), so :func:`agents.evaluate.evaluate` and the benchmark can run it.

    Parameters
    ----------
    policy : object with ``predict(obs, deterministic=...)``
    scale : array (obs_dim,)
        :func:`offshore_gym.integrations.wrappers.observation_scale` of the env.
    """

    def __init__(self, policy: Any, scale: Any) -> None:
        import numpy as np

        self.policy = policy
        self.scale = np.asarray(scale, dtype=np.float32)

    def predict(self, obs: Any, deterministic: bool = True) -> Any:
        import numpy as np

        return self.policy.predict(np.asarray(obs, dtype=np.float32) / self.scale,
                                   deterministic=deterministic)


def zoo_policy(path: str | Path, env_id: str = "OffshoreCrane-v0") -> ScaledInputPolicy:
    """The PPO policy of an rl-zoo3 run (``logs/ppo/<env>_<n>/<env>.zip``) trained with the
    ``ScaleObservation`` env_wrapper of ``agents/hyperparams/ppo.yml``, loaded without
    unpickling (:func:`agents.loading.load_policy`) and fed raw observations."""
    from agents.loading import load_policy
    from offshore_gym.integrations.wrappers import observation_scale

    env = gym.make(env_id)
    try:
        scale = observation_scale(env.unwrapped.task)
    finally:
        env.close()
    return ScaledInputPolicy(load_policy(path), scale)
