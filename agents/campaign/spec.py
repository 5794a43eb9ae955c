"""The campaign file: a YAML description of a risk map over sea states.

A campaign evaluates controllers on a grid of operating conditions (the *cells*: every
combination of the axis values) by Monte Carlo, each cell cut into chunks of a fixed
number of paired episodes (:mod:`agents.campaign.chunks`).  Example
(``examples/campaign_small.yaml``)::

    name: small-map
    env_id: OffshoreCrane-v0
    task: Irregular               # optional: a benchmark task's env, horizon, window, event
    env: {}                       # further EnvConfig fields (x_crit, max_thrust, ...)
    forcing: {gamma: 3.3}         # WaveForcing fields shared by every cell
    axes:                         # the grid; order = the map's (y, x) and then facets
      hs: [0.3, 0.6, 1.0]
      tp: [6.0, 8.0, 10.0]
    controllers: [zero, lqr]
    episodes: 64                  # per cell and controller
    chunk_size: 16
    horizon_steps: 240
    event: {quantity: alpha, threshold: 0.05}
    budget: 0.05                  # the admissible P of the event
    compare: [lqr, zero]          # the difference map
    seed: 2026
    method: mc                    # or subset / ams (rare events, below)

With ``method: subset`` or ``ams`` a cell's probability is a rare-event estimate
(:func:`agents.rare_eval.rare_exceedance`, the env's start and sea, the controller in the
loop): one chunk per (cell, controller) with its own seed, ``episodes`` is the sample
size (samples per level, or AMS particles in all) and ``chunk_size`` is ignored; an
optional ``rare: {p0: 0.1, max_levels: 7, k: null, split_start: null}`` sets the rest
(``split_start``, default on for subset simulation of alpha from t = 0: the start's exact
share 2 Phi(-c / init_std) plus the simulated rest, ``agents.rare_eval``).  The event must be
a threshold on alpha or x; the report has no paired difference map for them.

Axes (:data:`AXES`): ``hs`` and ``tp`` (the JONSWAP sea; either one makes the noise
``"jonswap"``), ``sigma`` (white-noise level), ``wave_period`` (the regular wave's T_w =
2 pi / Omega, s), ``gamma`` (JONSWAP peak factor), ``max_thrust`` and ``max_tagline``
(actuator limits, N) and ``plant`` (names of the variants under ``plants:``, each a dict
of :class:`~offshore_gym.params.CraneParams` fields changed from the operating point).

The *fingerprint* is the SHA-256 of everything that changes a result (not the store
path); a store records it and refuses a campaign with another one
(:mod:`agents.campaign.store`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from offshore_gym.envs.config import CONFIG_FIELDS
from offshore_gym.forcing import WaveForcing
from offshore_gym.validators import check_choice, check_int, check_real

__all__ = ["AXES", "METHODS", "QUANTITIES", "CampaignSpec", "Cell", "load_campaign",
           "campaign_from_dict"]

#: Axis name -> where its value goes: a WaveForcing field, an EnvConfig field, or a plant.
AXES: dict[str, str] = {"hs": "forcing", "tp": "forcing", "sigma": "forcing",
                        "wave_period": "forcing", "gamma": "forcing",
                        "max_thrust": "config", "max_tagline": "config", "plant": "plant"}
#: Estimators of a cell's probability: plain Monte Carlo over chunks of episodes, or a
#: rare-event method (agents.rare_eval.rare_exceedance: subset simulation, AMS), one chunk
#: per (cell, controller).
METHODS: tuple[str, ...] = ("mc", "subset", "ams")
#: The ``rare:`` section of a rare-event campaign and its defaults (agents.rare_eval).
RARE_DEFAULTS: dict[str, Any] = {"p0": 0.1, "max_levels": 7, "k": None, "split_start": None}
#: The quantities an event can threshold: max |alpha| (rad), max |X - X_eq| (m), or the
#: jump to a dangerous attractor (no threshold; agents.evaluate's definition).
QUANTITIES: tuple[str, ...] = ("alpha", "x", "jump")

_KEYS = {"name", "task", "env_id", "env", "forcing", "axes", "plants", "controllers", "episodes",
         "chunk_size", "horizon_steps", "transient_steps", "event", "budget", "compare",
         "seed", "method", "confidence", "store", "numba_threads", "rare"}
_FORCING_FIELDS = {f.name for f in dataclasses.fields(WaveForcing)}


def _known_controllers() -> tuple[str, ...]:
    from agents.benchmark import BUILTIN, SHIPPED

    return tuple(BUILTIN) + tuple(SHIPPED)


@dataclass(frozen=True)
class Cell:
    """One grid point: its index (row-major over the axes) and the axis values."""

    index: int
    values: tuple[tuple[str, Any], ...]

    def label(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.values)


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign (see the module docstring for the fields)."""

    name: str
    task: str | None
    env_id: str
    env: tuple[tuple[str, Any], ...]
    forcing: tuple[tuple[str, Any], ...]
    axes: tuple[tuple[str, tuple[Any, ...]], ...]
    plants: tuple[tuple[str, tuple[tuple[str, float], ...]], ...]
    controllers: tuple[str, ...]
    episodes: int
    chunk_size: int
    horizon_steps: int
    transient_steps: int
    event: tuple[str, float]
    budget: float
    compare: tuple[str, str] | None
    seed: int
    method: str
    confidence: float
    numba_threads: int
    source: str = ""
    store: str = ""
    rare: tuple[tuple[str, Any], ...] = ()

    # --- the grid ------------------------------------------------------------------------
    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(values) for _, values in self.axes)

    @property
    def is_rare(self) -> bool:
        """A rare-event method: one chunk per (cell, controller)."""
        return self.method != "mc"

    @property
    def n_chunks(self) -> int:
        """Chunks per (cell, controller): the last one may be shorter (rare methods: 1)."""
        if self.is_rare:
            return 1
        return -(-self.episodes // self.chunk_size)

    def chunk_episodes(self, chunk: int) -> int:
        """Episodes in chunk ``chunk`` (all chunk_size but possibly the last; rare
        methods: the sample size)."""
        if self.is_rare:
            return self.episodes
        return min(self.chunk_size, self.episodes - chunk * self.chunk_size)

    def cells(self) -> list[Cell]:
        """Every combination of axis values, row-major (the last axis fastest)."""
        names = self.axis_names
        combos = itertools.product(*(values for _, values in self.axes))
        return [Cell(i, tuple(zip(names, combo, strict=True))) for i, combo in enumerate(combos)]

    def env_kwargs(self, cell: Cell) -> dict[str, Any]:
        """The environment's constructor arguments at ``cell``."""
        from offshore_gym.params import CraneParams

        kwargs = dict(self.env)
        forcing = dict(self.forcing)
        plant: dict[str, float] = {}
        for name, value in cell.values:
            where = AXES[name]
            if where == "forcing":
                forcing[name] = value
            elif where == "config":
                kwargs[name] = value
            else:
                plant = dict(dict(self.plants)[value])
        if forcing:
            if "noise" not in forcing:
                forcing["noise"] = "jonswap" if {"hs", "tp"} & set(forcing) else "white"
            kwargs["forcing"] = WaveForcing(**forcing)
        if plant:
            kwargs["params"] = dataclasses.replace(CraneParams(), **plant)
        return kwargs

    # --- identity ------------------------------------------------------------------------
    def content(self) -> dict[str, Any]:
        """Everything that changes a result, JSON-ready (the fingerprint's input; the
        ``rare`` settings only for a rare method, so Monte Carlo campaigns keep theirs)."""
        out = {
            "task": self.task, "env_id": self.env_id, "env": dict(self.env),
            "forcing": dict(self.forcing),
            "axes": {k: list(v) for k, v in self.axes},
            "plants": {k: dict(v) for k, v in self.plants},
            "controllers": list(self.controllers), "episodes": self.episodes,
            "chunk_size": self.chunk_size, "horizon_steps": self.horizon_steps,
            "transient_steps": self.transient_steps,
            "event": {"quantity": self.event[0], "threshold": self.event[1]},
            "seed": self.seed, "method": self.method,
        }
        if self.is_rare:
            out["rare"] = dict(self.rare)
        return out

    @property
    def fingerprint(self) -> str:
        text = json.dumps(self.content(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, **self.content(), "budget": self.budget,
                "compare": None if self.compare is None else list(self.compare),
                "confidence": self.confidence, "numba_threads": self.numba_threads,
                "source": self.source, "store": self.store, "fingerprint": self.fingerprint}


# --- parsing -----------------------------------------------------------------------------
def _mapping(name: str, value: object) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise TypeError(f"{name} must be a mapping, got {value!r}")
    return dict(value)


def _scalar(name: str, value: object) -> Any:
    """A JSON scalar (numbers as float unless integral ints, strings kept)."""
    if isinstance(value, str):
        return value
    return check_real(name, value)


def _axes(raw: object, plants: Mapping[str, Any]) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    axes = _mapping("axes", raw)
    if not axes:
        raise ValueError("axes must name at least one axis, got none")
    out = []
    for name, values in axes.items():
        if name not in AXES:
            raise ValueError(f"axes: unknown axis {name!r}; known axes are {sorted(AXES)}")
        if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
            raise TypeError(f"axes.{name} must be a list of values, got {values!r}")
        if len(values) == 0:
            raise ValueError(f"axes.{name} is empty: give at least one value")
        if name == "plant":
            vals = tuple(str(v) for v in values)
            for v in vals:
                if v not in plants:
                    raise ValueError(f"axes.plant: unknown plant variant {v!r}; the plants "
                                     f"section defines {sorted(plants)}")
        else:
            low_open = name in ("hs", "tp", "wave_period", "max_thrust", "max_tagline")
            vals = tuple(check_real(f"axes.{name}[{i}]", v, 0.0, low_open=low_open)
                         for i, v in enumerate(values))
        if len(set(vals)) != len(vals):
            raise ValueError(f"axes.{name} repeats a value: {list(values)}")
        out.append((name, vals))
    return tuple(out)


def _controllers(raw: object, base: Path) -> tuple[str, ...]:
    if isinstance(raw, str) or not isinstance(raw, Sequence) or len(raw) == 0:
        raise ValueError(f"controllers must be a non-empty list of names, got {raw!r}")
    known = _known_controllers()
    names = []
    for i, c in enumerate(raw):
        name = str(c).strip()
        if name not in known:
            path = Path(name) if Path(name).is_absolute() else base / name
            if not (name.endswith(".zip") and path.is_file()):
                raise ValueError(f"controllers[{i}]: unknown controller {name!r}; known are "
                                 f"{list(known)} or a path to a PPO .zip")
            name = str(path)
        names.append(name)
    if len(set(names)) != len(names):
        raise ValueError(f"controllers repeats a name: {names}")
    return tuple(names)


def _task_defaults(name: object) -> dict[str, Any]:
    """The env arguments, horizon, transient and event of a benchmark task
    (:mod:`offshore_gym.envs.tasks`): its EnvConfig fields, its forcing's fields, its
    episode length, the start of its headline window as the transient (in control
    intervals: EnvConfig's default T_w / 16) and P(max |alpha| > alpha_crit)."""
    from offshore_gym.envs.tasks import get_task

    task = get_task(str(name))
    env = dict(task.env_kwargs)
    forcing_obj = env.pop("forcing", None)
    forcing = dataclasses.asdict(forcing_obj) if forcing_obj is not None else {}
    if "sigma" in env:  # a white-noise level: a forcing field of the cell's WaveForcing
        forcing = {"noise": "white", "sigma": env.pop("sigma")}
    window = next(w for w in task.windows if w.name == task.headline)
    wave_period = forcing.get("wave_period", WaveForcing().wave_period)
    dt = env.get("control_interval") or wave_period / 16.0
    return {"env": env, "forcing": forcing, "horizon_steps": task.max_episode_steps,
            "transient_steps": int(round(window.start / dt)),
            "event": {"quantity": "alpha", "threshold": task.alpha_crit},
            "task": f"{task.name}-v{task.version}"}


def campaign_from_dict(data: Mapping[str, Any], source: str | os.PathLike = "") -> CampaignSpec:
    """Validate a campaign given as a mapping (the parsed YAML).

    Parameters
    ----------
    data : mapping
        The campaign's fields (module docstring).
    source : str or path
        The campaign file it came from (relative paths in it are resolved against its
        folder; named in error messages and in the store).

    Raises
    ------
    ValueError, TypeError
        Naming the field and its value: unknown keys, axes or controllers, empty axes,
        out-of-range numbers.
    """
    data = _mapping("campaign", data)
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise ValueError(f"campaign {str(source)!r}: unknown key(s) {unknown}; known are "
                         f"{sorted(_KEYS)}")
    base = Path(source).resolve().parent if source else Path.cwd()
    defaults: dict[str, Any] = {"env": {}, "forcing": {}, "task": None}
    if data.get("task") is not None:
        defaults = _task_defaults(data["task"])
    env = _mapping("env", data.get("env"))
    bad = sorted(set(env) - set(CONFIG_FIELDS) | ({"forcing", "params", "sigma"} & set(env)))
    if bad:
        raise ValueError(f"env: unsupported EnvConfig field(s) {bad} (forcing fields go under "
                         f"forcing:, model parameters under plants:)")
    env = {**defaults["env"], **{k: _scalar(f"env.{k}", v) for k, v in env.items()}}
    forcing = _mapping("forcing", data.get("forcing"))
    bad = sorted(set(forcing) - _FORCING_FIELDS)
    if bad:
        raise ValueError(f"forcing: unknown WaveForcing field(s) {bad}")
    forcing = {**defaults["forcing"],
               **{k: _scalar(f"forcing.{k}", v) for k, v in forcing.items()}}
    plants_raw = _mapping("plants", data.get("plants"))
    from offshore_gym.params import CraneParams

    param_fields = {f.name for f in dataclasses.fields(CraneParams)}
    plants = {}
    for pname, fields in plants_raw.items():
        fields = _mapping(f"plants.{pname}", fields)
        bad = sorted(set(fields) - param_fields)
        if bad:
            raise ValueError(f"plants.{pname}: unknown CraneParams field(s) {bad}")
        plants[str(pname)] = tuple(sorted((k, check_real(f"plants.{pname}.{k}", v))
                                          for k, v in fields.items()))
    axes = _axes(data.get("axes"), plants)
    if defaults["task"]:  # an axis sweeps what the task fixed
        for name, _ in axes:
            forcing.pop(name, None)
            env.pop(name, None)
    overlap = sorted({n for n, _ in axes} & (set(env) | set(forcing)))
    if overlap:
        raise ValueError(f"axes {overlap} are also fixed under env:/forcing:; give each once")
    controllers = _controllers(data.get("controllers"), base)
    episodes = check_int("episodes", data.get("episodes", 256), 1)
    chunk_size = check_int("chunk_size", data.get("chunk_size", 64), 1)
    event = _mapping("event", data.get("event", defaults.get(
        "event", {"quantity": "alpha", "threshold": 0.1})))
    quantity = check_choice("event.quantity", event.get("quantity", "alpha"), QUANTITIES)
    threshold = (math.inf if quantity == "jump"
                 else check_real("event.threshold", event.get("threshold"), 0.0, low_open=True))
    compare = data.get("compare")
    if compare is not None:
        if isinstance(compare, str) or len(compare) != 2 or compare[0] == compare[1]:
            raise ValueError(f"compare must name two different controllers, got {compare!r}")
        compare = tuple(str(c) for c in compare)
        for c in compare:
            if c not in controllers:
                raise ValueError(f"compare: {c!r} is not one of the controllers {controllers}")
    store = data.get("store") or (Path(source).stem + ".store" if source else "campaign.store")
    store_path = Path(store) if Path(store).is_absolute() else base / store
    horizon = check_int("horizon_steps",
                        data.get("horizon_steps", defaults.get("horizon_steps", 800)), 1)
    transient = check_int("transient_steps",
                          data.get("transient_steps", defaults.get("transient_steps", 0)), 0)
    if transient >= horizon:
        raise ValueError(f"transient_steps={transient} must be below horizon_steps={horizon}")
    method = check_choice("method", data.get("method", "mc"), METHODS)
    transient0 = check_int("transient_steps", data.get(
        "transient_steps", defaults.get("transient_steps", 0)), 0)
    rare = _rare(data.get("rare"), method, quantity, episodes, transient0)
    spec = CampaignSpec(
        name=str(data.get("name", Path(source).stem if source else "campaign")),
        task=defaults["task"], env_id=str(data.get("env_id", "OffshoreCrane-v0")),
        env=tuple(sorted(env.items())), forcing=tuple(sorted(forcing.items())), axes=axes,
        plants=tuple(sorted(plants.items())), controllers=controllers, episodes=episodes,
        chunk_size=chunk_size, horizon_steps=horizon, transient_steps=transient,
        event=(quantity, threshold),
        budget=check_real("budget", data.get("budget", 0.01), 0.0, 1.0, low_open=True),
        compare=compare, seed=check_int("seed", data.get("seed", 0), 0),
        method=method, rare=rare,
        confidence=check_real("confidence", data.get("confidence", 0.95), 0.0, 1.0,
                              low_open=True, high_open=True),
        numba_threads=check_int("numba_threads", data.get("numba_threads", 1), 1),
        source=str(Path(source).resolve()) if source else "", store=str(store_path),
    )
    spec.env_kwargs(spec.cells()[0])  # the physics of a cell builds (WaveForcing checks)
    return spec


def _rare(raw: object, method: str, quantity: str, episodes: int, transient: int
          ) -> tuple[tuple[str, Any], ...]:
    """The validated ``rare:`` section (empty for Monte Carlo)."""
    if method == "mc":
        if raw is not None:
            raise ValueError("rare: is only read with method subset or ams, got method mc")
        return ()
    if quantity == "jump":
        raise ValueError(f"event.quantity='jump' has no threshold to split on: method "
                         f"{method!r} needs alpha or x")
    given = _mapping("rare", raw)
    bad = sorted(set(given) - set(RARE_DEFAULTS))
    if bad:
        raise ValueError(f"rare: unknown key(s) {bad}; known are {sorted(RARE_DEFAULTS)}")
    out = {**RARE_DEFAULTS, **given}
    out["p0"] = check_real("rare.p0", out["p0"], 0.0, 0.5, low_open=True)
    out["max_levels"] = check_int("rare.max_levels", out["max_levels"], 1)
    if method == "ams":
        from analysis.rare.ams import batch_sizes

        check_int("episodes", episodes, 4)
        k = out["k"] if out["k"] is not None else max(1, episodes // 10)
        out["k"] = check_int("rare.k", k, 1)
        batch_sizes(episodes, out["k"])  # k < n, per batch too (names k)
    else:
        check_int("episodes", episodes, 2)
        n_c = int(round(episodes * out["p0"]))
        if n_c < 1 or episodes % n_c:
            raise ValueError(f"episodes * rare.p0 must be a whole divisor of episodes (the "
                             f"chains of subset simulation), got episodes={episodes}, "
                             f"p0={out['p0']}")
        if out["k"] is not None:
            raise ValueError(f"rare.k={out['k']!r} is an AMS setting; method is {method!r}")
    can_split = method == "subset" and quantity == "alpha" and transient == 0
    if out["split_start"] is None:
        out["split_start"] = can_split
    elif not isinstance(out["split_start"], bool):
        raise TypeError(f"rare.split_start must be true, false or null, got "
                        f"{out['split_start']!r}")
    elif out["split_start"] and not can_split:
        raise ValueError("rare.split_start=true needs method subset, event alpha and "
                         f"transient_steps 0, got method={method!r}, quantity={quantity!r}, "
                         f"transient_steps={transient}")
    return tuple(sorted(out.items()))


def load_campaign(path: str | os.PathLike) -> CampaignSpec:
    """Read and validate a campaign file (YAML).

    Raises
    ------
    ValueError
        For a missing or unparsable file and every invalid field (named).
    """
    import yaml

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"campaign file {str(p)!r} does not exist")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"campaign file {str(p)!r} is not valid YAML: {exc}") from None
    return campaign_from_dict(data, p)
