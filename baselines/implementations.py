"""Which library trains an algorithm, and how a model trained with SBX ships as a Stable-Baselines3 one.

Two implementations of the same algorithms with the same API train here (issue 22 item 2; measured by
``python scripts/bench_rl.py``):

* ``"sb3"``: Stable-Baselines3 (torch), the baselines' reference and the format every shipped model has;
* ``"sbx"``: SBX (``pip install -e ".[sbx]"``: JAX, flax, optax), whose whole gradient step is one jitted function.
  On this project's 2-core machine it runs SAC with a [64, 64] network 2.4x faster than SB3 (SB3's per-step torch
  overhead dominates there); at [256, 256] both are bound by the arithmetic.

A SAC model trained with SBX ships as the same network in SB3's ``SAC`` (:func:`sb3_sac_from_sbx`): the benchmark,
``baselines.load`` and the main job need torch only, and the exported model's deterministic action is the SBX
model's (``tanh`` of the actor's mean, unscaled to the action box) to float32 rounding (tested).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["IMPLEMENTATIONS", "algorithm_class", "sac_params_from_sbx", "sb3_sac_from_params", "sb3_sac_from_sbx"]

#: the libraries that train (``config.impl``)
IMPLEMENTATIONS = ("sb3", "sbx")


def algorithm_class(algo: str, impl: str = "sb3") -> type:
    """The model class of ``algo`` (``"sac"`` or ``"ppo"``) in ``impl`` (:data:`IMPLEMENTATIONS`)."""
    algo, impl = algo.lower(), impl.lower()
    if algo not in ("sac", "ppo"):
        raise ValueError(f"algo must be 'sac' or 'ppo', got {algo!r}")
    if impl == "sb3":
        import stable_baselines3 as lib
    elif impl == "sbx":
        try:
            import sbx as lib
        except ImportError as exc:
            raise ImportError(f"impl='sbx' needs SBX (not installed: {exc.name}): pip install -e \".[sbx]\"") from exc
    else:
        raise ValueError(f"impl must be one of {IMPLEMENTATIONS}, got {impl!r}")
    return lib.SAC if algo == "sac" else lib.PPO


def sac_params_from_sbx(model: Any) -> dict[str, Any]:
    """The weights of an SBX ``SAC`` as numpy, in torch's ``Linear`` layout (``weight`` (out, in), ``bias`` (out,)):
    ``{"actor": [layers..., mean, log_std], "critics": [[layers..., q] per critic], "critics_target": ...,
    "log_ent_coef": float}``."""
    pol = model.policy

    def dense(p: Any) -> dict[str, np.ndarray]:
        return {"weight": np.asarray(p["kernel"]).T.copy(), "bias": np.asarray(p["bias"]).copy()}

    def layers(params: Any) -> list[Any]:
        names = sorted((k for k in params if k.startswith("Dense_")), key=lambda k: int(k.split("_")[1]))
        return [params[k] for k in names]

    actor = [dense(p) for p in layers(pol.actor_state.params["params"])]

    def critics(params: Any) -> list[list[dict[str, np.ndarray]]]:
        vm = params["params"]["VmapContinuousCritic_0"]  # flax's vmap over the critics: a leading axis
        n = np.asarray(vm["Dense_0"]["kernel"]).shape[0]
        return [[dense({k: np.asarray(v)[i] for k, v in p.items()}) for p in layers(vm)] for i in range(n)]

    ent = model.ent_coef_state.params if hasattr(model, "ent_coef_state") else None
    log_ent = float(np.asarray(ent["log_ent_coef"])) if ent is not None and "log_ent_coef" in ent else None
    return {"actor": actor, "critics": critics(pol.qf_state.params), "critics_target": critics(
        pol.qf_state.target_params), "log_ent_coef": log_ent}  # fmt: skip


def sb3_sac_from_params(params: dict[str, Any], env: Any, **sac_kwargs: Any) -> Any:
    """An SB3 ``SAC`` on ``env`` whose actor, critics, target critics and entropy coefficient hold ``params``
    (:func:`sac_params_from_sbx`'s layout; ``net_arch`` from the hidden layers' widths). ``sac_kwargs`` go to the
    constructor (the training hyperparameters, recorded in the saved zip)."""
    import torch
    from stable_baselines3 import SAC

    arch = [int(p["weight"].shape[0]) for p in params["actor"][:-2]]
    kw = dict(sac_kwargs)
    kw["policy_kwargs"] = {**kw.get("policy_kwargs", {}), "net_arch": arch}
    model = SAC("MlpPolicy", env, device="cpu", **kw)

    def load(linears: list[torch.nn.Linear], ps: list[dict[str, np.ndarray]]) -> None:
        if len(linears) != len(ps):
            raise ValueError(f"{len(ps)} layers of weights for a network of {len(linears)}")
        for lin, p in zip(linears, ps, strict=True):
            if tuple(lin.weight.shape) != p["weight"].shape:
                raise ValueError(f"a weight of shape {p['weight'].shape} for a layer of {tuple(lin.weight.shape)}")
            lin.weight.data.copy_(torch.as_tensor(p["weight"]))
            lin.bias.data.copy_(torch.as_tensor(p["bias"]))

    def linears(module: torch.nn.Module) -> list[torch.nn.Linear]:
        return [m for m in module.modules() if isinstance(m, torch.nn.Linear)]

    actor = model.policy.actor
    load([*linears(actor.latent_pi), actor.mu, actor.log_std], params["actor"])
    for key, critic in (("critics", model.policy.critic), ("critics_target", model.policy.critic_target)):
        nets = critic.q_networks
        if len(nets) != len(params[key]):
            raise ValueError(f"{len(params[key])} critics for SB3's {len(nets)}")
        for net, ps in zip(nets, params[key], strict=True):
            load(linears(net), ps)
    if params.get("log_ent_coef") is not None and getattr(model, "log_ent_coef", None) is not None:
        model.log_ent_coef.data.fill_(params["log_ent_coef"])
    return model


def sb3_sac_from_sbx(model: Any, env: Any, **sac_kwargs: Any) -> Any:
    """The SB3 ``SAC`` with the weights of the SBX ``SAC`` ``model`` (:func:`sb3_sac_from_params`), its
    ``num_timesteps`` kept."""
    out = sb3_sac_from_params(sac_params_from_sbx(model), env, **sac_kwargs)
    out.num_timesteps = int(model.num_timesteps)
    return out
