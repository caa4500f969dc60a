"""CleanRL-style PPO on the project's batched Gymnasium vector env, in one file.

    python examples/cleanrl_ppo.py                       # 3,145,728 transitions, then the report
    python examples/cleanrl_ppo.py --total-timesteps 1048576 --num-envs 512
    python examples/cleanrl_ppo.py --smoke               # a few seconds: the whole script, tiny

The loop is CleanRL's ``ppo_continuous_action.py`` (a Gaussian policy with a state-independent
log-std, GAE, clipped surrogate, value loss, one Adam optimiser, annealed learning rate) on
``gymnasium.make_vec("oversight_rl/TurbulentOversight-v0", vectorization_mode=
"vector_entry_point")``: every path of the batch steps in one simulator call. The policy acts in
``[-1, 1]^3``; ``to_physical`` maps its clipped sample affinely onto the control box
``(a, e, nu)`` (as the SB3 adapter does). Episodes end at the horizon (160 decisions: a true
termination, no bootstrap); the vector env resets a path on the step that ends it
(same-step autoreset), which is the loop CleanRL was written for. Observations are normalised by
running means and variances and clipped to [-10, 10], rewards divided by the running standard
deviation of the return and clipped likewise: CleanRL's ``NormalizeObservation``,
``TransformObservation``, ``NormalizeReward`` and ``TransformReward`` wrappers, written out
(``RunningNorm``), since Gymnasium's wrappers take next-step autoreset envs only.

After training, the deterministic policy (the Gaussian's mean) is evaluated by the project's
``Evaluator`` on 4,096 common-noise paths per start (seed 2024, the paths of every report in
``outputs/reports``), beside the pure-AI benchmark on the same paths.
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np
import torch
from torch import nn
from torch.distributions.normal import Normal

import oversight_rl.envs  # noqa: F401 (registers the Gymnasium id)
from oversight_rl.common.checks import check_range, check_seed
from oversight_rl.envs import EnvSpec
from oversight_rl.envs.gym import ENV_ID
from oversight_rl.evaluation import Evaluator, PureAIPolicy
from oversight_rl.physics.params import ModelParams

SMOKE = {"total_timesteps": 2 * 64 * 32, "num_envs": 64, "minibatch_size": 512,
         "eval_paths": 64, "horizon": 0.5}


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--total-timesteps", type=int, default=3_145_728)
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--num-steps", type=int, default=32, help="decisions per rollout")
    p.add_argument("--learning-rate", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=1.0)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--minibatch-size", type=int, default=4096)
    p.add_argument("--update-epochs", type=int, default=4)
    p.add_argument("--clip-coef", type=float, default=0.2)
    p.add_argument("--ent-coef", type=float, default=0.0)
    p.add_argument("--vf-coef", type=float, default=0.5)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--clip", type=float, default=10.0, help="of normalised observations, rewards")
    p.add_argument("--seed", type=int, default=0, help="training seed (noise and networks)")
    p.add_argument("--eval-paths", type=int, default=4096)
    p.add_argument("--eval-seed", type=int, default=2024)
    p.add_argument("--horizon", type=float, default=ModelParams().horizon)
    p.add_argument("--smoke", action="store_true", help="a tiny run of the whole script")
    args = p.parse_args(argv)
    if args.smoke:  # the tiny run's sizes for the flags not given (the given ones kept)
        p.set_defaults(**SMOKE)
        args = p.parse_args(argv)
    try:
        check_args(args)
    except ValueError as err:
        p.error(str(err))
    return args


def check_args(args: argparse.Namespace) -> None:
    """Refuse, before any training, a setting the run cannot use (``ValueError`` naming the
    flag and its allowed range)."""
    for name, low, high, kw in (
            ("num_envs", 1, None, {"integer": True}), ("num_steps", 1, None, {"integer": True}),
            ("update_epochs", 1, None, {"integer": True}),
            ("eval_paths", 2, None, {"integer": True}),
            ("learning_rate", 0.0, None, {"low_open": True}), ("gamma", 0.0, 1.0, {}),
            ("gae_lambda", 0.0, 1.0, {}), ("clip_coef", 0.0, None, {"low_open": True}),
            ("ent_coef", 0.0, None, {}), ("vf_coef", 0.0, None, {}),
            ("max_grad_norm", 0.0, None, {"low_open": True}),
            ("clip", 0.0, None, {"low_open": True})):
        check_range(_flag(name), getattr(args, name), low, high, **kw)
    batch = args.num_envs * args.num_steps
    rollout = f" (one rollout: --num-envs x --num-steps = {batch:,} transitions)"
    for name, high in (("total_timesteps", None), ("minibatch_size", batch)):
        try:
            check_range(_flag(name), getattr(args, name), batch if high is None else 1, high,
                        integer=True)
        except ValueError as err:
            raise ValueError(f"{err}{rollout}") from None
    check_seed("--seed", args.seed)
    check_seed("--eval-seed", args.eval_seed)
    try:
        ModelParams(horizon=args.horizon)
    except ValueError as err:
        raise ValueError(f"--horizon={args.horizon!r}: {err}") from None


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def layer_init(layer: nn.Linear, std: float = np.sqrt(2), bias: float = 0.0) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias)
    return layer


class RunningNorm:
    """Observations centred and scaled by the running mean and variance of those seen."""

    def __init__(self, dim: int, epsilon: float = 1e-8):
        self.mean, self.var = torch.zeros(dim), torch.ones(dim)
        self.count, self.epsilon = 1e-4, epsilon

    def update(self, x: torch.Tensor) -> None:
        mean, var, n = x.mean(0), x.var(0, correction=0), x.shape[0]
        delta, total = mean - self.mean, self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + var * n + delta**2 * self.count * n / total) / total
        self.count = total

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / torch.sqrt(self.var + self.epsilon)


class Agent(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int):
        super().__init__()
        self.critic = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, 1), std=1.0),
        )
        self.actor_mean = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, act_dim), std=0.01),
        )
        self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        mean = self.actor_mean(x)
        probs = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)


def main(argv=None) -> dict:
    args = parse_args(argv)
    batch_size = args.num_envs * args.num_steps
    iterations = args.total_timesteps // batch_size
    torch.manual_seed(args.seed)
    params = ModelParams(horizon=args.horizon)
    evaluator = Evaluator(EnvSpec(params), paths=args.eval_paths, seed=args.eval_seed,
                          progress=False)  # before the training: its settings checked first

    envs = gymnasium.make_vec(ENV_ID, num_envs=args.num_envs,
                              vectorization_mode="vector_entry_point", params=params,
                              initial_regime="split")  # the first half of the paths Human
    box = envs.single_action_space
    low, high = torch.as_tensor(box.low), torch.as_tensor(box.high)

    def to_physical(v: torch.Tensor) -> torch.Tensor:
        """[-1, 1]^3 (clipped) -> the physical box: (v + 1) / 2 * (high - low) + low."""
        return low + (v.clamp(-1.0, 1.0) + 1.0) * 0.5 * (high - low)

    obs_dim, act_dim = envs.single_observation_space.shape[0], box.shape[0]
    agent, norm, return_norm = Agent(obs_dim, act_dim), RunningNorm(obs_dim), RunningNorm(1)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    obs = torch.zeros((args.num_steps, args.num_envs, obs_dim))
    actions = torch.zeros((args.num_steps, args.num_envs, act_dim))
    logprobs = torch.zeros((args.num_steps, args.num_envs))
    rewards = torch.zeros((args.num_steps, args.num_envs))
    dones = torch.zeros((args.num_steps, args.num_envs))
    values = torch.zeros((args.num_steps, args.num_envs))

    start = time.perf_counter()
    next_obs, _ = envs.reset(seed=args.seed)
    next_obs, next_done = torch.as_tensor(next_obs), torch.zeros(args.num_envs)
    norm.update(next_obs)
    next_obs = norm(next_obs).clamp(-args.clip, args.clip)
    running_return = np.zeros(args.num_envs)
    returns_seen = []  # undiscounted episode returns (the objective) of the training paths
    episode_return = np.zeros(args.num_envs)
    for iteration in range(1, iterations + 1):
        frac = 1.0 - (iteration - 1.0) / iterations
        optimizer.param_groups[0]["lr"] = frac * args.learning_rate

        for step in range(args.num_steps):
            obs[step], dones[step] = next_obs, next_done
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
            values[step], actions[step], logprobs[step] = value.flatten(), action, logprob
            next_obs, reward, terminated, truncated, _ = envs.step(to_physical(action).numpy())
            episode_return += reward
            done = np.logical_or(terminated, truncated)
            if done.any():
                returns_seen.extend(episode_return[done].tolist())
                episode_return[done] = 0.0
            # NormalizeReward: divided by the running std of the (gamma-discounted) return
            running_return = running_return * args.gamma + reward
            return_norm.update(torch.as_tensor(running_return, dtype=torch.float32)[:, None])
            running_return[done] = 0.0
            scaled = torch.as_tensor(reward, dtype=torch.float32) / return_norm.var.sqrt()
            rewards[step] = scaled.clamp(-args.clip, args.clip)
            next_obs = torch.as_tensor(next_obs)
            next_done = torch.as_tensor(done, dtype=torch.float32)
            norm.update(next_obs)
            next_obs = norm(next_obs).clamp(-args.clip, args.clip)

        # GAE; a path that terminated is not bootstrapped
        with torch.no_grad():
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages = torch.zeros_like(rewards)
            lastgaelam = 0
            for t in reversed(range(args.num_steps)):
                if t == args.num_steps - 1:
                    nextnonterminal, nextvalues = 1.0 - next_done, next_value
                else:
                    nextnonterminal, nextvalues = 1.0 - dones[t + 1], values[t + 1]
                delta = rewards[t] + args.gamma * nextvalues * nextnonterminal - values[t]
                lastgaelam = delta + args.gamma * args.gae_lambda * nextnonterminal * lastgaelam
                advantages[t] = lastgaelam
            returns = advantages + values

        b_obs, b_actions = obs.reshape(-1, obs_dim), actions.reshape(-1, act_dim)
        b_logprobs, b_advantages = logprobs.reshape(-1), advantages.reshape(-1)
        b_returns = returns.reshape(-1)
        for _ in range(args.update_epochs):
            for mb in torch.randperm(batch_size).split(args.minibatch_size):
                _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb],
                                                                              b_actions[mb])
                ratio = (newlogprob - b_logprobs[mb]).exp()
                mb_adv = b_advantages[mb]
                mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
                clipped = ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)
                pg_loss = torch.max(-mb_adv * ratio, -mb_adv * clipped).mean()
                v_loss = 0.5 * ((newvalue.view(-1) - b_returns[mb]) ** 2).mean()
                loss = pg_loss - args.ent_coef * entropy.mean() + v_loss * args.vf_coef
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()

        if returns_seen and iteration % max(iterations // 10, 1) == 0:
            print(f"iteration {iteration}/{iterations}: {iteration * batch_size:,} transitions, "
                  f"mean training return {np.mean(returns_seen[-args.num_envs:]):.3f}, "
                  f"{iteration * batch_size / (time.perf_counter() - start):,.0f} transitions/s",
                  flush=True)
    seconds = time.perf_counter() - start
    envs.close()

    # the deterministic policy (the normalisation frozen) on the project's evaluation paths
    def policy(td):
        with torch.no_grad():
            v = agent.actor_mean(norm(td["observation"]).clamp(-args.clip, args.clip))
        return td.set("action", to_physical(v))

    report = {"transitions": iterations * batch_size, "train_seconds": seconds}
    for name, pol in (("cleanrl_ppo", policy), ("pure_ai", PureAIPolicy())):
        report[name] = {start: s["objective"] for start, s in
                        evaluator.summarise(evaluator.run(pol)).items()}
    print(f"\n{report['transitions']:,} transitions in {seconds:.0f} s; objective on "
          f"{args.eval_paths:,} common-noise paths per start (90% interval):")
    for name in ("cleanrl_ppo", "pure_ai"):
        for start, o in report[name].items():
            print(f"  {name:12s} {start:12s} {o['mean']:.3f} "
                  f"[{o['ci_low']:.3f}, {o['ci_high']:.3f}]")
    return report


if __name__ == "__main__":
    main()
