"""rl-baselines3-zoo trains the offshore envs from the project's YAML files unchanged
(PPO, SAC, TD3 on tiny budgets), names the observation scaling as an env_wrapper, and
``rl_zoo3.enjoy`` loads what it trained."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
HYPERPARAMS = ROOT / "agents" / "hyperparams"
TINY = {  # a few hundred steps: the smoke budget of the zoo's own tests
    "ppo": ["n_envs:2", "n_steps:128", "batch_size:64", "n_epochs:1"],
    "sac": ["learning_starts:64", "batch_size:32"],
    "td3": ["learning_starts:64", "batch_size:32"],
}


def _zoo(module: str, *args: str, cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_yaml_files_name_the_scaling_wrapper(algo):
    table = yaml.safe_load((HYPERPARAMS / f"{algo}.yml").read_text())
    for env_id in ("OffshoreCrane-v0", "OffshoreBarge-v0"):
        assert table[env_id]["env_wrapper"] == [
            "offshore_gym.integrations.wrappers.ScaleObservation"]


def test_scale_observation_divides_by_the_reference_scales():
    import gymnasium as gym

    import offshore_gym  # noqa: F401
    from offshore_gym.integrations.wrappers import ScaleObservation

    raw, scaled = gym.make("OffshoreCrane-v0"), ScaleObservation(gym.make("OffshoreCrane-v0"))
    o_raw, _ = raw.reset(seed=4)
    o_scaled, _ = scaled.reset(seed=4)
    task = raw.unwrapped.task
    expected = np.concatenate([np.asarray(task.reference_scale)[task.obs_index], [1, 1]])
    np.testing.assert_allclose(o_scaled * expected, o_raw, rtol=1e-6)
    # the shipped policies' first layer divides by the same numbers
    from agents.ppo import observation_scale

    np.testing.assert_allclose(observation_scale(task), expected, rtol=1e-6)
    a = raw.action_space.sample()
    np.testing.assert_allclose(scaled.step(a)[0] * expected, raw.step(a)[0], rtol=1e-6)


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_zoo_trains_from_the_project_yaml(algo, tmp_path):
    n = "256"
    run = _zoo("rl_zoo3.train", "--algo", algo, "--env", "OffshoreCrane-v0",
               "--gym-packages", "offshore_gym", "--conf-file", str(HYPERPARAMS / f"{algo}.yml"),
               "-n", n, "--seed", "0", "--eval-freq", "-1", "-f", str(tmp_path / "logs"),
               "--verbose", "0", "--hyperparams", *TINY[algo], cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    exp = tmp_path / "logs" / algo / "OffshoreCrane-v0_1"
    model_zip = exp / "OffshoreCrane-v0.zip"
    assert model_zip.exists(), sorted(p.name for p in exp.iterdir())
    with zipfile.ZipFile(model_zip) as zf:
        assert "policy.pth" in zf.namelist()
    saved = yaml.unsafe_load((exp / "OffshoreCrane-v0" / "config.yml").read_text())
    assert dict(saved)["env_wrapper"] == ["offshore_gym.integrations.wrappers.ScaleObservation"]
    monitors = sorted(exp.glob("*.monitor.csv"))  # the zoo's Monitor CSVs (training envs)
    assert monitors
    for path in monitors:
        rows = path.read_text().splitlines()[2:]  # "#{json}" line, then the header r,l,t
        assert all(0 < int(r.split(",")[1]) <= 800 for r in rows)

    if algo == "ppo":  # rl_zoo3.enjoy loads the model and runs it on the wrapped env
        enjoy = _zoo("rl_zoo3.enjoy", "--algo", algo, "--env", "OffshoreCrane-v0",
                     "--gym-packages", "offshore_gym", "-f", str(tmp_path / "logs"),
                     "--exp-id", "1", "-n", "50", "--no-render", "--deterministic",
                     cwd=tmp_path)
        assert enjoy.returncode == 0, enjoy.stderr[-3000:]
        assert "Loading" in enjoy.stdout

        # the project's evaluation runs the zoo model on raw observations (scaled first)
        import gymnasium as gym

        from agents.evaluate import evaluate
        from agents.loading import load_policy
        from agents.training import zoo_policy

        policy = zoo_policy(model_zip)
        raw = gym.make("OffshoreCrane-v0")
        obs, _ = raw.reset(seed=2)
        expected = load_policy(model_zip).predict(obs / policy.scale, deterministic=True)[0]
        np.testing.assert_array_equal(policy.predict(obs)[0], expected)
        rep = evaluate(policy, "OffshoreCrane-v0", n_episodes=2, seed=0, horizon_steps=20,
                       batch_size=2)
        assert np.isfinite(rep.mean_return)


# --- offshore-gym train: rl_zoo3's ExperimentManager on the native vector env -------------
TINY_FRONT = {  # hyperparameter overrides of agents.training.train_algorithm per algorithm
    "sac": {"learning_starts": 64, "batch_size": 32, "policy_kwargs": "dict(net_arch=[8])"},
    "td3": {"learning_starts": 64, "batch_size": 32, "policy_kwargs": "dict(net_arch=[8])"},
    "ppo_lagrangian": {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1,
                       "policy_kwargs": "dict(net_arch=[8])"},
}
FRONT_ENV = {"sac": "OffshoreCrane-v0", "td3": "OffshoreCrane-v0",
             "ppo_lagrangian": "OffshoreCraneLimitedTagline-v1"}


def _adapter_under(venv):
    from offshore_gym.envs import SB3VecEnvAdapter

    while not isinstance(venv, SB3VecEnvAdapter):
        venv = venv.venv
    return venv


@pytest.mark.parametrize("algo", ["sac", "td3", "ppo_lagrangian"])
def test_offshore_train_runs_the_zoo_experiment_on_the_batched_env(algo, tmp_path):
    """`offshore-gym train --algo A` is rl_zoo3's ExperimentManager (the zoo's record is
    written, the class comes from the zoo's ALGOS, the project's learner registered in it)
    training on the native batched vector env with the scales as the first layer."""
    from rl_zoo3.exp_manager import ExperimentManager
    from rl_zoo3.utils import ALGOS

    from agents.ppo import ScaledObservation
    from agents.training import _experiment_class, train_algorithm

    env_id = FRONT_ENV[algo]
    model = train_algorithm(algo, env_id, 128, 0, tmp_path, hyperparams=TINY_FRONT[algo],
                            env_kwargs={"max_episode_steps": 32}, eval_freq=10_000,
                            n_eval_episodes=1, checkpoint_freq=10_000, progress=False)
    assert issubclass(_experiment_class(), ExperimentManager)
    assert type(model) is ALGOS[algo] and model.num_timesteps == 128
    if algo == "ppo_lagrangian":
        from agents.learners import PPOLagrangian

        assert ALGOS["ppo_lagrangian"] is PPOLagrangian
    assert _adapter_under(model.get_env()).num_envs == TINY_FRONT[algo].get("n_envs", 1)
    policy = getattr(model.policy, "actor", model.policy)  # SAC / TD3: the actor's own
    assert isinstance(policy.features_extractor, ScaledObservation)
    zoo = yaml.unsafe_load((tmp_path / env_id / "config.yml").read_text())
    assert dict(zoo)["policy_kwargs"] == TINY_FRONT[algo]["policy_kwargs"]  # as written
    args = yaml.unsafe_load((tmp_path / env_id / "args.yml").read_text())
    assert dict(args)["algo"] == algo and dict(args)["seed"] == 0
    for name in ("model.zip", "config.yml", "command.txt", "learning_curve.csv",
                 f"checkpoints/{algo}_128_steps.zip", f"{env_id}/command.txt"):
        assert (tmp_path / name).is_file(), name


def test_zoo_schedule_and_no_eval_of_policy_kwargs(tmp_path):
    """The zoo turns "lin_<x>" into its linear schedule; a policy_kwargs string is parsed
    by the whitelist (never handed to the zoo's eval): code in it is refused up front."""
    from agents.loading import PolicyLoadError
    from agents.training import algo_hyperparams, train_algorithm

    tiny = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1,
            "policy_kwargs": "dict(net_arch=[8])", "learning_rate": "lin_1e-3"}
    model = train_algorithm("ppo", "OffshoreCrane-v0", 128, 0, tmp_path, hyperparams=tiny,
                            eval_freq=10_000, n_eval_episodes=1, progress=False)
    assert model.lr_schedule(1.0) == pytest.approx(1e-3)
    assert model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    target = tmp_path / "pwned"
    evil = {"policy_kwargs": f"dict(a=__import__('os').system('touch {target}'))"}
    for algo in ("ppo", "sac"):
        with pytest.raises(PolicyLoadError):
            algo_hyperparams(algo, "OffshoreCrane-v0", evil)
    with pytest.raises(TypeError, match="unknown hyperparameters.*n_stepz"):
        algo_hyperparams("sac", "OffshoreCrane-v0", {"n_stepz": 3})
    assert not target.exists()


# --- the learners of issue 12 through `offshore-gym train` (one trainer) -------------------
LEARNER_TASK = "OffshoreCraneLimitedTagline-v1"
LEARNER_TINY = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "cost_start": 0}
LEARNER_EXTRA = {  # the residual starts at the baseline; cvar: CVaR_0.5 of max|alpha| <= 0.12
    "residual_ppo_lagrangian": {"policy_kwargs": "dict(net_arch=[8], log_std_init=-3.0)"},
    "ppo_lagrangian": {"policy_kwargs": "dict(net_arch=[8])", "constraint": "cvar",
                       "budget": 0.12, "cvar_level": 0.5},
}


def _probe_obs():
    return (np.random.default_rng(2).normal(size=(32, 6))
            * [1, 0.3, 0.05, 0.03, 1, 1]).astype(np.float32)


@pytest.mark.parametrize("algo", ["residual_ppo_lagrangian", "ppo_lagrangian"])
def test_learners_train_through_the_offshore_gym_command(algo, tmp_path, capsys):
    """`offshore-gym train --algo <learner> --task LimitedTagline` runs the zoo front (run
    folder sealed by its manifest, curve, config) and is the same trainer as
    `python -m agents.learners` / train_learner: one seed, identical weights."""
    import json

    import torch

    from agents.learners import PPOLagrangian, ResidualPolicy, base_controller, load_policy
    from agents.learners.train import train_learner
    from agents.loading import load_policy as load_weights
    from offshore_gym.cli import app

    hp = {**LEARNER_TINY, **LEARNER_EXTRA[algo]}
    run = tmp_path / "cli"
    code = app.main(["train", "--algo", algo, "--task", "LimitedTagline", "--timesteps", "128",
                     "--seed", "1", "--out", str(run), "--hyperparams", json.dumps(hp),
                     "--eval-freq", "128", "--checkpoint-freq", "128", "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["completed"] and result["env_id"] == LEARNER_TASK
    assert result["timesteps"] == 128
    assert json.loads((run / "manifest.json").read_text())["completed"] is True
    config = yaml.safe_load((run / "config.yml").read_text())
    assert config["algo"] == algo and config["hyperparams"]["budget"] == hp.get("budget", 0.1)
    kinds = [r.split(",")[1] for r in (run / "learning_curve.csv").read_text().splitlines()[1:]]
    assert "train" in kinds and "eval" in kinds

    pol = load_policy(run / "model.zip", LEARNER_TASK)  # from the run's config.yml
    obs = _probe_obs()
    if algo == "residual_ppo_lagrangian":
        assert config["residual"]["base"]["kind"] == "lqr_ff"
        assert config["residual"]["scale"] == 1.0
        assert isinstance(pol, ResidualPolicy)
        gains = config["residual"]["base"]  # the YAML pins R x 3, Qv x 0.1 on this task
        assert (gains["R_scale"], gains["Qv_scale"]) == (3.0, 0.1)
        base, _ = base_controller(LEARNER_TASK, "lqr_ff",
                                  {k: gains[k] for k in ("R_scale", "Qv_scale")})
        # the orthogonal init's action gain 0.01: one tiny update leaves a small correction
        assert 0 < np.max(np.abs(pol(obs) - base(obs))) < 0.1
    else:
        assert isinstance(pol, PPOLagrangian) and pol.constraint == "cvar"
        assert pol.cvar_level == 0.5 and config["residual"] is None

    lib = train_learner(algo, LEARNER_TASK, seed=1, timesteps=128, out_dir=tmp_path / "lib",
                        overrides=hp, progress=False, eval_freq=10_000)
    a = load_weights(run / "model.zip").state_dict()
    b = lib.policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    record = json.loads((tmp_path / "lib" / "model.json").read_text())
    assert record["algo"] == algo and record["timesteps"] == 128
    assert [r["lambda"] for r in record["lagrangian_trace"]] == \
        [r["lambda"] for r in lib.lagrangian_trace]


@pytest.mark.parametrize("algo", ["residual_ppo_lagrangian", "ppo_lagrangian"])
def test_learner_resume_extends_the_run_and_keeps_the_multiplier(algo, tmp_path):
    """A resumed learner goes on to the larger total from its last checkpoint, on the same
    residual env, with the multiplier where the checkpoint left it:
    lambda <- max(0, lambda + eta (J_c - d)) continues from the first run's last lambda."""
    from agents.learners.residual import ResidualVecEnv
    from agents.training import train_algorithm

    hp = {**LEARNER_TINY, **LEARNER_EXTRA[algo], "lagrangian_lr": 10.0}
    if algo == "residual_ppo_lagrangian":
        hp["budget"] = 0.05
    kw = {"hyperparams": hp, "env_kwargs": {"max_episode_steps": 32}, "eval_freq": 10_000,
          "n_eval_episodes": 1, "checkpoint_freq": 10_000, "progress": False}
    first = train_algorithm(algo, LEARNER_TASK, 256, 0, tmp_path, **kw)
    trace1 = [dict(r) for r in first.lagrangian_trace]
    second = train_algorithm(algo, LEARNER_TASK, 384, 0, tmp_path, **kw)
    assert second.num_timesteps == 384
    config = yaml.safe_load((tmp_path / "config.yml").read_text())
    assert config["resumed_from"].endswith(f"{algo}_256_steps.zip")
    trace2 = second.lagrangian_trace
    assert len(trace1) == 2 and len(trace2) == 3
    np.testing.assert_array_equal([r["lambda"] for r in trace2[:2]],
                                  [r["lambda"] for r in trace1])
    row = trace2[2]
    assert not np.isnan(row["cost"])  # 32-step episodes end in every rollout
    assert row["lambda"] == pytest.approx(
        max(0.0, trace1[-1]["lambda"] + 10.0 * (row["cost"] - hp["budget"])))
    venv = second.get_env()
    while not isinstance(venv, ResidualVecEnv) and hasattr(venv, "venv"):
        venv = venv.venv
    assert isinstance(venv, ResidualVecEnv) == (algo == "residual_ppo_lagrangian")
