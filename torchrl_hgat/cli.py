"""Command line: ``torchrl-hgat train|evaluate`` (also ``python -m torchrl_hgat``).

    torchrl-hgat train [key=value ...]            e.g. env.n_uavs=10 model.dtype=bf16 resume=runs/x/checkpoint.pt
    torchrl-hgat evaluate --checkpoint PATH --episodes K [--epsilon E] --out FILE.json [env.key=value ...]
    torchrl-hgat evaluate --baseline random|greedy --episodes K --out FILE.json [env.key=value ...]
    torchrl-hgat tournament --predators A.pt random heuristic --prey B.pt heuristic --episodes K --out FILE.json

``resume=PATH`` and ``logger=NAME`` are short for ``training.resume`` and ``training.logger``.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

ALIASES = {"resume": "training.resume", "logger": "training.logger"}
BASELINES = ("random", "greedy")


def _overrides(items: list[str]) -> list[str]:
    out = []
    for item in items:
        key, sep, value = item.partition("=")
        out.append(f"{ALIASES[key]}={value}" if sep and key in ALIASES else item)
    return out


def _train(args) -> int:
    from .config import parse_overrides
    from .train import train

    cfg = parse_overrides(_overrides(args.overrides))
    summary = train(cfg)
    c = summary["counters"]
    print(f"trained {c['frames']} frames, {c['updates']} updates in {c['train_seconds']:.0f} s; "
          f"checkpoint: {summary['checkpoint']}")
    return 0


def _baseline_policy(name: str, env):
    from .heuristics import GreedyCoveragePolicy, RandomPolicy

    base = getattr(env, "base_env", env)
    if name == "random":
        import torch

        return RandomPolicy("uav", generator=torch.Generator(device=base.device).manual_seed(0))
    return GreedyCoveragePolicy(recon_range=base.recon_range, area_size=base.area_size, max_speed=base.max_speed,
                                acc=base.acc)


def _evaluate(args) -> int:
    from .checkpoint import checkpoint_config, load_checkpoint, load_networks
    from .config import Config, ConfigError, parse_overrides
    from .evaluation import evaluate
    from .train import make_env, make_policy, versions

    if (args.checkpoint is None) == (args.baseline is None):
        raise ConfigError("give exactly one of --checkpoint PATH or --baseline {random,greedy}")
    bad = [o for o in args.overrides if not o.startswith("env.")]
    if bad:
        raise ConfigError(f"evaluate takes env.* overrides only, got {bad}")
    if not 0.0 <= args.epsilon <= 1.0:
        raise ConfigError(f"--epsilon must be in [0, 1], got {args.epsilon}")
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    if args.checkpoint is not None:
        state = load_checkpoint(args.checkpoint)
        cfg = parse_overrides(args.overrides, base=checkpoint_config(state))
        nets = load_networks(state, cfg.env.make(num_envs=1))
        for net in nets.values():
            net.eval()
        make = lambda n, seed: make_env(cfg, nets, num_envs=n, seed=args.seed + seed)  # noqa: E731
        policy_of = lambda env: make_policy(nets, args.epsilon)  # noqa: E731
        source = {"checkpoint": str(args.checkpoint), "epsilon": args.epsilon}
    else:
        cfg = parse_overrides(args.overrides, base=Config())
        if cfg.env.name != "uav_recon":
            raise ConfigError("--baseline runs on UAV recon only; use the tournament for predator-prey")
        make = lambda n, seed: cfg.env.make(num_envs=n, seed=args.seed + seed)  # noqa: E731
        policy_of = lambda env: _baseline_policy(args.baseline, env)  # noqa: E731
        source = {"baseline": args.baseline}
    metrics = evaluate(make, policy_of, args.episodes, chunk=args.chunk)
    result = {"metrics": metrics, "episodes": args.episodes, **source, "env": vars(cfg.env),
              "command": "torchrl-hgat " + " ".join(shlex.quote(a) for a in sys.argv[1:]), "versions": versions()}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2))
    print("  ".join(f"{k} {v['mean']:.3f} ± {v['std']:.3f}" for k, v in metrics.items()) + f"   -> {args.out}")
    return 0


def _tournament(args) -> int:
    from .train import versions
    from .tournament import markdown, tournament, write

    bad = [o for o in args.overrides if not o.startswith("env.")]
    if bad:
        raise ValueError(f"tournament takes env.* overrides only, got {bad}")
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    result = tournament(args.predators, args.prey, args.episodes, args.epsilon, args.overrides, args.seed)
    result["command"] = "torchrl-hgat " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    result["versions"] = versions()
    paths = write(result, args.out)
    print(markdown(result) + "wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .config import describe

    parser = argparse.ArgumentParser(prog="torchrl-hgat", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    train = sub.add_parser("train", help="train HGAT on a scenario", epilog=describe(),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    train.add_argument("overrides", nargs="*", help="config overrides key=value (see below)")
    train.set_defaults(func=_train)

    ev = sub.add_parser("evaluate", help="evaluate a checkpoint or a baseline over whole episodes")
    ev.add_argument("--checkpoint", type=Path, help="a checkpoint written by train")
    ev.add_argument("--baseline", choices=BASELINES, help="a built-in UAV recon policy instead of a checkpoint")
    ev.add_argument("--episodes", type=int, required=True, help="number of episodes")
    ev.add_argument("--epsilon", type=float, default=0.3, help="exploration epsilon at test (paper protocol: 0.3)")
    ev.add_argument("--out", required=True, help="JSON file to write")
    ev.add_argument("--seed", type=int, default=1000, help="seed of the evaluation worlds")
    ev.add_argument("--chunk", type=int, default=64, help="worlds run at once")
    ev.add_argument("overrides", nargs="*", help="env overrides, e.g. env.n_uavs=30 env.poi_distribution=clustered")
    ev.set_defaults(func=_evaluate)

    tour = sub.add_parser("tournament", help="play every predator policy against every prey policy")
    tour.add_argument("--predators", nargs="+", required=True, help="checkpoints ([LABEL=]PATH) or random|heuristic")
    tour.add_argument("--prey", nargs="+", required=True, help="checkpoints ([LABEL=]PATH) or random|heuristic")
    tour.add_argument("--episodes", type=int, required=True, help="episodes per pair")
    tour.add_argument("--epsilon", type=float, default=0.0, help="exploration epsilon of the learned policies")
    tour.add_argument("--seed", type=int, default=2000, help="seed of the worlds")
    tour.add_argument("--out", required=True, help="JSON file; .md and .png are written beside it")
    tour.add_argument("overrides", nargs="*", help="env overrides, e.g. env.n_prey=3")
    tour.set_defaults(func=_tournament)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:  # ConfigError and the envs' argument checks
        print(f"torchrl-hgat: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
