"""Can an actor imitate the prior offline, and does it then drive like it? (recipe screening, round 6)

    .venv/bin/python experiments/scripts/offline_imitation.py --objective kl --encoder image --pushed
    .venv/bin/python experiments/scripts/offline_imitation.py --objective nll --encoder image

Fits a SAC-KL actor with its own encoder (image: EPRL's CNN; dgmrl: STC-DGNN + CNN) on the states of
the prior's demonstrations (data/<scenario>/demos_expert.npz, with --pushed also the pushed episodes
it learnt from): by KL(pi || prior) (`kl`) or by the Gaussian NLL of the expert's labels (`nll`, BC).
Prints, as JSON lines, the actor's mean speed action on the expert's stopped, braking and cruising
states beside the prior's (imitation_gap.py's states), then its deterministic success on validation
reset seeds 50..50+episodes-1.
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import torch
from imitation_gap import state_kinds

from dgmrl_sumo.agents.common import obs_to_tensors
from dgmrl_sumo.agents.distributions import gaussian_nll, kl_diag_gaussians
from dgmrl_sumo.agents.prior import ExpertPrior
from dgmrl_sumo.agents.sac_kl import SACKL, SACKLConfig
from dgmrl_sumo.buffers.demos import concat_datasets, load_demos
from dgmrl_sumo.core.paths import CHECKPOINTS_DIR
from dgmrl_sumo.envs.driving_env import DrivingEnv
from dgmrl_sumo.envs.spec import ACTION_DIM, OBS_KEYS
from dgmrl_sumo.models import EncoderConfig
from dgmrl_sumo.rollout.episodes import run_episode
from dgmrl_sumo.training.prior_pipeline import DATA_DIR, demos_path

REPORT_AT = (250, 500, 1000, 2000, 4000, 8000)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--objective", choices=("kl", "nll"), default="kl")
    p.add_argument("--encoder", choices=("image", "dgmrl"), default="image")
    p.add_argument("--pushed", action="store_true", help="also the pushed episodes (demos_pushed_2.npz)")
    p.add_argument("--updates", type=int, default=4000)
    p.add_argument("--episodes", type=int, default=60)
    a = p.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    prior = ExpertPrior.load(CHECKPOINTS_DIR / a.scenario / "prior.pt")
    clean = load_demos(demos_path(a.scenario))
    data = concat_datasets([clean, load_demos(DATA_DIR / a.scenario / "demos_pushed_2.npz")]) if a.pushed else clean
    n = len(data["actions"])
    spec = {k: (data[k].shape[1:], data[k].dtype) for k in OBS_KEYS}
    encoder = EncoderConfig(modalities="image") if a.encoder == "image" else EncoderConfig()
    agent = SACKL(spec, ACTION_DIM, encoder, SACKLConfig(actor_encoder="separate", lr=3e-4), prior=prior)
    stats = [prior.distribution({k: data[k][s:s + 256] for k in prior.obs_keys}) for s in range(0, n, 256)]
    prior_mean, prior_std = torch.cat([m for m, _ in stats]), torch.cat([s for _, s in stats])
    kinds = state_kinds(clean)
    labels = torch.from_numpy(data["actions"])
    rng = np.random.default_rng(0)
    for update in range(1, a.updates + 1):
        j = rng.integers(0, n, 32)
        obs, _ = obs_to_tensors({k: data[k][j] for k in agent.obs_keys}, agent.obs_keys, agent.spec, agent.device)
        mean, std = agent._policy(obs)
        if a.objective == "kl":
            loss = kl_diag_gaussians(mean, std, prior_mean[j], prior_std[j]).mean()
        else:  # the prior's own label noise
            loss = gaussian_nll((labels[j] + prior.cfg.label_noise * torch.randn(32, ACTION_DIM)).clamp(-1, 1),
                                mean, std).mean()
        agent.actor_opt.zero_grad()
        loss.backward()
        agent.actor_opt.step()
        if update in REPORT_AT:
            row = {"updates": update}
            for kind, idx in kinds.items():
                obs, _ = obs_to_tensors({k: clean[k][idx] for k in agent.obs_keys}, agent.obs_keys, agent.spec,
                                        agent.device)
                with torch.no_grad():
                    mean, _ = agent._policy(obs)
                row[kind] = {"prior": round(float(prior_mean[idx, 0].mean()), 3),
                             "actor": round(float(mean[:, 0].mean()), 3)}
            print(json.dumps(row), flush=True)
    env = DrivingEnv(a.scenario, split="val", obs_keys=tuple(agent.obs_keys))

    class Actor:
        def reset(self, seed: int) -> None:
            pass

        def act(self, obs):
            return agent.act(obs, deterministic=True)

    results = [run_episode(env, Actor(), s) for s in range(50, 50 + a.episodes)]
    print(json.dumps({"val_seeds": [50, 49 + a.episodes], "success": round(float(np.mean([r.success for r in results])), 4)}))


if __name__ == "__main__":
    main()
