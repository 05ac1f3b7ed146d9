"""Benchmark runner: agents x envs x conditions x magnitudes x seeds from a config file, with IQM and bootstrap CIs.

A config (TOML, or YAML with PyYAML installed) names what to run; ``baselines/configs/`` ships ``quick`` (the
pendulums of ``vsa-compare --quick``, which runs it) and ``full`` (every env, agent and sweep)::

    name = "quick"
    envs = ["vsa_envs/PendulumTrack-v0", "vsa_envs/PendulumVSA-v0"]
    agents = ["oc_open", "oc_closed", "oc_rh", "sac", "ppo", "zero"]   # baselines.compare's agents
    seeds = [0, 1, 2]
    episodes = 3                     # per seed
    [conditions]                     # family = magnitudes (baselines.compare.condition's sizes)
    nominal = [0]
    push = [0.5, 1.0]                # velocity jump, rad/s (the hopper: m/s)
    mass = [-0.2, 0.2]               # plant parameters x (1 + magnitude); also length, damping, ...
    action_noise = [0.1]
    obs_noise = [0.02]
    # a family = "default" (or "quick") takes vsa-compare's sizes for each env (the env's own factors)

Optional keys: ``description``, ``models`` (folder of the RL zips), ``replan_every`` (receding horizon),
``bootstrap_reps``, ``bootstrap_seed``, ``confidence``, and ``[env_kwargs."<env id>"]`` (default
``baselines.compare.ENV_KWARGS``: the hopper's 10 hops). A family an env does not have is skipped for it.

A *cell* is one (agent, env, condition, magnitude, seed): :class:`CellSpec`. It runs ``episodes`` episodes with the
machinery of :mod:`baselines.compare` (its agents, conditions, :func:`~baselines.compare.rollout`); episode ``i``
starts from ``compare.initial_states(env, episodes, seed)[i]`` (the env's nominal start for ``i = 0``, then seeded
perturbed starts) and resets the env with the ``i``-th seed of ``numpy.random.SeedSequence(seed)`` (the noise
conditions' draws): a cell is a deterministic function of its spec, whatever process or machine runs it, and
every agent and condition sees the same starts and noise for a seed. Cells run in local processes
(``--workers``, all cores by default) or as Ray tasks (``--ray ADDRESS``); each finished cell is stored as
``<out>/cells/<hash of its spec>.json``, so a rerun resumes where the last one stopped.

An RL cell (``sac``, ``ppo``) of seed ``k`` runs the per-training-seed model
``<models>/seeds/<EnvName>_<algo>_seed<k>.zip`` where it exists, else the default ``<models>/<EnvName>_<algo>.zip``;
the file and the first 12 hex digits of its SHA-256 are part of the cell's spec (:func:`rl_model`), so a cell is
recomputed when its model changes.

The report (:mod:`baselines.stats`), per env:

* the env's success criterion (its ``success_criterion``; every episode's ``success`` is 0 or 1 by
  :func:`baselines.compare.episode_success`: a tracking error below the env's bound, all bars grasped, all hops);
* per sweep (condition family) and agent: the success fraction of its episodes and the *normalised cost*, the
  IQM of ``J / J_ref`` with its bootstrap CI, ``J_ref`` = the IQM of J of the OC closed loop under the nominal
  condition on the same env (:func:`reference_costs`: 1 is the planned feedback law's nominal cost);
* per (agent, condition): the interquartile mean of the cost J over the seeds x episodes, with a 95 % stratified
  bootstrap interval over the seeds (rliable's method), the seeds and episodes behind each number, the success
  fraction, and which agents' intervals overlap;
* per RL agent, how many training seeds (distinct model files) are behind its numbers;
* beside the binary success, a *graded score* that ranks the agents that fail (:class:`GradedScore`, per episode
  in ``episodes.csv``; IQM [CI over the seeds] as J): ``progress``, the fraction of the task done (the goal events
  reached of those the task has: bars grasped, the hopper's touchdowns and lift-offs; a tracking task: the
  fraction of the horizon run before a failure), and for the brachiators ``gripper_miss``, the closest approach
  (m) of the free gripper to the bar the episode was swinging to when it ended (0 once every bar is grasped),
  measured from the episode's states and its plant model; in the sweep table and a per-condition table of their
  own for the tasks with switches.

``--readme README.md`` writes the headline table (per env and agent: nominal IQM J [CI], success fraction and
normalised cost over all conditions) between the README's ``<!-- benchmark-table: CONFIG ... -->`` and
``<!-- /benchmark-table -->`` lines and copies the report to ``baselines/reports/CONFIG.md``.

Usage::

    vsa-benchmark quick                          # or python -m baselines.benchmark baselines/configs/quick.toml
    vsa-benchmark quick --readme README.md       # and regenerate the README's table
    vsa-benchmark full --workers 2 --dry-run     # the cells and episodes it would run
    vsa-benchmark my.toml --ray auto             # on a running Ray cluster (pip install -e ".[ray]")
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import hashlib
import json
import os
import sys
import time
import types
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.reporting import command_line, figures_or_note, fmt_sig, parser, progress, pyplot, require, save_figure

__all__ = [
    "CONFIG_DIR",
    "BenchmarkConfig",
    "CellSpec",
    "GradedScore",
    "code_fingerprint",
    "RunSummary",
    "cells",
    "episode_seeds",
    "load_config",
    "main",
    "parse_config",
    "report",
    "run_benchmark",
    "run_cell",
    "summarise",
    "warm_up",
]

#: the shipped configs (``vsa-benchmark quick`` is ``baselines/configs/quick.toml``)
CONFIG_DIR = Path(__file__).resolve().parent / "configs"
#: part of every cell's hash: bump it when what a cell stores changes, so that stored cells are not reused (a change
#: of the code is in every cell's hash without it: :func:`code_fingerprint`)
CELL_VERSION = 3  # 2: the env's success per episode, q_rms, the RL model file and its hash in the spec; 3: the
# graded score (progress, gripper_miss)
#: the packages whose code decides a cell's result: their ``.py`` files are hashed into every cell
#: (:func:`code_fingerprint`)
CODE_PACKAGES = ("vsa_envs", "planners", "baselines")
_ROOT = Path(__file__).resolve().parents[1]
#: the columns of ``episodes.csv``, in order (``success``: 0 or 1 by the env's ``success_criterion``,
#: :func:`baselines.compare.episode_success`; ``q_rms``: a tracking task's RMS joint-angle error, rad; ``progress``
#: and ``gripper_miss``: the graded score, :class:`GradedScore`; ``model``, ``model_sha``: an RL agent's zip,
#: relative to the models folder, and its SHA-256's first 12 hex digits)
EPISODE_COLUMNS = (
    "env", "agent", "condition", "magnitude", "label", "seed", "episode", "reset_seed",
    "J", "J_tracking", "J_control", "success", "reached", "goal", "terminated", "failure", "q_rms",
    "progress", "gripper_miss", "model", "model_sha",
)  # fmt: skip
#: the agent whose nominal cost normalises every agent's (``normalised cost = J / J_ref``, :func:`reference_costs`)
REFERENCE_AGENT = "oc_closed"
_CONFIG_KEYS = {
    "name", "description", "envs", "agents", "conditions", "seeds", "episodes", "env_kwargs", "models",
    "replan_every", "bootstrap_reps", "bootstrap_seed", "confidence",
}  # fmt: skip

FIGURES = """files written to --out (default outputs/benchmark/<config name>):
  cells/<hash>.json              one finished cell (its spec and episodes): a rerun skips it
  episodes.csv                   one row per episode (agent, env, condition, magnitude, seed, episode, J, ...)
  report.md                      per env: the success criterion, per sweep the success fraction and the normalised
                                 cost of each agent, IQM [95 % CI] of J per agent and condition, overlaps; the
                                 graded score (the task done, the brachiators' closest gripper miss)
figures written to --out:
  benchmark_<EnvName>.png        IQM and 95 % CI of J per condition, the agents side by side (log scale)
  benchmark_<EnvName>_summary.png
                                 per sweep: success fraction and normalised cost vs magnitude, one line per agent
"""


@dataclass(frozen=True)
class CellSpec:
    """One cell: ``episodes`` episodes of ``agent`` on ``env`` under a ``condition`` family of ``magnitude``
    (:func:`baselines.compare.condition`), for ``seed``. Everything the cell's result depends on is here."""

    env: str
    agent: str
    condition: str
    magnitude: float
    seed: int
    episodes: int
    #: keyword arguments of ``gym.make(env)``, sorted ``(name, value)`` pairs (values JSON-able)
    env_kwargs: tuple[tuple[str, Any], ...] = ()
    models_dir: str | None = None
    replan_every: int = 20
    #: an RL agent's zip, relative to the models folder (``seeds/<EnvName>_<algo>_seed<k>.zip`` for the cell's
    #: training seed where it exists, else the default ``<EnvName>_<algo>.zip``; :func:`baselines.compare.model_file`)
    #: and the first 12 hex digits of its SHA-256: a changed model file is another cell
    model: str = ""
    model_sha: str = ""
    #: :func:`code_fingerprint` when the cells were listed: a change of the code is another cell
    code: str = ""

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["env_kwargs"] = dict(self.env_kwargs)
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> CellSpec:
        return cls(**{**d, "env_kwargs": _freeze_kwargs(d.get("env_kwargs") or {})})

    def key(self) -> str:
        """16 hex digits of the SHA-256 of the spec (and :data:`CELL_VERSION`): the cell's file name."""
        text = json.dumps({"version": CELL_VERSION, **self.to_json()}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class BenchmarkConfig:
    """A benchmark: the product of ``envs`` x ``agents`` x ``conditions`` (family, magnitudes) x ``seeds``, each
    cell ``episodes`` episodes; the statistics' settings. Magnitudes ``"default"`` / ``"quick"`` stand for
    ``baselines.compare.condition_sizes``' sizes of that family for each env."""

    name: str
    envs: tuple[str, ...]
    agents: tuple[str, ...]
    conditions: tuple[tuple[str, tuple[float, ...] | str], ...]
    seeds: tuple[int, ...]
    episodes: int
    description: str = ""
    env_kwargs: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    models: str | None = None
    replan_every: int = 20
    bootstrap_reps: int = 2000
    bootstrap_seed: int = 0
    confidence: float = 0.95

    def kwargs_of(self, env_id: str) -> dict[str, Any]:
        """``gym.make`` keyword arguments of ``env_id``: the config's, else ``baselines.compare.ENV_KWARGS``'."""
        from baselines.compare import ENV_KWARGS

        given = dict(self.env_kwargs)
        return dict(given[env_id]) if env_id in given else dict(ENV_KWARGS.get(env_id, {}))

    def replace(self, **changes: Any) -> BenchmarkConfig:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class RunSummary:
    """What :func:`run_benchmark` did and wrote."""

    out: Path
    cells: int  #: cells of the config (runnable ones)
    run: int  #: cells executed by this call
    resumed: int  #: cells found finished in ``out/cells``
    skipped: int  #: cells not runnable here (an agent without its model or extra), see ``notes``
    episodes: int
    wall_s: float
    notes: tuple[str, ...] = ()
    files: tuple[Path, ...] = field(default=())


# ----------------------------------------------------------------------------------------------------------- config
def _const_text(c: Any) -> str:
    if isinstance(c, types.CodeType):
        return _code_text(c)
    if isinstance(c, frozenset):  # (a set literal's constant: its order depends on the hash seed)
        return "frozenset(" + ",".join(sorted(_const_text(x) for x in c)) + ")"
    if isinstance(c, tuple):
        return "(" + ",".join(_const_text(x) for x in c) + ")"
    return repr(c)


def _code_text(code: types.CodeType) -> str:
    return repr((code.co_code.hex(), code.co_exceptiontable.hex(), code.co_names, code.co_varnames,
                 code.co_freevars, code.co_cellvars, [_const_text(c) for c in code.co_consts]))  # fmt: skip


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """16 hex digits of a SHA-256 of the code of :data:`CODE_PACKAGES`: each ``.py`` file's path and its bytecode
    compiled without docstrings (``optimize=2``), without line numbers, so that comments, docstrings and layout do
    not count and any other change does (files outside the packages, such as the docs, neither). Computed once per
    process; part of every cell listed by :func:`cells`, so that stored cells of other code are not reused."""
    h = hashlib.sha256(f"python {sys.version_info[0]}.{sys.version_info[1]}".encode())
    for pkg in CODE_PACKAGES:
        for path in sorted((_ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(_ROOT).as_posix()
            h.update(rel.encode() + b"\0")
            try:
                text = _code_text(compile(path.read_bytes(), rel, "exec", dont_inherit=True, optimize=2))
            except (SyntaxError, ValueError):  # pragma: no cover - a broken file: its bytes
                text = path.read_bytes().hex()
            h.update(text.encode() + b"\0")
    return h.hexdigest()[:16]


def _freeze_kwargs(d: Mapping[str, Any]) -> tuple[tuple[str, Any], ...]:
    def freeze(v: Any) -> Any:
        if isinstance(v, Mapping):
            return tuple(sorted((k, freeze(x)) for k, x in v.items()))
        if isinstance(v, list | tuple):
            return tuple(freeze(x) for x in v)
        return v

    return tuple(sorted((str(k), freeze(v)) for k, v in d.items()))


def _read(path: Path) -> dict[str, Any]:
    if path.suffix in (".yaml", ".yml"):
        yaml = require("yaml", "a YAML config")
        return yaml.safe_load(path.read_text()) or {}
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def config_path(name_or_path: str | os.PathLike) -> Path:
    """A config file: a path, or the name of a shipped config (``quick`` -> ``baselines/configs/quick.toml``)."""
    p = Path(name_or_path)
    if p.exists():
        return p
    shipped = CONFIG_DIR / f"{name_or_path}.toml"
    if shipped.exists():
        return shipped
    names = ", ".join(sorted(q.stem for q in CONFIG_DIR.glob("*.toml")))
    raise FileNotFoundError(f"no config {name_or_path!r}: not a file, nor a shipped config ({names})")


def load_config(name_or_path: str | os.PathLike) -> BenchmarkConfig:
    """Read a TOML (or YAML) config: :func:`parse_config` of its contents (name: the file's stem by default)."""
    path = config_path(name_or_path)
    return parse_config(_read(path), default_name=path.stem)


def parse_config(data: Mapping[str, Any], default_name: str = "benchmark") -> BenchmarkConfig:
    """A :class:`BenchmarkConfig` from a config's contents (see the module docstring).

    Raises:
        ValueError: an unknown key or agent, a missing required key, a bad magnitude list.
    """
    from baselines.compare import ALL_AGENTS

    unknown = set(data) - _CONFIG_KEYS
    if unknown:
        known = ", ".join(sorted(_CONFIG_KEYS))
        raise ValueError(f"unknown config key(s) {', '.join(sorted(unknown))}; known: {known}")
    missing = {"envs", "agents", "conditions", "seeds", "episodes"} - set(data)
    if missing:
        raise ValueError(f"config lacks {', '.join(sorted(missing))}")
    agents = tuple(str(a) for a in data["agents"])
    bad = [a for a in agents if a not in ALL_AGENTS]
    if bad:
        raise ValueError(f"unknown agent(s) {', '.join(bad)}; choose from {', '.join(ALL_AGENTS)}")
    conds: list[tuple[str, tuple[float, ...] | str]] = []
    for family, mags in dict(data["conditions"]).items():
        if isinstance(mags, str):
            if mags not in ("default", "quick"):
                raise ValueError(f"conditions.{family}: a list of magnitudes, 'default' or 'quick', not {mags!r}")
            conds.append((str(family), mags))
        else:
            values = [mags] if isinstance(mags, int | float) else list(mags)
            if not values:
                raise ValueError(f"conditions.{family}: no magnitudes")
            conds.append((str(family), tuple(float(m) for m in values)))
    episodes = int(data["episodes"])
    seeds = tuple(int(s) for s in data["seeds"])
    if episodes < 1 or not seeds:
        raise ValueError("a config needs episodes >= 1 and at least one seed")
    env_kwargs = tuple(sorted((str(k), _freeze_kwargs(v)) for k, v in dict(data.get("env_kwargs", {})).items()))
    return BenchmarkConfig(
        name=str(data.get("name", default_name)),
        envs=tuple(str(e) for e in data["envs"]),
        agents=agents,
        conditions=tuple(conds),
        seeds=seeds,
        episodes=episodes,
        description=str(data.get("description", "")),
        env_kwargs=env_kwargs,
        models=data.get("models"),
        replan_every=int(data.get("replan_every", 20)),
        bootstrap_reps=int(data.get("bootstrap_reps", 2000)),
        bootstrap_seed=int(data.get("bootstrap_seed", 0)),
        confidence=float(data.get("confidence", 0.95)),
    )


def _magnitudes(env: Any, family: str, mags: tuple[float, ...] | str) -> tuple[float, ...]:
    if isinstance(mags, str):
        from baselines.compare import condition_sizes

        return tuple(round(s, 12) for f, s in condition_sizes(env, quick=mags == "quick") if f == family)
    return mags


_SHA: dict[tuple[str, int, int], str] = {}


def file_sha(path: str | os.PathLike, digits: int = 12) -> str:
    """The first ``digits`` hex digits of the SHA-256 of a file's bytes (cached on its path, size and mtime)."""
    st = os.stat(path)
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key not in _SHA:
        _SHA[key] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return _SHA[key][:digits]


def models_root(models_dir: str | os.PathLike | None) -> Path:
    """The folder of the RL zips: ``models_dir``, else the shipped ``baselines/models``."""
    import baselines

    return Path(models_dir) if models_dir else baselines.MODELS_DIR


def rl_model(env_id: str, agent: str, seed: int, models_dir: str | os.PathLike | None = None) -> tuple[str, str]:
    """``(model, model_sha)`` of an RL cell: the zip :func:`baselines.compare.model_file` picks for the training
    ``seed`` (the per-seed model, else the default one), relative to the models folder, and its content hash;
    ``("", "")`` where there is none (the cell is skipped with a note)."""
    from baselines.compare import model_file

    root = models_root(models_dir)
    path = model_file(env_id, agent, root, seed)
    if not path.exists():
        return "", ""
    return path.relative_to(root).as_posix(), file_sha(path)


def cells(config: BenchmarkConfig) -> tuple[list[CellSpec], list[str]]:
    """The config's cells, in order (env, agent, condition, magnitude, seed), and notes on what was left out (a
    family an env does not have). An RL cell of seed ``s`` names the model it runs (:func:`rl_model`)."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401  (registers the envs)
    from baselines.compare import RL_AGENTS, condition_families

    out, notes = [], []
    code = code_fingerprint()
    for env_id in config.envs:
        kwargs = config.kwargs_of(env_id)
        env = gym.make(env_id, **kwargs)
        have = condition_families(env)
        todo = []
        for family, mags in config.conditions:
            if family not in have:  # named with magnitudes: say so; "default" means "where the env has it"
                if not isinstance(mags, str):
                    notes.append(f"{env_id}: no condition family {family!r} (it has {', '.join(have)}), skipped")
                continue
            todo += [(family, m) for m in _magnitudes(env, family, mags)]
        env.close()
        for agent in config.agents:
            models = {s: rl_model(env_id, agent, s, config.models) if agent in RL_AGENTS else ("", "")
                      for s in config.seeds}  # fmt: skip
            for family, mag in todo:
                for seed in config.seeds:
                    out.append(
                        CellSpec(
                            env_id,
                            agent,
                            family,
                            float(mag),
                            seed,
                            config.episodes,
                            _freeze_kwargs(kwargs),
                            config.models,
                            config.replan_every,
                            *models[seed],
                            code,
                        )  # fmt: skip
                    )
    return out, notes


# -------------------------------------------------------------------------------------------------------- one cell
class GradedScore(gym.Wrapper):
    """The graded score of an episode, beside its binary success: an observer around a cell's env (it passes
    every call through, so that the episode and its J are the same without it) that follows the task's progress
    and, for a brachiator, the free gripper's distance to the bars.

    :meth:`score` of a finished :func:`baselines.compare.rollout` result gives

    * ``progress``: the fraction of the task done, in [0, 1]. A task with switches: the goal events reached of
      those it has (``reached / goal``, :meth:`~vsa_envs.envs.base.HybridTaskEnv.events_reached` over
      :attr:`~vsa_envs.envs.base.HybridTaskEnv.n_goal_events`: the bars grasped, the hopper's touchdowns and
      lift-offs, i.e. the phase reached); a tracking task (no switches): the fraction of the horizon
      (``max_episode_steps``) run before a failure ended the episode, 1 without one;
    * ``gripper_miss`` (m; brachiators, else ``nan``): how close the free gripper came to the bar the episode was
      swinging to when it ended (the first bar not grasped), over the phases that swung to it: the least distance
      ``|r - b|`` of the gripper ``r = model.gripper(mode, x)[:2]`` (the episode's plant model, coordinates on the
      current handhold) to that bar ``b = model.bar_position(transition)`` (the phase's grasp), at the start, after
      each control step and at each event's state before the jump (a grasp inside the capture disc, e.g. one too
      fast to hold); 0 when every bar was grasped. Lower is better: it ranks the agents that grasp nothing.
    """

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        base = env.unwrapped
        task = base.task
        phases = getattr(task, "phases", None)
        model = base.model
        self._targets: tuple[int | None, ...] = ()
        if phases is not None and hasattr(model, "bar_position") and hasattr(model, "gripper"):
            final = getattr(task, "final_transition", None)
            self._targets = tuple(final if ph.transition is None else ph.transition for ph in phases)
        self._steps = 0
        self._closest: dict[int, float] = {}

    @property
    def brachiator(self) -> bool:
        """Whether the env's model has a gripper and bars (:attr:`gripper_miss` is measured)."""
        return bool(self._targets)

    def _distance(self, mode: int, x: Any, transition: int | None) -> None:
        if transition is None:
            return
        model = self.env.unwrapped.model
        r = np.asarray(model.gripper(int(mode), np.asarray(x, dtype=np.float64)), dtype=np.float64)[:2]
        d = float(np.hypot(*(r - np.asarray(model.bar_position(int(transition)), dtype=np.float64).reshape(2))))
        if d < self._closest.get(int(transition), np.inf):
            self._closest[int(transition)] = d

    def _state(self) -> None:
        base = self.env.unwrapped
        phase = int(base.phase)
        if phase < len(self._targets):
            self._distance(int(base.mode), base.state, self._targets[phase])

    def reset(self, **kwargs: Any) -> Any:
        out = self.env.reset(**kwargs)
        self._steps, self._closest = 0, {}
        if self._targets:
            self._state()
        return out

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        self._steps += 1
        if self._targets:
            for ev in out[4].get("events", ()) or ():
                self._distance(ev.mode_before, ev.state_before, ev.transition)
            self._state()
        return out

    def score(self, result: Mapping[str, Any]) -> dict[str, float]:
        """``{"progress", "gripper_miss"}`` of the episode just run (``result``: its rollout)."""
        base = self.env.unwrapped
        goal, reached = int(result["goal"]), int(result["reached"])
        if goal:
            progress = min(reached, goal) / goal
        else:
            horizon = int(getattr(base, "max_episode_steps", 0) or 0)
            progress = 1.0 if result["failure"] is None or not horizon else min(1.0, self._steps / horizon)
        miss = float("nan")
        if self._targets:
            if goal and reached >= goal:
                miss = 0.0
            else:
                target = self._targets[min(reached, len(self._targets) - 1)]
                miss = self._closest.get(int(target), float("nan")) if target is not None else float("nan")
        return {"progress": float(progress), "gripper_miss": miss}


def episode_seeds(seed: int, n: int) -> list[int]:
    """The env reset seeds of a cell's ``n`` episodes: ``numpy.random.SeedSequence(seed)``'s first ``n`` words."""
    return [int(s) for s in np.random.SeedSequence(seed).generate_state(n, dtype=np.uint32)]


#: this process's agents and OC plans (a worker plans each env once): ``{(env, kwargs, models, replan): ...}``
_AGENTS: dict[tuple[Any, ...], tuple[Any, list[str]]] = {}
_PLANS: dict[tuple[Any, ...], dict[str, Any]] = {}


def _agent(spec: CellSpec, env: Any) -> tuple[Any, list[str]]:
    from baselines.compare import make_agents

    where = (spec.env, spec.env_kwargs, spec.models_dir, spec.replan_every)
    key = (*where, spec.agent, spec.model, spec.model_sha)
    if key not in _AGENTS:
        models = Path(spec.models_dir) if spec.models_dir else None
        plans = _PLANS.setdefault(where, {})
        paths = {}
        if spec.model:
            path = models_root(spec.models_dir) / spec.model
            if path.exists() and file_sha(path) != spec.model_sha:
                raise RuntimeError(f"{path} changed since the cells were listed (sha {spec.model_sha}): rerun")
            paths[spec.agent] = path
        agents, notes = make_agents(env, spec.env, [spec.agent], models, spec.replan_every, plans, paths)
        _AGENTS[key] = (agents.get(spec.agent), notes)
        return _AGENTS[key]
    return _AGENTS[key][0], []  # the notes (the OC plan's cost and time) once per process


def run_cell(spec: CellSpec) -> dict[str, Any]:
    """Run one cell: ``{"key", "spec", "episodes": [row per episode], "notes", "wall_s"}``; ``episodes`` is empty
    where the agent cannot run on the env (a missing RL zip; the receding horizon of a task that is not periodic),
    with a note saying why."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401  (registers the envs, in a fresh worker too)
    from baselines.compare import condition, condition_env, episode_success, initial_states, rollout

    t0 = time.perf_counter()
    kwargs = json.loads(json.dumps(dict(spec.env_kwargs)))  # the JSON values (lists, dicts) the config gave
    env0 = gym.make(spec.env, **kwargs)
    agent, notes = _agent(spec, env0)
    rows: list[dict[str, Any]] = []
    if agent is not None:
        cond = condition(env0, spec.condition, spec.magnitude)
        env = condition_env(spec.env, cond, kwargs)
        env = GradedScore(env)
        x0s = initial_states(env0, spec.episodes, spec.seed)
        for i, (x0, reset_seed) in enumerate(zip(x0s, episode_seeds(spec.seed, spec.episodes), strict=True)):
            r = rollout(env, agent, x0, reset_seed)
            graded = env.score(r)
            rows.append(
                {
                    "env": spec.env,
                    "agent": spec.agent,
                    "condition": spec.condition,
                    "magnitude": spec.magnitude,
                    "label": cond.label,
                    "seed": spec.seed,
                    "episode": i,
                    "reset_seed": reset_seed,
                    "J": float(r["J"]),
                    "J_tracking": float(r["J_tracking"]),
                    "J_control": float(r["J_control"]),
                    "success": float(episode_success(env, r)),
                    "reached": int(r["reached"]),
                    "goal": int(r["goal"]),
                    "terminated": bool(r["terminated"]),
                    "failure": "" if r["failure"] is None else str(r["failure"]),
                    "q_rms": float(r["q_rms"]),
                    **graded,
                    "model": spec.model,
                    "model_sha": spec.model_sha,
                }
            )
        env.close()
    env0.close()
    return {"key": spec.key(), "spec": spec.to_json(), "episodes": rows, "notes": notes,
            "wall_s": time.perf_counter() - t0}  # fmt: skip


# ------------------------------------------------------------------------------------------------------- executors
def warm_up(specs: Sequence[CellSpec]) -> float:
    """Compile in this process (or load from numba's disk cache) the compiled code the cells run, before worker
    processes start, so that each worker loads it from the cache instead of compiling it again and saying so
    (one compile, and one "compiling" line, per run): per env of the cells, one step of the env (the robot's
    compiled step) and, where an OC agent runs on it, a plan of one iLQR iteration and one action of each OC
    agent (the planners' kernels, the compiled linearisation). Returns the CPU seconds it took; a failure is
    left to the cells to report."""
    try:
        from vsa_envs.sim.compiled import compiled_available
    except ImportError:  # pragma: no cover
        return 0.0
    if not compiled_available():
        return 0.0
    import gymnasium as gym

    import vsa_envs  # noqa: F401  (registers the envs)
    from baselines.compare import _replan_options

    t0 = time.process_time()
    envs: dict[tuple[Any, ...], set[str]] = {}
    for s in specs:
        envs.setdefault((s.env, s.env_kwargs, s.replan_every), set()).add(s.agent)
    for (env_id, env_kwargs, replan_every), agents in envs.items():
        try:
            env = gym.make(env_id, **json.loads(json.dumps(dict(env_kwargs))))
            obs, _ = env.reset(seed=0)
            env.step(np.zeros(env.action_space.shape))
            oc = sorted(a for a in agents if a.startswith("oc_"))
            if oc:
                from planners.agent import OCAgent
                from planners.ilqr import ILQROptions

                # one iteration compiles the planner's kernels for this env (the cells load the shipped plans)
                plan = OCAgent.from_env(env, mode="closed_loop", solver_options=ILQROptions(max_iter=1))
                modes = {"oc_open": "open_loop", "oc_closed": "closed_loop", "oc_rh": "receding_horizon"}
                for name in oc:
                    rh = modes.get(name) == "receding_horizon"
                    if name not in modes or (rh and not hasattr(plan.task, "reference")):
                        continue
                    agent = plan.with_mode(modes[name], replan_every=replan_every if rh else None,
                                           replan_options=_replan_options() if rh else None)  # fmt: skip
                    obs, _ = env.reset(seed=0)
                    action, _ = agent.predict(obs[None], state=None, episode_start=np.ones(1, dtype=bool),
                                              deterministic=True)  # fmt: skip
                    env.step(np.asarray(action).reshape(env.action_space.shape))
            env.close()
        except Exception:  # noqa: BLE001 - the cells say what is wrong
            continue
    return time.process_time() - t0


def _local(specs: Sequence[CellSpec], workers: int) -> Iterable[dict[str, Any]]:
    """The cells' results as they finish: in this process with one worker, else a spawn process pool (after
    :func:`warm_up`, so that the workers load the compiled code from numba's disk cache)."""
    if workers <= 1 or len(specs) <= 1:
        for s in specs:
            yield run_cell(s)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    warm_up(specs)

    # spawn, not fork: torch and numba threads do not survive a fork
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(run_cell, s) for s in specs]
        try:
            for f in as_completed(futures):
                yield f.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _ray(specs: Sequence[CellSpec], address: str, workers: int | None) -> Iterable[dict[str, Any]]:
    """The cells as Ray tasks (one CPU each) on the cluster at ``address`` (``local``: a new local instance of
    ``workers`` CPUs; ``auto``: the running one); an already initialised Ray is used as it is."""
    ray = require("ray", "--ray")
    started = not ray.is_initialized()
    if address == "local":  # workers on this machine: they share its numba cache
        warm_up(specs)
    if started:
        local = address == "local"
        ray.init(address=None if local else address, num_cpus=workers if local else None, include_dashboard=False,
                 log_to_driver=False)  # fmt: skip
    try:
        task = ray.remote(num_cpus=1)(run_cell)
        pending = [task.remote(s) for s in specs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        if started:
            ray.shutdown()


# ---------------------------------------------------------------------------------------------------------- a run
def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _stored(path: Path, spec: CellSpec) -> dict[str, Any] | None:
    try:
        res = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return res if res.get("spec") == spec.to_json() and res.get("episodes") else None


def run_benchmark(
    config: BenchmarkConfig,
    out: str | os.PathLike,
    workers: int | None = None,
    ray_address: str | None = None,
    fresh: bool = False,
    show_progress: bool = True,
    log: Callable[[str], None] = print,
) -> tuple[RunSummary, list[dict[str, Any]]]:
    """Run the config's cells that ``out/cells`` does not hold yet (all with ``fresh``), store each as it
    finishes, and write ``out/episodes.csv``. Returns the summary and the episode rows (in cell order).

    ``workers``: local processes (default: all cores; 1 runs in this process); ``ray_address``: run the cells as
    Ray tasks instead. The results do not depend on either."""
    from baselines.compare import RL_AGENTS, rl_available

    out = Path(out)
    cell_dir = out / "cells"
    cell_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    specs, notes = cells(config)
    if any(s.agent in RL_AGENTS for s in specs) and not rl_available():
        dropped = sorted({s.agent for s in specs if s.agent in RL_AGENTS})
        hint = 'pip install -e ".[rl]"'
        notes.append(f"{', '.join(dropped)} skipped: torch / stable-baselines3 not installed ({hint})")
        specs = [s for s in specs if s.agent not in RL_AGENTS]
    results: dict[str, dict[str, Any]] = {}
    if not fresh:
        for s in specs:
            res = _stored(cell_dir / f"{s.key()}.json", s)
            if res is not None:
                results[s.key()] = res
    todo = [s for s in specs if s.key() not in results]
    resumed = len(specs) - len(todo)
    workers = workers or os.cpu_count() or 1
    where = f"Ray at {ray_address}" if ray_address else f"{min(workers, max(1, len(todo)))} process(es)"
    log(f"{config.name}: {len(specs)} cells, {resumed} already done in {cell_dir}, {len(todo)} to run on {where}")
    stream = _ray(todo, ray_address, workers) if ray_address else _local(todo, workers)
    bar = progress(total=len(todo), desc=f"{config.name} cells", disable=not show_progress)
    skipped = set()
    for res in stream:
        if res["episodes"]:
            _write_atomic(cell_dir / f"{res['key']}.json", json.dumps(res, indent=1) + "\n")
        else:
            skipped.add(res["key"])
        results[res["key"]] = res
        bar.update(1)
    bar.close()
    seen = set(notes)
    for s in specs:  # the cells' notes in cell order; an OC plan's once (each worker plans, in its own time)
        for n in results[s.key()]["notes"]:
            key = n.split(" in ")[0] if ": OC plan " in n else n
            if key not in seen:
                seen.add(key)
                notes.append(n)
    rows = [r for s in specs for r in results[s.key()]["episodes"]]
    write_episodes_csv(rows, out / "episodes.csv")
    summary = RunSummary(
        out=out, cells=len(specs), run=len(todo) - len(skipped), resumed=resumed, skipped=len(skipped),
        episodes=len(rows), wall_s=time.perf_counter() - t0, notes=tuple(notes), files=(out / "episodes.csv",),
    )  # fmt: skip
    return summary, rows


def write_episodes_csv(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    """``episodes.csv``: :data:`EPISODE_COLUMNS`, floats as Python writes them (round-trip exact)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(EPISODE_COLUMNS), extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


def read_episodes_csv(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of an ``episodes.csv`` with their types back (for :func:`summarise` of a finished run)."""
    ints = ("seed", "episode", "reset_seed", "reached", "goal")
    floats = ("magnitude", "J", "J_tracking", "J_control", "success", "q_rms", "progress", "gripper_miss")
    out = []
    for r in csv.DictReader(open(path, newline="")):
        d: dict[str, Any] = dict(r)
        for k in ints:
            d[k] = int(d[k])
        for k in floats:
            d[k] = float(d[k]) if k in d and d[k] != "" else float("nan")
        d["terminated"] = d["terminated"] == "True"
        out.append(d)
    return out


# ------------------------------------------------------------------------------------------------------ statistics
def _score_matrix(rs: Sequence[Mapping[str, Any]], value: Callable[[Mapping[str, Any]], float]) -> np.ndarray:
    """``(seeds, strata)`` of ``value(row)``: one row per seed, one column per (condition, magnitude, episode) slot;
    a ragged set (cells of several configs) is one stratum of all the rows."""
    seeds = sorted({r["seed"] for r in rs})
    slots = list(dict.fromkeys((r["condition"], r["magnitude"], r["episode"]) for r in rs))
    col = {k: i for i, k in enumerate(slots)}
    scores = np.full((len(seeds), len(slots)), np.nan)
    for r in rs:
        scores[seeds.index(r["seed"]), col[r["condition"], r["magnitude"], r["episode"]]] = value(r)
    if np.isnan(scores).any() or len(rs) != scores.size:
        scores = np.array([value(r) for r in rs])[:, None]
    return scores


def summarise(
    rows: Sequence[Mapping[str, Any]],
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    backend: str = "numpy",
) -> list[dict[str, Any]]:
    """One record per (env, agent, condition, magnitude), in the rows' order: the IQM of J and its bootstrap CI
    over the seeds (:func:`baselines.stats.estimate` of the seeds x episodes matrix), seeds, episodes, the success
    fraction (episodes that meet the env's ``success_criterion``), for tasks with switches the fraction of
    the switches reached (``events``), and the graded score (:class:`GradedScore`) with the same statistics as J:
    ``progress`` (IQM of the fraction of the task done, ``progress_low`` / ``progress_high`` its CI) and
    ``gripper_miss`` (the brachiators: IQM of the closest approach to the bar not grasped, m; else ``nan``)."""
    from baselines.stats import estimate

    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["env"], r["agent"], r["condition"], r["magnitude"]), []).append(r)
    out = []
    for (env, agent, family, mag), rs in groups.items():
        scores = _score_matrix(rs, lambda r: r["J"])
        est = estimate(scores, reps=reps, confidence=confidence, seed=seed, backend=backend)
        goal = sum(r["goal"] for r in rs)
        out.append(
            {
                "env": env,
                "agent": agent,
                "condition": family,
                "magnitude": mag,
                "label": rs[0]["label"],
                "iqm": est.iqm,
                "ci_low": est.low,
                "ci_high": est.high,
                "seeds": len({r["seed"] for r in rs}),
                "episodes": len(rs),
                "success": float(np.mean([r["success"] for r in rs])),
                "events": (sum(r["reached"] for r in rs) / goal) if goal else float("nan"),
                "goal_events": rs[0]["goal"],
                "J_mean": float(np.mean([r["J"] for r in rs])),
                **graded_estimates(rs, reps, confidence, seed, backend),
            }
        )
    return out


#: the graded scores of :class:`GradedScore`, as ``(episode column, record key prefix)``
GRADED = (("progress", "progress"), ("gripper_miss", "miss"))


def graded_estimates(
    rs: Sequence[Mapping[str, Any]], reps: int = 2000, confidence: float = 0.95, seed: int = 0, backend: str = "numpy"
) -> dict[str, float]:
    """The IQM and bootstrap CI over the seeds (:func:`baselines.stats.estimate`, as J's) of each graded score of
    the episodes ``rs``: ``{"progress", "progress_low", "progress_high", "miss", "miss_low", "miss_high"}``; ``nan``
    for a score the episodes do not have (``gripper_miss`` off the brachiators; rows of an older run)."""
    from baselines.stats import estimate

    out: dict[str, float] = {}
    for col, key in GRADED:
        values = [float(r.get(col, float("nan"))) for r in rs]
        if not values or not np.isfinite(values).all():
            out.update({key: float("nan"), f"{key}_low": float("nan"), f"{key}_high": float("nan")})
            continue
        est = estimate(_score_matrix(rs, lambda r, c=col: float(r[c])), reps=reps, confidence=confidence, seed=seed,
                       backend=backend)  # fmt: skip
        out.update({key: est.iqm, f"{key}_low": est.low, f"{key}_high": est.high})
    return out


def reference_costs(summary: Sequence[Mapping[str, Any]], agent: str = REFERENCE_AGENT) -> dict[str, float]:
    """``J_ref`` per env, the denominator of the normalised cost ``J / J_ref``: the IQM of J of ``agent`` (the OC
    closed loop: the planned feedback law on the model it was planned on) under the nominal condition. An env
    without that record has no normalised cost."""
    return {r["env"]: float(r["iqm"]) for r in summary if r["agent"] == agent and r["condition"] == "nominal"}


def _pooled(
    rs: Sequence[Mapping[str, Any]], j_ref: float | None, reps: int, confidence: float, seed: int, backend: str
) -> dict[str, Any]:
    """Success fraction, normalised cost (IQM of J / J_ref, with its CI over seeds) and graded score
    (:func:`graded_estimates`) of a set of episodes."""
    from baselines.stats import estimate

    out: dict[str, Any] = {"success": float(np.mean([r["success"] for r in rs])), "episodes": len(rs),
                           "seeds": len({r["seed"] for r in rs}), "goal_events": rs[0].get("goal", 0),
                           **graded_estimates(rs, reps, confidence, seed, backend)}  # fmt: skip
    if j_ref is None or not j_ref > 0:
        return {**out, "norm": float("nan"), "norm_low": float("nan"), "norm_high": float("nan")}
    est = estimate(_score_matrix(rs, lambda r: r["J"] / j_ref), reps=reps, confidence=confidence, seed=seed,
                   backend=backend)  # fmt: skip
    return {**out, "norm": est.iqm, "norm_low": est.low, "norm_high": est.high}


def sweep_summary(
    rows: Sequence[Mapping[str, Any]],
    ref: Mapping[str, float],
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    backend: str = "numpy",
) -> list[dict[str, Any]]:
    """One record per (env, agent, sweep family), in the rows' order: the magnitudes, the success fraction of all
    the family's episodes and their normalised cost (IQM of ``J / ref[env]`` over the seeds x (magnitude,
    episode) matrix, with its bootstrap CI over seeds)."""
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["env"], r["agent"], r["condition"]), []).append(r)
    return [
        {"env": env, "agent": agent, "condition": family,
         "magnitudes": tuple(sorted({r["magnitude"] for r in rs})),
         **_pooled(rs, ref.get(env), reps, confidence, seed, backend)}
        for (env, agent, family), rs in groups.items()
    ]  # fmt: skip


def training_seeds(rows: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str], str]:
    """Per (env, RL agent): how many training seeds are behind its numbers, in words (the distinct model files
    its cells ran: per-seed models ``seeds/..._seed<k>.zip``, or the one default model), and the evaluation
    seeds they ran under."""
    from baselines.compare import AGENT_LABELS

    by: dict[tuple[str, str], dict[int, str]] = {}
    shas: dict[tuple[str, str], set[str]] = {}
    for r in rows:
        if r.get("model"):
            by.setdefault((r["env"], r["agent"]), {})[r["seed"]] = r["model"]
            shas.setdefault((r["env"], r["agent"]), set()).add(r.get("model_sha") or r["model"])
    out = {}
    for (env, agent), seed_model in by.items():
        n_eval = len(seed_model)
        ev = f"{n_eval} evaluation seed{'s' if n_eval != 1 else ''}"
        per_seed = sorted({m for m in seed_model.values() if m.startswith("seeds/")})
        default = sorted({m for m in seed_model.values() if not m.startswith("seeds/")})
        name = AGENT_LABELS.get(agent, agent)
        if per_seed and default and len(shas[env, agent]) == len(per_seed):  # the default is one of the seeds
            missing = sorted(s for s, m in seed_model.items() if not m.startswith("seeds/"))
            out[env, agent] = (f"{name}: {len(per_seed)} training seeds (per-seed models seeds/; evaluation seed(s) "
                               f"{', '.join(map(str, missing))} run the default model {default[0]}, the same file as "
                               f"one of them) under {ev}")  # fmt: skip
        elif not per_seed:
            out[env, agent] = f"{name}: 1 training seed (the default model {default[0]}) under {ev}"
        elif not default:
            n = len(per_seed)
            out[env, agent] = f"{name}: {n} training seed{'s' if n != 1 else ''} (per-seed models seeds/) under {ev}"
        else:
            missing = sorted(s for s, m in seed_model.items() if not m.startswith("seeds/"))
            out[env, agent] = (f"{name}: {len(per_seed)} per-seed models and the default model {default[0]} "
                               f"(for evaluation seed(s) {', '.join(map(str, missing))}) under {ev}")  # fmt: skip
    return out


def _overlaps(recs: Sequence[Mapping[str, Any]]) -> list[tuple[str, str]]:
    from baselines.stats import intervals_overlap

    pairs = []
    for i, a in enumerate(recs):
        for b in recs[i + 1 :]:
            if intervals_overlap((a["ci_low"], a["ci_high"]), (b["ci_low"], b["ci_high"])):
                pairs.append((a["agent"], b["agent"]))
    return pairs


def _fmt_estimate(r: Mapping[str, Any], per_cell_n: bool) -> str:
    s = f"{fmt_sig(r['iqm'], 4)} [{fmt_sig(r['ci_low'], 4)}, {fmt_sig(r['ci_high'], 4)}]"
    if r["goal_events"]:  # tasks with switches: the switches (bars, touchdowns and lift-offs) reached too
        s += f" ({100 * r['success']:.0f} %; {100 * r['events']:.0f} % of switches)"
    else:
        s += f" ({100 * r['success']:.0f} %)"
    if per_cell_n:
        s += f" (n = {r['seeds']}x{r['episodes'] // max(1, r['seeds'])})"
    return s


def _fmt_progress(rec: Mapping[str, Any], ci: bool = True) -> str:
    """The IQM of the fraction of the task done (%), with its CI."""
    if not np.isfinite(rec.get("progress", float("nan"))):
        return "-"
    s = f"{100 * rec['progress']:.0f} %"
    return s + (f" [{100 * rec['progress_low']:.0f}, {100 * rec['progress_high']:.0f}]" if ci else "")


def _fmt_miss(rec: Mapping[str, Any], ci: bool = True) -> str:
    """The IQM of the closest gripper approach to the bar not grasped (m, to the mm), with its CI."""
    if not np.isfinite(rec.get("miss", float("nan"))):
        return "-"
    s = f"{rec['miss']:.3f}"
    return s + (f" [{rec['miss_low']:.3f}, {rec['miss_high']:.3f}]" if ci else "") + " m"


def _fmt_graded(rec: Mapping[str, Any], miss: bool, ci: bool = True) -> str:
    """``done P % [CI]`` and, for a brachiator, ``· miss D [CI] m``."""
    s = "done " + _fmt_progress(rec, ci)
    return s + (f" · miss {_fmt_miss(rec, ci)}" if miss else "")


GRADED_SCORE = (
    "Graded score (ranks the agents that fail, beside the binary success): *done* = the fraction of the task done "
    "per episode (the goal events reached of those the task has: bars grasped, the hopper's touchdowns and "
    "lift-offs), *miss* (the brachiators) = the closest approach of the free gripper to the bar the episode was "
    "swinging to when it ended (the first bar not grasped; 0 m once every bar is grasped), over its states at the "
    "control steps and at its events; IQM over the episodes [CI over the seeds], as J."
)


def _fmt_norm(rec: Mapping[str, Any], ci: bool = True) -> str:
    if not np.isfinite(rec["norm"]):
        return "-"
    s = fmt_sig(rec["norm"], 3)
    return s + (f" [{fmt_sig(rec['norm_low'], 3)}, {fmt_sig(rec['norm_high'], 3)}]" if ci else "")


def _is_mismatch(family: str) -> bool:
    from baselines.compare import FAMILIES

    return family not in FAMILIES


def _fmt_magnitudes(family: str, mags: Sequence[float]) -> str:
    if family in ("nominal", "paper_pushes"):
        return "-"
    if _is_mismatch(family):
        return ", ".join(f"x{1 + m:g}" for m in mags)
    return ", ".join(f"{m:g}" for m in mags)


NORMALISED_COST = (
    "Normalised cost = J / J_ref, J_ref = the IQM of J of the OC closed loop (the feedback law planned on the "
    "env's nominal model) under the nominal condition on the same env: 1 is the planned law's nominal cost, lower "
    "is better, and the ratio compares envs whose costs differ by orders of magnitude. An episode that fails early "
    "(a fall) can cost less than one that finishes: read the cost with the success fraction."
)


def report(
    summary: Sequence[Mapping[str, Any]],
    agents: Sequence[str],
    confidence: float = 0.95,
    header: Sequence[str] = (),
    sweeps: Sequence[Mapping[str, Any]] = (),
    criteria: Mapping[str, str] | None = None,
    ref: Mapping[str, float] | None = None,
    seeds_text: Mapping[tuple[str, str], str] | None = None,
) -> str:
    """The markdown report: per env its success criterion (``criteria``), the normalised cost's reference
    (``ref``), the RL models' training seeds (``seeds_text``), a table (sweeps down, agents across) of the success
    fraction and the normalised cost (``sweeps``, :func:`sweep_summary`), then a table (conditions down, agents
    across) of ``IQM [CI] (success %)`` of J, the seeds and episodes behind each number, and per condition the
    agents whose intervals overlap; for a task with switches the graded score (:class:`GradedScore`: the fraction
    of the task done, and for a brachiator the closest gripper approach to the bar not grasped) in the sweep table
    and in a table of its own per condition, IQM [CI]."""
    from baselines.compare import AGENT_LABELS

    pct = f"{100 * confidence:g} %"
    out = [*header]
    for env_id in dict.fromkeys(r["env"] for r in summary):
        er = [r for r in summary if r["env"] == env_id]
        names = [a for a in agents if any(r["agent"] == a for r in er)]
        heads = " | ".join(AGENT_LABELS.get(a, a) for a in names)
        ns = {(r["seeds"], r["episodes"]) for r in er}
        per_cell = len(ns) > 1
        goals = any(r["goal_events"] for r in er)
        out += ["", f"## {env_id.split('/')[-1]}", ""]
        if criteria and env_id in criteria:
            out.append(f"Success (the env's `success_criterion`): {criteria[env_id]}.")
        if ref is not None:
            j = ref.get(env_id)
            none = f"No normalised cost: the run has no {AGENT_LABELS[REFERENCE_AGENT]} nominal condition."
            out.append(f"{NORMALISED_COST} Here J_ref = {fmt_sig(j, 4)}." if j else none)
        rl = [seeds_text[env_id, a] for a in names if seeds_text and (env_id, a) in seeds_text]
        if rl:
            out.append("RL models: " + "; ".join(rl) + ".")
        # the graded score where the task has switches (a tracking task's progress is 1 but for a failure)
        graded = goals and any(np.isfinite(r.get("progress", float("nan"))) for r in er)
        miss = graded and any(np.isfinite(r.get("miss", float("nan"))) for r in er)
        if graded:
            out.append(GRADED_SCORE if miss else GRADED_SCORE.split(", *miss*")[0] + "; IQM over the episodes [CI "
                       "over the seeds], as J.")  # fmt: skip
        es = [w for w in sweeps if w["env"] == env_id]
        if es:
            out += ["", "### Per sweep: success fraction and normalised cost" + (", graded score" if graded else ""),
                    "", f"Each cell: the fraction of the sweep's episodes (all its magnitudes) that succeed, then the "
                    f"IQM of J / J_ref over them [{pct} stratified bootstrap CI over the seeds]"
                    + ("; then the IQM of the graded score over them (done, miss)" if miss else
                       "; then the IQM of the fraction of the task done over them" if graded else "")
                    + ".", "", f"| sweep | magnitudes | {heads} |", "|---" * (len(names) + 2) + "|"]  # fmt: skip
            for family in dict.fromkeys(w["condition"] for w in es):
                recs = {w["agent"]: w for w in es if w["condition"] == family}
                mags = next(iter(recs.values()))["magnitudes"]
                cells_ = [f"{100 * recs[a]['success']:.0f} % · {_fmt_norm(recs[a])}"
                          + (f" · {_fmt_graded(recs[a], miss, ci=False)}" if graded else "") if a in recs else "-"
                          for a in names]  # fmt: skip
                out.append(f"| {family} | {_fmt_magnitudes(family, mags)} | " + " | ".join(cells_) + " |")
            out += ["", "### Per condition: IQM [CI] of J", ""]
        if per_cell:
            what = "n = seeds x episodes per seed, in brackets"
        else:
            n_seeds, n_eps = next(iter(ns))
            what = f"each number: {n_seeds} seeds x {n_eps // n_seeds} episodes = {n_eps} episodes"
        out.append(
            f"Cost J = minus the return (lower is better): interquartile mean [{pct} stratified bootstrap CI over the "
            f"seeds]; {what}; in brackets the fraction of the episodes that succeed"
            + ("; for tasks with switches, then the fraction of the switches reached" if goals else "")
            + ". The last column lists the agents whose intervals overlap (no clear order between them)."
        )
        out += ["", f"| condition | {heads} | overlapping CIs |", "|---" * (len(names) + 2) + "|"]
        for key in dict.fromkeys((r["condition"], r["magnitude"]) for r in er):
            recs = {r["agent"]: r for r in er if (r["condition"], r["magnitude"]) == key}
            cells_ = [_fmt_estimate(recs[a], per_cell) if a in recs else "-" for a in names]
            pairs = _overlaps([recs[a] for a in names if a in recs])
            lap = "; ".join(f"{AGENT_LABELS.get(a, a)} ~ {AGENT_LABELS.get(b, b)}" for a, b in pairs) or "none"
            label = next(iter(recs.values()))["label"]
            out.append(f"| {label} | " + " | ".join(cells_) + f" | {lap} |")
        if graded:
            out += ["", "### Per condition: graded score", "",
                    f"Each cell: the IQM [{pct} stratified bootstrap CI over the seeds] of the fraction of the task "
                    "done" + (" and of the closest gripper approach to the bar not grasped" if miss else "")
                    + " (see above).", "", f"| condition | {heads} |", "|---" * (len(names) + 1) + "|"]  # fmt: skip
            for key in dict.fromkeys((r["condition"], r["magnitude"]) for r in er):
                recs = {r["agent"]: r for r in er if (r["condition"], r["magnitude"]) == key}
                cells_ = [_fmt_graded(recs[a], miss) if a in recs else "-" for a in names]
                out.append(f"| {next(iter(recs.values()))['label']} | " + " | ".join(cells_) + " |")
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------------------------------ README headline
#: the README's generated table sits between these (the name: the config's)
README_BEGIN = "<!-- benchmark-table: {name} (generated: {command}) -->"
README_END = "<!-- /benchmark-table -->"
README_HEADER = (
    "| env | agent | nominal J: IQM [95 % CI] | success, all conditions | normalised cost, all conditions | "
    "RL training seeds |",
    "|---|---|---|---|---|---|",
)
#: where ``--readme README.md`` copies the full report, relative to the README's folder
REPORT_COPY = "baselines/reports/{name}.md"


def headline(
    rows: Sequence[Mapping[str, Any]],
    summary: Sequence[Mapping[str, Any]],
    agents: Sequence[str],
    ref: Mapping[str, float],
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Per (env, agent), in the config's agent order: the nominal IQM of J and its CI, the success fraction and the
    normalised cost (IQM of J / J_ref) of all its episodes under all conditions, the RL training seeds."""
    out = []
    for env_id in dict.fromkeys(r["env"] for r in summary):
        for agent in agents:
            rs = [r for r in rows if r["env"] == env_id and r["agent"] == agent]
            nominal = [r for r in summary if (r["env"], r["agent"], r["condition"]) == (env_id, agent, "nominal")]
            if not rs or not nominal:
                continue
            models = {r["seed"]: r.get("model", "") for r in rs}
            n_train = len({r.get("model_sha") or r.get("model") for r in rs if r.get("model")})  # distinct trainings
            out.append({"env": env_id, "agent": agent, "nominal": nominal[0],
                        "training_seeds": n_train, "per_seed": any(m.startswith("seeds/") for m in models.values()),
                        **_pooled(rs, ref.get(env_id), reps, confidence, seed, "numpy")})  # fmt: skip
    return out


def readme_table(
    lines: Sequence[Mapping[str, Any]],
    config: BenchmarkConfig,
    rows: Sequence[Mapping[str, Any]],
    command: str,
) -> str:
    """The README's block: the markers, what the numbers are (seeds x episodes, conditions, the definitions), the
    :data:`README_HEADER` table of :func:`headline`'s records, and a link to the full report."""
    from baselines.compare import AGENT_LABELS

    per_env = []
    for env_id in dict.fromkeys(r["env"] for r in rows):
        er = [r for r in rows if r["env"] == env_id]
        n_cond = len({(r["condition"], r["magnitude"]) for r in er})
        per_env.append(f"`{env_id.split('/')[-1]}` {n_cond} conditions")
    body = [
        README_BEGIN.format(name=config.name, command=command),
        f"Config `{config.name}`: {len(config.seeds)} seeds x {config.episodes} episode{'s' * (config.episodes != 1)} "
        "per (agent, condition); "
        f"{', '.join(per_env)}. Nominal J: IQM [{100 * config.confidence:g} % stratified bootstrap CI over seeds]. "
        "Success: the fraction of all the agent's episodes (every condition) that meet the env's "
        "`success_criterion`. Normalised cost: the IQM over the same episodes of J / J_ref, J_ref = the OC closed "
        "loop's nominal IQM J on the same env (1 = the planned feedback law's nominal cost). "
        f"Full report (per sweep and per condition): [{REPORT_COPY.format(name=config.name)}]"
        f"({REPORT_COPY.format(name=config.name)}).",
        "",
        *README_HEADER,
    ]
    for h in lines:
        n = h["nominal"]
        nominal = f"{fmt_sig(n['iqm'], 4)} [{fmt_sig(n['ci_low'], 4)}, {fmt_sig(n['ci_high'], 4)}]"
        if h["training_seeds"]:
            ts = f"{h['training_seeds']}" + (" (per-seed models)" if h["per_seed"] else " (the default model)")
        else:
            ts = "-"
        body.append(f"| {h['env'].split('/')[-1]} | {AGENT_LABELS.get(h['agent'], h['agent'])} | {nominal} | "
                    f"{100 * h['success']:.0f} % | {_fmt_norm(h, ci=False)} | {ts} |")  # fmt: skip
    return "\n".join([*body, README_END]) + "\n"


def write_readme(readme: str | os.PathLike, block: str, name: str) -> Path:
    """Replace the README's block of config ``name`` (from its ``<!-- benchmark-table: name ...-->`` line to
    :data:`README_END`, inclusive) by ``block``.

    Raises:
        ValueError: the README has no such block."""
    import re

    path = Path(readme)
    text = path.read_text()
    pat = re.compile(r"<!-- benchmark-table: " + re.escape(name) + r"\b[^\n]*-->\n.*?" + re.escape(README_END) + r"\n",
                     re.S)  # fmt: skip
    if not pat.search(text):
        raise ValueError(f"{path} has no '<!-- benchmark-table: {name} ... -->' ... '{README_END}' block")
    path.write_text(pat.sub(lambda m: block, text, count=1))
    return path


# ----------------------------------------------------------------------------------------------------------- plots
def plot_env(summary: Sequence[Mapping[str, Any]], env_id: str, out: Path, confidence: float = 0.95) -> Path:
    """``benchmark_<EnvName>.png``: the IQM of J per condition (x) with its CI, the agents side by side."""
    from baselines.compare import AGENT_LABELS, AGENT_STYLES

    plt = pyplot()
    er = [r for r in summary if r["env"] == env_id]
    keys = list(dict.fromkeys((r["condition"], r["magnitude"]) for r in er))
    labels = [next(r["label"] for r in er if (r["condition"], r["magnitude"]) == k) for k in keys]
    agents = list(dict.fromkeys(r["agent"] for r in er))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.75 * len(keys) + 3.0), 4.2))
    width = 0.8 / max(1, len(agents))
    for j, agent in enumerate(agents):
        pts = [(keys.index((r["condition"], r["magnitude"])), r) for r in er if r["agent"] == agent]
        x = np.array([i for i, _ in pts]) + (j - (len(agents) - 1) / 2) * width
        y = np.array([r["iqm"] for _, r in pts])
        err = np.array([[r["iqm"] - r["ci_low"] for _, r in pts], [r["ci_high"] - r["iqm"] for _, r in pts]])
        style = {k: v for k, v in AGENT_STYLES.get(agent, {}).items() if k in ("color", "marker", "ms", "mfc")}
        ax.errorbar(x, y, yerr=np.maximum(err, 0), ls="none", capsize=2, label=AGENT_LABELS.get(agent, agent), **style)
    for i in range(1, len(keys)):  # a faint line between the conditions
        ax.axvline(i - 0.5, color="0.88", lw=0.8, zorder=0)
    if all(r["ci_low"] > 0 for r in er):
        ax.set_yscale("log")
    ax.set_xticks(range(len(keys)), labels, rotation=35, ha="right", fontsize=8)
    ax.set_ylabel("cost J (IQM; lower is better)")
    ax.set_title(f"{env_id.split('/')[-1]}: IQM of J with {100 * confidence:g} % bootstrap CI over seeds", fontsize=10)
    ax.grid(True, which="both", axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    fig.tight_layout()
    return save_figure(fig, out, f"benchmark_{env_id.split('/')[-1]}.png", dpi=110)


def plot_summary(
    summary: Sequence[Mapping[str, Any]], env_id: str, out: Path, ref: Mapping[str, float], confidence: float = 0.95
) -> Path:
    """``benchmark_<EnvName>_summary.png``: per sweep family (a column), the success fraction (top) and the
    normalised cost J / J_ref (bottom, log scale, IQM with its CI) vs the magnitude, one line per agent; each line
    starts at the nominal condition (magnitude 0)."""
    from baselines.compare import AGENT_LABELS, AGENT_STYLES, FAMILY_TITLES, family_axis

    plt = pyplot()
    base = gym.make(env_id).unwrapped  # the sweeps' axes in its model's units
    er = [r for r in summary if r["env"] == env_id]
    fams = [f for f in dict.fromkeys(r["condition"] for r in er) if f not in ("nominal", "paper_pushes")]
    agents = list(dict.fromkeys(r["agent"] for r in er))
    j_ref = ref.get(env_id)
    ncol = max(1, min(5, len(fams)))
    nblk = -(-max(1, len(fams)) // ncol)
    fig, axes = plt.subplots(2 * nblk, ncol, figsize=(3.1 * ncol + 2.0, 4.4 * nblk + 0.6), squeeze=False)
    handles = {}
    for k in range(nblk * ncol):
        top, bot = axes[2 * (k // ncol), k % ncol], axes[2 * (k // ncol) + 1, k % ncol]
        if k >= len(fams):
            top.axis("off")
            bot.axis("off")
            continue
        fam = fams[k]
        scale = 100.0 if _is_mismatch(fam) else 1.0
        mags = sorted({r["magnitude"] for r in er if r["condition"] in (fam, "nominal")})
        span = (max(mags) - min(mags)) * scale or 1.0
        for j, agent in enumerate(agents):
            pts = sorted((r for r in er if r["agent"] == agent and r["condition"] in (fam, "nominal")),
                         key=lambda r: r["magnitude"])  # fmt: skip
            x = np.array([r["magnitude"] for r in pts]) * scale + (j - (len(agents) - 1) / 2) * 0.012 * span
            st = AGENT_STYLES.get(agent, {})
            h = top.plot(x, [100 * r["success"] for r in pts], label=AGENT_LABELS.get(agent, agent), **st)[0]
            handles.setdefault(agent, h)
            if j_ref:
                y = np.array([r["iqm"] for r in pts]) / j_ref
                err = np.array([[r["iqm"] - r["ci_low"] for r in pts], [r["ci_high"] - r["iqm"] for r in pts]]) / j_ref
                bot.errorbar(x, y, yerr=np.maximum(err, 0), capsize=2, **st)
        top.set_title(FAMILY_TITLES.get(fam, fam), fontsize=9)
        top.set_ylim(-5, 105)
        top.set_ylabel("success (%)", fontsize=8)
        bot.set_ylabel("J / J_ref (IQM)", fontsize=8)
        if j_ref and all(r["ci_low"] > 0 for r in er if r["condition"] in (fam, "nominal")):
            bot.set_yscale("log")
        bot.set_xlabel(family_axis(fam, base), fontsize=7)
        for ax in (top, bot):
            ax.grid(True, which="both", alpha=0.3)
            ax.tick_params(labelsize=7)
    fig.legend(list(handles.values()), [AGENT_LABELS.get(a, a) for a in handles], loc="center right", fontsize=8,
               frameon=False)  # fmt: skip
    what = f"J_ref = {fmt_sig(j_ref, 4)}, OC closed loop nominal" if j_ref else "no J_ref"
    fig.suptitle(f"{env_id.split('/')[-1]}: success fraction and normalised cost per sweep ({what}; "
                 f"{100 * confidence:g} % bootstrap CI over seeds)", fontsize=10)  # fmt: skip
    fig.tight_layout(rect=(0, 0, 1 - 1.9 / fig.get_figwidth(), 1))
    return save_figure(fig, out, f"benchmark_{env_id.split('/')[-1]}_summary.png", dpi=100)


# ------------------------------------------------------------------------------------------------------------- CLI
def _build_parser():
    p = parser(
        __doc__.split("\n")[0],
        epilog=FIGURES,
        prog="vsa-benchmark",
        out_default="outputs/benchmark/<config name>",
        fast_help="a smoke run of the config: its first 2 seeds, at most 2 episodes per seed",
    )
    p.add_argument("config", help="a TOML (or YAML) config file, or a shipped config's name (quick, full)")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="local processes (default: all cores)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the cells as Ray tasks on the cluster at ADDRESS ('auto': the running one; 'local': a "
                        "new local instance); needs the ray extra")  # fmt: skip
    p.add_argument("--fresh", action="store_true", help="rerun every cell (ignore the finished cells in --out)")
    p.add_argument(
        "--stats",
        choices=("numpy", "rliable"),
        default="numpy",
        help="bootstrap: baselines.stats' numpy implementation, or rliable's (stats extra; slower)",
    )
    p.add_argument("--dry-run", action="store_true", help="list the cells and episodes the config runs, run nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--readme", default=None, metavar="README",
                   help="write the headline table (per env and agent: nominal IQM J [CI], success, normalised cost) "
                        "between the README's '<!-- benchmark-table: CONFIG ... -->' and '<!-- /benchmark-table -->' "
                        f"lines, and copy report.md to {REPORT_COPY.format(name='CONFIG')} next to it")  # fmt: skip
    return p


def _dry_run(config: BenchmarkConfig) -> int:
    specs, notes = cells(config)
    for n in notes:
        print(f"note: {n}")
    print(f"{config.name}: {len(specs)} cells, {sum(s.episodes for s in specs)} episodes")
    for env_id in config.envs:
        es = [s for s in specs if s.env == env_id]
        conds = len({(s.condition, s.magnitude) for s in es})
        print(f"  {env_id}: {len({s.agent for s in es})} agents x {conds} conditions x {len(config.seeds)} seeds "
              f"= {len(es)} cells, {sum(s.episodes for s in es)} episodes")  # fmt: skip
    return 0


def run_and_report(
    config: BenchmarkConfig,
    out: Path,
    cmd: str,
    workers: int | None = None,
    ray_address: str | None = None,
    fresh: bool = False,
    show_progress: bool = True,
    backend: str = "numpy",
    json_path: Path | None = None,
    figures: bool = True,
    readme: str | os.PathLike | None = None,
) -> int:
    """Run the config (:func:`run_benchmark`), write ``report.md`` (printed), the JSON summary and the figures;
    with ``readme``, write :func:`readme_table` into that README and copy the report to :data:`REPORT_COPY` next to
    it (``vsa-benchmark quick --readme README.md``)."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401
    from baselines.compare import success_criterion

    summary, rows = run_benchmark(config, out, workers=workers, ray_address=ray_address, fresh=fresh,
                                  show_progress=show_progress)  # fmt: skip
    stats = summarise(rows, config.bootstrap_reps, config.confidence, config.bootstrap_seed, backend)
    ref = reference_costs(stats)
    sweeps = sweep_summary(rows, ref, config.bootstrap_reps, config.confidence, config.bootstrap_seed, backend)
    criteria = {}
    for env_id in dict.fromkeys(r["env"] for r in stats):
        env = gym.make(env_id, **config.kwargs_of(env_id))
        criteria[env_id] = success_criterion(env)
        env.close()
    impl = "rliable" if backend == "rliable" else "baselines.stats (numpy)"
    header = [
        f"# Benchmark: {config.name}",
        "",
        *([config.description, ""] if config.description else []),
        f"Command: `{cmd}`; {summary.cells} cells ({summary.run} run, {summary.resumed} resumed from {out / 'cells'}), "
        f"{summary.episodes} episodes, {summary.wall_s:.0f} s. Bootstrap: {config.bootstrap_reps} replicates, seed "
        f"{config.bootstrap_seed}, {impl}.",
        "",
        *[f"- {n}" for n in summary.notes],
    ]
    md = report(stats, config.agents, config.confidence, header, sweeps, criteria, ref, training_seeds(rows))
    (out / "report.md").write_text(md)
    print(md)
    print(f"wrote {out / 'episodes.csv'}, {out / 'report.md'}")
    from baselines.reporting import write_json

    write_json(stats, json_path)
    if readme is not None and stats:
        lines = headline(rows, stats, config.agents, ref, config.bootstrap_reps, config.confidence,
                         config.bootstrap_seed)  # fmt: skip
        readme_cmd = f"vsa-benchmark {config.name} --readme {Path(readme).name}"
        path = write_readme(readme, readme_table(lines, config, rows, readme_cmd), config.name)
        copy = Path(readme).parent / REPORT_COPY.format(name=config.name)
        copy.parent.mkdir(parents=True, exist_ok=True)
        copy.write_text(md)
        print(f"wrote the headline table into {path}, the report to {copy}")
    if figures and stats:
        envs = list(dict.fromkeys(r["env"] for r in stats))

        def make() -> list[Path]:
            paths = [plot_env(stats, e, out, config.confidence) for e in envs]
            return paths + [plot_summary(stats, e, out, ref, config.confidence) for e in envs]

        figures_or_note(make)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _build_parser().parse_args(argv)
    cmd = command_line("python -m baselines.benchmark", argv)
    try:
        config = load_config(args.config)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.fast:
        config = config.replace(seeds=config.seeds[:2], episodes=min(config.episodes, 2))
    if args.ray:
        require("ray", "--ray")
    if args.stats == "rliable":
        require("rliable", "--stats rliable")
    if args.dry_run:
        return _dry_run(config)
    out = Path(str(args.out).replace("<config name>", config.name))
    return run_and_report(config, out, cmd, workers=args.workers, ray_address=args.ray, fresh=args.fresh,
                          show_progress=not args.no_progress, backend=args.stats, json_path=args.json,
                          figures=not args.no_figures, readme=args.readme)  # fmt: skip


if __name__ == "__main__":
    raise SystemExit(main())
