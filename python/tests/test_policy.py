"""The integer runtime from Python against `reins run`'s log of the same policy, and replay."""

import shutil

import numpy as np
import pytest

import reins
from conftest import LOG, LOG_EPISODES, LOG_STEPS, POLICY, TAMPERED, TAMPERED_STEP


def test_the_log_fixture_is_what_it_claims(log):
    assert log["complete"] and log["cut"] is None
    meta = log["meta"]
    assert (meta["map"], meta["route"], meta["label"]) == ("town07", "A", "rel-0.5")
    assert int(meta["policy_crc"], 16) == reins.Policy(POLICY).crc
    steps = log["steps"]
    assert len(steps) == LOG_EPISODES * LOG_STEPS
    assert [(s["episode"], s["index"]) for s in steps] == [(e, i) for e in range(LOG_EPISODES) for i in range(LOG_STEPS)]
    assert steps[-1]["termination"] == "max_steps"
    # The drive is not trivial: the policy steers both ways and changes throttle.
    assert len({s["action"] for s in steps}) >= 3


def test_policy_gives_every_logged_decision(log):
    p = reins.Policy(POLICY)
    assert (p.action_space, p.n_actions) == ("rel-0.5", 10)
    episode = None
    for s in log["steps"]:
        if s["episode"] != episode:
            p.reset()
            episode = s["episode"]
        action, mask, logits, value = p.step(s["frame"], s["scalars"])
        at = f"episode {s['episode']} step {s['index']}"
        assert action == s["action"], at
        assert p.steer_tenths == s["steer_tenths"], at
        np.testing.assert_array_equal(mask, s["mask"], err_msg=at)
        np.testing.assert_array_equal(logits, s["logits"], err_msg=at)
        assert logits.dtype == np.int32 and mask.dtype == bool
        assert value == s["value"], at


def test_policy_without_reset_between_episodes_differs(log):
    # The history and the steering state carry over without reset(): the first decision of
    # the second episode then differs from the log's, so the previous test's reset() matters.
    p = reins.Policy(POLICY)
    steps = log["steps"]
    outs = [p.step(s["frame"], s["scalars"]) for s in steps[: LOG_STEPS + 1]]
    first2 = steps[LOG_STEPS]
    action, mask, logits, value = outs[LOG_STEPS]
    assert not np.array_equal(logits, first2["logits"])


def test_python_env_and_policy_reproduce_the_logged_run(log):
    # `reins run` drives route A from the lane centre: make_env's named-route default.
    env = reins.make_env("town07", routes="A", action_space="rel-0.5")
    p = reins.Policy(POLICY)
    by_episode = [[s for s in log["steps"] if s["episode"] == e] for e in range(LOG_EPISODES)]
    for steps in by_episode:
        obs, info = env.reset()
        p.reset()
        assert info["route"] == "A"
        for s in steps:
            at = f"episode {s['episode']} step {s['index']}"
            np.testing.assert_array_equal(obs["frames"][-1], s["frame"], err_msg=at)
            np.testing.assert_array_equal(obs["scalars"], s["scalars"], err_msg=at)
            action, mask, logits, value = p.step(obs["frames"][-1], obs["scalars"])
            assert action == s["action"], at
            # The runtime's mask and the environment's are the same rules (runtime::actions).
            np.testing.assert_array_equal(mask, env.action_masks(), err_msg=at)
            obs, reward, terminated, truncated, info = env.step(action)
            assert reward == s["reward"], at
            assert info["reward_terms"] == s["reward_terms"], at
            assert round(info["steer"] * 10) == s["steer_tenths"], at
            assert not (terminated or truncated), at


def test_replay_of_the_log_is_identical_and_of_a_tampered_copy_diverges(tmp_path):
    assert reins.replay(LOG) is None
    assert reins.replay(LOG, policy=POLICY) is None
    d = reins.replay(TAMPERED)
    assert isinstance(d, reins.Divergence)
    assert (d.step, d.episode, d.index) == (TAMPERED_STEP, 1, TAMPERED_STEP - LOG_STEPS)
    assert d.field == "action" and d.logged != d.replayed
    assert (d.count, d.decisions) == (1, LOG_EPISODES * LOG_STEPS)
    assert "field='action'" in repr(d)


def test_replay_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.mcap"):
        reins.replay(tmp_path / "nowhere.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all" * 10)
    with pytest.raises(reins.ReinsError, match="junk.mcap"):
        reins.replay(junk)
    with pytest.raises(reins.ReinsError, match="junk.mcap"):
        reins.read_log(junk)
    cut = tmp_path / "cut.mcap"
    data = LOG.read_bytes()
    # The policy attachment comes first; cut inside the step messages after it.
    cut.write_bytes(data[: len(data) - 15_000])
    with pytest.raises(reins.ReinsError, match=r"cut.mcap: log cut short"):
        reins.replay(cut)
    partial = reins.read_log(cut)
    assert not partial["complete"] and partial["cut"]
    assert 0 < len(partial["steps"]) < LOG_EPISODES * LOG_STEPS
    other = tmp_path / "other.rpol"
    shutil.copy(POLICY.parent / "generalist-rel-0.5.rpol", other)
    with pytest.raises(reins.ReinsError, match="other.rpol has CRC"):
        reins.replay(LOG, policy=other)
    d = reins.replay(LOG, policy=other, force=True)
    assert d is not None and d.step == 0


def test_the_latent_is_the_encoders_output_of_the_last_frame(log):
    p = reins.Policy(POLICY)
    assert not p.latent().any(), "zeros before the first step"
    steps = log["steps"]
    p.step(steps[0]["frame"], steps[0]["scalars"])
    z0 = p.latent()
    assert z0.dtype == np.float32 and z0.ndim == 1 and z0.size > 0 and z0.any()
    # The encoder sees only the frame: other scalars, same latent; another frame, another one.
    p.step(steps[0]["frame"], [0.0] * 5)
    np.testing.assert_array_equal(p.latent(), z0)
    later = next(s for s in steps if not np.array_equal(s["frame"], steps[0]["frame"]))
    p.step(later["frame"], later["scalars"])
    assert not np.array_equal(p.latent(), z0)
