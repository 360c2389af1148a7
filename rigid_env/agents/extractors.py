"""The likelihood image through a CNN: an SB3 features extractor (``TrainConfig.features="cnn"``).

With ``observation="likelihood"`` the env observation is the flat vector followed by a
``G x G`` likelihood image (:mod:`rigid_env.core.observation`; the per-agent view appends the
agent identity after it). The default ``"flat"`` features feed all of it to the MLP, which sees
the image as ``G^2`` unrelated numbers. :class:`LikelihoodCNN` instead cuts the image out of
the observation, reads it with two convolutions (weights shared over the map, so a basin of
the posterior is recognised wherever it lies) and passes the CNN's features, concatenated with
the untouched vector (and identity), to the usual policy and value MLPs.

The layers (:func:`cnn_shapes` gives their parameter shapes, which
:func:`rigid_env.agents.train_bounds.expected_state_shapes` checks a model file against):

- ``Conv2d(1, c1, 3, padding=1)``, ReLU: ``c1 x G x G``;
- ``Conv2d(c1, c2, 3, stride=2, padding=1)``, ReLU: ``c2 x ceil(G / 2) x ceil(G / 2)``;
- flatten, ``Linear(c2 ceil(G / 2)^2, k)``, ReLU;

with ``(c1, c2) = CNN_CHANNELS`` and ``k = CNN_FEATURES``. One extractor is shared by the
policy and the value network (SB3's default for image policies). The observation stays one
float32 Box: every wrapper, vector env and the evaluation harness see the documented flat
layout; only the network reads it as an image. :func:`split_likelihood_obs` is the same cut in
numpy, for users who want a Dict (``{"vector": ..., "image": (1, G, G)}``) for their own CNN.
Needs the ``rl`` extra (torch, stable-baselines3).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from rigid_env.core.observation import obs_size

__all__ = [
    "CNN_CHANNELS",
    "CNN_FEATURES",
    "LikelihoodCNN",
    "cnn_features_dim",
    "cnn_shapes",
    "image_slice",
    "split_likelihood_obs",
]

CNN_CHANNELS = (16, 32)
"""Channels of the two convolutions."""
CNN_FEATURES = 64
"""Features of the CNN's last (linear) layer."""


def image_slice(num_uavs: int, cells: int) -> slice:
    """Where the ``cells x cells`` image lies in a likelihood observation (central or per
    agent): after the ``6 I + 7`` vector, before any agent identity."""
    start = obs_size(num_uavs)
    return slice(start, start + cells * cells)


def _check(obs_dim: int, num_uavs: int, cells: int) -> slice:
    for name, v, lo in (("num_uavs", num_uavs, 1), ("cells", cells, 1), ("obs_dim", obs_dim, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    s = image_slice(int(num_uavs), int(cells))
    if obs_dim < s.stop:
        raise ValueError(
            f"obs_dim={obs_dim} is shorter than the {s.start}-value vector plus the "
            f"{cells} x {cells} image ({s.stop}) of num_uavs={num_uavs}: not a likelihood "
            "observation of this team"
        )
    return s


def cnn_shapes(obs_dim: int, num_uavs: int, cells: int) -> dict[str, tuple[int, ...]]:
    """Parameter shapes of :class:`LikelihoodCNN`, by ``state_dict`` key (without a prefix)."""
    _check(obs_dim, num_uavs, cells)
    c1, c2 = CNN_CHANNELS
    half = math.ceil(cells / 2)
    return {
        "cnn.0.weight": (c1, 1, 3, 3),
        "cnn.0.bias": (c1,),
        "cnn.2.weight": (c2, c1, 3, 3),
        "cnn.2.bias": (c2,),
        "cnn.5.weight": (CNN_FEATURES, c2 * half * half),
        "cnn.5.bias": (CNN_FEATURES,),
    }


def cnn_features_dim(obs_dim: int, num_uavs: int, cells: int) -> int:
    """Length of :class:`LikelihoodCNN`'s output: the observation without its image, plus
    :data:`CNN_FEATURES`."""
    _check(obs_dim, num_uavs, cells)
    return obs_dim - cells * cells + CNN_FEATURES


def split_likelihood_obs(obs: np.ndarray, num_uavs: int, cells: int) -> dict[str, np.ndarray]:
    """A likelihood observation (``(..., D)``) as ``{"vector": (..., D - G^2), "image": (..., 1,
    G, G)}``: the cut :class:`LikelihoodCNN` makes, in numpy.

    >>> import numpy as np
    >>> parts = split_likelihood_obs(np.arange(13 + 4, dtype=np.float32), 1, 2)
    >>> parts["vector"].shape, parts["image"].shape, parts["image"].ravel().tolist()
    ((13,), (1, 2, 2), [13.0, 14.0, 15.0, 16.0])
    """
    obs = np.asarray(obs)
    if obs.ndim < 1:
        raise ValueError(f"obs must have a last axis of observation values, got shape {obs.shape}")
    s = _check(int(obs.shape[-1]), num_uavs, cells)
    vector = np.concatenate((obs[..., : s.start], obs[..., s.stop :]), axis=-1)
    image = obs[..., s].reshape(*obs.shape[:-1], 1, cells, cells)
    return {"vector": vector, "image": image}


class LikelihoodCNN(BaseFeaturesExtractor):
    """SB3 features extractor: the observation's image through a small CNN, beside the rest.

    Parameters
    ----------
    observation_space : gymnasium.spaces.Box
        The flat likelihood observation (central or per agent) of ``num_uavs`` UAVs.
    num_uavs : int
        The team's size (where the image starts: after ``6 I + 7`` values).
    cells : int
        ``G``, the image's cells per side (``TrainConfig.likelihood_cells``).
    """

    def __init__(self, observation_space: Any, num_uavs: int, cells: int) -> None:
        obs_dim = int(np.prod(observation_space.shape))
        super().__init__(observation_space, cnn_features_dim(obs_dim, num_uavs, cells))
        self.cells = int(cells)
        s = image_slice(int(num_uavs), self.cells)
        self.start, self.stop = s.start, s.stop
        c1, c2 = CNN_CHANNELS
        half = math.ceil(self.cells / 2)
        self.cnn = torch.nn.Sequential(
            torch.nn.Conv2d(1, c1, 3, padding=1),
            torch.nn.ReLU(),
            torch.nn.Conv2d(c1, c2, 3, stride=2, padding=1),
            torch.nn.ReLU(),
            torch.nn.Flatten(),
            torch.nn.Linear(c2 * half * half, CNN_FEATURES),
            torch.nn.ReLU(),
        )

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        g = self.cells
        image = observations[:, self.start : self.stop].reshape(-1, 1, g, g)
        rest = torch.cat((observations[:, : self.start], observations[:, self.stop :]), dim=1)
        return torch.cat((rest, self.cnn(image)), dim=1)
