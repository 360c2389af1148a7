"""Deprecated location of :func:`sigma_k_batch`: now :func:`rigid_env.rigidity.sigma_k_batch`.

The env's reward and the planners share one exact solver (:mod:`rigid_env.kernels.rigidity`);
the numpy Laguerre code that lived here is the test oracle ``tests/oracles_rigidity.py``. This
re-export keeps ``from rigid_env.rigidity_batch import sigma_k_batch`` working until its last
importer (``rigid_env/simulation.py``) imports from :mod:`rigid_env.rigidity`.
"""

from __future__ import annotations

from rigid_env.rigidity import sigma_k_batch

__all__ = ["sigma_k_batch"]
