"""Demonstrations and the expert prior as cached, reproducible pipeline steps.

The prior of a scenario is built once and shared by every KL-regularised method (DGMRL, EPRL, the
ablations) and seed: its settings are the `prior:` section of the config alone (with its own
`prior.encoder` and `prior.seed`), never the policy's encoder, so that the ablation tables compare
policy encoders and not priors.

Building it (`train_prior`):
1. `prior.demo_episodes` successful expert episodes on training traffic (data/<scenario>/demos_expert.npz),
   and `prior.pushed_episodes` DART-style ones: SUMO's driver pushed off its speed by N(0, push_sigma)
   m/s for a second now and then, labelled on its own steps only, so that the data shows how the expert
   recovers from states it would not drive into (data/<scenario>/demos_pushed_<sigma>.npz), and
   `prior.stopped_episodes` ones pushed to a standstill now and then, which show it setting off
   again from stops it did not choose (data/<scenario>/demos_stopped.npz);
2. fit the K-member ensemble on them;
3. DAgger, `prior.dagger_rounds` times: the current prior drives `prior.dagger_episodes` training
   episodes, SUMO's driver labels every state the prior visits (DrivingEnv.expert_action), the
   labelled states join the data, and the ensemble is fitted anew on all of it;
4. keep the round whose prior drove best (closed-loop success on training traffic, measured on the
   episodes the next round records; the last round is measured on as many extra episodes). Held-out
   NLL is not used: it does not predict closed-loop driving. The test split is never touched.

A fitted prior is cached as data/<scenario>/prior_<key>.pt, the key hashing the prior settings, the
observation settings and the demonstrations; a committed checkpoints/<scenario>/prior.pt (or any
method's checkpoints/<scenario>/<method>/prior.pt, its own first) with the same key is used as it
is, so a fresh clone does not fit it again.
"""
from __future__ import annotations

import fcntl
import hashlib
import json
import os
import sys
import zipfile
import zlib
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.agents.prior import ExpertPrior, PriorConfig
from dgmrl_sumo.buffers.demos import LABELLED, concat_datasets, episodes_dataset, load_demos, save_demos
from dgmrl_sumo.core.config import load_config, parse_set
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_file, check_writable
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR, PROJECT_ROOT, display
from dgmrl_sumo.drivers.learned import PriorPolicy
from dgmrl_sumo.envs.spec import ACTION_DIM, OBS_SETTINGS, env_kwargs_of, obs_settings_tag
from dgmrl_sumo.evaluation.stats import summarise
from dgmrl_sumo.models import EncoderConfig
from dgmrl_sumo.rollout.episodes import drive_episodes, iter_episodes
from dgmrl_sumo.rollout.record import PolicyBehaviour, record_demos, record_labelled, record_pushed

# demonstrations and fitted priors; DGMRL_DATA moves them (a shared folder for a cluster, a temporary one)
DATA_DIR = Path(os.environ["DGMRL_DATA"]) if os.environ.get("DGMRL_DATA") else PROJECT_ROOT / "data"
COMMITTED_DIR = CHECKPOINTS_DIR
# reset seeds of the prior's own closed-loop episodes on training traffic (apart from the demos')
DAGGER_SEED_BASE = 100_000
PUSHED_SEED_BASE = 50_000
STOPPED_SEED_BASE = 60_000
# the `prior:` keys that say which data the prior learns from (the rest are PriorConfig's)
PIPELINE_KEYS = ("demo_episodes", "pushed_episodes", "push_sigma", "stopped_episodes", "dagger_rounds",
                 "dagger_episodes", "encoder")
# data settings younger than the committed priors: at their off value they stay out of a prior's key,
# so that the priors fitted before them keep theirs
KEYED_WHEN_SET = ("stopped_episodes",)
# what np.load and reading an array raise on a truncated or corrupted .npz (or one without our keys)
DAMAGED_NPZ = (zipfile.BadZipFile, EOFError, ValueError, KeyError, zlib.error)


def demos_path(scenario: str, env_kwargs: dict | None = None) -> Path:
    """data/<scenario>/demos_expert.npz; other observation settings than the env's defaults
    (env_kwargs) get their own file, e.g. demos_expert_radius60.npz."""
    return DATA_DIR / scenario / f"demos_expert{obs_settings_tag(env_kwargs or {})}.npz"


def ensure_demos(scenario: str, episodes: int, env_kwargs: dict | None = None, seed: int = 0,
                 progress: bool = True, force: bool = False) -> Path:
    """Expert demonstrations for `scenario`, observed with `env_kwargs`, holding at least `episodes`
    episodes (recorded from reset seed `seed` on when missing). Users take exactly the count they
    need (load_demos(episodes=...))."""
    path = demos_path(scenario, env_kwargs)
    if not force and _holds(path, episodes):
        return path
    record_demos(scenario, episodes, path, seed=seed, progress=progress, env_kwargs=env_kwargs)
    return path


def set_aside_damaged(path: Path, exc: BaseException) -> Path:
    """Rename a damaged cache file to <name>.damaged (kept for a look, out of the way), saying so on stderr."""
    aside = path.with_name(f"{path.name}.damaged")
    try:
        os.replace(path, aside)
    except FileNotFoundError:  # another process set it aside first
        return aside
    print(f"{display(path)}: damaged ({type(exc).__name__}); set aside as {aside.name}, recording it again",
          file=sys.stderr)
    return aside


def _holds(path: Path, episodes: int, **meta) -> bool:
    """Whether the demo file `path` exists with at least `episodes` episodes and these meta values
    (a damaged one is set aside: it is a cache, recorded again)."""
    if not path.is_file():
        return False
    try:
        with np.load(path, allow_pickle=False) as data:
            return int(data["meta_episodes"]) >= episodes and all(
                data[f"meta_{k}"].item() == v for k, v in meta.items())
    except DAMAGED_NPZ as exc:
        set_aside_damaged(path, exc)
        return False


def ensure_pushed(scenario: str, episodes: int, sigma: float, env_kwargs: dict, seed: int = 0,
                  progress: bool = True, stop: bool = False) -> Path:
    """DART-style demonstrations (SUMO's driver, pushed off its speed now and then; `stop`: pushed to a
    standstill) holding at least `episodes` episodes, recorded when missing:
    data/<scenario>/demos_pushed_<sigma>[<settings>].npz, or demos_stopped[<settings>].npz."""
    name = "demos_stopped" if stop else f"demos_pushed_{sigma:g}"
    path = DATA_DIR / scenario / f"{name}{obs_settings_tag(env_kwargs)}.npz"
    if _holds(path, episodes, seed=seed):
        return path
    # episode i of seed k: reset seed base + k * 10000 + i, so a longer file starts with a shorter one
    base = STOPPED_SEED_BASE if stop else PUSHED_SEED_BASE
    seeds = [base + seed * 10_000 + i for i in range(episodes)]
    recorded, _ = record_pushed(scenario, sigma, seeds, env_kwargs, progress=progress, stop=stop)
    meta = {"driver": "expert_stopped"} if stop else {"driver": "expert_pushed", "sigma": sigma}
    save_demos(path, recorded, {"scenario": scenario, **meta, "episodes": episodes, "seed": seed})
    return path


def prior_config(config: dict) -> PriorConfig:
    """The ensemble settings of the config's `prior:` block (all but its data settings)."""
    return PriorConfig.from_dict({k: v for k, v in config["prior"].items() if k not in PIPELINE_KEYS})


def prior_encoder_config(config: dict):
    return EncoderConfig.from_dict(config["prior"]["encoder"])


def demos_digest(path: Path) -> str:
    """A hash of a demo file's arrays (not of its zip container, which holds time stamps)."""
    h = hashlib.sha256()
    with np.load(path, allow_pickle=False) as data:
        for key in sorted(data.files):
            h.update(key.encode())
            h.update(np.ascontiguousarray(data[key]).tobytes())
    return h.hexdigest()[:12]


def prior_key(config: dict, demos: Path) -> str:
    digest = demos_digest(demos)
    env = {k: config["env"].get(k) for k in OBS_SETTINGS}
    prior = {k: v for k, v in config["prior"].items() if k not in KEYED_WHEN_SET or v}
    key = json.dumps({"scenario": config["scenario"], "prior": prior, "env": env, "demos": digest},
                     sort_keys=True)
    return hashlib.sha256(key.encode()).hexdigest()[:12]


def fit_prior(config: dict, data: dict, device: str = "cpu", progress: bool = True, desc: str = "prior"):
    """A new ensemble of the config's prior settings, fitted on `data` (load_demos arrays)."""
    keep = data[LABELLED]  # pushed steps carry no expert action
    data = {k: v[keep] for k, v in data.items() if k not in ("episode_starts", LABELLED)}
    obs_space = {k: (v.shape[1:], v.dtype) for k, v in data.items() if k != "actions"}
    pcfg = prior_config(config)
    prior = ExpertPrior(obs_space, ACTION_DIM, prior_encoder_config(config), pcfg, device=device)
    bar = tqdm(total=pcfg.members * pcfg.epochs, desc=f"{desc} (K={pcfg.members}, {len(data['actions'])} samples)",
               disable=not progress, unit="epoch", leave=False)

    def on_epoch(member: int, epoch: int, loss: float) -> None:
        bar.update(1)
        bar.set_postfix(member=member, nll=f"{loss:.3f}")

    metrics = prior.fit(data, progress=on_epoch)
    bar.close()
    prior.fit_metrics = {k: v for k, v in metrics.items() if k != "history"}
    return prior


def demonstration_files(config: dict, progress: bool = True) -> list[tuple[Path, int]]:
    """(file, episodes used) of the demonstrations a prior of this config learns from before any
    DAgger round, recorded when missing: the expert's clean episodes and, with prior.pushed_episodes
    and prior.stopped_episodes, the pushed ones."""
    p, scenario = config["prior"], config["scenario"]
    env_kwargs = env_kwargs_of(config)
    files = [(ensure_demos(scenario, p["demo_episodes"], env_kwargs, seed=p["seed"], progress=progress),
              p["demo_episodes"])]
    if p["pushed_episodes"]:
        files.append((ensure_pushed(scenario, p["pushed_episodes"], p["push_sigma"], env_kwargs, p["seed"], progress),
                      p["pushed_episodes"]))
    if p["stopped_episodes"]:
        files.append((ensure_pushed(scenario, p["stopped_episodes"], 0.0, env_kwargs, p["seed"], progress, stop=True),
                      p["stopped_episodes"]))
    return files


def demonstration_datasets(config: dict, progress: bool = True) -> list[dict[str, np.ndarray]]:
    """The arrays of demonstration_files, each cut to the episodes the config uses; any recording
    happens under the scenario's lock, as every prior and run of the scenario shares the files."""
    with scenario_lock(config["scenario"]):
        files = demonstration_files(config, progress)
    return [load_demos(path, episodes=episodes) for path, episodes in files]


def train_prior(config: dict, device: str = "cpu", progress: bool = True):
    """Demonstrations -> prior -> DAgger rounds; the round that drove best on training traffic."""
    p, scenario = config["prior"], config["scenario"]
    env_kwargs = env_kwargs_of(config)
    datasets = demonstration_datasets(config, progress)
    rounds: list[dict[str, Any]] = []
    best = None
    for r in range(p["dagger_rounds"] + 1):
        data = concat_datasets(datasets)
        prior = fit_prior(config, data, device, progress, desc=f"prior {scenario} round {r}")
        # the prior of this round drives; its episodes measure it and (but for the last) feed the next
        seeds = list(range(DAGGER_SEED_BASE * (r + 1), DAGGER_SEED_BASE * (r + 1) + p["dagger_episodes"]))
        if r < p["dagger_rounds"]:
            episodes, results = record_labelled(scenario, PolicyBehaviour(PriorPolicy(prior)), seeds, env_kwargs,
                                                progress=progress, desc=f"dagger round {r}")
        else:  # measured only: no labels needed
            results = drive_episodes(scenario, PriorPolicy(prior), seeds, env_kwargs, progress, f"prior round {r}")
        success = float(np.mean([res.success for res in results]))
        rounds.append({"round": r, "samples": int(data[LABELLED].sum()), "train_traffic_success": success,
                       "val_nll": prior.fit_metrics.get("val_nll")})
        if progress:
            print(f"prior {scenario} round {r}: {rounds[-1]['samples']} samples, drives {success:.2f} on training traffic")
        if best is None or success >= best[0]:  # ties: the later round, which saw more data
            best = (success, r, prior)
        if r < p["dagger_rounds"]:
            datasets.append(episodes_dataset(episodes))
    success, chosen, prior = best
    prior.fit_metrics = {**prior.fit_metrics, "rounds": rounds, "chosen_round": chosen,
                         "train_traffic_success": success}
    return prior


@contextmanager
def scenario_lock(scenario: str, name: str = ""):
    """Held while a process records demonstrations of `scenario` (no name) or fits one of its priors
    (name: prior_<key>): parallel runs wait for the first to build what they share instead of
    building it twice, and priors of different settings fit side by side."""
    path = DATA_DIR / scenario / f".{name}.lock" if name else DATA_DIR / scenario / ".lock"
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def ensure_prior(config: dict, device: str = "cpu", progress: bool = True) -> tuple[Any, Path, dict]:
    """The expert prior of this config: committed, cached, or built (train_prior) and cached."""
    check_prior_settings(config)
    scenario = config["scenario"]
    with scenario_lock(scenario):  # the demonstrations, which every prior of the scenario shares
        key = keyed_demonstrations(config, progress)
    with scenario_lock(scenario, f"prior_{key}"):  # this prior's fit alone: others of the scenario go on
        return _find_or_fit_prior(config, key, device, progress)


def keyed_demonstrations(config: dict, progress: bool = True) -> str:
    """The key of this config's prior, its expert demonstrations recorded first where missing or damaged."""
    scenario = config["scenario"]
    demos = ensure_demos(scenario, config["prior"]["demo_episodes"], env_kwargs_of(config),
                         seed=config["prior"]["seed"], progress=progress)
    try:
        return prior_key(config, demos)
    except DAMAGED_NPZ as exc:  # readable index, damaged arrays: only reading them all shows it
        set_aside_damaged(demos, exc)
        demos = ensure_demos(scenario, config["prior"]["demo_episodes"], env_kwargs_of(config),
                             seed=config["prior"]["seed"], progress=progress)
        return prior_key(config, demos)


def _existing_prior(config: dict, key: str) -> Path | None:
    """A committed prior of this key (the scenario's shared checkpoints/<scenario>/prior.pt, or one
    that a method's exports share, checkpoints/<scenario>/<method>/prior.pt: a method whose prior
    settings are another's uses that one), else the cached one of this key, else None."""
    scenario_dir = COMMITTED_DIR / config["scenario"]
    own = scenario_dir / str(config.get("method")) / "prior.pt"
    candidates = [scenario_dir / "prior.pt", own, *sorted(set(scenario_dir.glob("*/prior.pt")) - {own})]
    for committed in candidates:
        if committed.is_file() and load_checkpoint(committed).get("fit_metrics", {}).get("key") == key:
            return committed
    cached = _cached_prior(config, key)
    return cached if cached.is_file() else None


def _cached_prior(config: dict, key: str) -> Path:
    return DATA_DIR / config["scenario"] / f"prior_{key}.pt"


def _find_or_fit_prior(config: dict, key: str, device: str, progress: bool) -> tuple[Any, Path, dict]:
    found = _existing_prior(config, key)
    if found is not None:
        prior = ExpertPrior.load(found, device=device)
        return prior, found, prior.fit_metrics
    cached = _cached_prior(config, key)
    prior = train_prior(config, device, progress)
    prior.fit_metrics["key"] = key
    prior.save(cached)
    if progress:
        print(f"prior saved to {display(cached)}: round {prior.fit_metrics['chosen_round']} drives "
              f"{prior.fit_metrics['train_traffic_success']:.2f} on training traffic")
    return prior, cached, prior.fit_metrics


def export_prior(path: Path, scenario: str) -> Path:
    """Copy a fitted prior to checkpoints/<scenario>/prior.pt (the one a fresh clone uses)."""
    out = COMMITTED_DIR / scenario / "prior.pt"
    with atomic_file(out) as fh:
        fh.write(Path(path).read_bytes())
    return out


def check_prior_settings(config: dict) -> None:
    """One-line errors for prior settings that would only fail after the demonstrations."""
    p = config["prior"]
    for key in ("demo_episodes", "members"):
        if p[key] < 1:
            raise UserInputError(f"prior.{key}: must be >= 1, got {p[key]!r}")
    for key in ("dagger_rounds", "dagger_episodes", "epochs", "pushed_episodes", "push_sigma", "stopped_episodes"):
        if p[key] < 0:
            raise UserInputError(f"prior.{key}: must be >= 0, got {p[key]!r}")
    if p["dagger_episodes"] < 1:
        raise UserInputError("prior.dagger_episodes: must be >= 1 (the prior's own episodes also choose the round)")
    prior_config(config)  # the ensemble's own checks (mean_head, lr, ...)
    prior_encoder_config(config)


def main_prior(args) -> int:
    """`prior`: build (or find) a scenario's prior, optionally export it and drive it on test traffic."""
    overrides = parse_set(args.set or [])
    overrides["scenario"] = args.scenario
    if args.seed is not None:
        overrides.setdefault("prior", {})["seed"] = args.seed
    config = load_config(args.algo, overrides)
    torch.set_num_threads(int(config["torch_threads"]))
    _, path, metrics = ensure_prior(config, device="cpu", progress=not args.quiet)
    result = {"prior": display(path), "train_nll": metrics.get("train_nll"), "heldout_nll": metrics.get("val_nll"),
              "chosen_round": metrics.get("chosen_round"),
              "train_traffic_success": metrics.get("train_traffic_success")}
    if args.export:
        result["exported"] = display(export_prior(path, args.scenario))
    if args.episodes > 0:
        seeds = list(range(args.episodes))
        episodes = list(iter_episodes(args.scenario, {"prior": str(path)}, seeds, workers=args.workers,
                                      env_kwargs={**env_kwargs_of(config), "split": "test"}))
        result.update({f"prior_{k}": v for k, v in summarise(episodes).items()})
    print(json.dumps(result))
    return 0


def main_demos(args) -> int:
    """`demos`: record demonstrations (default: into the data folder, where the prior looks for them)."""
    out = check_writable(args.out or demos_path(args.scenario), "--out")
    if args.driver == "human":
        from dgmrl_sumo.drivers.human import record_human_demos  # deferred: pygame

        info = record_human_demos(args.scenario, args.episodes, out, seed=args.seed)
        print(f"wrote {display(out)}: {info['episodes']} successful human episodes")
        return 0
    info = record_demos(args.scenario, args.episodes, out, seed=args.seed, driver=args.driver,
                        progress=not args.quiet)
    print(f"wrote {display(out)}: {info['episodes']} successful episodes of {info['attempts']} tried, "
          f"{info['transitions']} (observation, action) pairs")
    return 0
