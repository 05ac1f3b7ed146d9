"""Benchmark runner: agents x envs x conditions x magnitudes x seeds from a config file, with IQM and bootstrap CIs.

A config (TOML, or YAML with PyYAML installed) names what to run; ``baselines/configs/`` ships ``quick`` (the
pendulums of ``vsa-compare --quick``) and ``full`` (every env, agent and condition)::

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

The report (:mod:`baselines.stats`): per env, the interquartile mean of the cost J over the seeds x episodes of
each (agent, condition), with a 95 % stratified bootstrap interval over the seeds (rliable's method), the seeds and
episodes behind each number, and which agents' intervals overlap.

Usage::

    vsa-benchmark quick                          # or python -m baselines.benchmark baselines/configs/quick.toml
    vsa-benchmark full --workers 2 --dry-run     # the cells and episodes it would run
    vsa-benchmark my.toml --ray auto             # on a running Ray cluster (pip install -e ".[ray]")
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baselines.reporting import command_line, figures_or_note, fmt_sig, parser, progress, pyplot, require, save_figure

__all__ = [
    "CONFIG_DIR",
    "BenchmarkConfig",
    "CellSpec",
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
]

#: the shipped configs (``vsa-benchmark quick`` is ``baselines/configs/quick.toml``)
CONFIG_DIR = Path(__file__).resolve().parent / "configs"
#: part of every cell's hash: bump it when what a cell computes changes, so that stored cells are not reused
CELL_VERSION = 1
#: the columns of ``episodes.csv``, in order
EPISODE_COLUMNS = (
    "env", "agent", "condition", "magnitude", "label", "seed", "episode", "reset_seed",
    "J", "J_tracking", "J_control", "success", "reached", "goal", "terminated", "failure",
)  # fmt: skip
_CONFIG_KEYS = {
    "name", "description", "envs", "agents", "conditions", "seeds", "episodes", "env_kwargs", "models",
    "replan_every", "bootstrap_reps", "bootstrap_seed", "confidence",
}  # fmt: skip

FIGURES = """files written to --out (default outputs/benchmark/<config name>):
  cells/<hash>.json              one finished cell (its spec and episodes): a rerun skips it
  episodes.csv                   one row per episode (agent, env, condition, magnitude, seed, episode, J, ...)
  report.md                      per env: IQM [95 % CI] of J per agent and condition, seeds and episodes, overlaps
figures written to --out:
  benchmark_<EnvName>.png        IQM and 95 % CI of J per condition, the agents side by side (log scale)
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


def cells(config: BenchmarkConfig) -> tuple[list[CellSpec], list[str]]:
    """The config's cells, in order (env, agent, condition, magnitude, seed), and notes on what was left out (a
    family an env does not have)."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401  (registers the envs)
    from baselines.compare import condition_families

    out, notes = [], []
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
                        )  # fmt: skip
                    )
    return out, notes


# -------------------------------------------------------------------------------------------------------- one cell
def episode_seeds(seed: int, n: int) -> list[int]:
    """The env reset seeds of a cell's ``n`` episodes: ``numpy.random.SeedSequence(seed)``'s first ``n`` words."""
    return [int(s) for s in np.random.SeedSequence(seed).generate_state(n, dtype=np.uint32)]


#: this process's agents and OC plans (a worker plans each env once): ``{(env, kwargs, models, replan): ...}``
_AGENTS: dict[tuple[Any, ...], tuple[Any, list[str]]] = {}
_PLANS: dict[tuple[Any, ...], dict[str, Any]] = {}


def _agent(spec: CellSpec, env: Any) -> tuple[Any, list[str]]:
    from baselines.compare import make_agents

    where = (spec.env, spec.env_kwargs, spec.models_dir, spec.replan_every)
    key = (*where, spec.agent)
    if key not in _AGENTS:
        models = Path(spec.models_dir) if spec.models_dir else None
        plans = _PLANS.setdefault(where, {})
        agents, notes = make_agents(env, spec.env, [spec.agent], models, spec.replan_every, plans)
        _AGENTS[key] = (agents.get(spec.agent), notes)
        return _AGENTS[key]
    return _AGENTS[key][0], []  # the notes (the OC plan's cost and time) once per process


def run_cell(spec: CellSpec) -> dict[str, Any]:
    """Run one cell: ``{"key", "spec", "episodes": [row per episode], "notes", "wall_s"}``; ``episodes`` is empty
    where the agent cannot run on the env (a missing RL zip; the receding horizon of a task that is not periodic),
    with a note saying why."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401  (registers the envs, in a fresh worker too)
    from baselines.compare import condition, condition_env, initial_states, rollout, success_rate

    t0 = time.perf_counter()
    kwargs = json.loads(json.dumps(dict(spec.env_kwargs)))  # the JSON values (lists, dicts) the config gave
    env0 = gym.make(spec.env, **kwargs)
    agent, notes = _agent(spec, env0)
    rows: list[dict[str, Any]] = []
    if agent is not None:
        cond = condition(env0, spec.condition, spec.magnitude)
        env = condition_env(spec.env, cond, kwargs)
        x0s = initial_states(env0, spec.episodes, spec.seed)
        for i, (x0, reset_seed) in enumerate(zip(x0s, episode_seeds(spec.seed, spec.episodes), strict=True)):
            r = rollout(env, agent, x0, reset_seed)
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
                    "success": float(success_rate([r])),
                    "reached": int(r["reached"]),
                    "goal": int(r["goal"]),
                    "terminated": bool(r["terminated"]),
                    "failure": "" if r["failure"] is None else str(r["failure"]),
                }
            )
        env.close()
    env0.close()
    return {"key": spec.key(), "spec": spec.to_json(), "episodes": rows, "notes": notes,
            "wall_s": time.perf_counter() - t0}  # fmt: skip


# ------------------------------------------------------------------------------------------------------- executors
def _local(specs: Sequence[CellSpec], workers: int) -> Iterable[dict[str, Any]]:
    """The cells' results as they finish: in this process with one worker, else a spawn process pool."""
    if workers <= 1 or len(specs) <= 1:
        for s in specs:
            yield run_cell(s)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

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
    floats = ("magnitude", "J", "J_tracking", "J_control", "success")
    out = []
    for r in csv.DictReader(open(path, newline="")):
        d: dict[str, Any] = dict(r)
        for k in ints:
            d[k] = int(d[k])
        for k in floats:
            d[k] = float(d[k])
        d["terminated"] = d["terminated"] == "True"
        out.append(d)
    return out


# ------------------------------------------------------------------------------------------------------ statistics
def summarise(
    rows: Sequence[Mapping[str, Any]],
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
    backend: str = "numpy",
) -> list[dict[str, Any]]:
    """One record per (env, agent, condition, magnitude), in the rows' order: the IQM of J and its bootstrap CI
    over the seeds (:func:`baselines.stats.estimate` of the seeds x episodes matrix), seeds, episodes, success."""
    from baselines.stats import estimate

    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["env"], r["agent"], r["condition"], r["magnitude"]), []).append(r)
    out = []
    for (env, agent, family, mag), rs in groups.items():
        seeds = sorted({r["seed"] for r in rs})
        n_ep = max(r["episode"] for r in rs) + 1
        scores = np.full((len(seeds), n_ep), np.nan)
        for r in rs:
            scores[seeds.index(r["seed"]), r["episode"]] = r["J"]
        if np.isnan(scores).any():  # a ragged group (cells of several configs): one stratum of all the episodes
            scores = np.array([r["J"] for r in rs])[:, None]
        est = estimate(scores, reps=reps, confidence=confidence, seed=seed, backend=backend)
        goal = sum(r["goal"] for r in rs)
        success = (sum(r["reached"] for r in rs) / goal) if goal else float(np.mean([r["success"] for r in rs]))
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
                "seeds": len(seeds),
                "episodes": len(rs),
                "success": success,
                "goal_events": rs[0]["goal"],
                "J_mean": float(np.mean(scores)),
            }
        )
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
    if r["goal_events"]:
        s += f" ({100 * r['success']:.0f} %)"
    if per_cell_n:
        s += f" (n = {r['seeds']}x{r['episodes'] // max(1, r['seeds'])})"
    return s


def report(
    summary: Sequence[Mapping[str, Any]],
    agents: Sequence[str],
    confidence: float = 0.95,
    header: Sequence[str] = (),
) -> str:
    """The markdown report: per env a table (conditions down, agents across) of ``IQM [CI]`` of J, the seeds and
    episodes behind each number, and per condition the agents whose intervals overlap."""
    from baselines.compare import AGENT_LABELS

    pct = f"{100 * confidence:g} %"
    out = [*header]
    for env_id in dict.fromkeys(r["env"] for r in summary):
        er = [r for r in summary if r["env"] == env_id]
        names = [a for a in agents if any(r["agent"] == a for r in er)]
        ns = {(r["seeds"], r["episodes"]) for r in er}
        per_cell = len(ns) > 1
        goals = any(r["goal_events"] for r in er)
        out += ["", f"## {env_id.split('/')[-1]}", ""]
        if per_cell:
            what = "n = seeds x episodes per seed, in brackets"
        else:
            n_seeds, n_eps = next(iter(ns))
            what = f"each number: {n_seeds} seeds x {n_eps // n_seeds} episodes = {n_eps} episodes"
        out.append(
            f"Cost J = minus the return (lower is better): interquartile mean [{pct} stratified bootstrap CI over the "
            f"seeds]; {what}"
            + ("; for tasks with switches, the switches reached of those to reach in brackets" if goals else "")
            + ". The last column lists the agents whose intervals overlap (no clear order between them)."
        )
        out += ["", "| condition | " + " | ".join(AGENT_LABELS.get(a, a) for a in names) + " | overlapping CIs |",
                "|---" * (len(names) + 2) + "|"]  # fmt: skip
        for key in dict.fromkeys((r["condition"], r["magnitude"]) for r in er):
            recs = {r["agent"]: r for r in er if (r["condition"], r["magnitude"]) == key}
            cells_ = [_fmt_estimate(recs[a], per_cell) if a in recs else "-" for a in names]
            pairs = _overlaps([recs[a] for a in names if a in recs])
            lap = "; ".join(f"{AGENT_LABELS.get(a, a)} ~ {AGENT_LABELS.get(b, b)}" for a, b in pairs) or "none"
            label = next(iter(recs.values()))["label"]
            out.append(f"| {label} | " + " | ".join(cells_) + f" | {lap} |")
    return "\n".join(out) + "\n"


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
    summary, rows = run_benchmark(config, out, workers=args.workers, ray_address=args.ray, fresh=args.fresh,
                                  show_progress=not args.no_progress)  # fmt: skip
    stats = summarise(rows, config.bootstrap_reps, config.confidence, config.bootstrap_seed, args.stats)
    impl = "rliable" if args.stats == "rliable" else "baselines.stats (numpy)"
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
    md = report(stats, config.agents, config.confidence, header)
    (out / "report.md").write_text(md)
    print(md)
    print(f"wrote {out / 'episodes.csv'}, {out / 'report.md'}")
    from baselines.reporting import write_json

    write_json(stats, args.json)
    if not args.no_figures and stats:
        envs = list(dict.fromkeys(r["env"] for r in stats))
        figures_or_note(lambda: [plot_env(stats, e, out, config.confidence) for e in envs])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
