"""Training that loses nothing and resumes only itself: identity of checkpoints, corrupt
checkpoints skipped, SIGTERM keeps a resumable run, one process per --out, bad
hyperparameters as usage errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import yaml

from agents.ppo import train

TINY = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1,
        "policy_kwargs": "dict(net_arch=[8])"}
COMMON = dict(hyperparams=TINY, env_kwargs={"max_episode_steps": 32}, eval_freq=10_000,
              n_eval_episodes=1, checkpoint_freq=128, progress=False)


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("first")
    train("OffshoreCrane-v0", 256, 5, out, **COMMON)
    return out


def test_resume_with_another_configuration_names_the_differences(first_run, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(first_run, out)
    with pytest.raises(ValueError, match=r"another configuration.*seed: 5 -> 6"):
        train("OffshoreCrane-v0", 512, 6, out, **COMMON)
    other = {**COMMON, "hyperparams": {**TINY, "learning_rate": 1e-3}}
    with pytest.raises(ValueError, match=r"hyperparams.learning_rate"):
        train("OffshoreCrane-v0", 512, 5, out, **other)
    with pytest.raises(ValueError, match=r"env_kwargs.sigma"):
        train("OffshoreCrane-v0", 512, 5, out, **{**COMMON, "env_kwargs": {
            "max_episode_steps": 32, "sigma": 0.01}})


def test_corrupt_newest_checkpoint_is_skipped_with_a_warning(first_run, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(first_run, out)
    ckpt = out / "checkpoints"
    assert (ckpt / "ppo_256_steps.zip").exists()
    (ckpt / "ppo_384_steps.zip").write_bytes(b"")  # what a kill -9 mid-write leaves
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = train("OffshoreCrane-v0", 384, 5, out, **COMMON)
    assert any("ppo_384_steps.zip is unusable" in str(w.message) for w in caught)
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["resumed_from"].endswith("ppo_256_steps.zip")
    assert model.num_timesteps == 384


def test_bad_hyperparameters_are_usage_errors(tmp_path, capsys):
    from offshore_gym.cli.app import main

    for text, key in (('{"n_steps": 0}', "n_steps"), ('{"gamma": 1.5}', "gamma"),
                      ('{"n_stepz": 8}', "n_stepz"), ('[1, 2]', "JSON object")):
        rc = main(["train", "--out", str(tmp_path / "r"), "--seed", "0", "-q",
                   "--hyperparams", text])
        assert rc == 2, text
        assert key in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # refused before anything was written


def test_timesteps_in_scientific_notation():
    from offshore_gym.cli.app import build_parser

    args = build_parser().parse_args(["train", "--timesteps", "2e5", "--eval-freq", "1e4"])
    assert args.timesteps == 200_000 and args.eval_freq == 10_000


def _train_cmd(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "offshore_gym.cli", "train", "--out", str(out), "--seed", "1",
            "--timesteps", "100000", "--checkpoint-freq", "1e5", "--eval-freq", "1e5",
            "--hyperparams", json.dumps(TINY), "-q", *extra]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_sigterm_keeps_model_curve_timing_and_a_resumable_checkpoint(tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(_train_cmd(out), env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    # wait until training runs (the first automatic checkpoint folder exists)
    deadline = time.monotonic() + 400
    while not (out / "checkpoints" / "identity.json").exists():
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        assert time.monotonic() < deadline
        time.sleep(0.5)
    time.sleep(3.0)
    # a second process on the same --out is refused while the first holds it
    second = subprocess.run(_train_cmd(out, "--resume"), env=env, capture_output=True,
                            text=True, timeout=300)
    try:
        assert second.returncode == 2 and "in use" in second.stderr, second.stderr[-1500:]
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)
    assert proc.returncode == 143, err[-2000:]
    for name in ("model.zip", "learning_curve.csv", "learning_curve.png", "timing.json"):
        assert (out / name).is_file(), name
    timing = json.loads((out / "timing.json").read_text())
    assert timing[-1]["completed"] is False and timing[-1]["timesteps"] > 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["completed"] is False
    ckpts = sorted((out / "checkpoints").glob("ppo_*_steps.zip"))
    assert ckpts, "no checkpoint to resume from"
    from agents.ppo import _latest_checkpoint

    path, steps = _latest_checkpoint(out / "checkpoints")
    assert steps == timing[-1]["timesteps"]


class _Payload:
    """Unpickling this runs ``touch target`` (issue 10 item 1, the resume path)."""

    def __init__(self, target: Path) -> None:
        self.target = target

    def __reduce__(self):
        return os.system, (f"touch {self.target}",)


def test_resume_restores_weights_without_unpickling_the_checkpoint(first_run, tmp_path):
    """Automatic resume reads only the tensors of a checkpoint: a code-running pickle in
    its ``data`` is never loaded, one in place of its weights is refused."""
    import base64
    import pickle
    import shutil
    import zipfile

    target = tmp_path / "pwned"
    blob = pickle.dumps(_Payload(target))
    for where in ("data", "policy.pth"):
        out = tmp_path / where
        shutil.copytree(first_run, out)
        good, evil = out / "checkpoints" / "ppo_256_steps.zip", out / "checkpoints" / "x.zip"
        with zipfile.ZipFile(good) as src, zipfile.ZipFile(evil, "w") as dst:
            for name in src.namelist():
                content = src.read(name)
                if name == "data" == where:
                    data = json.loads(content)
                    for value in data.values():
                        if isinstance(value, dict) and ":serialized:" in value:
                            value[":serialized:"] = base64.b64encode(blob).decode()
                    content = json.dumps(data).encode()
                elif name == "policy.pth" == where:
                    content = blob
                dst.writestr(name, content)
        evil.replace(good)
        if where == "data":
            model = train("OffshoreCrane-v0", 384, 5, out, **COMMON)
            assert model.num_timesteps == 384
        else:
            with pytest.raises(Exception):  # noqa: B017 (torch's refusal of the pickle)
                train("OffshoreCrane-v0", 384, 5, out, **COMMON)
        assert not target.exists()


def _small_train_cmd(out: Path, *extra: str) -> list[str]:
    # 16384 steps with a checkpoint every 1024: a kill lands between, or inside, checkpoints
    return [sys.executable, "-m", "offshore_gym.cli", "train", "--out", str(out), "--seed", "1",
            "--timesteps", "16384", "--checkpoint-freq", "1024", "--eval-freq", "1e5",
            "--hyperparams", json.dumps(TINY), "-q", *extra]


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("delay", [0.0, 2.5])
def test_kill_9_during_training_leaves_a_folder_that_resumes_to_completion(tmp_path, delay):
    """kill -9 (no handler can run) once training has started: the folder is marked
    incomplete, and `train --resume` finishes the run from the newest valid checkpoint."""
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(_small_train_cmd(out), env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 600
    while not (out / "checkpoints" / "identity.json").exists():
        if proc.poll() is not None:  # finished before the kill: nothing to test at this delay
            break
        assert time.monotonic() < deadline
        time.sleep(0.1)
    time.sleep(delay)
    killed = proc.poll() is None
    assert killed or delay > 0, "training ended before the kill"
    if killed:
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=60)
        assert proc.returncode == -signal.SIGKILL
        manifest = json.loads((out / "manifest.json").read_text())
        if manifest["completed"]:
            # the kill landed after the last write (the process was exiting): the folder is
            # whole, nothing to resume
            from offshore_gym.cli.output import verify

            check = verify(out)
            assert check["completed"] and not check["bad"], check
            return
    resumed = subprocess.run(_small_train_cmd(out, "--resume"), env=env, capture_output=True,
                             text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["completed"] is True
    assert (out / "model.zip").is_file() and (out / "timing.json").is_file()
    timing = json.loads((out / "timing.json").read_text())
    assert timing[-1]["completed"] is True and timing[-1]["timesteps"] >= 16384


def test_resume_to_more_timesteps_extends_the_run(tmp_path, capsys):
    """--timesteps is the total to reach, not part of a training run's identity: --resume
    with a larger value continues from the run's last checkpoint (written at its end) to
    the new total; another seed or other hyperparameters are still refused."""
    import csv

    from offshore_gym.cli.app import main

    out = tmp_path / "run"
    base = ["train", "--out", str(out), "--seed", "4", "--checkpoint-freq", "1e5",
            "--eval-freq", "1e5", "--hyperparams", json.dumps(TINY), "--json", "-q"]
    assert main([*base, "--timesteps", "256"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["timesteps"] == 256 and "checkpoints/ppo_256_steps.zip" in first["files"]

    assert main([*base, "--timesteps", "512", "--resume"]) == 0
    second = json.loads(capsys.readouterr().out)
    assert second["completed"] and second["timesteps"] == 512
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["resumed_from"].endswith("ppo_256_steps.zip") and cfg["timesteps"] == 512
    rows = list(csv.DictReader(open(out / "learning_curve.csv")))
    # 2 envs x 64 steps per rollout: the first run's two rollouts, then the resumed two
    assert [int(r["timesteps"]) for r in rows if r["kind"] == "train"] == [128, 256, 384, 512]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["completed"] is True and manifest["identity"]["config"]["timesteps"] == 512
    timing = json.loads((out / "timing.json").read_text())
    assert [t["timesteps"] for t in timing] == [256, 512]

    assert main([*base, "--timesteps", "1024", "--resume", "--seed", "5"]) == 2
    assert "seed: 4 -> 5" in capsys.readouterr().err
    other = [a if a != json.dumps(TINY) else json.dumps({**TINY, "n_epochs": 2}) for a in base]
    assert main([*other, "--timesteps", "1024", "--resume"]) == 2
    assert "hyperparams" in capsys.readouterr().err
