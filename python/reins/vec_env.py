"""N reins simulators stepped in parallel in Rust threads (the GIL released), with SB3's
``VecEnv`` interface: finished episodes restart at once, the final observation is in that
environment's ``info["terminal_observation"]``, and ``info["episode"]`` holds its return
``r``, length ``l`` and wall time ``t`` (as SB3's Monitor writes them).

When stable-baselines3 is importable, :func:`make_vec_env` returns a subclass of its
``VecEnv``; otherwise a plain class with the same methods.
"""

from __future__ import annotations

import os
import random
import time
from typing import Any

import numpy as np
from gymnasium import spaces

from . import _reins
from .env import _seed, _spec, observation_space


class ReinsVecEnv:
    """N reins simulators on one map. See :func:`make_vec_env` for the arguments."""

    def __init__(
        self,
        n: int,
        map: str | os.PathLike = "town07",
        routes: str = "train",
        action_space: str = "rel-0.5",
        seed: int = 0,
        start_noise: bool | None = None,
        standstill_throttle: bool = False,
    ):
        n = _seed(n, "n")
        self._venv = _reins.VecEnv(
            n,
            _spec(map, "map"),
            _spec(routes, "routes"),
            _spec(action_space, "action_space"),
            _seed(seed),
            start_noise,
            bool(standstill_throttle),
        )
        self._actions: np.ndarray | None = None
        self._started = [time.perf_counter()] * n
        obs_space = observation_space()
        act_space = spaces.Discrete(self._venv.n_actions)
        # SB3's __init__ asks get_attr("render_mode"), which needs num_envs.
        self.num_envs = n
        base = _sb3_base()
        if base is not None and isinstance(self, base):
            # Sets the spaces, reset_infos, _seeds, _options, render_mode and metadata.
            base.__init__(self, n, obs_space, act_space)
        else:
            self.observation_space = obs_space
            self.action_space = act_space
            self.reset_infos: list[dict[str, Any]] = [{} for _ in range(n)]
            self._seeds: list[int | None] = [None] * n
            self._options: list[dict[str, Any]] = [{} for _ in range(n)]
            self.render_mode = None
            self.metadata = {"render_modes": []}

    # -- stepping ---------------------------------------------------------------------------

    def reset(self):
        """Resets every environment (with the seeds ``seed()`` set, once); returns the
        observations, ``{"frames": (n, STACK, 64, 64, 3), "scalars": (n, 5)}``."""
        if any(self._options):
            raise ValueError(f"options: reins takes no reset options, found {self._options!r}")
        obs, infos = self._live().reset(list(self._seeds))
        self.reset_infos = infos
        self._seeds = [None] * self.num_envs
        self._started = [time.perf_counter()] * self.num_envs
        return obs

    def step_async(self, actions) -> None:
        a = np.asarray(actions)
        if a.dtype.kind not in "iu":
            raise TypeError(f"actions: expected integer action indices, found dtype {a.dtype}")
        a = a.reshape(-1)
        if a.shape[0] != self.num_envs:
            raise ValueError(f"actions: expected {self.num_envs} (one per environment), found {a.shape[0]}")
        self._actions = a.astype(np.int64)

    def step_wait(self):
        """Steps with the actions of ``step_async``; returns ``(obs, rewards, dones, infos)``.
        A masked action raises ``ValueError`` naming the environment; nothing steps then."""
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async(): there are no actions to take")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, infos = self._live().step(actions)
        dones = terminated | truncated
        now = time.perf_counter()
        for i in np.flatnonzero(dones):
            info = infos[i]
            info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            info["episode"]["t"] = round(now - self._started[i], 6)
            self._started[i] = now
            self.reset_infos[i] = info.pop("reset_info")
        return obs, rewards, dones, infos

    def step(self, actions):
        self.step_async(actions)
        return self.step_wait()

    def action_masks(self) -> np.ndarray:
        """The valid actions of every environment, ``(n, n_actions)`` bools."""
        return self._live().action_masks()

    def close(self) -> None:
        self._venv = None

    # -- SB3's VecEnv interface -------------------------------------------------------------

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Environment ``i`` is reset with ``seed + i`` at the next ``reset()``."""
        if seed is None:
            seed = random.randrange(2**32)
        seed = _seed(seed)
        self._seeds = [(seed + i) % 2**64 for i in range(self.num_envs)]
        return list(self._seeds)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        idx = self._indices(indices)
        if attr_name == "render_mode":
            return [None for _ in idx]
        if attr_name == "action_masks":
            return [self._mask_of(i) for i in idx]
        if attr_name in ("observation_space", "action_space"):
            return [getattr(self, attr_name) for _ in idx]
        raise AttributeError(
            f"get_attr: reins environments have the attributes render_mode, action_masks, "
            f"observation_space and action_space; found {attr_name!r}"
        )

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"set_attr: reins environments have no settable attributes; found {attr_name!r}")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        if method_name != "action_masks":
            raise AttributeError(
                f"env_method: reins environments have the method action_masks; found {method_name!r}"
            )
        if method_args or method_kwargs:
            raise TypeError("action_masks() takes no arguments")
        masks = self.action_masks()
        return [masks[i] for i in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    @property
    def unwrapped(self) -> ReinsVecEnv:
        return self

    # -- reins ------------------------------------------------------------------------------

    @property
    def action_space_label(self) -> str:
        return self._live().action_space

    @property
    def map_name(self) -> str:
        return self._live().map_name

    @property
    def route_names(self) -> list[str]:
        return self._live().route_names

    def _live(self) -> _reins.VecEnv:
        if self._venv is None:
            raise RuntimeError("the VecEnv is closed")
        return self._venv

    def _mask_of(self, i: int):
        return lambda: self.action_masks()[i]

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            idx = [int(indices)]
        else:
            idx = [int(i) for i in indices]
        for i in idx:
            if not 0 <= i < self.num_envs:
                raise IndexError(f"indices: expected environment indices in 0..{self.num_envs}, found {i}")
        return idx


_SB3_CHECKED = False
_SB3_BASE: type | None = None
_SB3_CLASS: type | None = None


def _sb3_base() -> type | None:
    """stable-baselines3's ``VecEnv`` if it can be imported (it imports torch: only looked for
    when a VecEnv is made, not when reins is imported)."""
    global _SB3_CHECKED, _SB3_BASE
    if not _SB3_CHECKED:
        try:
            from stable_baselines3.common.vec_env import VecEnv
        except ImportError:
            VecEnv = None
        _SB3_BASE = VecEnv
        _SB3_CHECKED = True
    return _SB3_BASE


def _vec_env_class() -> type:
    global _SB3_CLASS
    base = _sb3_base()
    if base is None:
        return ReinsVecEnv
    if _SB3_CLASS is None:
        _SB3_CLASS = type(
            "ReinsVecEnv",
            (ReinsVecEnv, base),
            {"__module__": __name__, "__doc__": ReinsVecEnv.__doc__},
        )
    return _SB3_CLASS


def make_vec_env(
    n: int,
    map: str | os.PathLike = "town07",
    routes: str = "train",
    action_space: str = "rel-0.5",
    seed: int = 0,
    start_noise: bool | None = None,
    standstill_throttle: bool = False,
) -> ReinsVecEnv:
    """``n`` environments as :func:`reins.make_env` makes them (environment ``i``'s RNG starts
    from ``seed + i``), stepped in parallel in Rust threads. An SB3 ``VecEnv`` when
    stable-baselines3 is installed, so sb3-contrib's ``MaskablePPO`` takes it as it is."""
    return _vec_env_class()(
        n,
        map=map,
        routes=routes,
        action_space=action_space,
        seed=seed,
        start_noise=start_noise,
        standstill_throttle=standstill_throttle,
    )
