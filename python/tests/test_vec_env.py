"""N environments stepped in Rust threads, with SB3's VecEnv contract."""

import sys
import types
from abc import ABC, abstractmethod

import numpy as np
import pytest

import reins
from reins import vec_env as vec_env_module


def random_valid(rng, masks):
    return np.array([rng.choice(np.flatnonzero(m)) for m in masks], dtype=np.int64)


def test_vec_env_matches_single_envs_step_for_step():
    n = 3
    venv = reins.make_vec_env(n, map="town07", routes="train", seed=20)
    singles = [reins.make_env("town07", routes="train", seed=20 + i) for i in range(n)]
    assert venv.num_envs == n and venv.action_space.n == 10
    obs = venv.reset()
    assert obs["frames"].shape == (n, 4, 64, 64, 3) and obs["scalars"].shape == (n, 5)
    single_obs = [e.reset()[0] for e in singles]
    for i in range(n):
        np.testing.assert_array_equal(obs["frames"][i], single_obs[i]["frames"])
    assert [i["route"] for i in venv.reset_infos] == [e.reset(seed=20 + k)[1]["route"] for k, e in enumerate(singles)]
    venv.seed(20)
    obs = venv.reset()
    for e, k in zip(singles, range(n)):
        e.reset(seed=20 + k)
    rng = np.random.default_rng(1)
    for _ in range(30):
        masks = venv.action_masks()
        assert masks.shape == (n, 10)
        np.testing.assert_array_equal(masks, np.stack([e.action_masks() for e in singles]))
        actions = random_valid(rng, masks)
        obs, rewards, dones, infos = venv.step(actions)
        for i, e in enumerate(singles):
            o, r, term, trunc, info = e.step(int(actions[i]))
            np.testing.assert_array_equal(obs["frames"][i], o["frames"])
            np.testing.assert_array_equal(obs["scalars"][i], o["scalars"])
            assert rewards[i] == np.float32(r) and dones[i] == (term or trunc)
            assert infos[i]["reward_terms"] == info["reward_terms"]


def test_finished_episodes_restart_with_the_terminal_observation_in_info():
    venv = reins.make_vec_env(2, map="town07", routes="A", seed=0)
    single = reins.make_env("town07", routes="A", seed=0)
    venv.reset()
    single.reset()
    # Env 0 steers right twice but never accelerates, and stalls after 10 s; env 1 drives.
    ret = 0.0
    for t in range(200):
        a0 = 4 * 2 if t < 2 else 2 * 2
        obs, rewards, dones, infos = venv.step(np.array([a0, 2 * 2 + 1]))
        last, r, *_ = single.step(a0)
        ret += float(rewards[0])
        if dones[0]:
            break
    assert t == 99 and dones.tolist() == [True, False]
    info = infos[0]
    assert info["termination"] == "stalled" and info["TimeLimit.truncated"] is False
    assert info["episode"]["l"] == 100
    assert info["episode"]["r"] == pytest.approx(ret, rel=1e-6)
    assert info["episode"]["t"] >= 0
    terminal = info["terminal_observation"]
    np.testing.assert_array_equal(terminal["frames"], last["frames"])
    np.testing.assert_array_equal(terminal["scalars"], last["scalars"])
    # The returned observation is the new episode's first: its frames are all the same, and it
    # is the single environment's next reset.
    fresh, _ = single.reset()
    np.testing.assert_array_equal(obs["frames"][0], fresh["frames"])
    assert terminal["scalars"][2] == pytest.approx(0.4) and obs["scalars"][0][2] == 0.0
    assert venv.reset_infos[0]["route"] == "A"
    assert "terminal_observation" not in infos[1] and "episode" not in infos[1]


def test_a_masked_action_names_the_environment_and_nothing_steps():
    venv = reins.make_vec_env(2, map="town07", routes="A", action_space="dyn-0.5")
    venv.reset()
    before = venv.action_masks()
    with pytest.raises(ValueError, match=r"environment 1: action 0 is masked"):
        venv.step(np.array([12, 0]))
    np.testing.assert_array_equal(venv.action_masks(), before)
    with pytest.raises(ValueError, match=r"expected 2 \(one per environment\), found 3"):
        venv.step(np.array([12, 12, 12]))
    with pytest.raises(TypeError, match="integer action indices"):
        venv.step(np.array([1.0, 2.0]))
    with pytest.raises(RuntimeError, match="step_async"):
        venv.step_wait()


def test_sb3_hooks_for_maskable_ppo():
    venv = reins.make_vec_env(2, map="town07", routes="A")
    venv.reset()
    # sb3-contrib finds masks with get_attr("action_masks") and env_method("action_masks").
    assert len(venv.get_attr("action_masks")) == 2
    masks = np.stack(venv.env_method("action_masks"))
    np.testing.assert_array_equal(masks, venv.action_masks())
    assert venv.get_attr("render_mode") == [None, None]
    assert venv.env_is_wrapped(object) == [False, False]
    assert venv.seed(5) == [5, 6]
    with pytest.raises(AttributeError, match="nothing_here"):
        venv.get_attr("nothing_here")
    venv.close()
    with pytest.raises(RuntimeError, match="closed"):
        venv.reset()


def test_subclasses_sb3_vec_env_when_it_is_importable(monkeypatch):
    # A stand-in with SB3's VecEnv shape: abstract methods, and an __init__ that asks
    # get_attr("render_mode") before it returns.
    class VecEnv(ABC):
        def __init__(self, num_envs, observation_space, action_space):
            self.num_envs = num_envs
            self.observation_space = observation_space
            self.action_space = action_space
            self.reset_infos = [{} for _ in range(num_envs)]
            self._seeds = [None] * num_envs
            self._options = [{} for _ in range(num_envs)]
            self.render_mode = self.get_attr("render_mode")[0]
            self.metadata = {"render_modes": []}

    abstract = ("reset", "step_async", "step_wait", "close", "get_attr", "set_attr", "env_method", "env_is_wrapped")
    for name in abstract:
        setattr(VecEnv, name, abstractmethod(lambda self, *a, **k: None))
    VecEnv.__abstractmethods__ = frozenset(abstract)
    with pytest.raises(TypeError, match="abstract"):
        VecEnv(1, None, None)

    mod = types.ModuleType("stable_baselines3.common.vec_env")
    mod.VecEnv = VecEnv
    for name in ("stable_baselines3", "stable_baselines3.common"):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    monkeypatch.setitem(sys.modules, "stable_baselines3.common.vec_env", mod)
    monkeypatch.setattr(vec_env_module, "_SB3_CHECKED", False)
    monkeypatch.setattr(vec_env_module, "_SB3_BASE", None)
    monkeypatch.setattr(vec_env_module, "_SB3_CLASS", None)
    venv = reins.make_vec_env(2, map="town07", routes="A")
    assert isinstance(venv, VecEnv) and isinstance(venv, reins.ReinsVecEnv)
    assert venv.render_mode is None and venv.num_envs == 2  # set by the base's __init__
    obs = venv.reset()
    obs, rewards, dones, infos = venv.step(np.array([5, 5]))
    assert rewards.shape == (2,) and dones.tolist() == [False, False]
