"""PPO (stable-baselines3) learning quadsim/Hover-v0 from normalised CTBR actions.

    pip install -e ".[rl,plot]"
    python examples/ppo_hover.py --timesteps 300000 --envs 16 --seed 0 --out ppo_hover

Trains on the native vector env's copies (every copy stepped in one MuJoCo batch call a control
step) through a small adapter to stable-baselines3's VecEnv (SB3 resets a copy in the step
that ends it and keeps the last observation in info["terminal_observation"]). Writes
OUT.csv (the learning curve: timesteps, mean return and length of the last 50 episodes, wall
seconds), OUT.png (the curve) and OUT.zip (the policy; observations and rewards go through SB3's
VecNormalize, whose statistics the evaluation uses), then evaluates the deterministic policy
on 20 seeded episodes beside the constant hover action. Not run in CI.
"""

from __future__ import annotations

import argparse
import csv
import time
from collections import deque

import numpy as np


def make_vec_env(n: int, seed: int):
    """An SB3 VecEnv over n copies of Hover-v0 (quadsim.envs.core.Copies)."""
    from gymnasium.utils import seeding
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    from quadsim.envs.env import make_copies, spaces

    class HoverVecEnv(VecEnv):
        def __init__(self):
            self.copies = make_copies("hover", n)
            obs_space, act_space = spaces(self.copies)
            super().__init__(n, obs_space, act_space)
            self.rngs = [seeding.np_random(seed + i)[0] for i in range(n)]
            self.returns, self.lengths = np.zeros(n), np.zeros(n, dtype=int)
            self.episodes = deque(maxlen=50)  # (return, length) of the last episodes
            self.total_episodes = 0

        def reset(self):
            for i in range(n):
                self.copies.reset(i, self.rngs[i])
            return self.copies.observe()

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            c = self.copies
            reward, terminated, truncated, status, _, _ = c.step(self._actions, np.arange(n))
            obs = c.observe()
            done = terminated | truncated
            self.returns += reward
            self.lengths += 1
            infos = [{} for _ in range(n)]
            for i in np.flatnonzero(done).tolist():
                infos[i] = {"terminal_observation": obs[i].copy(), "TimeLimit.truncated": bool(truncated[i]),
                            "status": status[i]}
                self.episodes.append((self.returns[i], self.lengths[i]))
                self.total_episodes += 1
                self.returns[i], self.lengths[i] = 0.0, 0
                c.reset(i, self.rngs[i])
                obs[i] = c.observe()[i]
            return obs, reward.astype(np.float32), done, infos

        def close(self):
            pass

        def get_attr(self, attr_name, indices=None):
            return [getattr(self, attr_name)] * n

        def set_attr(self, attr_name, value, indices=None):
            setattr(self, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [None] * n

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * n

    return HoverVecEnv()


def evaluate(policy, episodes: int = 20, seed: int = 1000) -> dict:
    """Mean return, mean distance to the goal over the last second, and how episodes ended."""
    import gymnasium as gym

    import quadsim.envs  # noqa: F401

    env = gym.make("quadsim/Hover-v0")
    returns, final_dist, ends = [], [], {}
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        total, dists = 0.0, []
        while True:
            obs, r, te, tr, info = env.step(policy(obs))
            total += r
            dists.append(float(np.linalg.norm(obs[:3])))
            if te or tr:
                break
        returns.append(total)
        final_dist.append(float(np.mean(dists[-100:])))
        ends[info["status"]] = ends.get(info["status"], 0) + 1
    return {"mean_return": float(np.mean(returns)), "mean_final_distance_m": float(np.mean(final_dist)),
            "ends": ends}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timesteps", type=int, default=300_000)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="ppo_hover")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    env = make_vec_env(args.envs, args.seed)
    normalized = VecNormalize(env, norm_obs=True, norm_reward=True, gamma=0.99)  # running mean and std
    curve, start = [], time.perf_counter()

    class Curve(BaseCallback):
        def _on_rollout_end(self) -> None:
            if env.episodes:
                ret, length = np.mean(env.episodes, axis=0)
                curve.append((self.num_timesteps, float(ret), float(length), time.perf_counter() - start))
                print(f"{self.num_timesteps:>8} steps  return {ret:8.1f}  length {length:6.1f}  "
                      f"{curve[-1][3]:6.0f} s", flush=True)

        def _on_step(self) -> bool:
            return True

    # A small initial action noise (std e^-1.5 = 0.22 of the range): at std 1 the random body
    # rates (+-2 pi rad/s) tumble the vehicle before anything is learned.
    model = PPO("MlpPolicy", normalized, n_steps=256, batch_size=1024, n_epochs=10, learning_rate=3e-4, gamma=0.99,
                policy_kwargs={"log_std_init": -1.5}, seed=args.seed, verbose=0, device="cpu")
    model.learn(args.timesteps, callback=Curve())
    wall = time.perf_counter() - start
    model.save(args.out)
    with open(f"{args.out}.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["timesteps", "mean_return_last_50", "mean_length_last_50", "wall_s"])
        w.writerows(curve)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t, ret = np.array(curve)[:, 0], np.array(curve)[:, 1]
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot(t, ret)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("mean episode return (last 50)")
        ax.set_title(f"PPO on quadsim/Hover-v0, {args.envs} copies ({wall:.0f} s wall)")
        fig.tight_layout()
        fig.savefig(f"{args.out}.png", dpi=120)
    except ImportError:
        print("matplotlib missing: pip install 'quadsim[plot]' for the curve's PNG")
    normalized.training = False
    learned = evaluate(lambda o: model.predict(normalized.normalize_obs(o), deterministic=True)[0])
    hover = env.copies.actions.hover
    baseline = evaluate(lambda o: hover)
    print(f"trained {args.timesteps} steps in {wall:.0f} s wall ({args.timesteps / wall:.0f} steps/s, PPO included)")
    print(f"PPO policy:   {learned}")
    print(f"hover action: {baseline}")


if __name__ == "__main__":
    main()
