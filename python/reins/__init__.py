"""reins from Python.

- ``make_env`` / ``ReinsEnv``: the simulator as a ``gymnasium.Env`` with ``action_masks()``
  (sb3-contrib's MaskablePPO protocol), the same environment the trainer trains in.
- ``make_vec_env`` / ``ReinsVecEnv``: N simulators stepped in parallel in Rust threads, an SB3
  ``VecEnv`` when stable-baselines3 is installed.
- ``Policy``: a policy file (``.rpol``) run by the integer runtime, as ``reins run`` runs it.
- ``read_log`` / ``replay``: the MCAP logs of ``reins run``, read, or replayed through the
  runtime (``reins replay``).

Bad arguments raise ``ValueError``/``TypeError``, missing files ``FileNotFoundError``, unusable
files and logs ``ReinsError``.
"""

from ._reins import (
    ACTION_SPACES,
    MAPS,
    STACK,
    Divergence,
    Policy,
    ReinsError,
    read_log,
    replay,
)
from .env import SCALAR_NAMES, ReinsEnv, make_env, observation_space
from .vec_env import ReinsVecEnv, make_vec_env

__all__ = [
    "ACTION_SPACES",
    "MAPS",
    "SCALAR_NAMES",
    "STACK",
    "Divergence",
    "Policy",
    "ReinsEnv",
    "ReinsError",
    "ReinsVecEnv",
    "make_env",
    "make_vec_env",
    "observation_space",
    "read_log",
    "replay",
]
