"""The simulator as a gymnasium environment: the environment the trainer trains in.

An action is an index into the action space's flat grid (``steer_index * 2 + throttle_index``,
SPEC §1). ``runtime::actions`` (the code the deployed runtime runs) checks it against the mask,
decodes it to an absolute steering and throttle command and keeps the steering state; the
simulator steps once (0.1 s). The observation is the last ``STACK`` BEV frames, oldest first
(an episode starts with its first frame repeated, as the runtime's history does), and five
scalars.
"""

from __future__ import annotations

import operator
import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _reins

STACK: int = _reins.STACK
#: The five scalars, in order (SPEC §2). Offset and heading are signed, + left.
SCALAR_NAMES = ("throttle", "speed", "steer", "lane_offset", "heading")
_SCALARS_LOW = np.array([0.0, 0.0, -1.0, -1.0, -1.0], dtype=np.float32)
_SCALARS_HIGH = np.ones(5, dtype=np.float32)


def observation_space() -> spaces.Dict:
    """The observation: ``frames`` uint8 ``(STACK, 64, 64, 3)`` and ``scalars`` float32 ``(5,)``."""
    return spaces.Dict(
        {
            "frames": spaces.Box(0, 255, (STACK, 64, 64, 3), np.uint8),
            "scalars": spaces.Box(_SCALARS_LOW, _SCALARS_HIGH, dtype=np.float32),
        }
    )


def _seed(seed: Any, what: str = "seed") -> int:
    try:
        s = operator.index(seed)
    except TypeError:
        raise TypeError(f"{what}: expected an integer, found {seed!r} ({type(seed).__name__})") from None
    if not 0 <= s < 2**64:
        raise ValueError(f"{what}: expected an integer in 0..2**64, found {s}")
    return s


def _action(action: Any, n: int) -> int:
    try:
        a = operator.index(action)
    except TypeError:
        raise TypeError(
            f"action: expected an integer index in 0..{n}, found {action!r} ({type(action).__name__})"
        ) from None
    if not -(2**63) <= a < 2**63:
        raise ValueError(f"action: expected an index in 0..{n}, found {a}")
    return a


def _spec(value: Any, what: str) -> str:
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if not isinstance(value, str):
        raise TypeError(f"{what}: expected a string, found {value!r} ({type(value).__name__})")
    return value


class ReinsEnv(gym.Env):
    """One reins simulator. See :func:`make_env` for the arguments.

    ``step`` raises ``ValueError`` (and steps nothing) for an action the mask forbids or one out
    of range; ``action_masks()`` gives the valid ones. ``terminated`` is every ending but the
    600 s time limit, which is ``truncated``.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        map: str | os.PathLike = "town07",
        routes: str = "train",
        action_space: str = "rel-0.5",
        seed: int = 0,
        start_noise: bool | None = None,
        render_mode: str | None = None,
        standstill_throttle: bool = False,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode: expected None (reins renders nothing), found {render_mode!r}")
        self._env = _reins.Env(
            _spec(map, "map"),
            _spec(routes, "routes"),
            _spec(action_space, "action_space"),
            _seed(seed),
            start_noise,
            bool(standstill_throttle),
        )
        self.render_mode = None
        self.action_space = spaces.Discrete(self._env.n_actions)
        self.observation_space = observation_space()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Starts an episode; ``seed`` restarts the environment's RNG (route and start draw)."""
        if options:
            raise ValueError(f"options: reins takes no reset options, found {options!r}")
        super().reset(seed=seed)
        return self._env.reset(None if seed is None else _seed(seed))

    def step(self, action):
        return self._env.step(_action(action, self._env.n_actions))

    def action_masks(self) -> np.ndarray:
        """The valid actions now: one bool per action (sb3-contrib's MaskablePPO calls this)."""
        return self._env.action_mask()

    @property
    def action_space_label(self) -> str:
        """The action space's label, e.g. ``rel-0.5``."""
        return self._env.action_space

    @property
    def map_name(self) -> str:
        return self._env.map_name

    @property
    def route_names(self) -> list[str]:
        """The routes episodes are drawn from (``["random"]`` for random routes)."""
        return self._env.route_names

    @property
    def start_noise(self) -> bool:
        return self._env.start_noise

    @property
    def steer_tenths(self) -> int:
        """The current absolute steering command, in tenths of full lock."""
        return self._env.steer_tenths


def make_env(
    map: str | os.PathLike = "town07",
    routes: str = "train",
    action_space: str = "rel-0.5",
    seed: int = 0,
    start_noise: bool | None = None,
    standstill_throttle: bool = False,
) -> ReinsEnv:
    """A reins driving environment.

    - ``map``: ``default``, ``town01``, ``town02``, ``town07`` (CARLA's maps, from
      ``$REINS_SHARED/maps``, by default ``../shared/maps`` beside the checkout) or the path of
      a ``.xodr`` file.
    - ``routes``: ``"train"`` (the map's training sections B1..B4, one drawn per episode, as the
      trainer does), ``"random"`` (a seeded random route through the lane graph each episode),
      or route names from the map's route file (``"A"``, ``"K"``, ``"B1,B3"``: one drawn per
      episode).
    - ``action_space``: one of ``reins.ACTION_SPACES`` (``rel-0.5``, ``f-0.5``, ``dyn-1.0``, ...).
    - ``seed``: the environment's RNG, which draws each episode's route and start.
    - ``start_noise``: start each episode up to 0.5 m / 0.1 rad off the lane centre; ``None``
      is the trainer's choice: on for ``"train"`` and ``"random"``, off for named routes (as
      evaluation and ``reins run`` drive them).
    - ``standstill_throttle``: the standstill rule of ``reins train --standstill-throttle``
      (beyond the paper): below 1 km/h ``action_masks()`` masks the coasting (throttle 0)
      actions, so a car at rest always drives off.
    """
    return ReinsEnv(
        map=map,
        routes=routes,
        action_space=action_space,
        seed=seed,
        start_noise=start_noise,
        standstill_throttle=standstill_throttle,
    )
