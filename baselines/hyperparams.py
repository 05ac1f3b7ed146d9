"""Every RL-baseline hyperparameter, in one place: one frozen dataclass per algorithm, one entry per env.

Starting point: rl-baselines3-zoo's settings for Gymnasium's ``Pendulum-v1`` (a torque pendulum with a
200-step episode, which is the closest standard task):

* SAC (zoo ``hyperparams/sac.yml``): 20k steps, ``learning_rate=1e-3``, everything else SB3's defaults
  (buffer 1e6, batch 256, gamma 0.99, tau 0.005, learning_starts 100, train_freq 1, gradient_steps 1,
  ent_coef "auto", net_arch [256, 256]).
* PPO (zoo ``hyperparams/ppo.yml``): 1e5 steps, ``n_envs=4, n_steps=1024, gae_lambda=0.95, gamma=0.9,
  n_epochs=10, ent_coef=0.0, learning_rate=1e-3, clip_range=0.2, use_sde=True, sde_sample_freq=4``
  (batch 64 and the rest SB3's defaults).

What we change, and why:

* ``reward_scale`` (training only, :func:`baselines.train.make_train_env`, a fixed factor on the
  reward): 0.01 for PPO, and for SAC on ``PendulumVSA-v0`` (SAC on ``PendulumTrack-v0``, whose returns
  stay within Pendulum-v1's range, keeps 1). The env's reward is ``-h(x, u, t) dt`` with paper 1's
  ``Q = diag(1000, 1000)``: returns run from ~ -0.1 (optimal, VSA) and ~ -6 (optimal, torque pendulum)
  to ~ -1e4 for poor early policies on the VSA task (errors of several rad/s on a 9.4 rad/s
  reference), so the value targets are huge; scaled by 0.01 they are of order 1-100. SAC on
  ``PendulumVSA-v0``: eval J 66.4 with 0.01 vs 168.7 with 1 (25k steps, seed 0). Evaluation always
  reports the env's true cost ``J = -return``.
* PPO: the zoo's Pendulum-v1 settings failed on ``PendulumVSA-v0``: eval J 343 after 250k steps and
  1811 after 1M (the policy got worse with training). With ``learning_rate=3e-4`` (SB3's default),
  ``gamma=0.98``, ``use_sde=False``, ``batch_size=256`` and ``reward_scale=0.01`` it reached J = 5.84
  after 500k steps (160 s); on ``PendulumTrack-v0`` the same settings gave 11.6 vs 15.5 with the zoo's
  (500k vs 250k steps). One PPO configuration now serves both envs.
* ``init_q_std``, ``init_qdot_std`` (training only, :class:`baselines.train.PerturbInitialState`): the
  env always starts on the reference; training episodes start at it plus N(0, 0.1 rad) and
  N(0, 0.2 rad/s), twice the spread of the evaluation starts (``scripts/compare.py``), so the policy
  has seen where it will be tested (the OC agent gets the same starts, and handles them by feedback).
* ``gamma``: the tracking cost is nearly myopic (large Q), but undoing an error takes a fraction of a
  period (~0.2-0.5 s = 20-50 steps at dt = 0.01): gamma 0.98 (horizon ~50 steps) for both (zoo's 0.9
  for PPO was tuned for Pendulum-v1's swing-up with 0.05 s steps).
* ``buffer_size``: 200k, not 1e6 -- the budget never fills it and the shipped zip stays small (the
  buffer is not saved).
* ``learning_starts``: 1000 random steps (5 episodes) before SAC updates, not 100: a first batch that
  covers the whole phase of the reference.
* budgets: sized to this repo's CPU (2 cores, ``torch.set_num_threads(1)``): SAC ~75 steps/s, PPO with
  4 envs ~3000 steps/s; SAC 25k-30k steps (~6-8 min), PPO 500k steps (~2.5 min) per env.
* ``net_arch``: SAC keeps [256, 256]; PPO [64, 64] (SB3 default).

Searched with Optuna (:mod:`baselines.tune`; the studies, search spaces and every trial in ``baselines/tuning/``,
``summary.md`` there): PPO on both pendulums (10 and 6 trials of 60k steps), SAC on ``PendulumVSA-v0`` (8 trials
of 6k steps). A trial's budget is a fraction of the final one, so each study's best trial was then trained at the
final budget, and it lost there every time: PPO's best (gamma 0.95, [256, 256], reward scale 0.001) gave eval J
9.8 / 44.2 / 19.4 on ``PendulumVSA-v0`` (training seeds 0-2, 300k steps) and 21.1 on ``PendulumTrack-v0``
against the hand-set 5.84 and 11.6 (500k steps, a quarter of the CPU time with its [64, 64] net); SAC's best gave
268 against the hand-set 66.4 (25k steps each). So the hand-set values above stay (each study's JSON records
the choice and the evidence; ``tests/test_tune.py`` keeps this file equal to it). The brachiators and the hopper
were not searched: ``baselines/models/BUDGET.md`` says why.

The brachiators (``Brachiation-v0``, ``BrachiationSwingUp-v0``, ``BrachiationVSA-v0``): the env's reward is
minus paper 1's / 2's cost, whose large terms come only at the grasp (the gripper's miss, ``1e3``-``1e4`` per
m^2) or, when no grasp comes, at the episode's end (the failure cost: the same miss measured where the arm
is). What was tried on ``Brachiation-v0`` (PPO, seed 0, 150k steps; eval J of 5 episodes; zero action scores
8650, the OC agent 0.007): the pendulum settings (gamma 0.98) got worse with training (mean training return
-6.7e3 at 37k steps, -1.3e4 at 94k); ``gamma = 0.995`` (a horizon of ~200 steps, the length of a swing): eval
J 7110, no grasp; plus ``gripper_shaping = 1000`` (potential-based shaping ``Phi = -1000 |gripper - bar|``,
:class:`baselines.train.GripperShaping`, which keeps the optimal policy): training return -5.0e3 at 100k
steps. Those two are the brachiators' settings, with the budget of 300k PPO and 30k SAC steps (2 x the
pendulums' wall time: a brachiation step costs ~4x a pendulum step). Since the failure charge (issue 21) a miss
costs 1e4 whatever the approach, and PPO with these settings found no grasp in 6M steps (seeds 0-1); with a grasp
curriculum, ``capture_radius`` (training only: the training envs' disc 0.15 m, then 0.08 m, then the env's 0.05 m,
resumed stages of ``baselines.long_run``), it grasps on 10/10 held-out starts from 0.9M steps on
(``baselines/models/BUDGET.md``). The swing-ups from rest (``BrachiationSwingUp-v0``, ``BrachiationVSA-v0``) found
no grasp with the same curriculum (2.1M and 3.2M steps): the gripper's potential does not pay the pumping a swing
from rest needs (it first moves the gripper away from the bar). ``energy_shaping`` (training only) adds a
potential of the arm's energy, peaked at the energy of the grasp posture (:mod:`baselines.shaping`).

The hopper (``HopperVSA-v0``, 1 ms steps, a hop every ~490 steps, 100 hops per episode): ``gamma = 0.998`` (a
horizon of ~500 steps, one hop), ``reward_scale = 0.01`` (a fall was charged 10 per hop not completed, up to
~1e3, when this was set; since issue 21 it is also charged 1e4 per second of the planned hops left, up to ~5e5:
not retuned),
start perturbations of 0.01 (m, rad) and 0.05 (m/s, rad/s) on ``x, y, theta, phi`` and their rates (the
passive gait is unstable: larger starts fall at once), and the brachiators' budget. Not tuned further.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

__all__ = ["ALGOS", "PPOConfig", "SACConfig", "config_for", "parse_settings", "registered_env_ids"]

ALGOS = ("sac", "ppo")


#: config fields that are not SB3 constructor keywords
_NOT_SB3 = ("total_timesteps", "reward_scale", "n_envs", "net_arch", "init_q_std", "init_qdot_std", "gripper_shaping",
            "energy_shaping", "capture_radius", "n_hops", "plan_starts", "log_std_init", "impl")


def _sb3_kwargs(cfg: Any) -> dict[str, Any]:
    """The SB3 constructor keywords of a config: its fields less :data:`_NOT_SB3`, plus ``policy_kwargs``."""
    kw = {k: v for k, v in asdict(cfg).items() if k not in _NOT_SB3}
    kw["policy_kwargs"] = {"net_arch": list(cfg.net_arch)}
    if getattr(cfg, "log_std_init", 0.0):  # SB3's ActorCriticPolicy default is 0.0: passed only when set
        kw["policy_kwargs"]["log_std_init"] = float(cfg.log_std_init)
    return kw


@dataclass(frozen=True)
class SACConfig:
    """SAC hyperparameters (``stable_baselines3.SAC`` keywords, plus the budget and reward scale)."""

    total_timesteps: int = 25_000  # zoo Pendulum-v1: 20_000
    learning_rate: float = 1e-3  # zoo
    buffer_size: int = 200_000  # SB3/zoo: 1_000_000; the budget never fills it
    batch_size: int = 256  # SB3 default
    gamma: float = 0.98  # SB3 default 0.99: ~50-step horizon for tracking
    tau: float = 0.005  # SB3 default
    learning_starts: int = 1_000  # SB3 default 100
    train_freq: int = 1  # SB3 default
    gradient_steps: int = 1  # SB3 default
    ent_coef: str = "auto"  # SB3 default
    use_sde: bool = False  # SB3 default
    net_arch: tuple[int, ...] = (256, 256)  # SB3 default
    reward_scale: float = 1.0  # training only (see the module docstring)
    init_q_std: float = 0.1  # training only: initial-state noise (rad)
    init_qdot_std: float = 0.2  # training only: initial-state noise (rad/s)
    gripper_shaping: float = 0.0  # training only: potential-based shaping toward the bar (per m), 0 = off
    energy_shaping: float = 0.0  # training only: shaping by the arm's energy, peaked at the grasp's (baselines.shaping)
    capture_radius: float = 0.0  # training only: the training envs' grasp capture radius (m), 0 = the env's own
    n_hops: int = 0  # training only: the hopper's training episodes' hops, 0 = the env's own
    plan_starts: float = 0.0  # training only: start along the OC agent's episode's last fraction (baselines.starts)
    n_envs: int = 1
    impl: str = "sb3"  # the library that trains: "sb3" or "sbx" (baselines.implementations; the model ships as SB3)

    def sb3_kwargs(self) -> dict[str, Any]:
        return _sb3_kwargs(self)


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (``stable_baselines3.PPO`` keywords, plus the budget and reward scale)."""

    total_timesteps: int = 500_000  # zoo Pendulum-v1: 100_000
    n_envs: int = 4  # zoo
    n_steps: int = 1024  # zoo
    batch_size: int = 256  # SB3 default 64
    gae_lambda: float = 0.95  # zoo
    gamma: float = 0.98  # zoo 0.9
    n_epochs: int = 10  # zoo
    ent_coef: float = 0.0  # zoo
    learning_rate: float = 3e-4  # zoo 1e-3 (collapsed on PendulumVSA-v0); SB3 default
    clip_range: float = 0.2  # zoo
    use_sde: bool = False  # zoo True
    sde_sample_freq: int = 4  # zoo (unused without gSDE)
    net_arch: tuple[int, ...] = (64, 64)  # SB3 default
    reward_scale: float = 0.01  # training only (see the module docstring)
    init_q_std: float = 0.1  # training only: initial-state noise (rad)
    init_qdot_std: float = 0.2  # training only: initial-state noise (rad/s)
    gripper_shaping: float = 0.0  # training only: potential-based shaping toward the bar (per m), 0 = off
    energy_shaping: float = 0.0  # training only: shaping by the arm's energy, peaked at the grasp's (baselines.shaping)
    capture_radius: float = 0.0  # training only: the training envs' grasp capture radius (m), 0 = the env's own
    n_hops: int = 0  # training only: the hopper's training episodes' hops, 0 = the env's own
    plan_starts: float = 0.0  # training only: start along the OC agent's episode's last fraction (baselines.starts)
    log_std_init: float = 0.0  # SB3 default: the policy's initial log standard deviation (policy_kwargs)
    impl: str = "sb3"  # the library that trains (baselines.implementations): SBX's PPO is no faster here

    def sb3_kwargs(self) -> dict[str, Any]:
        return _sb3_kwargs(self)


_DEFAULTS = {"sac": SACConfig(), "ppo": PPOConfig()}

#: the brachiators (see the module docstring): a long horizon (the reward comes at the grasp, 1.4-4.2 s =
#: 140-420 steps away), shaping toward the bar, and the budget of 300k PPO / 30k SAC steps
_BRACHIATION: dict[str, dict[str, Any]] = {
    "sac": {"gamma": 0.995, "reward_scale": 0.01, "gripper_shaping": 1000.0, "total_timesteps": 30_000},
    "ppo": {"gamma": 0.995, "gripper_shaping": 1000.0, "total_timesteps": 300_000},
}

#: the hopper (see the module docstring): a hop is ~490 steps of 1 ms, small start perturbations (the gait is
#: unstable), the brachiators' budget
_HOPPER: dict[str, dict[str, Any]] = {
    algo: {"gamma": 0.998, "reward_scale": 0.01, "init_q_std": 0.01, "init_qdot_std": 0.05,
           "total_timesteps": 30_000 if algo == "sac" else 300_000}
    for algo in ("sac", "ppo")
}  # fmt: skip

#: per-env overrides of the defaults above: ``{env_id: {algo: {field: value}}}``
OVERRIDES: dict[str, dict[str, dict[str, Any]]] = {
    # 628-step episodes (one period at omega = 1): 30k SAC steps are 48 episodes. PPO searched
    # (baselines/tuning/PendulumTrack-v0_ppo.json): its best trial did worse at the final budget, kept hand-set
    "vsa_envs/PendulumTrack-v0": {"sac": {"total_timesteps": 30_000}, "ppo": {}},
    "vsa_envs/PendulumVSA-v0": {
        # reward_scale 0.01: eval J 66.4 vs 168.7 at 1.0 (25k steps, seed 0). Searched
        # (baselines/tuning/PendulumVSA-v0_sac.json): its best trial did worse at the final budget, kept hand-set
        # the shipped models: SBX with [64, 64] networks, 300k-600k steps (baselines.long_run, training seeds 0-2)
        "sac": {"reward_scale": 0.01, "impl": "sbx", "net_arch": (64, 64), "total_timesteps": 600_000},
        # searched (baselines/tuning/PendulumVSA-v0_ppo.json): its best trial did worse at the final budget, kept
        "ppo": {},
    },
    # PPO on Brachiation-v0: the long runs' settings (16 native envs, 256-step rollouts; the shipped models add the
    # capture-radius curriculum of baselines/models/BUDGET.md, which long_run's stages record)
    # SAC on Brachiation-v0: the long runs' SBX training on 8 envs (with the capture-radius curriculum, as PPO's)
    "vsa_envs/Brachiation-v0": {"sac": {**_BRACHIATION["sac"], "n_envs": 8, "impl": "sbx"},
                                "ppo": {**_BRACHIATION["ppo"], "n_envs": 16, "n_steps": 256}},
    # PPO on BrachiationSwingUp-v0: the long runs' settings plus the energy shaping (the swing-up from rest; the
    # shipped models add the curriculum from a 0.3 m capture disc, baselines/models/BUDGET.md)
    "vsa_envs/BrachiationSwingUp-v0": {**_BRACHIATION, "ppo": {**_BRACHIATION["ppo"], "n_envs": 16, "n_steps": 256,
                                                               "energy_shaping": 1000.0}},
    # PPO on BrachiationVSA-v0: the swing-up's settings (none of its runs grasps yet; baselines/models/BUDGET.md)
    "vsa_envs/BrachiationVSA-v0": {**_BRACHIATION, "ppo": {**_BRACHIATION["ppo"], "n_envs": 16, "n_steps": 256,
                                                           "energy_shaping": 1000.0}},
    # the hopper's long runs: PPO on 16 native envs of 10 hops with 512-step rollouts and a narrow start of the
    # policy's noise (log std -2); SAC on SBX with 8 envs of 10 hops (none completes its 10 hops reliably yet)
    "vsa_envs/HopperVSA-v0": {"ppo": {**_HOPPER["ppo"], "n_envs": 16, "n_steps": 512, "n_hops": 10,
                                      "log_std_init": -2.0},
                              "sac": {**_HOPPER["sac"], "impl": "sbx", "n_envs": 8, "n_hops": 10}},
}


def config_for(env_id: str, algo: str, **overrides: Any) -> SACConfig | PPOConfig:
    """The hyperparameters for ``algo`` on ``env_id``: defaults, then the env's entry in
    :data:`OVERRIDES`, then keyword ``overrides`` (e.g. ``total_timesteps=500`` for a smoke run)."""
    algo = algo.lower()
    if algo not in _DEFAULTS:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    cfg = replace(_DEFAULTS[algo], **OVERRIDES.get(env_id, {}).get(algo, {}))
    return replace(cfg, **overrides) if overrides else cfg


def parse_settings(items: list[str]) -> dict[str, Any]:
    """Command-line ``--set KEY=VALUE`` items as :func:`config_for` keywords: each value parsed as JSON where it is
    JSON (``n_envs=16``, ``net_arch=[64,64]``), else kept as a string (``impl=sbx``). ``ValueError`` for an item
    without ``=``."""
    import json

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set needs KEY=VALUE, got {item!r}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def registered_env_ids() -> list[str]:
    """Every registered id of this package (``gymnasium.registry`` ids starting with ``vsa_envs/``)."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401  (registers the envs)

    try:
        import vsa_envs.registration  # noqa: F401
    except ImportError:
        pass
    return sorted(k for k in gym.registry if k.startswith("vsa_envs/"))
