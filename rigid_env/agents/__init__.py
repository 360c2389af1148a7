"""Learning agents (PPO with stable-baselines3) for the rigid-env scenario.

Requires the ``rl`` extra (``pip install -e ".[rl]"``); the environments and the heuristic
planners never import this package.

Modules: :mod:`rigid_env.agents.ppo` (``TrainConfig``, ``train``: the ``rigid-env train`` entry
point), :mod:`rigid_env.agents.sb3_adapters` (SB3 ``VecEnv`` adapters of the PettingZoo env and of
the batched vector env), :mod:`rigid_env.agents.callbacks` (TensorBoard episode statistics,
checkpoints, progress), :mod:`rigid_env.agents.observation` (the env observation from a
``PlannerState``) and :mod:`rigid_env.agents.ppo_policy` (``PPOPolicy``: a trained model as a
planner of the evaluation). Only :mod:`rigid_env.agents.observation` and the config half of
:mod:`rigid_env.agents.ppo` import without stable-baselines3.

:func:`make_sb3_vec_env` gives a scenario's batched env as an SB3 ``VecEnv`` (SB3 and sbx
do not take a Gymnasium ``VectorEnv``): ``PPO("MlpPolicy", make_sb3_vec_env(id, 8))``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["make_sb3_vec_env"]


def make_sb3_vec_env(
    env_id: str = "rigid_env/RSSLocalization-v0",
    num_envs: int = 8,
    *,
    monitor: bool = True,
    **kwargs: Any,
) -> Any:
    """A registered scenario's batched env as a stable-baselines3 ``VecEnv`` (SB3 and sbx).

    SB3 does not take a Gymnasium ``VectorEnv``: ``PPO("MlpPolicy", gym.make_vec(id, ...,
    vectorization_mode="vector_entry_point"))`` fails with "not a Gymnasium environment". This
    makes the same batched env (``num_envs`` episodes in one numpy call) and wraps it in
    :class:`rigid_env.agents.sb3_adapters.BatchedVecEnv` (SB3's same-step autoreset, the
    ``terminal_observation`` and ``TimeLimit.truncated`` infos) and, with ``monitor``, in SB3's
    ``VecMonitor`` (episode returns in SB3's logs). Needs the ``rl`` extra.

    Parameters
    ----------
    env_id : str
        A Gymnasium id of ``rigid_env.SCENARIOS``.
    num_envs : int
        Episodes stepped at once.
    monitor : bool
        Wrap in ``VecMonitor``.
    **kwargs
        The env's keywords (``num_uavs=3``, ``reward=...``, ``terminate_on_success=True``,
        ``num_threads``, ...), as ``gym.make_vec`` takes them.

    Examples
    --------
    >>> from stable_baselines3 import PPO  # doctest: +SKIP
    >>> model = PPO("MlpPolicy", make_sb3_vec_env(num_envs=8)).learn(10_000)  # doctest: +SKIP
    """
    import gymnasium as gym

    import rigid_env  # registers the ids
    from rigid_env.agents.sb3_adapters import BatchedVecEnv
    from rigid_env.envs.vector_env import RSSLocalizationVectorEnv

    if env_id not in rigid_env.SCENARIOS:
        known = ", ".join(sorted(rigid_env.SCENARIOS))
        raise ValueError(
            f"env_id must be a scenario of rigid_env.SCENARIOS ({known}), got {env_id!r}"
        )
    venv = gym.make_vec(
        env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )
    assert isinstance(venv, RSSLocalizationVectorEnv)  # the registered vector entry point
    out: Any = BatchedVecEnv(venv)
    if monitor:
        from stable_baselines3.common.vec_env import VecMonitor

        out = VecMonitor(out)
    return out
