"""Demonstrations and the expert prior as cached, reproducible pipeline steps.

Demonstrations live in data/<scenario>/demos_expert.npz; a fitted prior in
data/<scenario>/prior_<key>.pt, where the key hashes the encoder and prior settings and the demo
file, so a changed setting fits a new prior instead of reusing a stale one.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from dgmrl_sumo.paths import PROJECT_ROOT, display

DATA_DIR = PROJECT_ROOT / "data"


def demos_path(scenario: str) -> Path:
    return DATA_DIR / scenario / "demos_expert.npz"


def ensure_demos(scenario: str, episodes: int, seed: int = 0, progress: bool = True, force: bool = False) -> Path:
    """Record expert demonstrations for `scenario` unless a file with at least `episodes` exists."""
    import numpy as np

    from dgmrl_sumo.expert.demos import record_demos

    path = demos_path(scenario)
    if path.is_file() and not force:
        with np.load(path) as data:
            if int(data["meta_episodes"]) >= episodes:
                return path
    record_demos(scenario, episodes, path, seed=seed, progress=progress)
    return path


def prior_config(config: dict):
    from dgmrl_sumo.agents.prior import PriorConfig

    p = config["prior"]
    return PriorConfig(k=p["members"], lr=p["lr"], batch_size=p["batch_size"], epochs=p["epochs"],
                       label_noise=p["label_noise"], min_std=p["min_std"], hidden=tuple(p["hidden"]),
                       seed=config["seed"])


def prior_path(config: dict, demos: Path) -> Path:
    digest = hashlib.sha256(demos.read_bytes()).hexdigest()[:12]
    key = json.dumps({"encoder": config["encoder"], "prior": config["prior"], "seed": config["seed"],
                      "demos": digest}, sort_keys=True)
    return DATA_DIR / config["scenario"] / f"prior_{hashlib.sha256(key.encode()).hexdigest()[:12]}.pt"


def ensure_prior(config: dict, device: str = "cpu", progress: bool = True) -> tuple[Any, Path, dict]:
    """The fitted expert prior for this config (recording demos and fitting it when missing)."""
    from tqdm import tqdm

    from dgmrl_sumo.agents.prior import ExpertPrior
    from dgmrl_sumo.expert.demos import load_demos
    from dgmrl_sumo.models import EncoderConfig

    scenario = config["scenario"]
    demos = ensure_demos(scenario, config["prior"]["demo_episodes"], seed=config["seed"], progress=progress)
    path = prior_path(config, demos)
    if path.is_file():
        prior = ExpertPrior.load(path, device=device)
        return prior, path, prior.fit_metrics
    data = load_demos(demos)
    data.pop("episode_starts")
    obs_space = {k: (v.shape[1:], v.dtype) for k, v in data.items() if k != "actions"}
    pcfg = prior_config(config)
    prior = ExpertPrior(obs_space, 2, EncoderConfig.from_dict(config["encoder"]), pcfg, device=device)
    total = pcfg.k * pcfg.epochs
    bar = tqdm(total=total, desc=f"prior {scenario} (K={pcfg.k})", disable=not progress, unit="epoch")

    def on_epoch(member: int, epoch: int, loss: float) -> None:
        bar.update(1)
        bar.set_postfix(member=member, nll=f"{loss:.3f}")

    metrics = prior.fit(data, progress=on_epoch)
    bar.close()
    prior.fit_metrics = {k: v for k, v in metrics.items() if k != "history"}
    prior.save(path)
    if progress:
        print(f"prior saved to {display(path)}: held-out NLL {metrics.get('val_nll', float('nan')):.3f}")
    return prior, path, prior.fit_metrics
