"""Command line: ``torchrl-hgat COMMAND`` (also ``python -m torchrl_hgat COMMAND``), one of:

    torchrl-hgat train [key=value ...]            e.g. env.n_uavs=10 algo=NAME model.dtype=bf16
    torchrl-hgat train resume=runs/x/checkpoint.pt training.total_frames=800000
    torchrl-hgat evaluate --checkpoint PATH --episodes K [--epsilon E] [--out FILE.json] [env.key=value ...]
    torchrl-hgat evaluate --baseline random|greedy|greedy_memory --episodes K [--out FILE.json] [env.key=value ...]
    torchrl-hgat evaluate --baseline random --episodes K env=NAME [training.fixed_groups=G=POLICY] [env.key=value ...]
    torchrl-hgat tournament --predators A.pt random heuristic --prey B.pt heuristic --episodes K [--out FILE.json]
    torchrl-hgat export CHECKPOINT OUT.pt        the policy alone (what evaluate and tournament need)
    torchrl-hgat reproduce --frames F --seeds S --out DIR [--only METHOD ...]   every method, one report
    torchrl-hgat sweep --grid KEY=V1,V2 ... --seeds S --set key=value ... --episodes K --epsilons E ... --out DIR
    torchrl-hgat docs [--out docs]              the generated reference pages (config.md, cli.md)

``resume=PATH`` and ``logger=NAME`` are short for ``training.resume`` and ``training.logger``; give each key
once. Results are printed; ``--out`` also writes them. Errors end in one line naming the problem, with exit code 2.
Ctrl-C (or SIGTERM) keeps what was written so far and prints the command that continues (exit code 130, 143).
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from .bookkeeping import exit_code, signals_interrupt

ALIASES = {"resume": "training.resume", "logger": "training.logger"}
BASELINES = ("random", "greedy", "greedy_memory")


def _overrides(items: list[str]) -> list[str]:
    """``items`` with the aliases written out (``resume=`` -> ``training.resume=``); a key given twice, in
    either spelling, is refused in one line naming it."""
    from .config import check_once

    out = []
    for item in items:
        key, sep, value = item.partition("=")
        out.append(f"{ALIASES[key]}={value}" if sep and key in ALIASES else item)
    check_once(out, given=items)
    return out


def _command() -> str:
    return "torchrl-hgat " + shlex.join(sys.argv[1:])


def _train(args) -> int:
    from .evaluation import describe_env
    from .train import train_from_overrides

    summary = train_from_overrides(_overrides(args.overrides))
    c, cfg = summary["counters"], summary["config"]
    print(f"trained {cfg['algo']['name']} on {describe_env(cfg['env'])}, seed {cfg['training']['seed']}: "
          f"{c['frames']} frames, {c['updates']} updates in {c['train_seconds']:.0f} s; checkpoint: "
          f"{summary['checkpoint']}")
    return 0


def _check_env_overrides(command: str, overrides: list[str], variant: bool = False) -> None:
    """Refuse anything but ``env.*`` overrides (and ``env=NAME`` and ``training.fixed_groups=...`` where
    ``variant``), and a key given twice."""
    from .config import ConfigError, check_once

    bad = [o for o in overrides
           if not (o.startswith("env.") or variant and o.startswith(("env=", "training.fixed_groups=")))]
    if bad:
        extra = ", env=NAME and training.fixed_groups=..." if variant else ""
        raise ConfigError(f"{command} takes env.* overrides only{extra}, got {bad}")
    check_once(overrides)


def _write(result: dict, out) -> str:
    if out is None:
        return ""
    Path(out).write_text(json.dumps(result, indent=2))
    return f"   -> {out}"


def _evaluate(args) -> int:
    from .bookkeeping import versions
    from .config import Config, ConfigError, parse_overrides
    from .config.env import UAVReconConfig
    from .evaluation import describe, evaluate, evaluate_checkpoint
    from .paths import readable_file, writable_file

    if (args.checkpoint is None) == (args.baseline is None):
        raise ConfigError("give exactly one of --checkpoint PATH or --baseline {random,greedy,greedy_memory}")
    if args.out is not None:
        writable_file(args.out, "--out")
    _check_env_overrides("evaluate", args.overrides, variant=args.baseline is not None)
    if not 0.0 <= args.epsilon <= 1.0:
        raise ConfigError(f"--epsilon must be in [0, 1], got {args.epsilon}")
    for name in ("episodes", "chunk"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.checkpoint is not None:
        result = evaluate_checkpoint(readable_file(args.checkpoint, "--checkpoint"), args.episodes, args.epsilon,
                                     args.seed, args.chunk, args.overrides, progress=sys.stdout.isatty(),
                                     estimate=True)
    else:
        from .heuristics import baseline_policy, fixed_groups

        cfg = parse_overrides(args.overrides, base=Config())
        if args.baseline != "random" and not isinstance(cfg.env, UAVReconConfig):
            raise ConfigError(f"--baseline {args.baseline} runs on UAV recon only (--baseline random runs on every "
                              f"env, with training.fixed_groups=GROUP=POLICY for the groups it does not draw for)")
        if args.baseline != "random" and cfg.training.fixed_groups:
            raise ConfigError(f"training.fixed_groups goes with --baseline random only, got --baseline {args.baseline}")
        fixed_groups(cfg).check(cfg.env, cfg.env.make(num_envs=1))
        metrics = evaluate(lambda n, c: cfg.env.make(num_envs=n, seed=args.seed + c),
                           lambda env: baseline_policy(args.baseline, env, cfg), args.episodes, chunk=args.chunk,
                           seed=args.seed, progress=sys.stdout.isatty(), estimate=True)
        result = {"metrics": metrics, "episodes": args.episodes, "seed": args.seed, "baseline": args.baseline,
                  "env": vars(cfg.env), "fixed_groups": cfg.training.fixed_groups, "versions": versions()}
    result["command"] = _command()
    print(describe(result) + _write(result, args.out))
    return 0


def _tournament(args) -> int:
    from .bookkeeping import versions
    from .config import ConfigError
    from .evaluation import describe_env
    from .tournament import markdown, tournament, write

    from .paths import writable_file

    _check_env_overrides("tournament", args.overrides)
    if args.out is not None:
        writable_file(args.out, "--out")
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    result = tournament(args.predators, args.prey, args.episodes, args.epsilon, args.overrides, args.seed,
                        progress=sys.stdout.isatty())
    result["command"] = _command()
    result["versions"] = versions()
    print(markdown(result), end="")
    print(f"cross-play on {describe_env(result['env'])}: {len(result['predators'])} predator x {len(result['prey'])} "
          f"prey policies, eps={args.epsilon:g}, {args.episodes} episodes per pair, seed {args.seed}")
    if args.out is not None:
        print("wrote " + ", ".join(str(p) for p in write(result, args.out).values()))
    return 0


def _export(args) -> int:
    from .checkpoint import export_policy
    from .paths import readable_file, writable_file

    readable_file(args.checkpoint, "checkpoint")
    writable_file(args.out, "out")
    path = export_policy(args.checkpoint, args.out)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB, from {Path(args.checkpoint).stat().st_size / 1e6:.2f} MB)")
    return 0


def _reproduce(args) -> int:
    from .algorithms import ALGORITHMS
    from .config import ConfigError
    from .config import parse_overrides
    from .experiments.plan import check_reserved, time_limit
    from .paths import readable_file, writable_dir
    from .experiments.ray_launch import check_backend
    from .reproduce import ABLATIONS, METHODS, ReproduceOptions, reproduce

    allowed = (*METHODS, *ABLATIONS)
    bad = [m for m in args.only or [] if m not in allowed]
    if bad:
        raise ConfigError(f"--only takes methods of {allowed}, got {bad}")
    missing = [m for m in METHODS if m not in ALGORITHMS]
    if missing:
        raise ConfigError(f"algorithms {missing} are not registered")
    for name in ("frames", "seeds", "episodes"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.workers < 0:
        raise ConfigError(f"--workers must be >= 0, got {args.workers}")
    check_backend(args.backend, args.ray_address)
    sets = _overrides(args.set or [])
    check_reserved(sets, "--set")
    parse_overrides(sets)  # a bad --set item fails here, not in every run
    time_limit(args.seconds, sets)  # a bad --seconds fails here, before --out is made
    writable_dir(args.out, "--out")
    options = ReproduceOptions(frames=args.frames, out=Path(args.out), seeds=args.seeds, seconds=args.seconds,
                               only=tuple(args.only) if args.only else None, episodes=args.episodes,
                               workers=args.workers, backend=args.backend, ray_address=args.ray_address,
                               dtype=args.dtype, sets=tuple(sets),
                               bound=readable_file(args.bound, "--bound") if args.bound else None,
                               command=_command())
    path, failed = reproduce(options)
    print(f"wrote {path}")
    if failed:
        print(f"torchrl-hgat: error: {len(failed)} runs, evaluations or the cross-play failed: " + ", ".join(failed),
              file=sys.stderr)
        return 1
    return 0


def _sweep(args) -> int:
    from .config import ConfigError
    from .experiments import PLANS, Plan, metrics_of, plan_runs, sweep, with_options
    from .experiments.ray_launch import check_backend
    from .paths import writable_dir

    if args.list_plans:
        print("\n".join(f"{name}: {plan.description}" for name, plan in PLANS.items()))
        return 0
    if args.plan is not None and args.plan not in PLANS:
        raise ConfigError(f"--plan must be one of {', '.join(PLANS)}, got {args.plan!r}")
    if args.out is None and args.plan is None:
        args.usage_error("the following arguments are required: --out")
    plan = with_options(PLANS[args.plan] if args.plan else Plan(""),
                        sets=None if args.set is None else _overrides(args.set),
                        grid=None if args.grid is None else _overrides(args.grid), one_at_a_time=args.one_at_a_time,
                        seeds=args.seeds, seconds=args.seconds, episodes=args.episodes, epsilons=args.epsilons,
                        rank=args.rank)
    runs, configs = plan_runs(plan)
    if plan.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {plan.episodes}")
    epsilons = list(plan.epsilons)
    bad = [e for e in epsilons if not 0.0 <= e <= 1.0]
    if bad or len(set(epsilons)) < len(epsilons):
        raise ConfigError(f"--epsilons must be distinct values in [0, 1], got {epsilons}")
    if args.workers < 0:
        raise ConfigError(f"--workers must be >= 0, got {args.workers}")
    check_backend(args.backend, args.ray_address)
    metrics = [metrics_of(cfg) for cfg in configs.values()]
    common = tuple(m for m in metrics[0] if all(m in ms for ms in metrics))
    if plan.rank not in common:
        raise ConfigError(f"--rank must be an evaluation metric of every point, one of {common}, got {plan.rank!r}")
    out = args.out or f"runs/{args.plan}"
    writable_dir(out, "--out")
    names = list(configs)
    unknown = [p for p in args.points or () if p not in names]
    if unknown:
        raise ConfigError(f"--points must name points of the sweep, one of {', '.join(names)}; got {unknown}")
    result = sweep(runs, configs, out, plan.episodes, epsilons, args.eval_seed, args.workers, plan.rank,
                   args.ascending, _command(), points=args.points, backend=args.backend, ray_address=args.ray_address)
    if result["failed"]:
        print(f"torchrl-hgat: error: {len(result['failed'])} runs or evaluations failed: "
              + ", ".join(result["failed"]), file=sys.stderr)
        return 1
    return 0


def _docs(args) -> int:
    from .config.reference import write

    print("wrote " + ", ".join(str(p) for p in write(build_parser(), args.out)))
    return 0


def _backend_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="where the runs train: local (--workers subprocesses on this machine) or ray (one Ray "
                             "actor per run on any node of the cluster, as many at once as its CPUs allow; the "
                             "evaluations stay here, --workers at a time; docs/ray.md)")
    parser.add_argument("--ray-address", default=None,
                        help="the Ray cluster of --backend ray, e.g. HEAD:6379 (default: a new Ray instance on this "
                             "machine)")


def build_parser() -> argparse.ArgumentParser:
    from .config import describe

    parser = argparse.ArgumentParser(prog="torchrl-hgat", description=__doc__.replace("``", ""),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True,
                                metavar="{train,evaluate,tournament,export,reproduce,sweep,docs}")
    train = sub.add_parser("train", help="train an algorithm on a scenario (every config field: train --help)",
                           epilog=describe(), formatter_class=argparse.RawDescriptionHelpFormatter)
    train.add_argument("overrides", nargs="*", help="config overrides key=value (see below)")
    train.set_defaults(func=_train)

    ev = sub.add_parser("evaluate", help="evaluate a checkpoint or a baseline over whole episodes")
    ev.add_argument("--checkpoint", type=Path, help="a checkpoint written by train (or export)")
    ev.add_argument("--baseline", choices=BASELINES,
                    help="a built-in policy instead of a checkpoint: greedy and greedy_memory on UAV recon; random "
                         "on every env (uniform actions for every group not in training.fixed_groups=G=POLICY)")
    ev.add_argument("--episodes", type=int, required=True, help="number of episodes")
    ev.add_argument("--epsilon", type=float, default=0.3, help="exploration epsilon at test (paper protocol: 0.3)")
    ev.add_argument("--out", help="JSON file to write (the result is printed either way)")
    ev.add_argument("--seed", type=int, default=1000, help="seed of the evaluation worlds and the policy's draws")
    ev.add_argument("--chunk", type=int, default=64, help="worlds run at once")
    ev.add_argument("overrides", nargs="*", help="env overrides, e.g. env.n_uavs=30 env.poi_distribution=clustered "
                                                 "(a baseline also takes env=NAME and training.fixed_groups=...)")
    ev.set_defaults(func=_evaluate)

    tour = sub.add_parser("tournament", help="play every predator policy against every prey policy")
    tour.add_argument("--predators", nargs="+", required=True, help="checkpoints ([LABEL=]PATH) or random|heuristic")
    tour.add_argument("--prey", nargs="+", required=True, help="checkpoints ([LABEL=]PATH) or random|heuristic")
    tour.add_argument("--episodes", type=int, required=True, help="episodes per pair")
    tour.add_argument("--epsilon", type=float, default=0.0, help="exploration epsilon of the learned policies")
    tour.add_argument("--seed", type=int, default=2000, help="seed of the worlds and the policies' draws")
    tour.add_argument("--out", help="JSON file; .md and .png are written beside it (the table is printed either way)")
    tour.add_argument("overrides", nargs="*", help="env overrides, e.g. env.n_prey=3")
    tour.set_defaults(func=_tournament)

    ex = sub.add_parser("export", help="write a checkpoint's policy alone (no optimiser, targets or RNG state)")
    ex.add_argument("checkpoint", help="a checkpoint written by train")
    ex.add_argument("out", help="the policy file to write")
    ex.set_defaults(func=_export)

    rep = sub.add_parser("reproduce", help="train every method at equal frames and seeds, evaluate, write a report")
    rep.add_argument("--frames", type=int, required=True, help="frames per run (rounded up to whole batches)")
    rep.add_argument("--seconds", type=float, default=None,
                     help="budget of every run in training seconds as well (training.time_limit_minutes; collection "
                          "and updates count, checkpoints and evaluation do not); --frames stays the cap")
    rep.add_argument("--seeds", type=int, default=3, help="seeds of the N = 20 runs (seed 0 elsewhere)")
    rep.add_argument("--out", required=True, help="folder of the runs, evaluations and REPORT.md (reused)")
    rep.add_argument("--only", nargs="+", help="methods to include (default: all, with the ablations)")
    rep.add_argument("--episodes", type=int, default=200, help="evaluation episodes per case and per tournament pair")
    rep.add_argument("--workers", type=int, default=2, help="runs at once (subprocesses, one thread each); 0: in this process")
    _backend_options(rep)
    rep.add_argument("--set", nargs="*", action="extend",
                     help="config overrides applied to every run, e.g. model.hidden=64 (repeatable: each adds)")
    rep.add_argument("--dtype", default="fp32", choices=("fp32", "bf16", "auto"), help="model.dtype of every run")
    rep.add_argument("--bound", default=None,
                     help="a placement-bound table to include in the report (the markdown that "
                          "benchmarks/uav_placement_bound.py --grid writes; default: none)")
    rep.set_defaults(func=_reproduce)

    sw = sub.add_parser("sweep", help="train a grid of overrides × seeds, evaluate, rank the points by a metric")
    sw.add_argument("--plan", help="a named plan (--list-plans names them): it fills the options not given; --set "
                                   "items replace its items of their keys, --grid its grid")
    sw.add_argument("--list-plans", action="store_true", help="print each named plan and what it reproduces")
    sw.add_argument("--grid", nargs="*", action="extend",
                    help="KEY=V1,V2,... items; the points are their Cartesian product (repeatable: each adds)")
    sw.add_argument("--one-at-a-time", action=argparse.BooleanOptionalAction, default=None,
                    help="points: the base (--set alone) and one per --grid value, the other keys at the base's")
    sw.add_argument("--seconds", type=float, default=None,
                    help="budget of every run in training seconds (training.time_limit_minutes; collection and updates "
                         "count, checkpoints and evaluation do not); training.total_frames stays the cap")
    sw.add_argument("--seeds", type=int, help="seeds 0..S-1 of every point (training.seed; default 2)")
    sw.add_argument("--set", nargs="*", action="extend",
                    help="config overrides of every run, e.g. env=uav_recon_drgn model.hidden=128 (repeatable: each adds)")
    sw.add_argument("--episodes", type=int, help="evaluation episodes per run and epsilon (default 64)")
    sw.add_argument("--epsilons", type=float, nargs="+",
                    help="test epsilons of the evaluation grid; the first ranks (default 0.3 0)")
    sw.add_argument("--eval-seed", type=int, default=1000, help="seed of the evaluation worlds and policy draws")
    sw.add_argument("--workers", type=int, default=2,
                    help="runs and evaluations at once (subprocesses, one thread each); 0: in this process")
    sw.add_argument("--out", help="folder of the runs, evaluations and results (reused; with --plan NAME, default "
                                  "runs/NAME)")
    sw.add_argument("--points", nargs="+", help="train and evaluate only these points (their folder names, e.g. "
                                                "base or algo.dueling-true); the table holds every point --out has "
                                                "evaluations of")
    sw.add_argument("--rank", help="evaluation metric that ranks the points (default coverage)")
    sw.add_argument("--ascending", action="store_true", help="rank lowest first (e.g. --rank energy)")
    _backend_options(sw)
    sw.set_defaults(func=_sweep, usage_error=sw.error)

    docs = sub.add_parser("docs", help="write the reference pages generated from the code (config.md, cli.md)")
    docs.add_argument("--out", default="docs", help="folder of the pages")
    docs.set_defaults(func=_docs)
    return parser


def _interrupted(args, argv: list[str], err: KeyboardInterrupt) -> str:
    """What a stop in ``args.command`` left and the command that continues it."""
    again = "torchrl-hgat " + shlex.join(argv)
    checkpoint = getattr(err, "checkpoint", None)
    if args.command == "train" and checkpoint is not None and getattr(err, "trained", False):
        summary = json.loads((Path(checkpoint).parent / "summary.json").read_text())
        t = summary["config"]["training"]
        return (f"training is complete; to evaluate its checkpoint: torchrl-hgat evaluate --checkpoint "
                f"{shlex.quote(str(checkpoint))} --episodes {t['eval_episodes']} --epsilon {t['eval_epsilon']:g} "
                f"--seed {t['eval_seed']}")
    if args.command == "train" and checkpoint is not None:
        return f"to continue: torchrl-hgat train {shlex.quote(f'training.resume={checkpoint}')}"
    if args.command == "train":
        return f"no checkpoint was written yet; to start again: {again}"
    if args.command in ("sweep", "reproduce"):
        return (f"the finished runs and evaluations stay in {args.out or f'runs/{args.plan}'}, the interrupted runs "
                f"resume from their checkpoints; to continue: {again}")
    if args.command in ("evaluate", "tournament"):
        return f"nothing written (the figures need every episode); to run it again: {again}"
    return f"to run it again: {again}"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    try:
        with signals_interrupt():
            return args.func(args)
    except ValueError as err:  # ConfigError and the envs' argument checks
        print(f"torchrl-hgat: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:  # Ctrl-C or SIGTERM: what was written stays, and how to go on
        print(f"\ntorchrl-hgat: interrupted: {_interrupted(args, argv, err)}", file=sys.stderr)
        return exit_code(err)


if __name__ == "__main__":
    sys.exit(main())
