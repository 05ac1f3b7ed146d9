"""The potentials of potential-based reward shaping for training (Ng, Harada & Russell 1999).

A shaped reward is ``r + gamma * Phi(s') - Phi(s)`` with ``Phi(s') = 0`` once the episode has terminated: it
leaves the optimal policies of the discounted task unchanged and gives a signal long before the task's own cost
does (the brachiators' miss charge comes at the end of the swing). :class:`ShapingPotential` is ``Phi``, read from
the observation, batched; the wrappers that apply it are :class:`baselines.train.PotentialShaping` (one env) and
:class:`baselines.vec_env.VecPotentialShaping` (a ``VecEnv``), the same arithmetic in both. Evaluation always
reports the env's own cost.

Two terms, each off at weight 0:

* **gripper**: ``-w_g |gripper - bar|`` (m), from the observation's ``gripper_dx, gripper_dy`` (the brachiators):
  pulls the gripper toward the next bar.
* **energy**: ``w_e (1 - |E - E_j^grasp| / (E_j^grasp - E_j^rest))``, of the arm's mechanical energy ``E`` (J,
  the model's :meth:`~vsa_envs.models.hybrid.HybridModel.energy` of the observed state and mode) in phase ``j``:
  0 hanging at rest (``E_j^rest``), ``w_e`` at the energy of the arm at rest with the gripper on the phase's bar
  (``E_j^grasp``; the lower of the two elbow postures), falling again beyond it. It pays the pumping a swing-up
  needs before the gripper can get near the bar, which the gripper term does not (a swing from rest first moves
  the gripper away from the bar), and no more energy than a slow grasp needs: with the term capped at
  ``E_j^grasp`` instead, PPO on ``BrachiationSwingUp-v0`` pumped past it and reached the bar too fast
  (``grasp_too_fast``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["ShapingPotential"]


class ShapingPotential:
    """``Phi`` of observations ``(B, d)`` (float32, as the env gives them) -> ``(B,)`` float64 (module docstring).

    Args:
        names: the observation's feature names (``observation_names``).
        gripper_weight: ``w_g`` (per m); needs ``gripper_dx`` and ``gripper_dy`` among ``names``.
        energy: the energy term, ``(weight, env)`` with ``env`` the unwrapped single env of the task (its
            ``nominal_model``, ``observation_layout`` and ``task``'s phases), or ``None``.
    """

    def __init__(self, names: Sequence[str], gripper_weight: float = 0.0, energy: tuple[float, Any] | None = None):
        names = list(names)
        self.gripper_weight = float(gripper_weight)
        self._gripper = None
        if self.gripper_weight:
            missing = [k for k in ("gripper_dx", "gripper_dy") if k not in names]
            if missing:
                raise ValueError(f"gripper shaping needs the observation features {missing}")
            self._gripper = (names.index("gripper_dx"), names.index("gripper_dy"))
        self.energy_weight = float(energy[0]) if energy is not None else 0.0
        if self.energy_weight:
            self._setup_energy(energy[1])

    @classmethod
    def of(cls, env: Any, gripper_weight: float = 0.0, energy_weight: float = 0.0) -> ShapingPotential:
        """The potential of the unwrapped single env ``env`` with these weights."""
        return cls(env.observation_names, gripper_weight, (energy_weight, env) if energy_weight else None)

    def _setup_energy(self, env: Any) -> None:
        model, layout, task = env.nominal_model, env.observation_layout, env.task
        if layout.phase is None:
            raise ValueError("energy shaping needs a multi-phase task (the phase in the observation)")
        self._model, self._layout, self._phase_ix = model, layout, layout.phase
        rest, grasp = [], []
        for j, ph in enumerate(task.phases):
            k = ph.transition if ph.transition is not None else task.final_transition
            if k is None or not hasattr(model, "bar_position"):
                raise ValueError(f"energy shaping needs a bar to reach in every phase (phase {j} has none)")
            x = np.zeros(model.state_dim)
            e_rest = float(model.energy(ph.mode, x))
            energies = []
            for elbow in (1, -1):
                x = np.zeros(model.state_dim)
                x[:2] = model.arm(ph.mode).inverse_kinematics(model.bar_position(k), elbow)
                energies.append(float(model.energy(ph.mode, x)))
            e_grasp = min(energies)
            if not np.isfinite(e_grasp) or e_grasp <= e_rest:
                raise ValueError(f"phase {j}: the bar is out of reach or below the hanging arm's energy")
            rest.append(e_rest)
            grasp.append(e_grasp)
        self._rest, self._grasp = np.array(rest), np.array(grasp)  # per phase (J)

    def energy_term(self, obs: np.ndarray) -> np.ndarray:
        """The energy term ``(B,)`` of observations ``(B, d)`` (module docstring)."""
        obs = np.asarray(obs)
        phase = np.clip(np.rint(obs[:, self._phase_ix]).astype(np.int64), 0, len(self._rest) - 1)
        x = self._layout.state_of(obs)
        mode = self._layout.mode_of(obs)
        E = np.empty(obs.shape[0])
        for m in np.unique(mode).tolist():
            rows = mode == m
            E[rows] = self._model.energy(int(m), x[rows])
        rest, grasp = self._rest[phase], self._grasp[phase]
        return self.energy_weight * (1.0 - np.abs(E - grasp) / (grasp - rest))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        if obs.ndim != 2:
            raise ValueError(f"observations must be (B, d), got shape {obs.shape}")
        phi = np.zeros(obs.shape[0])
        if self._gripper is not None:
            i, j = self._gripper
            phi = -self.gripper_weight * np.hypot(obs[:, i], obs[:, j]).astype(np.float64)
        if self.energy_weight:
            phi = phi + self.energy_term(obs)
        return phi
