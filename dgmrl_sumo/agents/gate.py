"""A gate over the expert prior: every `hold` simulation steps it picks an option and keeps it.

Options: `follow` (the prior drives, re-deciding every 0.1 s as it was trained to), `stop` (target
speed 0, lane kept) or `go` (full speed, lane kept). The decision lasts, which a one-step critic at
0.1 s cannot value (docs/notebook/2026-12-18-recipe-screening.md, rounds 6-8), while the prior keeps
its 0.1 s reactions.

The gate is a double DQN on frozen features of the prior (each member's encoder output and the
mixture's mean and std): n-step targets over options, gamma per simulation step (gamma^steps per
option), epsilon-greedy exploration. Its last layer starts at zero and ties go to `follow`, so the
untrained gate is the prior itself. With `heads` K > 1, K gates learn side by side from the same
replay (each on batches of its own) and the prior is overridden only where all K choose the same
override. With `time_aware`, the gate also sees the share of the episode left and its run of
overrides, and a timeout is terminal (Pardo et al. 2018, "Time limits in reinforcement learning").

`Gate` drives a training episode decision by decision and records it; `GateAgent` is the same gate
behind the agents' `act(obs)` interface, step by step, for evaluation, the bench and rendering.
"""
from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from dgmrl_sumo.agents.common import obs_to_tensors, polyak_update
from dgmrl_sumo.agents.distributions import mixture_moments
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.core.config_section import ConfigSection
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.envs.spec import decision_kwargs_of

FORMAT = "dgmrl_sumo.gate/1"
OPTION_ACTIONS = {"stop": np.array([-1.0, 0.0], np.float32), "go": np.array([1.0, 0.0], np.float32)}
OPTIONS = ("follow", *OPTION_ACTIONS)
# What `follow` drives: the prior's mixture mean (eq. 11), or that with the slowest member's speed.
FOLLOW_ACTIONS = ("mixture_mean", "slowest_member")
# `auto`: the one of FOLLOW_ACTIONS whose prior alone drives the validation episodes better (training.gate)
FOLLOW_AUTO = "auto"
FOLLOW_SETTINGS = (*FOLLOW_ACTIONS, FOLLOW_AUTO)  # what gate.follow_action accepts
FOLLOW_CHOICE_FILE = "follow_action.json"  # in the run folder: the rule `auto` chose, and each rule's validation


@dataclass
class GateConfig(ConfigSection):
    """The `gate:` block (experiments/defaults.yaml documents each key)."""

    SECTION = "gate"

    options: tuple[str, ...] = ("follow", "stop")
    hold: int = 5
    heads: int = 3
    hidden: int = 256
    override_cost: float = 0.01
    time_aware: bool = False
    follow_action: str = "mixture_mean"
    gamma: float = 0.99
    n_step: int = 4
    lr: float = 3.0e-4
    batch_size: int = 64
    buffer_size: int = 20_000
    warmup_steps: int = 5_000
    warmup_epsilon: float = 0.3
    epsilon: float = 0.1
    updates_per_decision: float = 2.0
    tau: float = 0.005
    seed: int = 0

    def __post_init__(self) -> None:
        self.options = tuple(self.options)
        if not self.options or self.options[0] != "follow" or len(set(self.options)) != len(self.options) \
                or any(o not in OPTIONS for o in self.options):
            raise UserInputError(f"gate.options: must start with follow and name each of {', '.join(OPTIONS)} "
                                 f"at most once, got {list(self.options)}")
        if self.follow_action not in FOLLOW_SETTINGS:
            raise UserInputError(f"gate.follow_action: must be one of {', '.join(FOLLOW_SETTINGS)}, "
                                 f"got {self.follow_action!r}")
        for name in ("hold", "heads", "hidden", "n_step", "batch_size", "buffer_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise UserInputError(f"gate.{name}: must be an integer >= 1, got {value!r}")
        if isinstance(self.warmup_steps, bool) or not isinstance(self.warmup_steps, int) or self.warmup_steps < 0:
            raise UserInputError(f"gate.warmup_steps: must be an integer >= 0, got {self.warmup_steps!r}")
        ranges = {"gamma": (0.0, 1.0), "lr": (0.0, math.inf), "warmup_epsilon": (0.0, 1.0), "epsilon": (0.0, 1.0),
                  "updates_per_decision": (0.0, math.inf), "tau": (0.0, 1.0), "override_cost": (0.0, math.inf)}
        for name, (low, high) in ranges.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high \
                    or math.isinf(value):
                raise UserInputError(f"gate.{name}: must be a finite number in [{low:g}, {high:g}], got {value!r}")


def check_gate_run(config: dict) -> None:
    """The run settings a gate cannot honour, refused by name before a run folder exists."""
    if config.get("select", {}).get("rule") != "validation":
        raise UserInputError("select.rule: a gate chooses best.pt on validation traffic (set select.rule=validation)")
    if decision_kwargs_of(config):
        raise UserInputError("env.action_repeat: a gate holds its options itself (gate.hold); leave it at 1")
    if config.get("n_envs", 1) != 1:
        raise UserInputError(f"n_envs: a gate trains on one env in its own process, got {config['n_envs']!r}")
    if config.get("env", {}).get("speed_bonus"):
        raise UserInputError("env.speed_bonus: a gate learns from the sparse reward alone; leave it at 0")


class PriorFeatures:
    """The prior's action and the gate's input features for one observation.

    The action is the mixture mean, or with `follow_action="slowest_member"` the mixture mean with
    the speed of the member that asks for the lowest: members that disagree about going are not
    averaged into a half-speed approach. The features are the same either way.

    Inside `remembering()` the output for an observation seen before (in this block or an earlier
    one) is the one kept then, not recomputed. The prior is frozen and deterministic, so no result
    changes; what it saves is the prior's forward pass, most of a validation's time: validation
    drives the same episodes every time, and a gate that mostly follows its prior revisits its states.
    """

    MEMO_LIMIT = 100_000  # observations kept (a few hundred MB of features); later ones are not

    def __init__(self, prior: ExpertPrior, follow_action: str = "mixture_mean") -> None:
        if follow_action not in FOLLOW_ACTIONS:
            raise UserInputError(f"gate.follow_action: {follow_action!r} is chosen by a training run on validation "
                                 f"traffic; a gate driven outside one needs one of {', '.join(FOLLOW_ACTIONS)}")
        self.prior = prior.eval()
        self.slowest_member = follow_action == "slowest_member"
        self.dim = len(prior.members) * prior.members[0].encoder.out_dim + 2 * prior.act_dim
        self._memo: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._remembering = False
        self.memo_hits = self.memo_misses = 0

    @contextmanager
    def remembering(self):
        """Inside: an observation seen in this or an earlier block gets the output kept then (this
        block's reuses and computations are counted in memo_hits and memo_misses)."""
        self._remembering, self.memo_hits, self.memo_misses = True, 0, 0
        try:
            yield self
        finally:
            self._remembering = False

    def _memo_key(self, obs) -> bytes:
        digest = hashlib.blake2b(digest_size=16)
        for key in self.prior.obs_keys:
            value = np.ascontiguousarray(obs[key])
            digest.update(f"{key}:{value.dtype.str}:{value.shape}".encode())
            digest.update(memoryview(value).cast("B"))
        return digest.digest()

    @torch.no_grad()
    def batch(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """(actions, features) of a batch of observations, or of one with a batch axis of 1."""
        t, _ = obs_to_tensors(obs, self.prior.obs_keys, self.prior.spec, self.prior.device)
        zs, means, stds = [], [], []
        for member in self.prior.members:
            z = member.encoder(t)
            mean, std = member.head(z)
            zs.append(z)
            means.append(mean)
            stds.append(std)
        means = torch.stack(means)
        mean, std = mixture_moments(means, torch.stack(stds))
        action = mean
        if self.slowest_member:
            action = mean.clone()
            action[:, 0] = means[:, :, 0].min(dim=0).values
        return action.clamp(-1.0, 1.0).cpu().numpy(), torch.cat([*zs, mean, std], dim=-1).cpu().numpy()

    def __call__(self, obs) -> tuple[np.ndarray, np.ndarray]:
        if not self._remembering:
            action, feat = self.batch(obs)
            return action[0], feat[0]
        key = self._memo_key(obs)
        kept = self._memo.get(key)
        if kept is None:
            self.memo_misses += 1
            action, feat = self.batch(obs)
            kept = action[0], feat[0]
            if len(self._memo) < self.MEMO_LIMIT:
                self._memo[key] = kept
        else:
            self.memo_hits += 1
        return kept[0].copy(), kept[1].copy()  # what the caller does with them never reaches the memo


class GateQ(nn.Module):
    """Q(s, option) from the prior's features; zero last layer, so every option starts equal."""

    def __init__(self, in_dim: int, n_options: int, hidden: int = 256) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.LayerNorm(in_dim), nn.Linear(in_dim, hidden), nn.ReLU(),
                                 nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, n_options))
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def members(self) -> list[GateQ]:
        return [self]

    def values(self, x: torch.Tensor) -> torch.Tensor:
        """Q of every option."""
        return self(x)


class UnanimousGateQ(nn.Module):
    """`heads` gates learnt side by side from the same replay, each on batches of its own. The
    ensemble overrides the prior only where every member's greedy option is the same override:
    its forward gives a one-hot score of that option, and of `follow` wherever they disagree."""

    def __init__(self, in_dim: int, n_options: int, heads: int, hidden: int = 256) -> None:
        super().__init__()
        self.heads = nn.ModuleList(GateQ(in_dim, n_options, hidden) for _ in range(heads))
        self.n_options = n_options

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        greedy = torch.stack([head(x).argmax(-1) for head in self.heads])  # heads x batch; ties to follow
        agreed = torch.where((greedy == greedy[0]).all(0), greedy[0], torch.zeros_like(greedy[0]))
        return nn.functional.one_hot(agreed, self.n_options).float()

    def members(self) -> list[GateQ]:
        return list(self.heads)

    def values(self, x: torch.Tensor) -> torch.Tensor:
        """The members' mean Q of every option."""
        return torch.stack([head(x) for head in self.heads]).mean(0)


def make_gate_q(in_dim: int, n_options: int, heads: int = 1, hidden: int = 256) -> GateQ | UnanimousGateQ:
    return GateQ(in_dim, n_options, hidden) if heads == 1 else UnanimousGateQ(in_dim, n_options, heads, hidden)


class Gate:
    """Drives an env by options; `choose` is greedy (ties to option 0, follow) or epsilon-greedy.

    With `max_steps` the gate is time-aware: its input also holds the share of the episode left and
    how many overriding decisions in a row came just before, and a timeout is terminal (worth 0)."""

    def __init__(self, features: PriorFeatures, q: GateQ | UnanimousGateQ, options: list[str], hold: int,
                 gamma: float, max_steps: int | None = None, override_cost: float = 0.0) -> None:
        self.features, self.q, self.options, self.hold, self.gamma = features, q, list(options), hold, gamma
        self.max_steps, self.override_cost = max_steps, override_cost

    @property
    def in_dim(self) -> int:
        return self.features.dim + (2 if self.max_steps is not None else 0)

    def with_time(self, feat: np.ndarray, steps: int, override_run: int) -> np.ndarray:
        if self.max_steps is None:
            return feat
        clock = np.array([1.0 - steps / self.max_steps, min(override_run, 20) / 20], np.float32)
        return np.concatenate([feat, clock])

    def choose(self, feat: np.ndarray, epsilon: float, rng: np.random.Generator | None) -> int:
        if epsilon > 0 and rng.random() < epsilon:
            return int(rng.integers(len(self.options)))
        with torch.no_grad():
            return int(torch.argmax(self.q(torch.from_numpy(feat)[None]), dim=-1))

    def run_option(self, env, obs, prior_action: np.ndarray, option: int):
        """Hold `option` for up to `hold` steps: (obs, prior_action, feat, discounted reward, undiscounted
        reward, steps, terminated, truncated, info), with the prior's action and the features of the
        state the option ends in."""
        name, ret, total, feat = self.options[option], 0.0, 0.0, None
        for k in range(self.hold):
            action = prior_action if name == "follow" else OPTION_ACTIONS[name]
            obs, reward, terminated, truncated, info = env.step(action)
            ret += self.gamma ** k * float(reward)
            total += float(reward)
            if terminated:
                return obs, None, None, ret, total, k + 1, True, False, info
            if truncated:  # a timeout bootstraps from the state it stopped in
                return obs, None, self.features(obs)[1], ret, total, k + 1, False, True, info
            if name == "follow" or k == self.hold - 1:
                prior_action, feat = self.features(obs)
        return obs, prior_action, feat, ret, total, self.hold, False, False, info

    def episode(self, env, seed: int, epsilon: float = 0.0, rng: np.random.Generator | None = None,
                record: list | None = None, on_decision=None) -> dict:
        """One episode; with `record`, appends (feat, option, reward, steps, terminated, next_feat) per decision;
        `on_decision(steps, option_name, env)` is called after each decision's option has run."""
        rng = rng or np.random.default_rng(0)
        obs, _ = env.reset(seed=seed)
        prior_action, feat = self.features(obs)
        feat = self.with_time(feat, 0, 0)
        decisions = overrides = steps = override_run = 0
        episode_return = 0.0
        while True:
            option = self.choose(feat, epsilon, rng)
            obs, next_action, next_feat, ret, total, n, terminated, truncated, info = self.run_option(
                env, obs, prior_action, option)
            episode_return += total
            decisions += 1
            overrides += option != 0
            override_run = override_run + 1 if option != 0 else 0
            steps += n
            if on_decision is not None:
                on_decision(steps, self.options[option], env)
            if next_feat is not None:
                next_feat = self.with_time(next_feat, steps, override_run)
            if record is not None:
                ends = terminated or (truncated and self.max_steps is not None)
                reward = ret - (self.override_cost if option != 0 else 0.0)  # learning's reward, not the env's
                record.append((feat, option, reward, n, ends, next_feat if next_feat is not None else feat))
            if terminated or truncated:
                return {"seed": seed, "success": bool(info.get("is_success")), "collision": bool(info.get("collision")),
                        "timeout": bool(truncated and not terminated), "steps": steps, "decisions": decisions,
                        "overrides": overrides, "return": episode_return}
            prior_action, feat = next_action, next_feat


def build_gate(prior: ExpertPrior, cfg: GateConfig, max_steps: int | None = None,
               q_state: Mapping[str, Any] | None = None) -> Gate:
    """The gate of `cfg` over `prior` (`max_steps`: the episode length a time-aware gate's clock
    counts down); untrained (it follows the prior everywhere), or with the weights `q_state`."""
    features = PriorFeatures(prior, cfg.follow_action)
    q = make_gate_q(features.dim + (2 if cfg.time_aware else 0), len(cfg.options), cfg.heads, cfg.hidden)
    if q_state is not None:
        q.load_state_dict(q_state)
        q.eval()
    return Gate(features, q, list(cfg.options), cfg.hold, cfg.gamma, max_steps if cfg.time_aware else None,
                cfg.override_cost)


class GateAgent:
    """A trained gate over its prior behind the agents' interface: `reset()` at an episode's start,
    then `act(obs)` every simulation step, deciding greedily every `hold` steps as `Gate.episode`
    does. Acting only: it holds the gate's Q network and the frozen prior, nothing that learns."""

    def __init__(self, gate: Gate, spec: Mapping[str, Any]) -> None:
        self.gate = gate
        self.spec = dict(spec)  # the observation keys it reads (AgentPolicy has the env build only these)
        self.reset()

    @classmethod
    def over(cls, prior: ExpertPrior, cfg: GateConfig, max_steps: int | None = None,
             q_state: Mapping[str, Any] | None = None) -> GateAgent:
        """The agent of :func:`build_gate`, reading the prior's observation keys."""
        return cls(build_gate(prior, cfg, max_steps, q_state), {k: prior.spec[k] for k in prior.obs_keys})

    def reset(self, seed: int | None = None) -> None:
        self.steps = self.override_run = self.decisions = self.overrides = 0
        self._left, self._option = 0, 0

    def eval(self) -> GateAgent:
        return self

    def act(self, obs: Mapping[str, Any], deterministic: bool = True) -> np.ndarray:
        """The action of this simulation step (one unbatched observation)."""
        g = self.gate
        deciding = self._left == 0
        if deciding:
            if self.decisions:
                self.override_run = self.override_run + 1 if self._option != 0 else 0
            prior_action, feat = g.features(obs)
            self._option = g.choose(g.with_time(feat, self.steps, self.override_run), 0.0, None)
            self._left = g.hold
            self.decisions += 1
            self.overrides += self._option != 0
        name = g.options[self._option]
        if name != "follow":
            action = OPTION_ACTIONS[name]
        else:  # the prior re-decides every step, as it was trained to
            action = prior_action if deciding else g.features(obs)[0]
        self._left -= 1
        self.steps += 1
        return np.asarray(action, dtype=np.float32)

    # --- files ------------------------------------------------------------------------------------
    @staticmethod
    def state(cfg: GateConfig, q: nn.Module, sim_steps: int, max_steps: int | None = None) -> dict[str, Any]:
        """What a run's checkpoints hold under `agent`: the settings, the gate's weights and, for a
        time-aware gate, the episode length its clock counts down."""
        return {"format": FORMAT, "config": cfg.to_dict(), "sim_steps": int(sim_steps), "max_steps": max_steps,
                "q": {k: v.detach().cpu() for k, v in q.state_dict().items()}}

    @staticmethod
    def acting_state(sd: Mapping[str, Any]) -> dict[str, Any]:
        """All of it: a gate's state is what it acts with."""
        return dict(sd)

    @classmethod
    def from_state_dict(cls, sd: Mapping[str, Any], prior: ExpertPrior | None = None,
                        device: str | torch.device = "cpu", acting_only: bool = True) -> GateAgent:
        """The gate of :meth:`state` over `prior` (the run's prior.pt), for acting."""
        if not isinstance(sd, Mapping) or sd.get("format") != FORMAT:
            raise UserInputError(f"checkpoint: not a gate state (format {FORMAT})")
        if prior is None:
            raise UserInputError("checkpoint: a gate acts on its expert prior; load it with the run's prior.pt")
        cfg = GateConfig.from_dict(sd["config"])
        max_steps = sd.get("max_steps")
        if cfg.time_aware and not max_steps:
            raise UserInputError("checkpoint: a time-aware gate's state lacks the episode length its clock counts")
        return cls.over(prior.to_device(device), cfg, max_steps, sd["q"])


class NStepReplay:
    """Decisions as n-step transitions: (feat, option, n-step return, discount to the bootstrap, done, feat_n)."""

    def __init__(self, capacity: int, dim: int, gamma: float, n_step: int) -> None:
        self.feat = np.zeros((capacity, dim), np.float32)
        self.next_feat = np.zeros((capacity, dim), np.float32)
        self.option = np.zeros(capacity, np.int64)
        self.ret = np.zeros(capacity, np.float32)
        self.discount = np.zeros(capacity, np.float32)
        self.capacity, self.gamma, self.n_step, self.size, self.head = capacity, gamma, n_step, 0, 0

    def add_episode(self, record: list) -> None:
        for i in range(len(record)):
            window = record[i:i + self.n_step]  # a terminal decision is always the episode's last
            ret, scale = 0.0, 1.0
            for _, _, reward, n, _, _ in window:
                ret += scale * reward
                scale *= self.gamma ** n
            j = self.head
            self.feat[j], self.option[j], self.ret[j] = record[i][0], record[i][1], ret
            self.discount[j] = 0.0 if window[-1][4] else scale
            self.next_feat[j] = window[-1][5]
            self.head = (self.head + 1) % self.capacity
            self.size = min(self.size + 1, self.capacity)

    def state_dict(self) -> dict:
        n = self.size
        return {"feat": self.feat[:n].copy(), "next_feat": self.next_feat[:n].copy(), "option": self.option[:n].copy(),
                "ret": self.ret[:n].copy(), "discount": self.discount[:n].copy(), "size": n, "head": self.head}

    def load_state_dict(self, state: dict) -> None:
        n = state["size"]
        for name in ("feat", "next_feat", "option", "ret", "discount"):
            getattr(self, name)[:n] = state[name]
        self.size, self.head = n, state["head"]

    def sample(self, batch: int, rng: np.random.Generator):
        idx = rng.integers(self.size, size=batch)
        return (torch.from_numpy(self.feat[idx]), torch.from_numpy(self.option[idx]), torch.from_numpy(self.ret[idx]),
                torch.from_numpy(self.discount[idx]), torch.from_numpy(self.next_feat[idx]))


def td_loss(q: GateQ, target: GateQ, batch) -> torch.Tensor:
    feat, option, ret, discount, next_feat = batch
    with torch.no_grad():
        best = q(next_feat).argmax(-1, keepdim=True)  # double DQN: the online net picks, the target values
        y = ret + discount * target(next_feat).gather(-1, best).squeeze(-1)
    return nn.functional.smooth_l1_loss(q(feat).gather(-1, option[:, None]).squeeze(-1), y)


def update(q: GateQ | UnanimousGateQ, target: GateQ | UnanimousGateQ, opt: torch.optim.Optimizer,
           batches: list, tau: float = 0.005) -> float:
    """One step for every member, each on its own batch; the members' mean loss."""
    losses = [td_loss(m, t, b) for m, t, b in zip(q.members(), target.members(), batches, strict=True)]
    loss = sum(losses)
    opt.zero_grad()
    loss.backward()
    opt.step()
    polyak_update(q, target, tau)
    return loss.item() / len(losses)
