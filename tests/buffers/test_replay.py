"""ReplayBuffer: stacks rebuilt from single frames equal what the env produced."""

from collections import deque

import numpy as np
import pytest
import torch
from conftest import obs_space

from dgmrl_sumo.agents.common import atomic_torch_save, load_checkpoint
from dgmrl_sumo.buffers.replay import ReplayBuffer

N, F, HW = 4, 3, 6
SPACE = obs_space(N, F, HW)


class FakeVecEnv:
    """Vector env with history stacks, repeat-first padding and NEXT_STEP autoreset.

    Each frame is random, so a stack rebuilt from a wrong or overwritten frame cannot match.
    Every step gets a unique id, written into action[0], to find the ground truth of a sample.
    """

    def __init__(self, n_envs, rng, max_len=9):
        self.n, self.rng, self.max_len = n_envs, rng, max_len
        self.hist = [None] * n_envs
        self.t = [0] * n_envs
        self.len = [0] * n_envs
        self.needs_reset = [True] * n_envs
        self.frame_id = [None] * n_envs  # ids of the frames in the current stack (for checks)

    def _frame(self):
        r = self.rng
        return {
            "bev": r.integers(0, 256, (3, HW, HW), dtype=np.uint8),
            "node_features": r.random((1, N, F), dtype=np.float32),
            "adjacency": r.random((1, N, N), dtype=np.float32),
            "node_mask": (r.random((1, N)) > 0.3).astype(np.float32),
        }

    def _stack(self, i):
        frames = list(self.hist[i])
        out = {}
        for k in SPACE:
            h = 3 if k == "bev" else 7
            out[k] = np.concatenate([f[k] for f in frames[-h:]], axis=0)
        return out

    def _reset_one(self, i):
        first = self._frame()
        self.hist[i] = deque([first] * 7, maxlen=7)  # pad: first frame repeated
        self.t[i] = 0
        self.len[i] = int(self.rng.integers(1, self.max_len + 1))
        self.needs_reset[i] = False

    def reset(self):
        for i in range(self.n):
            self._reset_one(i)
        return self._batch([self._stack(i) for i in range(self.n)])

    @staticmethod
    def _batch(stacks):
        return {k: np.stack([s[k] for s in stacks]) for k in SPACE}

    def step(self):
        """Returns next_obs, reward, terminated, truncated, valid (False = autoreset step)."""
        stacks, rew, term, trunc, valid = [], [], [], [], []
        for i in range(self.n):
            if self.needs_reset[i]:
                self._reset_one(i)
                stacks.append(self._stack(i))
                rew.append(0.0), term.append(False), trunc.append(False), valid.append(False)
                continue
            self.hist[i].append(self._frame())
            self.t[i] += 1
            done = self.t[i] >= self.len[i]
            is_term = done and bool(self.rng.random() < 0.5)
            stacks.append(self._stack(i))
            rew.append(float(self.rng.normal())), term.append(is_term)
            trunc.append(done and not is_term), valid.append(True)
            self.needs_reset[i] = done
        return (self._batch(stacks), np.array(rew, np.float32), np.array(term),
                np.array(trunc), np.array(valid))


def run_env(buf, n_envs, steps, seed, max_len=9, every=None, check=None):
    """Drive the fake env like a trainer; return ground truth {id: transition} and frame count.

    ``check(truth, n_frames)`` is called every ``every`` steps.
    """
    rng = np.random.default_rng(seed)
    env = FakeVecEnv(n_envs, rng, max_len)
    obs = env.reset()
    truth = {}
    next_id = 0
    # frame bookkeeping that mirrors the documented write order, to predict validity
    n_frames = 0
    stream_frames = [[] for _ in range(n_envs)]
    for step in range(steps):
        act = rng.uniform(-1, 1, (n_envs, 2)).astype(np.float32)
        ids = np.arange(next_id, next_id + n_envs)
        next_id += n_envs
        act[:, 0] = ids
        nxt, rew, term, trunc, valid = env.step()
        buf.add(obs, act, rew, nxt, term, trunc, valid=valid)
        for i in range(n_envs):
            if not valid[i]:
                continue
            if not stream_frames[i]:
                stream_frames[i] = [n_frames]
                n_frames += 1
            stream_frames[i].append(n_frames)
            n_frames += 1
            chain = stream_frames[i][-9:]  # newest frame + 7 ancestors (or episode start)
            truth[int(ids[i])] = dict(
                obs={k: v[i].copy() for k, v in obs.items()},
                next_obs={k: v[i].copy() for k, v in nxt.items()},
                reward=rew[i], done=float(term[i]), end=bool(term[i] or trunc[i]), env=i,
                oldest=chain[-8] if len(chain) >= 8 else chain[0])
            if term[i] or trunc[i]:
                stream_frames[i] = []
        obs = nxt
        if every and (step + 1) % every == 0:
            check(truth, n_frames)
    return truth, n_frames


def check_samples(buf, truth, n_frames, rng):
    expected = {i for i, t in truth.items() if t["oldest"] >= n_frames - buf.capacity}
    b = buf.sample_numpy(20 * len(expected) + 100, rng)  # enough to draw every one
    ids, first = np.unique(b["actions"][:, 0].astype(np.int64), return_index=True)
    seen = set(ids.tolist())
    for tid, j in zip(ids, first):
        t = truth[int(tid)]
        for k in SPACE:
            np.testing.assert_array_equal(b["obs"][k][j], t["obs"][k], err_msg=f"obs {k}")
            np.testing.assert_array_equal(b["next_obs"][k][j], t["next_obs"][k],
                                          err_msg=f"next_obs {k}")
        assert b["rewards"][j] == t["reward"]
        assert b["dones"][j] == t["done"]
    return seen, expected


@pytest.mark.parametrize("n_envs,capacity,steps,max_len", [
    (1, 500, 60, 9), (3, 500, 100, 9), (3, 97, 300, 9), (4, 61, 400, 9), (2, 40, 400, 25)])
def test_rebuilt_stacks_match_env(n_envs, capacity, steps, max_len):
    buf = ReplayBuffer(capacity, SPACE, 2, n_envs=n_envs, check_consistency=True)
    rng = np.random.default_rng(0)
    n_checks = []

    def check(truth, n_frames):
        seen, expected = check_samples(buf, truth, n_frames, rng)
        # only transitions whose frames are all still held, and (many samples) all of them
        assert seen <= expected
        assert seen == expected
        assert len(buf) == len(expected)
        if n_frames > capacity:  # wrap-around happened and dropped old transitions
            assert len(expected) < len(truth)
        n_checks.append(n_frames > capacity)

    run_env(buf, n_envs, steps, seed=capacity + n_envs, max_len=max_len, every=5, check=check)
    assert capacity == 500 or sum(n_checks) > 20  # most checks ran after wrap-around


def test_consistency_check_catches_wrong_next_obs():
    buf = ReplayBuffer(100, SPACE, 2, n_envs=1, check_consistency=True)
    env = FakeVecEnv(1, np.random.default_rng(1), max_len=50)
    obs = env.reset()
    nxt, rew, term, trunc, valid = env.step()
    buf.add(obs, np.zeros((1, 2)), rew, nxt, term, trunc)
    with pytest.raises(ValueError, match="does not continue"):
        buf.add(obs, np.zeros((1, 2)), rew, nxt, term, trunc)  # obs is not the last next_obs


def test_state_dict_round_trip_exact(tmp_path):
    n_envs, cap, extras = 3, 120, {"prior_mean": (2,)}
    rng = np.random.default_rng(5)
    env = FakeVecEnv(n_envs, rng)
    obs = env.reset()
    steps = []  # record the add() calls once, replay them into several buffers
    for _ in range(100):
        nxt, rew, term, trunc, valid = env.step()
        ex = {"prior_mean": rng.random((n_envs, 2), dtype=np.float32)}
        steps.append((obs, rng.random((n_envs, 2)), rew, nxt, term, trunc, valid, ex))
        obs = nxt

    def feed(b, part):
        for o, a, r, n, te, tr, v, ex in part:
            b.add(o, a, r, n, te, tr, valid=v, obs_extras=ex, next_extras=ex)

    full = ReplayBuffer(cap, SPACE, 2, n_envs=n_envs, extras=extras)
    feed(full, steps)
    first = ReplayBuffer(cap, SPACE, 2, n_envs=n_envs, extras=extras)
    feed(first, steps[:70])  # wraps already (about 2 frames per step per env)
    sd = {k: np.array(v) for k, v in first.state_dict().items()}  # copies, as a file holds
    resumed = ReplayBuffer(cap, SPACE, 2, n_envs=n_envs, extras=extras)
    resumed.load_state_dict(sd)
    for k, v in first.state_dict().items():
        np.testing.assert_array_equal(resumed.state_dict()[k], v, err_msg=k)
    a = first.sample(64, np.random.default_rng(9))
    b = resumed.sample(64, np.random.default_rng(9))
    for k in SPACE:
        assert torch.equal(a.obs[k], b.obs[k]) and torch.equal(a.next_obs[k], b.next_obs[k])
    assert torch.equal(a.extras["prior_mean"], b.extras["prior_mean"])
    # the resumed buffer continues exactly like one that never stopped (streams mid-episode)
    feed(resumed, steps[70:])
    for k, v in full.state_dict().items():
        np.testing.assert_array_equal(resumed.state_dict()[k], v, err_msg=k)
    # through a file, as the trainer does: numpy arrays and the zero-copy tensor form
    for as_tensors in (False, True):
        path = tmp_path / f"buf{int(as_tensors)}.pt"
        atomic_torch_save({"buffer": first.state_dict(as_tensors=as_tensors)}, path)
        again = ReplayBuffer(cap, SPACE, 2, n_envs=n_envs, extras=extras)
        again.load_state_dict(load_checkpoint(path)["buffer"])
        for k, v in first.state_dict().items():
            np.testing.assert_array_equal(again.state_dict()[k], v, err_msg=k)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(cap + 1, SPACE, 2, n_envs=n_envs, extras=extras).load_state_dict(sd)


def test_batch_types_and_extras_alignment():
    buf = ReplayBuffer(50, SPACE, 2, n_envs=2, extras={"tag": (1,)})
    env = FakeVecEnv(2, np.random.default_rng(3))
    obs = env.reset()
    # tag = the node_features of the newest snapshot's first value, so it is checkable
    calls = []

    def lazy(o):
        def f():
            calls.append(1)
            return {"tag": o["node_features"][:, -1, 0, :1]}
        return f

    for _ in range(20):
        nxt, rew, term, trunc, valid = env.step()
        buf.add(obs, np.zeros((2, 2)), rew, nxt, term, trunc, valid=valid,
                obs_extras=lazy(obs), next_extras={"tag": nxt["node_features"][:, -1, 0, :1]})
        obs = nxt
    assert 1 <= len(calls) < 20  # only evaluated on steps where an episode starts
    b = buf.sample(32, np.random.default_rng(0))
    assert b.obs["bev"].dtype == torch.uint8 and b.obs["bev"].shape == (32, 9, HW, HW)
    assert b.next_obs["adjacency"].shape == (32, 7, N, N)
    assert b.actions.shape == (32, 2) and b.rewards.shape == (32,) and b.dones.shape == (32,)
    assert torch.equal(b.extras["tag"][:, 0], b.obs["node_features"][:, -1, 0, 0])
    assert torch.equal(b.next_extras["tag"][:, 0], b.next_obs["node_features"][:, -1, 0, 0])


def test_empty_buffer_and_full_size_memory():
    buf = ReplayBuffer(10, SPACE, 2)
    with pytest.raises(ValueError, match="no complete transition"):
        buf.sample(4, np.random.default_rng(0))
    space = {"bev": ((9, 80, 80), np.uint8), "node_features": ((7, 10, 8), np.float32),
             "adjacency": ((7, 10, 10), np.float32), "node_mask": ((7, 10), np.float32)}
    big = ReplayBuffer(200_000, space, 2, n_envs=8)  # np.zeros is lazy: no real allocation
    assert big.nbytes <= 5 * 1024**3


def test_key_without_history_is_stored_whole():
    space = {"node_mask": ((7, N), np.float32), "speed": ((3,), np.float32)}
    buf = ReplayBuffer(50, space, 1, n_envs=1)
    rng = np.random.default_rng(0)
    hist = [rng.random(N).astype(np.float32)] * 7
    obs = {"node_mask": np.stack(hist)[None], "speed": rng.random((1, 3), dtype=np.float32)}
    seen = {}
    for t in range(12):
        hist = hist[1:] + [rng.random(N).astype(np.float32)]
        nxt = {"node_mask": np.stack(hist)[None], "speed": rng.random((1, 3), dtype=np.float32)}
        buf.add(obs, np.array([[t]]), np.zeros(1), nxt, np.zeros(1), np.zeros(1))
        seen[t] = (obs, nxt)
        obs = nxt
    b = buf.sample_numpy(64, rng)
    for j, t in enumerate(b["actions"][:, 0].astype(int)):
        o, n = seen[t]
        np.testing.assert_array_equal(b["obs"]["speed"][j], o["speed"][0])
        np.testing.assert_array_equal(b["next_obs"]["speed"][j], n["speed"][0])
        np.testing.assert_array_equal(b["obs"]["node_mask"][j], o["node_mask"][0])


def _stack_summary(stacks):
    """A per-observation extra that depends on the whole stack (all 7 snapshots and 3 BEV frames)."""
    nf = stacks["node_features"].reshape(len(stacks["node_features"]), -1).sum(-1)
    bev = stacks["bev"].reshape(len(stacks["bev"]), -1).astype(np.float64).sum(-1)
    return {"summary": np.stack([nf, bev], -1).astype(np.float32)}


def _chunked_buffer(cap=60, n_envs=2, chunk=8, calls=None):
    def fn(stacks):
        if calls is not None:
            calls.append(len(stacks["bev"]))
        return _stack_summary(stacks)

    return ReplayBuffer(cap, SPACE, 2, n_envs=n_envs, extras={"summary": (2,)}, extras_fn=fn,
                        extras_chunk=chunk)


def test_extras_fn_computes_chunks_of_rebuilt_observations():
    calls = []
    buf = _chunked_buffer(calls=calls)
    env = FakeVecEnv(2, np.random.default_rng(4))
    obs = env.reset()
    for _ in range(60):  # wraps the 60-slot ring
        nxt, rew, term, trunc, valid = env.step()
        buf.add(obs, np.zeros((2, 2)), rew, nxt, term, trunc, valid=valid)
        obs = nxt
        assert buf.n_written - buf.extras_upto < 8
    assert calls and set(calls) == {8}  # only whole chunks, batched
    b = buf.sample(64, np.random.default_rng(1))
    np.testing.assert_allclose(b.extras["summary"].numpy(),
                               _stack_summary({k: v.numpy() for k, v in b.obs.items()})["summary"], rtol=1e-6)
    np.testing.assert_allclose(b.next_extras["summary"].numpy(),
                               _stack_summary({k: v.numpy() for k, v in b.next_obs.items()})["summary"], rtol=1e-6)
    # transitions whose chunk is still open are never sampled
    sampled = buf.sample_numpy(500, np.random.default_rng(2))["slots"]
    assert (buf.stamp[sampled] < buf.extras_upto).all()
    with pytest.raises(ValueError, match="computes its extras"):
        buf.add(obs, np.zeros((2, 2)), rew, nxt, term, trunc, obs_extras={"summary": np.zeros((2, 2))})


def test_extras_fn_waits_for_the_first_chunk():
    buf = _chunked_buffer(n_envs=1, chunk=8)
    env = FakeVecEnv(1, np.random.default_rng(6), max_len=50)
    obs = env.reset()
    for _ in range(6):  # 7 frames written (start + 6): the first chunk of 8 is open
        nxt, rew, term, trunc, valid = env.step()
        buf.add(obs, np.zeros((1, 2)), rew, nxt, term, trunc, valid=valid)
        obs = nxt
    assert len(buf) == 0
    nxt, rew, term, trunc, valid = env.step()
    buf.add(obs, np.zeros((1, 2)), rew, nxt, term, trunc, valid=valid)
    assert buf.extras_upto == 8 and len(buf) == 7


def test_extras_fn_resume_mid_chunk_equals_uninterrupted():
    rng = np.random.default_rng(8)
    env = FakeVecEnv(2, rng)
    obs = env.reset()
    steps = []
    for _ in range(50):
        nxt, rew, term, trunc, valid = env.step()
        steps.append((obs, rng.random((2, 2)), rew, nxt, term, trunc, valid))
        obs = nxt

    def feed(b, part):
        for o, a, r, n, te, tr, v in part:
            b.add(o, a, r, n, te, tr, valid=v)

    full, first = _chunked_buffer(), _chunked_buffer()
    feed(full, steps)
    feed(first, steps[:22])
    assert first.n_written % 8 != 0  # interrupted inside a chunk
    resumed = _chunked_buffer()
    resumed.load_state_dict({k: np.array(v) for k, v in first.state_dict().items()})
    feed(resumed, steps[22:])
    for k, v in full.state_dict().items():
        np.testing.assert_array_equal(resumed.state_dict()[k], v, err_msg=k)



def episodes_of(truth):
    """The transition ids of ``run_env``'s ground truth, episode by episode (ids grow with the step)."""
    episodes, current = [], {}
    for tid in sorted(truth):
        env = truth[tid]["env"]
        current.setdefault(env, []).append(tid)
        if truth[tid]["end"]:
            episodes.append(current.pop(env))
    return episodes + list(current.values())

@pytest.mark.parametrize("n_step,n_envs,capacity", [(3, 1, 500), (5, 3, 500), (4, 2, 53)])
def test_n_step_samples_sum_the_episode_rewards_up_to_its_end(n_step, n_envs, capacity):
    gamma = 0.9
    buf = ReplayBuffer(capacity, SPACE, 2, n_envs=n_envs, n_step=n_step, gamma=gamma)
    truth, _ = run_env(buf, n_envs, 150, seed=3)
    following = {tid: ep[j:j + n_step] for ep in episodes_of(truth) for j, tid in enumerate(ep)}
    b = buf.sample_numpy(400, np.random.default_rng(0))
    windows = 0
    for j, tid in enumerate(b["actions"][:, 0].astype(np.int64)):
        window = following[int(tid)]
        last = next((k for k, w in enumerate(window) if truth[w]["end"]), len(window) - 1)
        window = window[:last + 1]
        windows += len(window) > 1
        expected = sum(gamma ** k * truth[w]["reward"] for k, w in enumerate(window))
        assert b["rewards"][j] == pytest.approx(expected, rel=1e-5, abs=1e-5)
        assert b["discounts"][j] == pytest.approx(gamma ** len(window))
        assert b["dones"][j] == truth[window[-1]]["done"]
        for k in SPACE:
            np.testing.assert_array_equal(b["obs"][k][j], truth[int(tid)]["obs"][k], err_msg=k)
            np.testing.assert_array_equal(b["next_obs"][k][j], truth[window[-1]]["next_obs"][k], err_msg=k)
    assert windows > 100  # most samples reach past their first step


def test_one_step_buffer_has_no_discounts_and_n_step_survives_resume():
    one = ReplayBuffer(300, SPACE, 2, n_envs=2)
    run_env(one, 2, 60, seed=5)
    assert "discounts" not in one.sample_numpy(8, np.random.default_rng(0))
    assert one.sample(8, np.random.default_rng(0)).discounts is None
    buf = ReplayBuffer(97, SPACE, 2, n_envs=2, n_step=4, gamma=0.95)
    run_env(buf, 2, 200, seed=5)  # wraps the ring: some predecessors are overwritten
    again = ReplayBuffer(97, SPACE, 2, n_envs=2, n_step=4, gamma=0.95)
    again.load_state_dict(buf.state_dict())
    np.testing.assert_array_equal(again.succ, buf.succ)
    a, b = (x.sample_numpy(64, np.random.default_rng(1)) for x in (buf, again))
    for key in ("rewards", "dones", "discounts"):
        np.testing.assert_array_equal(a[key], b[key])


def test_n_step_must_be_positive_and_know_gamma():
    with pytest.raises(ValueError, match="n_step must be >= 1"):
        ReplayBuffer(50, SPACE, 2, n_step=0, gamma=0.99)
    with pytest.raises(ValueError, match="n_step > 1 needs the learner's gamma"):
        ReplayBuffer(50, SPACE, 2, n_step=3)
