"""sb3-contrib's MaskablePPO on reins' environment, with the small preset's head as features
extractor on the frozen encoder's latents: the peer `reins train` is checked against.

Run by scripts/sb3-crosscheck.sh (which installs torch, stable-baselines3 and sb3-contrib into
a virtual environment); writes a train.csv with the columns `reins curves` overlays.

    python scripts/sb3_crosscheck.py --config rel-0.5 --steps 300000 --seed 0 \
        --encoder-policy results/study-town07/runs/rel-0.5-s0/policy.rpol --out DIR

The encoder: the latents come from the integer runtime's encoder inside a policy file exported
from the same pretraining run `reins train --encoder` uses (reins.Policy.latent()), so both
learners see the same frozen features, up to the export's rounding.

Hyper-parameters: the small preset's (SPEC §4 with 8 x 256-step rollouts, minibatch 256, 15
epochs, lr 3e-4 decayed linearly to 0, gamma 0.99, lambda 0.95, clip 0.2, entropy 0.01, value
0.5, gradient norm 0.5; rewards x 0.001 before GAE), ReLU, pi and vf [64, 64].
"""

from __future__ import annotations

import argparse
import csv
import os
import time

import numpy as np
import torch
from gymnasium import spaces
from sb3_contrib import MaskablePPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnvWrapper
from torch import nn

import reins

STACK = 4


class Latents(VecEnvWrapper):
    """Replaces each environment's frames by the latents of its last STACK frames (oldest
    first; an episode's first frame repeated at its start, as reins' rollout does) and scales
    rewards; episode returns in ``info["episode"]`` stay raw."""

    def __init__(self, venv, policy_path: str, reward_scale: float):
        self.encoders = [reins.Policy(policy_path) for _ in range(venv.num_envs)]
        zero = np.zeros((64, 64, 3), np.uint8)
        self.encoders[0].step(zero, [0.0] * 5)
        self.dim = self.encoders[0].latent().size
        self.scale = reward_scale
        self.stacks = np.zeros((venv.num_envs, STACK, self.dim), np.float32)
        obs_space = spaces.Dict(
            {
                "latents": spaces.Box(-np.inf, np.inf, (STACK, self.dim), np.float32),
                "scalars": venv.observation_space["scalars"],
            }
        )
        super().__init__(venv, observation_space=obs_space)

    def _latent(self, i: int, frame: np.ndarray) -> np.ndarray:
        self.encoders[i].step(frame, [0.0] * 5)
        return self.encoders[i].latent()

    def _obs(self, scalars: np.ndarray) -> dict:
        return {"latents": self.stacks.copy(), "scalars": scalars}

    def reset(self):
        obs = self.venv.reset()
        for i in range(self.num_envs):
            self.stacks[i] = self._latent(i, obs["frames"][i][-1])
        return self._obs(obs["scalars"])

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in range(self.num_envs):
            if dones[i]:
                term = infos[i].get("terminal_observation")
                if term is not None:
                    last = np.concatenate([self.stacks[i][1:], self._latent(i, term["frames"][-1])[None]])
                    infos[i]["terminal_observation"] = {"latents": last, "scalars": term["scalars"]}
                self.stacks[i] = self._latent(i, obs["frames"][i][-1])
            else:
                self.stacks[i] = np.concatenate([self.stacks[i][1:], self._latent(i, obs["frames"][i][-1])[None]])
        return self._obs(obs["scalars"]), rewards * self.scale, dones, infos


class SmallHead(BaseFeaturesExtractor):
    """reins' small-preset head up to the shared features (trainer/src/nn/head.rs): two
    Conv1D (64 channels, kernel 2) with ReLU over the latents, average pool; each scalar
    through its own 1 -> 16 -> 16 MLP, concatenated and fused to 16; both fused to 80."""

    def __init__(self, space: spaces.Dict, temporal=((64, 2), (64, 2)), hidden=16, out=16, fused=16, features=80):
        super().__init__(space, features)
        c = space["latents"].shape[1]
        layers: list[nn.Module] = []
        for cout, k in temporal:
            layers += [nn.Conv1d(c, cout, k), nn.ReLU()]
            c = cout
        self.temporal = nn.Sequential(*layers)
        self.scalar_mlps = nn.ModuleList(
            nn.Sequential(nn.Linear(1, hidden), nn.ReLU(), nn.Linear(hidden, out), nn.ReLU()) for _ in range(5)
        )
        self.scalar_fusion = nn.Sequential(nn.Linear(5 * out, fused), nn.ReLU())
        self.fusion = nn.Sequential(nn.Linear(c + fused, features), nn.ReLU())

    def forward(self, obs: dict) -> torch.Tensor:
        pooled = self.temporal(obs["latents"].transpose(1, 2)).mean(dim=2)
        s = obs["scalars"]
        sf = torch.cat([m(s[:, k : k + 1]) for k, m in enumerate(self.scalar_mlps)], dim=1)
        return self.fusion(torch.cat([pooled, self.scalar_fusion(sf)], dim=1))


class TrainCsv(BaseCallback):
    """One row per rollout in reins' train.csv columns (the means over the last 100 episodes,
    as reins and SB3's logger both take them)."""

    def __init__(self, path: str):
        super().__init__()
        self.path = path
        self.rows: list[dict] = []
        self.t0 = time.perf_counter()

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        eps = list(self.model.ep_info_buffer)
        wins = list(self.model.ep_success_buffer)
        wall = time.perf_counter() - self.t0
        self.rows.append(
            {
                "update": len(self.rows) + 1,
                "steps": self.num_timesteps,
                "mean_reward": f"{np.mean([e['r'] for e in eps]):.4f}" if eps else "nan",
                "mean_len": f"{np.mean([e['l'] for e in eps]):.2f}" if eps else "nan",
                "success_rate": f"{np.mean(wins):.4f}" if wins else "nan",
                "episodes": len(eps),
                "env_steps_per_s": f"{self.num_timesteps / wall:.1f}",
            }
        )

    def _on_training_end(self) -> None:
        tmp = self.path + ".tmp"
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(self.rows[0]))
            w.writeheader()
            w.writerows(self.rows)
        os.replace(tmp, self.path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="rel-0.5")
    ap.add_argument("--map", default="town07")
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--encoder-policy", required=True, help="a policy file whose encoder gives the latents")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    os.makedirs(a.out, exist_ok=True)
    venv = Latents(
        reins.make_vec_env(8, map=a.map, routes="train", action_space=a.config, seed=a.seed),
        a.encoder_policy,
        reward_scale=0.001,
    )
    model = MaskablePPO(
        "MultiInputPolicy",
        venv,
        n_steps=256,
        batch_size=256,
        n_epochs=15,
        learning_rate=lambda progress_remaining: 3e-4 * progress_remaining,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.01,
        vf_coef=0.5,
        max_grad_norm=0.5,
        policy_kwargs=dict(
            features_extractor_class=SmallHead,
            net_arch=dict(pi=[64, 64], vf=[64, 64]),
            activation_fn=nn.ReLU,
        ),
        seed=a.seed,
        device="cpu",
        verbose=0,
    )
    cb = TrainCsv(os.path.join(a.out, "train.csv"))
    t0 = time.perf_counter()
    model.learn(total_timesteps=a.steps, callback=cb)
    wall = time.perf_counter() - t0
    print(f"sb3-contrib MaskablePPO {a.config}: {model.num_timesteps} steps in {wall:.0f} s "
          f"({model.num_timesteps / wall:.0f} env steps/s); {os.path.join(a.out, 'train.csv')}")


if __name__ == "__main__":
    main()
