"""Bad arguments and bad files raise typed exceptions naming what was expected and found."""

import numpy as np
import pytest

import reins
from conftest import POLICY


def test_unknown_map():
    with pytest.raises(ValueError, match=r'map: expected default, town01, town02, town07 .* found "town99" \(no such file\)'):
        reins.make_env("town99")
    with pytest.raises(ValueError, match="map"):
        reins.make_vec_env(2, map="/no/such/map.xodr")


def test_a_map_file_that_is_not_opendrive(tmp_path):
    bad = tmp_path / "bad.xodr"
    bad.write_text("<OpenDRIVE><header/></OpenDRIVE")
    with pytest.raises(reins.ReinsError, match="bad.xodr"):
        reins.make_env(bad, routes="random")


def test_unknown_action_space():
    with pytest.raises(ValueError, match=r'action_space: expected one of f-0.5, .*rel-1.0, found "rel-0.7"'):
        reins.make_env("town07", action_space="rel-0.7")
    # Labels are case-insensitive, as on the command line.
    assert reins.make_env("town07", action_space="Rel-1.0").action_space_label == "rel-1.0"


def test_unknown_route():
    with pytest.raises(ValueError, match=r"map \"town07\" has no route \"Z\".*some of: A, B1"):
        reins.make_env("town07", routes="Z")
    with pytest.raises(ValueError, match="route names separated by commas"):
        reins.make_env("town07", routes="A,,K")


def test_bad_seeds_and_sizes():
    with pytest.raises(ValueError, match="seed: expected an integer in 0..2\\*\\*64, found -1"):
        reins.make_env("town07", seed=-1)
    with pytest.raises(TypeError, match="seed: expected an integer"):
        reins.make_env("town07", seed=1.5)
    with pytest.raises(ValueError, match="at least one environment"):
        reins.make_vec_env(0, map="town07")
    with pytest.raises(TypeError, match="map: expected a string"):
        reins.make_env(7)


def test_policy_input_shapes():
    p = reins.Policy(POLICY)
    frame = np.zeros((64, 64, 3), np.uint8)
    scalars = np.zeros(5, np.float32)
    with pytest.raises(ValueError, match=r"frame: expected a uint8 array of shape \(64, 64, 3\), found shape \(4, 64, 64, 3\)"):
        p.step(np.zeros((4, 64, 64, 3), np.uint8), scalars)
    with pytest.raises(ValueError, match=r"found shape \(64, 64\)"):
        p.step(np.zeros((64, 64), np.uint8), scalars)
    with pytest.raises(TypeError):
        p.step(frame.astype(np.float32), scalars)
    with pytest.raises(ValueError, match="scalars: expected 5 numbers .* found 4"):
        p.step(frame, scalars[:4])
    # A non-contiguous view is read as it is seen.
    big = np.zeros((64, 128, 3), np.uint8)
    a, *_ = p.step(big[:, ::2], scalars)
    p.reset()
    b, *_ = p.step(frame, scalars)
    assert a == b


def test_missing_and_invalid_policy_files(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nothing.rpol: cannot read the policy file"):
        reins.Policy(tmp_path / "nothing.rpol")
    bad = tmp_path / "bad.rpol"
    bad.write_bytes(POLICY.read_bytes()[:1000])
    with pytest.raises(reins.ReinsError, match=r"bad.rpol: not a usable reins policy file: invalid policy file"):
        reins.Policy(bad)
    with pytest.raises(FileNotFoundError, match="nothing.rpol"):
        reins.replay(POLICY, policy=tmp_path / "nothing.rpol")
