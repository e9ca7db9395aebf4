"""Named plans: the arguments of a ``torchrl-hgat sweep`` call that reproduces a committed benchmark result,
run by ``torchrl-hgat sweep --plan NAME`` (docs/experiments.md, "Named plans"). Each trains at the project's
defaults but what its description names."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..config import Config
from .plan import Run, override_key, sweep_plan, time_limit


@dataclass(frozen=True)
class Plan:
    """What a sweep call holds, each field as the sweep option of its name (docs/experiments.md); the defaults are
    the sweep's, so ``Plan("")`` is a call without ``--plan``.

    description: one line: the benchmark section or committed result it reproduces, and how it differs from the
    script that made it.
    sets: overrides of every run (``--set``).
    grid: ``KEY=V1,V2,...`` items (``--grid``); none: one point, ``base``.
    one_at_a_time: the base and one point per grid value instead of the product (``--one-at-a-time``).
    seeds: seeds ``0..seeds-1`` of every point (``--seeds``).
    seconds: every run's budget in training seconds, or None (``--seconds``).
    episodes: evaluation episodes per run and epsilon (``--episodes``).
    epsilons: test epsilons of the evaluation grid, the first ranks (``--epsilons``).
    rank: the evaluation metric that ranks the points (``--rank``).
    """

    description: str
    sets: tuple[str, ...] = ()
    grid: tuple[str, ...] = ()
    one_at_a_time: bool = False
    seeds: int = 2
    seconds: float | None = None
    episodes: int = 64
    epsilons: tuple[float, ...] = (0.3, 0.0)
    rank: str = "coverage"


def with_options(plan: Plan, sets: list[str] | None = None, grid: list[str] | None = None, **fields) -> Plan:
    """``plan`` with a command line's options (None: not given). ``sets`` items replace the plan's items of
    their keys, in its sets or its grid, and add the others; ``grid`` (even empty) replaces the plan's grid and
    drops the plan's set items of the grid's keys; each other field replaces the plan's. A
    ``training.time_limit_minutes`` item given drops the plan's ``seconds``. A key in both ``sets`` and ``grid``
    stays in both (the sweep refuses it)."""
    given_sets, given_grid = {override_key(o) for o in sets or ()}, {override_key(g) for g in grid or ()}
    new_sets = [o for o in plan.sets if override_key(o) not in given_sets | given_grid] + list(sets or ())
    new_grid = list(grid) if grid is not None else [g for g in plan.grid if override_key(g) not in given_sets]
    fields = {k: v for k, v in fields.items() if v is not None}
    if fields.get("seconds") is None and "training.time_limit_minutes" in given_sets | given_grid:
        fields["seconds"] = None
    if "epsilons" in fields:
        fields["epsilons"] = tuple(fields["epsilons"])
    return dataclasses.replace(plan, sets=tuple(new_sets), grid=tuple(new_grid), **fields)


def plan_runs(plan: Plan) -> tuple[list[Run], dict[str, Config]]:
    """The runs and the config of each point of ``plan`` (:func:`~torchrl_hgat.experiments.plan.sweep_plan`, its
    ``seconds`` as ``training.time_limit_minutes``), every config checked; a failure raises one
    :class:`~torchrl_hgat.config.ConfigError` line."""
    sets = [*plan.sets, *time_limit(plan.seconds, [*plan.sets, *plan.grid])]
    return sweep_plan(list(plan.grid), sets, plan.seeds, plan.one_at_a_time)


# HGAT-VB predators at 5 v 5 against flee-nearest prey, 384,000 frames, epsilon to its end over 96,000 (the
# predators of pp_vs_flee_lr_decay and its control pp_vs_flee_long)
_PP_VS_FLEE_384K = ("env=predator_prey", "training.fixed_groups=prey=flee_nearest_predator", "model.hidden=128",
                    "model.dtype=fp32", "env.num_envs=32", "training.frames_per_batch=3200",
                    "training.warmup_frames=3200", "algo.eps_decay_frames=96000", "training.eval_episodes=0",
                    "training.checkpoint_every=5", "training.logger=none", "training.total_frames=384000")
# the screens in the named setting: 96,000 frames (30 batches of 3,200), epsilon 0.9 -> 0.3 over 48,000
# in the absolute frame (drgn_recipe compares it with the egocentric default)
_DRGN_SCREEN = ("env=uav_recon_drgn", "env.n_uavs=20", "model.hidden=128", "model.dtype=fp32", "model.frame=absolute",
                "env.num_envs=32", "training.frames_per_batch=3200", "training.warmup_frames=3200",
                "algo.eps_decay_frames=48000", "training.total_frames=96000", "training.eval_episodes=0",
                "training.logger=none")
#: every named plan, by name (``torchrl-hgat sweep --plan NAME``, ``--list-plans``)
PLANS: dict[str, Plan] = {
    "drgn_onpolicy": Plan(
        "benchmarks/results/sweeps/drgn_onpolicy_ego: MAPPO's and IPPO's losses on the HGAT (model=hgat) in the "
        "named setting at their defaults (32 updates of 128 per 3,200 frames, lr 1e-3, egocentric), 96,000 frames, "
        "2 seeds",
        sets=(*(o for o in _DRGN_SCREEN if override_key(o) not in ("model.frame", "algo.eps_decay_frames")),
              "model=hgat", "training.checkpoint_every=5"),
        grid=("algo=mappo,ippo",), episodes=100),
    "drgn_recipe": Plan(
        "benchmarks/results/sweeps/drgn_recipe: HGAT-VB in the named setting at its recipe (128 updates per 3,200 "
        "frames, lr 3e-3, a target copy every 200 updates) in the absolute frame (base), with 3-step returns, and in "
        "the egocentric frame (its default), 96,000 frames, 2 seeds",
        sets=(*_DRGN_SCREEN, "training.checkpoint_every=5", "training.updates_per_batch=128",
              "training.lr=3e-3", "algo.target_update_interval=200"),
        grid=("algo.n_steps=3", "model.frame=egocentric"), one_at_a_time=True, episodes=100),
    "drgn_recipe_long": Plan(
        "benchmarks/results/sweeps/drgn_recipe_long: HGAT-VB at its defaults (the recipe, egocentric) in the named "
        "setting, 320,000 frames with epsilon 0.9 -> 0.3 over 100,000, 2 seeds, 200 episodes",
        sets=(*(o for o in _DRGN_SCREEN if override_key(o) not in ("model.frame", "training.total_frames",
                                                                     "algo.eps_decay_frames")),
              "model.frame=egocentric", "training.total_frames=320000", "training.checkpoint_every=5",
              "training.updates_per_batch=128", "training.lr=3e-3", "algo.target_update_interval=200"),
        episodes=200),
    "pp_vs_flee_lr_decay": Plan(
        "benchmarks/results/sweeps/pp_vs_flee_lr_decay: HGAT-VB predators 5 v 5 at their defaults (the recipe, "
        "egocentric) trained against flee-nearest prey, fp32, with the learning rate linear from 3e-3 to 3e-4 over "
        "384,000 frames, a snapshot every 4 minutes for selection on validation worlds at 100 and 1,000 per side, 2 "
        "seeds; then benchmarks/predator_prey_scaling.py",
        sets=(*_PP_VS_FLEE_384K, "training.lr_schedule=linear", "training.lr_end=3e-4", "training.snapshot_minutes=4"),
        epsilons=(0.0,), rank="score", episodes=200),
    "pp_vs_flee_long": Plan(
        "benchmarks/results/sweeps/pp_vs_flee_long: pp_vs_flee_lr_decay's control, its 384,000 frames at the "
        "constant learning rate 3e-3, a snapshot every 4 minutes for the same selection on validation worlds, 2 "
        "seeds: does the decay or the frames lift the predators at scale; then benchmarks/predator_prey_scaling.py",
        sets=(*_PP_VS_FLEE_384K, "training.snapshot_minutes=4"),
        epsilons=(0.0,), rank="score", episodes=200),
    "uav_recipe_long": Plan(
        "benchmarks/results/sweeps/uav_recipe_long: HGAT-VB at its defaults (the recipe, egocentric) on UAV recon's "
        "uniform PoIs, N = 20, hidden 128, fp32, 160,000 frames, epsilon 0.9 -> 0.3 over 80,000, 2 seeds, 200 "
        "episodes; then benchmarks/frame_transfer.py up to N = 10,000",
        sets=("env=uav_recon", "env.n_uavs=20", "model.hidden=128", "model.dtype=fp32", "env.num_envs=32",
              "training.frames_per_batch=3200", "training.warmup_frames=3200", "algo.eps_decay_frames=80000",
              "training.total_frames=160000", "training.eval_episodes=0", "training.logger=none",
              "training.checkpoint_every=5"),
        episodes=200),
    "uav_seconds": Plan(
        "benchmarks/results/sweeps/uav_seconds: HGAT-VB, HGAT-AC, DQN, DGN, MAPPO and IPPO on UAV recon N = 20 at "
        "equal training seconds (20 minutes each), each at its own defaults (HGAT-VB at its recipe, the HGAT networks "
        "egocentric), hidden 128, fp32, 3 seeds (--seeds 1 first: every method at seed 0), 200 episodes",
        sets=("env=uav_recon", "env.n_uavs=20", "model.hidden=128", "model.dtype=fp32", "env.num_envs=32",
              "training.frames_per_batch=3200", "training.warmup_frames=3200", "training.total_frames=100000000",
              "training.checkpoint_every=5", "training.eval_episodes=0", "training.logger=none"),
        grid=("algo=hgat_vb,hgat_ac,dqn,dgn,mappo,ippo",), seeds=3, seconds=1200, episodes=200),
    "uav_n1000": Plan(
        "benchmarks/results/sweeps/uav_n1000: HGAT-VB egocentric trained at N = 1,000 (6,000 PoIs in 1,414 x 1,414, "
        "the paper's density; the sparse path), its recipe's lr and target copy, 40 updates of 3 worlds per 100 "
        "frames, epsilon to 0.3 over 15,000 frames, 2 hours, one seed; then benchmarks/frame_transfer.py at 1,000 "
        "and 10,000",
        sets=("env.n_uavs=1000", "env.n_pois=6000", "env.area_size=1414.2", "env.num_envs=1", "model.hidden=128",
              "model.dtype=fp32", "model.frame=egocentric", "training.batch_size=3", "training.buffer_size=4000",
              "training.frames_per_batch=100", "training.updates_per_batch=40", "training.warmup_frames=100",
              "training.total_frames=100000000", "algo.eps_decay_frames=15000", "training.checkpoint_every=20",
              "training.eval_episodes=0", "training.logger=none"),
        seeds=1, seconds=7200, episodes=8),
}
