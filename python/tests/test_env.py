"""The single environment: gymnasium's checker, the observation layout, masks, seeding."""

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import reins

# Rel-0.5: action = steer_index * 2 + throttle_index; the deltas are -0.2..+0.2 (index 0..4).
REL_UP_FAST = 4 * 2 + 1  # +0.2, throttle 0.2
REL_HOLD_FAST = 2 * 2 + 1  # +0.0, throttle 0.2


@pytest.mark.parametrize("space", ["rel-0.5", "f-0.5"])
def test_gymnasium_check_env_passes(space):
    env = reins.make_env("town07", routes="train", action_space=space, seed=3)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # The checker warns about what it dislikes instead of failing; none may remain.
    assert [str(w.message) for w in seen] == []


def test_spaces_and_observation_layout():
    env = reins.make_env("town07", routes="train", seed=1)
    assert env.action_space.n == 10
    assert env.observation_space["frames"].shape == (4, 64, 64, 3)
    obs, info = env.reset(seed=5)
    assert obs["frames"].dtype == np.uint8 and obs["frames"].shape == (4, 64, 64, 3)
    assert obs["scalars"].dtype == np.float32 and obs["scalars"].shape == (5,)
    assert info["route"] in ("B1", "B2", "B3", "B4")
    # An episode starts with its first frame repeated, as the runtime's history does.
    for k in range(1, 4):
        np.testing.assert_array_equal(obs["frames"][k], obs["frames"][0])
    assert obs["frames"].any(), "the BEV frame is drawn"
    newest = [obs["frames"][-1]]
    for _ in range(3):
        obs, *_ = env.step(REL_HOLD_FAST)
        newest.append(obs["frames"][-1])
    # Oldest first: the frame stack shifts by one each step.
    for k in range(4):
        np.testing.assert_array_equal(obs["frames"][k], newest[k])
    assert not np.array_equal(newest[0], newest[3]), "the car moved, the frame changed"
    assert obs["scalars"][0] == pytest.approx(0.2, abs=0.05)  # throttle
    assert obs["scalars"][1] > 0  # speed


def test_info_has_the_reward_terms_and_the_ending():
    env = reins.make_env("town07", routes="A", seed=0)
    env.reset()
    _, reward, terminated, truncated, info = env.step(REL_HOLD_FAST)
    terms = info["reward_terms"]
    assert set(terms) == {"lane", "heading", "speed", "lane_invasion", "goal_progress", "goal_bonus", "overridden", "total"}
    assert reward == terms["total"]
    parts = terms["lane"] + terms["heading"] + terms["speed"] + terms["lane_invasion"]
    assert terms["total"] == pytest.approx(parts + terms["goal_progress"] + terms["goal_bonus"], rel=1e-5)
    assert info["termination"] is None and not terminated and not truncated
    assert info["steer"] == 0.0 and info["throttle"] == pytest.approx(0.2)
    # Throttle 0 from rest: the car never moves and stalls after 10 s (SPEC §6), -50 overriding.
    env.reset()
    for t in range(200):
        _, reward, terminated, truncated, info = env.step(2 * 2)
        if terminated or truncated:
            break
    assert (terminated, truncated, info["termination"]) == (True, False, "stalled")
    assert reward == -50.0 and info["reward_terms"]["overridden"] == -50.0
    assert not info["is_success"]
    with pytest.raises(ValueError, match="episode ended"):
        env.step(2 * 2)


def test_masked_random_rollout_never_takes_a_masked_action():
    env = reins.make_env("town07", routes="train", action_space="rel-0.5", seed=11)
    rng = np.random.default_rng(0)
    env.reset(seed=11)
    masked_seen = 0
    for _ in range(400):
        mask = env.action_masks()
        assert mask.dtype == bool and mask.shape == (10,) and mask.any()
        masked_seen += int((~mask).sum())
        action = int(rng.choice(np.flatnonzero(mask)))
        assert mask[action]
        _, _, terminated, truncated, info = env.step(action)
        # Rel-0.5 keeps the absolute steering in [-0.5, 0.5].
        assert -0.5 <= info["steer"] <= 0.5
        assert env.steer_tenths == round(info["steer"] * 10)
        if terminated or truncated:
            env.reset()
    assert masked_seen > 0, "the rollout reached a steering bound, where the mask bites"


def test_a_masked_action_raises_and_steps_nothing():
    env = reins.make_env("town07", routes="A", action_space="rel-0.5")
    env.reset()
    env.step(REL_UP_FAST)
    obs, *_, info = env.step(REL_UP_FAST)
    assert env.steer_tenths == 4
    mask = env.action_masks()
    # One step inside the bound only +0.2 would leave [-0.5, 0.5].
    assert not mask[8] and not mask[9] and mask[:8].all()
    with pytest.raises(ValueError, match=r"action 9 is masked .*rel-0.5 at steering 0.4.*\[0, 1, 2, 3, 4, 5, 6, 7\]"):
        env.step(REL_UP_FAST)
    assert env.steer_tenths == 4
    obs2, *_, info2 = env.step(REL_HOLD_FAST)
    assert info2["steps"] == info["steps"] + 1, "the refused action took no step"
    with pytest.raises(ValueError, match=r"expected an index in 0\.\.10, found 10"):
        env.step(10)
    with pytest.raises(ValueError, match=r"found -1"):
        env.step(-1)
    with pytest.raises(TypeError, match="integer index"):
        env.step(1.0)


def test_dynamic_mask_at_the_start():
    env = reins.make_env("town07", routes="A", action_space="dyn-0.5")
    env.reset()
    mask = env.action_masks()
    # Dyn-0.5 starts at steering 0.0 (grid index 5 of 11): steering indices 3..7, actions 6..15.
    assert mask.shape == (22,)
    assert np.flatnonzero(mask).tolist() == list(range(6, 16))
    with pytest.raises(ValueError, match="masked"):
        env.step(0)


def test_seeding_is_deterministic_and_train_draws_every_section():
    a = reins.make_env("town07", routes="train", seed=0)
    b = reins.make_env("town07", routes="train", seed=0)
    routes = set()
    for _ in range(12):
        (oa, ia), (ob, ib) = a.reset(), b.reset()
        assert ia == ib
        np.testing.assert_array_equal(oa["frames"], ob["frames"])
        np.testing.assert_array_equal(oa["scalars"], ob["scalars"])
        routes.add(ia["route"])
    assert routes == {"B1", "B2", "B3", "B4"}
    (o1, i1), (o2, i2) = a.reset(seed=7), a.reset(seed=7)
    assert i1 == i2
    np.testing.assert_array_equal(o1["scalars"], o2["scalars"])
    # Start noise: different episodes start at different offsets.
    offsets = {float(a.reset()[0]["scalars"][3]) for _ in range(5)}
    assert len(offsets) > 1


def test_named_and_random_routes():
    env = reins.make_env("town07", routes="K")
    assert env.route_names == ["K"] and not env.start_noise
    o1, i1 = env.reset()
    o2, i2 = env.reset()
    assert i1["route"] == i2["route"] == "K"
    np.testing.assert_array_equal(o1["frames"], o2["frames"])  # no start noise: the same start
    both = reins.make_env("town07", routes="B1,B3", seed=2)
    assert {both.reset()[1]["route"] for _ in range(10)} == {"B1", "B3"}
    rnd = reins.make_env("town07", routes="random", seed=4)
    assert rnd.route_names == ["random"] and rnd.start_noise
    names = {rnd.reset()[1]["route"] for _ in range(4)}
    assert len(names) == 4 and all(n.startswith("rand-") for n in names)
    obs, *_ = rnd.step(REL_HOLD_FAST)
    assert obs["frames"].shape == (4, 64, 64, 3)


def test_the_standstill_rule_masks_coasting_at_rest_only():
    plain = reins.make_env("town07", routes="A", action_space="rel-0.5")
    plain.reset()
    assert plain.action_masks().all(), "the paper's Rel-0.5 at rest allows every action"
    env = reins.make_env("town07", routes="A", action_space="rel-0.5", standstill_throttle=True)
    env.reset()
    mask = env.action_masks()
    # Even indices coast (throttle 0): masked at rest; every steering choice can still drive.
    assert not mask[0::2].any() and mask[1::2].all()
    with pytest.raises(ValueError, match="masked"):
        env.step(4)
    for _ in range(40):
        _, _, terminated, truncated, info = env.step(5)
        assert not (terminated or truncated)
    assert info["speed_kmh"] > 1.0
    assert env.action_masks()[0::2].all(), "moving, coasting is allowed again"
