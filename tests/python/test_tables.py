"""TabularEnv offline: validation, the two file forms, determinism, Gymnasium's P."""

import io
import json
import types
import zipfile

import numpy as np
import pytest

import erpo

# Three states, two actions: state 0 moves right or slips back; 1 reaches the terminal goal 2.
THREE_STATE_P = {
    0: {0: [(1.0, 0, 0.0, False)], 1: [(0.75, 1, 0.0, False), (0.25, 0, 0.0, False)]},
    1: {0: [(1.0, 0, 0.0, False)], 1: [(1.0, 2, 1.0, True)]},
    2: {0: [(1.0, 2, 0.0, True)], 1: [(1.0, 2, 0.0, True)]},
}


def three_state(**overrides) -> dict:
    fields = dict(offsets=[0, 1, 3, 4, 5, 6, 7], next_state=[0, 1, 0, 0, 2, 2, 2],
                  probability=[1.0, 0.75, 0.25, 1.0, 1.0, 1.0, 1.0], reward=[0, 0, 0, 0, 1, 0, 0],
                  terminal=[False, False, False, False, True, True, True], start=[1.0, 0.0, 0.0], max_steps=10)
    fields.update(overrides)
    return fields


def test_from_p_of_a_hand_written_three_state_p():
    env = erpo.TabularEnv.from_p(THREE_STATE_P, [1.0, 0.0, 0.0], 10)
    assert (env.num_states, env.num_actions, env.num_outcomes, env.max_steps) == (3, 2, 7, 10)
    assert env == erpo.TabularEnv(**three_state())
    assert env.offsets.dtype == np.int64 and env.probability.dtype == np.float64 and env.terminal.dtype == bool
    assert env.reward_per_step is None
    # The same P as json.dump writes it (string keys) and as lists.
    as_json = json.loads(json.dumps(THREE_STATE_P))
    assert erpo.TabularEnv.from_p(as_json, [1, 0, 0], 10) == env
    as_lists = [[THREE_STATE_P[s][a] for a in range(2)] for s in range(3)]
    assert erpo.TabularEnv.from_p(as_lists, [1, 0, 0], 10) == env


def test_from_gymnasium_is_duck_typed():
    unwrapped = types.SimpleNamespace(P=THREE_STATE_P, initial_state_distrib=np.array([1.0, 0, 0]))
    env = types.SimpleNamespace(unwrapped=unwrapped, spec=types.SimpleNamespace(max_episode_steps=7))
    table = erpo.from_gymnasium(env)
    assert table.max_steps == 7 and table == erpo.TabularEnv(**three_state(max_steps=7))
    assert erpo.from_gymnasium(env, max_steps=3).max_steps == 3
    with pytest.raises(ValueError, match="give max_steps"):
        erpo.from_gymnasium(types.SimpleNamespace(unwrapped=unwrapped, spec=None))
    old_style = types.SimpleNamespace(P=THREE_STATE_P, isd=[1.0, 0, 0])
    assert erpo.from_gymnasium(old_style, max_steps=7) == table


@pytest.mark.parametrize("overrides, message", [
    (dict(probability=[1.0, 0.75, 0.5, 1.0, 1.0, 1.0, 1.0]),
     r"pair 1 \(state 0, action 1; outcomes \[1, 3\)\) sum to 1.25, not 1"),
    (dict(probability=[1.0, 0.75, 0.25 + 2e-9, 1.0, 1.0, 1.0, 1.0]), r"pair 1 .* not 1 \(tolerance 1e-09\)"),
    (dict(next_state=[0, 1, 0, 0, 3, 2, 2]), r"next_state\[4\] = 3 is out of range \[0, 3\)"),
    (dict(next_state=[0, 1, 0, 0, -1, 2, 2]), r"next_state\[4\] = -1 is out of range"),
    (dict(offsets=[0, 1, 3, 4, 5, 7]), r"offsets has 6 entries; it needs S\*A \+ 1 for S = 3"),
    (dict(offsets=[0, 1, 1, 4, 5, 6, 7]), r"pair 1 \(state 0, action 1\) has no outcome"),
    (dict(offsets=[1, 1, 3, 4, 5, 6, 7]), r"offsets\[0\] must be 0"),
    (dict(offsets=[0, 1, 3, 4, 5, 6, 6]), r"pair 5 \(state 2, action 1\) has no outcome"),
    (dict(reward=[0, 0, 0, 1]), r"reward has 4 entries; next_state has 7"),
    (dict(terminal=[0, 0, 0, 0, 2, 1, 1]), r"terminal\[4\] = 2; it must be 0 or 1"),
    (dict(terminal=[0.0, 0, 0, 0, 1, 1, 1]), r"terminal must hold booleans \(or 0/1 integers\); got dtype float64"),
    (dict(probability=[[1.0, 0.75, 0.25, 1.0, 1.0, 1.0, 1.0]]), r"probability must be one-dimensional"),
    (dict(reward=[0, 0, 0, 0, np.nan, 0, 0]), r"reward\[4\] = nan is not finite"),
    (dict(probability=[1.0, 1.25, -0.25, 1.0, 1.0, 1.0, 1.0]), r"probability\[1\] = 1.25 is not in \[0, 1\]"),
    (dict(start=[0.5, 0.25, 0.0]), r"start sums to 0.75, not 1"),
    (dict(start=[]), r"start must have one entry per state"),
    (dict(max_steps=0), r"max_steps must be a positive integer; got 0"),
    (dict(max_steps=2.5), r"max_steps must be a positive integer"),
    (dict(state_names=["a", "b"]), r"state_names has 2 names; the table has 3 states"),
    (dict(action_names=["left", 1]), r"action_names\[1\] must be a string"),
    (dict(reward_per_step=[0.0] * 6), r"reward_per_step has 6 entries; next_state has 7"),
])
def test_validation_names_the_field_and_index(overrides, message):
    with pytest.raises(ValueError, match=message):
        erpo.TabularEnv(**three_state(**overrides))


@pytest.mark.parametrize("P, message", [
    ({0: {0: []}}, r"P\[0\]\[0\] has no outcome"),
    ({0: {0: [(1.0, 0, 0.0)]}}, r"P\[0\]\[0\]\[0\] must be \(probability, next_state, reward, done"),
    ({0: {0: [(1.0, 0.0, 0.0, True)]}}, r"P\[0\]\[0\]\[0\]: the next state must be an integer"),
    ({0: {0: [(1.0, 0, 0.0, 2)]}}, r"P\[0\]\[0\]\[0\]: done must be true/false \(or 0/1\)"),
    ({0: {0: [(1.0, 0, 0.0, True)]}, 2: {0: [(1.0, 0, 0.0, True)]}}, r"P has 2 keys but not 1"),
    ({0: {0: [(1.0, 0, 0.0, True)]}, 1: {0: [(1.0, 0, 0.0, True)], 1: [(1.0, 0, 0.0, True)]}},
     r"P\[1\] has 2 actions; P\[0\] has 1"),
    ({"x": {}}, r"P has key 'x'"),
])
def test_from_p_validation(P, message):
    with pytest.raises(ValueError, match=message):
        erpo.TabularEnv.from_p(P, [1.0] + [0.0] * (len(P) - 1), 5)


def full_table():
    return erpo.TabularEnv(**three_state(reward_per_step=[0, 0, 0, 0, -0.1, 0, 0], state_names=["s0", "s1", "goal"],
                                         action_names=["stay", "go"], reward=[0.1, 0, 0, 0, 1 / 3, 0, 0]))


def test_npz_bytes_are_deterministic_and_numpy_reads_them():
    a, b = full_table().to_npz_bytes(), full_table().to_npz_bytes()
    assert a == b and full_table().digest() == erpo.TabularEnv.from_npz_bytes(a).digest()
    assert full_table().to_npz_bytes(compress=True) == full_table().to_npz_bytes(compress=True)
    with zipfile.ZipFile(io.BytesIO(a)) as archive:
        assert {info.date_time for info in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    with np.load(io.BytesIO(a)) as arrays:
        assert {name: arrays[name].dtype.str for name in arrays.files} == {
            "offsets": "<i8", "next_state": "<i8", "probability": "<f8", "reward": "<f8", "terminal": "|b1",
            "start": "<f8", "max_steps": "<i8", "reward_per_step": "<f8", "state_names": "<U4",
            "action_names": "<U4"}
        assert arrays["max_steps"].shape == () and list(arrays["action_names"]) == ["stay", "go"]
    assert full_table().digest().startswith("sha256:") and len(full_table().digest()) == 7 + 64


@pytest.mark.parametrize("table", [full_table(), erpo.TabularEnv(**three_state())])
def test_npz_and_json_round_trip(tmp_path, table):
    table.save_npz(tmp_path / "t.npz")
    table.save_json(tmp_path / "t.json")
    assert erpo.TabularEnv.load(tmp_path / "t.npz") == table
    assert erpo.TabularEnv.load(tmp_path / "t.json") == table
    assert (tmp_path / "t.npz").read_bytes() == table.to_npz_bytes()
    document = json.loads((tmp_path / "t.json").read_text())
    assert set(document["P"]) == {"0", "1", "2"} and document["max_steps"] == 10
    assert erpo.TabularEnv.from_gym_json(table.to_gym_json()).to_npz_bytes() == table.to_npz_bytes()


def test_numpy_savez_files_load(tmp_path):
    fields = three_state()
    arrays = {"offsets": np.array(fields["offsets"], dtype=np.int64),
              "next_state": np.array(fields["next_state"], dtype=np.int64),
              "probability": np.array(fields["probability"]), "reward": np.array(fields["reward"], dtype=np.float64),
              "terminal": np.array(fields["terminal"]), "start": np.array(fields["start"]),
              "max_steps": np.array([10], dtype=np.int64)}
    np.savez(tmp_path / "plain.npz", **arrays)
    np.savez_compressed(tmp_path / "compressed.npz", **arrays)
    expected = erpo.TabularEnv(**fields)
    assert erpo.TabularEnv.load(tmp_path / "plain.npz") == expected
    assert erpo.TabularEnv.load(tmp_path / "compressed.npz") == expected
    # The other dtypes the coordinator reads.
    np.savez(tmp_path / "narrow.npz", **dict(arrays, offsets=arrays["offsets"].astype(np.int32),
                                             next_state=arrays["next_state"].astype(np.uint8),
                                             probability=arrays["probability"].astype(np.float32),
                                             terminal=arrays["terminal"].astype(np.int32)))
    assert erpo.TabularEnv.load(tmp_path / "narrow.npz") == expected
    np.savez(tmp_path / "big-endian.npz", **dict(arrays, offsets=arrays["offsets"].astype(">i8")))
    with pytest.raises(ValueError, match=r"big-endian.npz: .npz array offsets must have dtype <i8 "
                                         r"\(or <i4, \|u1, \|b1\); got >i8"):
        erpo.TabularEnv.load(tmp_path / "big-endian.npz")
    np.savez(tmp_path / "short.npz", **{k: v for k, v in arrays.items() if k != "start"})
    with pytest.raises(ValueError, match=r".npz lacks the arrays start"):
        erpo.TabularEnv.load(tmp_path / "short.npz")


def test_json_forms():
    document = json.loads(erpo.TabularEnv(**three_state()).to_gym_json())
    document["initial_state_distrib"] = document.pop("isd")
    document["P"]["2"]["0"][0][3] = 1  # done as 0/1
    assert erpo.TabularEnv.from_gym_json(json.dumps(document)) == erpo.TabularEnv(**three_state())


def test_json_errors(tmp_path):
    with pytest.raises(ValueError, match=r"unknown keys max_step; allowed"):
        erpo.TabularEnv.from_gym_json('{"P": [], "isd": [], "max_step": 3}')
    with pytest.raises(ValueError, match=r"lacks max_steps"):
        erpo.TabularEnv.from_gym_json('{"P": [], "isd": []}')
    with pytest.raises(ValueError, match=r"a table file ends in .npz or .json"):
        erpo.TabularEnv.load(tmp_path / "t.env")


def test_to_gymnasium_policy():
    policy = np.array([[0.5, 0.5], [0.1, 0.9], [1.0, 0.0]])
    np.testing.assert_array_equal(erpo.to_gymnasium_policy(policy), policy)
    np.testing.assert_array_equal(erpo.to_gymnasium_policy(policy, greedy=True), [0, 1, 0])  # ties: lowest id
    with pytest.raises(ValueError, match=r"\[states, actions\] array"):
        erpo.to_gymnasium_policy(np.ones(3))
