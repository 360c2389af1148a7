"""TorchRL views of rigid-env (extra ``marl``): ``from rigid_env.torchrl import RSSMultiAgentEnv``.

:class:`~rigid_env.envs.torchrl_env.RSSMultiAgentEnv` is the batched multi-agent env (a TorchRL
``EnvBase`` laid out as ``VmasEnv``). The single-agent views need no module of ours: TorchRL's
``GymEnv("rigid_env/RSSSearch-v0")`` and ``PettingZooWrapper(rigid_env.parallel_env())`` take
them as they are.
"""

from __future__ import annotations

from rigid_env.envs.torchrl_env import GROUP, RSSMultiAgentEnv

__all__ = ["GROUP", "RSSMultiAgentEnv"]
