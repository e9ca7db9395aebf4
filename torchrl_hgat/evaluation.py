"""Evaluation: run whole episodes of a policy in parallel worlds and report the episode metrics.

All worlds start together and are read at their first end (T timeslots for UAV recon; the last prey's
fall or T for predator–prey), so ``episodes`` worlds give ``episodes`` independent episodes.
"""
from __future__ import annotations

import math
import sys

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp


@torch.no_grad()
def run_episodes(env: EnvBase, policy: TensorDictModuleBase, max_steps: int | None = None,
                 on_step=None) -> TensorDictBase:
    """Final ``("next","metrics")`` of one episode per world: a TensorDict ``[B]`` of ``[B, 1]`` entries.

    ``env`` must hold everything the policy reads (e.g. the recurrent transform); the policy runs under
    ``ExplorationType.RANDOM`` so that epsilon policies explore at their own ``eps`` (set it to 0 for greedy).
    ``on_step()``, where given, is called after every step.
    """
    steps = max_steps or getattr(env, "base_env", env).episode_length
    td = env.reset()
    final = None
    finished = torch.zeros(env.batch_size, dtype=torch.bool, device=env.device)
    with set_exploration_type(ExplorationType.RANDOM):
        for _ in range(steps):
            td = env.step(policy(td))
            if on_step is not None:
                on_step()
            metrics = td.get(("next", "metrics"))
            done = td.get(("next", "done")).reshape(finished.shape)
            final = metrics.clone() if final is None else final
            newly = done & ~finished
            final[newly] = metrics[newly]
            finished |= done
            if bool(finished.all()):
                break
            td = step_mdp(td)
    return final


def summarize(metrics: TensorDictBase) -> dict:
    """``{name: {"mean", "std", "n"}}`` over worlds of each ``[B, 1]`` metric."""
    out = {}
    for name, value in metrics.items():
        v = value.float().reshape(-1)
        out[name] = {"mean": v.mean().item(), "std": v.std(unbiased=False).item() if v.numel() > 1 else 0.0,
                     "n": v.numel()}
    return out


def evaluate(make_env, make_policy, episodes: int, chunk: int = 64, seed: int = 0, progress: bool | str = False,
             estimate: bool = False) -> dict:
    """Summary of ``episodes`` episodes, run ``chunk`` worlds at a time; the same ``seed`` gives the same figures.

    ``make_env(num_envs, c)`` returns an env ready for the policy (chunk ``c`` = 0, 1, ...: seed its worlds
    from ``c`` so that chunks differ); ``make_policy(env)`` its policy. The policy's own random draws (epsilon,
    sampled actions) in chunk ``c`` come from torch's RNG seeded with ``seed + c`` inside a fork, so torch's
    global RNG is left as it was. ``progress`` (True or a label) shows a progress bar over the episodes (moved at
    every step: a chunk of T steps moves it by its episodes / T a step); with ``progress`` or ``estimate`` the time
    the whole takes is said on stderr, measured on its first steps (:class:`~torchrl_hgat.bookkeeping.Estimate`).
    """
    from .bookkeeping import Estimate

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    label = progress if isinstance(progress, str) else "evaluation"
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, desc=label, dynamic_ncols=True, file=sys.stdout, leave=False, unit="episode",
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total_fmt} episodes "
                              "[{elapsed}<{remaining}, {rate_fmt}]")
    timer = None
    if progress or estimate:
        timer = Estimate(episodes, "episode", f"{label} of {episodes} episodes", after=min(episodes, chunk) / 10,
                         write=(lambda line: bar.write(line, file=sys.stderr)) if bar is not None else None)
    done = [0.0]

    def step(fraction: float) -> None:
        done[0] += fraction
        if bar is not None:
            bar.update(fraction)
        if timer is not None:
            timer.update(done[0])

    results = []
    for c in range(math.ceil(episodes / chunk)):
        n = min(chunk, episodes - c * chunk)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed + c)
            env = make_env(n, c)
            steps = getattr(env, "base_env", env).episode_length
            if timer is not None and timer.start is None:
                timer.update(0.0)
            results.append(run_episodes(env, make_policy(env), on_step=lambda: step(n / steps)))
        step(c * chunk + n - done[0])  # the chunk's episodes that ended before T
    if bar is not None:
        bar.close()
    return summarize(torch.cat(results, 0))


def describe_env(env: dict) -> str:
    """``"uav_recon (n_uavs=20, n_pois=120)"``: an env config's name and counts (its ``n_*`` fields), from
    ``vars(cfg.env)``."""
    counts = ", ".join(f"{k}={v}" for k, v in env.items() if k.startswith("n_"))
    return env["name"] + (f" ({counts})" if counts else "")


def describe(result: dict) -> str:
    """One line of what an evaluation result measured and its figures: ``"checkpoint runs/x/checkpoint.pt on
    uav_recon (n_uavs=20, n_pois=120), eps=0.3, 200 episodes, seed 1000: coverage 0.512 ± 0.040  ..."`` (a
    baseline: ``"baseline greedy on ..."``, no eps)."""
    what = (f"checkpoint {result['checkpoint']}" if "checkpoint" in result else f"baseline {result['baseline']}")
    eps = f", eps={result['epsilon']:g}" if "epsilon" in result else ""
    figures = "  ".join(f"{k} {v['mean']:.3f} ± {v['std']:.3f}" for k, v in result["metrics"].items())
    return f"{what} on {describe_env(result['env'])}{eps}, {result['episodes']} episodes, seed {result['seed']}: {figures}"


def evaluate_checkpoint(checkpoint, episodes: int, epsilon: float = 0.3, seed: int = 1000, chunk: int = 64,
                        env_overrides=(), progress=False, estimate: bool = False) -> dict:
    """A checkpoint's policy over ``episodes`` seeded episodes (``chunk`` worlds at a time) in its env, changed by
    ``env_overrides`` (``["env.n_uavs=30", ...]``): ``{"metrics": {name: {"mean", "std", "n"}}, "episodes", "seed",
    "checkpoint", "epsilon", "env", "versions"}``, what ``torchrl-hgat evaluate --checkpoint`` writes. The groups of
    the checkpoint's ``training.fixed_groups`` run their fixed policies, as in its training. ``progress`` and
    ``estimate`` as :func:`evaluate` takes them."""
    from .algorithms import get_algorithm
    from .bookkeeping import versions
    from .checkpoint import checkpoint_config, load_checkpoint, load_networks
    from .config import parse_overrides
    from .heuristics import fixed_groups

    state = load_checkpoint(checkpoint)
    cfg = parse_overrides(list(env_overrides), base=checkpoint_config(state))
    algorithm = get_algorithm(cfg)
    base = cfg.env.make(num_envs=1)
    fixed_groups(cfg).check(cfg.env, base)
    nets = load_networks(state, base, env_cfg=cfg.env)
    for net in nets.values():
        net.eval()
    metrics = evaluate(lambda n, c: algorithm.make_env(nets, num_envs=n, seed=seed + c),
                       lambda env: algorithm.with_fixed(algorithm.policy(nets, epsilon)), episodes, chunk=chunk,
                       seed=seed, progress=progress, estimate=estimate)
    return {"metrics": metrics, "episodes": episodes, "seed": seed, "checkpoint": str(checkpoint), "epsilon": epsilon,
            "env": vars(cfg.env), "versions": versions()}
