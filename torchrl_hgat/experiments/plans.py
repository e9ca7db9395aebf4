"""Named plans: the arguments of a ``torchrl-hgat sweep`` call that reproduces a committed benchmark result,
run by ``torchrl-hgat sweep --plan NAME`` (docs/experiments.md, "Named plans")."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..algorithms.hgat_vb import FIRST_RECIPE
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
    algo_sets: ``{algo name: items}`` set before ``sets`` in the points that train that algorithm: the settings of
        a result committed before the algorithm's defaults changed (no sweep option).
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
    algo_sets: dict[str, tuple[str, ...]] = field(default_factory=dict)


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
    return sweep_plan(list(plan.grid), sets, plan.seeds, plan.one_at_a_time, plan.algo_sets)


# the benchmarks/*.sh scripts named below are gone, these plans replaced them (docs/experiments.md, "Named plans");
# every plan pins model.frame (absolute but where it varies it): its committed results predate the egocentric default;
# and every plan that trains HGAT-VB at settings it does not set pins FIRST_RECIPE: they predate issue 20's recipe
_FIRST = {"hgat_vb": FIRST_RECIPE}
# benchmarks/budget_runs.sh's recipe: hidden 128, 32 worlds, 32 updates per 3,200 frames, epsilon 0.9 -> 0.3 over
# 200K frames, stopped by time (--seconds), not frames
_BUDGET = ("model.hidden=128", "model.frame=absolute", "env.num_envs=32", "training.frames_per_batch=3200",
           "training.updates_per_batch=32", "training.total_frames=100000000", "training.warmup_frames=3200",
           "algo.eps_decay_frames=200000", "training.checkpoint_every=10")
# --plan pp_vs_flee's: HGAT-VB predators at 5 v 5 against flee-nearest prey, 192,000 frames (pp_vs_flee_search adds to it)
_PP_VS_FLEE = ("env=predator_prey", "training.fixed_groups=prey=flee_nearest_predator", "model.hidden=128",
               "model.dtype=fp32", "env.num_envs=32", "training.frames_per_batch=3200", "training.warmup_frames=3200",
               "algo.eps_decay_frames=96000", "training.total_frames=192000", "training.eval_episodes=0",
               "training.checkpoint_every=5", "training.logger=none")
# pp_vs_flee at 2x its frames (pp_vs_flee_lr_decay and its control pp_vs_flee_long)
_PP_VS_FLEE_384K = (*(o for o in _PP_VS_FLEE if override_key(o) != "training.total_frames"),
                    "training.total_frames=384000")
# benchmarks/ac_runs.sh's: the same at equal frames, fp32, no end-of-run evaluation
_AC = ("model.hidden=128", "model.dtype=fp32", "model.frame=absolute", "env.num_envs=32",
       "training.frames_per_batch=3200", "training.updates_per_batch=32", "training.warmup_frames=3200",
       "algo.eps_decay_frames=200000", "training.checkpoint_every=10", "training.eval_episodes=0")
# benchmarks/headline_runs.sh's: bf16, 3-step returns, a checkpoint every 33 minutes of training
_HEADLINE = ("model.hidden=128", "model.dtype=bf16", "model.frame=absolute", "algo.n_steps=3", "env.num_envs=32",
             "training.frames_per_batch=3200", "training.updates_per_batch=32", "training.total_frames=100000000",
             "training.warmup_frames=3200", "algo.eps_decay_frames=200000", "training.checkpoint_every=10",
             "training.snapshot_minutes=33")
# issue 20's screens in the named setting: 96,000 frames (30 batches of 3,200), epsilon 0.9 -> 0.3 over 48,000
_DRGN_SCREEN = ("env=uav_recon_drgn", "env.n_uavs=20", "model.hidden=128", "model.dtype=fp32", "model.frame=absolute",
                "env.num_envs=32", "training.frames_per_batch=3200", "training.warmup_frames=3200",
                "algo.eps_decay_frames=48000", "training.total_frames=96000", "training.eval_episodes=0",
                "training.logger=none")
#: every named plan, by name (``torchrl-hgat sweep --plan NAME``, ``--list-plans``)
PLANS: dict[str, Plan] = {
    "headline": Plan(
        "benchmarks/README.md 'Headline run': HGAT-VB, UAV recon N = 20, bf16, 100 min, snapshots every 33 min "
        "(headline_runs.sh's N = 20 run; folders are the sweep's)",
        sets=(*_HEADLINE, "env.n_uavs=20"), seeds=1, seconds=6000, episodes=200, algo_sets=_FIRST),
    "budget33": Plan(
        "benchmarks/README.md 'Equal budgets, 33 min': HGAT-VB at N = 10, 30, 40, 33 min each (headline_runs.sh's "
        "other runs; folders are the sweep's; N = 20 is the headline's 33-min snapshot)",
        sets=_HEADLINE, grid=("env.n_uavs=10,30,40",), seeds=1, seconds=1980, episodes=200, algo_sets=_FIRST),
    "budget10_uav": Plan(
        "benchmarks/README.md 10-minute budget: HGAT-VB fp32 at N = 20 (base), 10, 30, 40 and HGAT-AC fp32 at N = 20, "
        "10 min each (budget_runs.sh's vb_uav_n*, ac_uav_n20; folders are the sweep's)",
        sets=(*_BUDGET, "model.dtype=fp32"), grid=("env.n_uavs=10,30,40", "algo=hgat_ac"), one_at_a_time=True,
        seeds=1, seconds=600, episodes=200, algo_sets=_FIRST),
    "budget10_variants": Plan(
        "benchmarks/README.md 'bf16 vs fp32' and 'Recipe variants': HGAT-VB N = 20 bf16 (base) and double DQN, 3-, "
        "5-step, 64 updates per batch, 10 min each (budget_runs.sh's vb_uav_n20_bf16*; folders are the sweep's)",
        sets=(*(o for o in _BUDGET if override_key(o) != "training.updates_per_batch"), "env.n_uavs=20",
              "model.dtype=bf16"),
        grid=("algo.double_dqn=true", "algo.n_steps=3,5", "training.updates_per_batch=64"), one_at_a_time=True,
        seeds=1, seconds=600, episodes=200, algo_sets=_FIRST),
    "budget10_h256": Plan(
        "benchmarks/README.md 'Recipe variants', hidden 256: HGAT-VB N = 20 bf16, 10 min (budget_runs.sh's "
        "vb_uav_n20_bf16_h256; folders are the sweep's)",
        sets=(*(o for o in _BUDGET if override_key(o) != "model.hidden"), "model.hidden=256", "env.n_uavs=20",
              "model.dtype=bf16"), seeds=1, seconds=600, episodes=200, algo_sets=_FIRST),
    "budget10_pp": Plan(
        "benchmarks/README.md predator-prey: HGAT-VB and HGAT-AC, both sides learning, bf16, 10 min each "
        "(budget_runs.sh's vb_pp, ac_pp; folders are the sweep's; the cross-play table is the tournament's)",
        sets=(*_BUDGET, "env=predator_prey", "model.dtype=bf16"), grid=("algo=hgat_vb,hgat_ac",), seeds=1,
        seconds=600, episodes=200, epsilons=(0.0,), rank="score", algo_sets=_FIRST),
    "ac_uav": Plan(
        "benchmarks/README.md HGAT-AC 'Equal frames': HGAT-AC and HGAT-VB, UAV recon N = 20, fp32, 320,000 frames "
        "each (ac_runs.sh's first two runs; folders are the sweep's)",
        sets=(*_AC, "training.total_frames=320000"), grid=("algo=hgat_ac,hgat_vb",), seeds=1, episodes=200, algo_sets=_FIRST),
    "ac_pp": Plan(
        "benchmarks/README.md predator-prey: HGAT-AC, both sides learning, fp32, 755,200 frames (ac_runs.sh's "
        "frames755k_ac_pp; folders are the sweep's; the cross-play table is the tournament's)",
        sets=(*_AC, "algo=hgat_ac", "env=predator_prey", "training.total_frames=755200"), seeds=1, episodes=200,
        epsilons=(0.0,), rank="score"),
    "drgn": Plan(
        "benchmarks/README.md 'HGAT-VB in the authors' earlier setting': env=uav_recon_drgn, fp32, 3-step, seeds 0, "
        "1, 640,000 frames or 25 min, 200 episodes at epsilon 0.3, 0 (drgn_runs.sh; folders are the sweep's)",
        sets=("env=uav_recon_drgn", "model.hidden=128", "model.dtype=fp32", "model.frame=absolute", "algo.n_steps=3",
              "env.num_envs=32", "training.frames_per_batch=3200", "training.updates_per_batch=32",
              "training.total_frames=640000", "training.warmup_frames=3200", "algo.eps_decay_frames=200000",
              "training.checkpoint_every=10", "training.eval_episodes=0", "training.logger=none"),
        seeds=2, seconds=1500, episodes=200, algo_sets=_FIRST),
    "drgn_replay_ratio": Plan(
        "benchmarks/results/sweeps/drgn_replay_ratio (issue 20): HGAT-VB in the named setting at the paper's replay "
        "ratio (128 updates per 3,200 frames) against ours (32), fp32, 96,000 frames, 2 seeds",
        sets=(*_DRGN_SCREEN, "training.lr=1e-3", "training.checkpoint_every=5"),
        grid=("training.updates_per_batch=32,128",), episodes=100, algo_sets=_FIRST),
    "drgn_knobs": Plan(
        "issue 20's knob screen: HGAT-VB in the named setting, the base (32 updates per 3,200 frames, lr 1e-3, hard "
        "target copy every 5 updates, 1-step, epsilon to 0.3, batch 128, hidden 128) and one knob changed at a time, "
        "96,000 frames, 2 seeds (runs/sweep_drgn_knobs, resumed over sessions; the points from the dueling head on "
        "were added in session 10)",
        sets=(*_DRGN_SCREEN, "training.checkpoint_every=5"), one_at_a_time=True,
        grid=("training.lr=3e-4,3e-3", "algo.target_update_interval=50,200", "algo.double_dqn=true", "algo.n_steps=3",
              "algo.eps_end=0.05", "training.reward_scale=10", "training.batch_size=32,256", "algo.dueling=true",
              "algo.target_tau=0.01", "training.lr_schedule=cosine"), episodes=100, algo_sets=_FIRST),
    "drgn_hidden": Plan(
        "issue 20's hidden sizes: drgn_knobs's base at model.hidden 64 and 256 (its base is 128), 96,000 frames, 2 seeds",
        sets=(*(o for o in _DRGN_SCREEN if override_key(o) != "model.hidden"), "training.checkpoint_every=5"),
        grid=("model.hidden=64,256",), episodes=100, algo_sets=_FIRST),
    "drgn_onpolicy": Plan(
        "issue 20's on-policy HGAT: MAPPO's and IPPO's losses on the HGAT (model=hgat) in the named setting, the knob "
        "screen's schedule (32 updates of 128 per 3,200 frames, lr 1e-3), 96,000 frames, 2 seeds",
        sets=(*(o for o in _DRGN_SCREEN if override_key(o) != "algo.eps_decay_frames"), "model=hgat",
              "training.checkpoint_every=5"),
        grid=("algo=mappo,ippo",), episodes=100),
    "drgn_recipe": Plan(
        "issue 20's combined recipe: HGAT-VB in the named setting with the knob screen's winners together, the "
        "paper's replay ratio (128 updates per 3,200 frames), lr 3e-3 and a target copy every 200 updates (base), and "
        "that with 3-step returns and that in the egocentric frame, 96,000 frames, 2 seeds (runs/sweep_drgn_recipe)",
        sets=(*_DRGN_SCREEN, "training.checkpoint_every=5", "training.updates_per_batch=128", "training.lr=3e-3",
              "algo.target_update_interval=200"),
        grid=("algo.n_steps=3", "model.frame=egocentric"), one_at_a_time=True, episodes=100),
    "drgn_recipe_long": Plan(
        "issue 20: drgn_recipe's winner (the recipe in the egocentric frame) at 320,000 frames with the default "
        "epsilon schedule (0.9 -> 0.3 over 100,000 frames), 2 seeds, 200 episodes: does it hold past 96,000 frames, "
        "before it becomes HGAT-VB's default",
        sets=(*(o for o in _DRGN_SCREEN if override_key(o) not in ("model.frame", "training.total_frames",
                                                                     "algo.eps_decay_frames")),
              "model.frame=egocentric", "training.total_frames=320000", "training.checkpoint_every=5",
              "training.updates_per_batch=128", "training.lr=3e-3", "algo.target_update_interval=200"),
        episodes=200),
    "pp_frames": Plan(
        "issue 22: HGAT-VB predator-prey 5 v 5, both sides learning, in the absolute and the egocentric frame, fp32, "
        "192,000 frames, one seed; then benchmarks/predator_prey_scaling.py on the two checkpoints",
        sets=("env=predator_prey", "model.hidden=128", "model.dtype=fp32", "env.num_envs=32",
              "training.frames_per_batch=3200", "training.warmup_frames=3200", "algo.eps_decay_frames=96000",
              "training.total_frames=192000", "training.eval_episodes=0", "training.checkpoint_every=5",
              "training.logger=none"),
        grid=("model.frame=absolute,egocentric",), seeds=1, epsilons=(0.0,), rank="score", algo_sets=_FIRST),
    "pp_vs_flee": Plan(
        "issue 22: HGAT-VB predators 5 v 5 at their defaults (the recipe, egocentric) trained against the "
        "flee-nearest prey that predator_prey_scaling.py evaluates them against, fp32, 192,000 frames, 2 seeds; "
        "then benchmarks/predator_prey_scaling.py on the checkpoints",
        sets=_PP_VS_FLEE,
        epsilons=(0.0,), rank="score", episodes=200),
    "pp_vs_flee_lr_decay": Plan(
        "issue 22: pp_vs_flee (5 v 5) with the lever that steadied pp_vs_flee_n100_worlds4's late policies: the "
        "learning rate linear from 3e-3 to 3e-4 over 384,000 frames (2x pp_vs_flee's), a snapshot every 4 minutes "
        "for selection on validation worlds at 100 and 1,000 per side, 2 seeds; then benchmarks/predator_prey_scaling.py",
        sets=(*_PP_VS_FLEE_384K, "training.lr_schedule=linear", "training.lr_end=3e-4", "training.snapshot_minutes=4"),
        epsilons=(0.0,), rank="score", episodes=200),
    "pp_vs_flee_long": Plan(
        "issue 22: pp_vs_flee_lr_decay's control, pp_vs_flee (5 v 5) at its 384,000 frames with the constant learning "
        "rate 3e-3, a snapshot every 4 minutes for the same selection on validation worlds, 2 seeds: does the decay or "
        "the frames lift the predators at scale; then benchmarks/predator_prey_scaling.py",
        sets=(*_PP_VS_FLEE_384K, "training.snapshot_minutes=4"),
        epsilons=(0.0,), rank="score", episodes=200),
    "pp_vs_flee_n20": Plan(
        "issue 22: pp_vs_flee at 20 v 20 in 200 x 200 (the paper's density), where a predator often sees no prey, "
        "so that searching pays: 96,000 frames (1.92M predator-steps, 2x pp_vs_flee's), epsilon to its end over "
        "48,000, 2 seeds; then benchmarks/predator_prey_scaling.py on the checkpoints",
        sets=("env=predator_prey", "env.n_predators=20", "env.n_prey=20", "env.area_size=200.0",
              "training.fixed_groups=prey=flee_nearest_predator", "model.hidden=128", "model.dtype=fp32",
              "env.num_envs=32", "training.frames_per_batch=3200", "training.warmup_frames=3200",
              "algo.eps_decay_frames=48000", "training.total_frames=96000", "training.eval_episodes=0",
              "training.checkpoint_every=5", "training.logger=none"),
        epsilons=(0.0,), rank="score", episodes=200),
    "pp_vs_flee_search": Plan(
        "issue 22: pp_vs_flee (5 v 5, 192,000 frames) with the predators' search shaping c*(0.95*phi' - phi), phi = "
        "-(distance to the nearest live prey)/obs_range, at c = 1 and 3, 2 seeds: a predator that sees no prey is "
        "paid for closing on one; then benchmarks/predator_search.py and predator_prey_scaling.py",
        sets=(*_PP_VS_FLEE, "env.shaping_gamma=0.95"),
        grid=("env.search_shaping=1.0,3.0",), epsilons=(0.0,), rank="score", episodes=200),
    "pp_vs_flee_search_wide": Plan(
        "issue 22: pp_vs_flee_search at c = 1 in a 200 x 200 world (a quarter of the density): a predator is farther "
        "than obs_range from every wall in 49% of the area (16% in 100 x 100), so training sees the open ground where "
        "the last prey escape at scale; 2 seeds; then benchmarks/predator_prey_scaling.py",
        sets=(*_PP_VS_FLEE, "env.shaping_gamma=0.95", "env.search_shaping=1.0", "env.area_size=200.0"),
        epsilons=(0.0,), rank="score", episodes=200),
    "pp_vs_flee_n100": Plan(
        "issue 22: HGAT-VB predators (its defaults: the recipe's lr and target copy, egocentric) trained at 100 v 100 "
        "in 447 x 447 (5 v 5's density) against flee-nearest prey, where a predator mostly sees no prey, as uav_n1000 "
        "trained UAVs at scale: one world, 40 updates of 16 world-steps per 100 frames, epsilon to 0.3 over 15,000 "
        "frames, 2 hours, one seed; then benchmarks/predator_prey_scaling.py",
        sets=("env=predator_prey", "env.n_predators=100", "env.n_prey=100", "env.area_size=447.2",
              "training.fixed_groups=prey=flee_nearest_predator", "model.hidden=128", "model.dtype=fp32",
              "model.frame=egocentric", "env.num_envs=1", "training.batch_size=16", "training.buffer_size=10000",
              "training.frames_per_batch=100", "training.updates_per_batch=40", "training.warmup_frames=100",
              "training.total_frames=100000000", "algo.eps_decay_frames=15000", "training.checkpoint_every=20",
              "training.eval_episodes=0", "training.logger=none"),
        seeds=1, seconds=7200, epsilons=(0.0,), rank="score", episodes=8),
    "pp_vs_flee_n100_worlds4": Plan(
        "issue 22: pp_vs_flee_n100 with the levers against its unstable greedy policy: 4 worlds per batch (400 frames, "
        "40 updates of 16 world-steps, a 20,000-frame buffer), the learning rate linear from 3e-3 to 3e-4 over "
        "150,000 frames, epsilon to 0.3 over 40,000 frames, a snapshot every 5 minutes for selection on validation "
        "worlds, 105 minutes, one seed; then benchmarks/predator_prey_scaling.py",
        sets=("env=predator_prey", "env.n_predators=100", "env.n_prey=100", "env.area_size=447.2",
              "training.fixed_groups=prey=flee_nearest_predator", "model.hidden=128", "model.dtype=fp32",
              "model.frame=egocentric", "env.num_envs=4", "training.batch_size=16", "training.buffer_size=20000",
              "training.frames_per_batch=400", "training.updates_per_batch=40", "training.warmup_frames=400",
              "training.total_frames=150000", "training.lr_schedule=linear", "training.lr_end=3e-4",
              "algo.eps_decay_frames=40000", "training.checkpoint_every=5", "training.snapshot_minutes=5",
              "training.eval_episodes=0", "training.logger=none"),
        seeds=1, seconds=6300, epsilons=(0.0,), rank="score", episodes=8),
    "uav_frames": Plan(
        "issue 22: HGAT-VB UAV recon N = 20 in the absolute and the egocentric frame, hidden 64, fp32, 160,000 "
        "frames, 2 seeds (benchmarks/results/egocentric/ holds one seed each, from the train CLI)",
        sets=("env.num_envs=32", "model.hidden=64", "model.dtype=fp32", "training.frames_per_batch=3200",
              "training.updates_per_batch=32", "training.total_frames=160000", "algo.eps_decay_frames=100000",
              "training.eval_episodes=0", "training.checkpoint_every=5", "training.logger=none"),
        grid=("model.frame=absolute,egocentric",), episodes=200, algo_sets=_FIRST),
    "uav_recipe_long": Plan(
        "issue 22: HGAT-VB at its defaults (the recipe, egocentric) on UAV recon's uniform PoIs, N = 20, hidden 128, "
        "fp32, 160,000 frames (uav_recipe's 64,000 x 2.5), epsilon 0.9 -> 0.3 over 80,000, 2 seeds, 200 episodes: "
        "does a longer run pass the greedy heuristic; then benchmarks/frame_transfer.py up to N = 10,000",
        sets=("env=uav_recon", "env.n_uavs=20", "model.hidden=128", "model.dtype=fp32", "env.num_envs=32",
              "training.frames_per_batch=3200", "training.warmup_frames=3200", "algo.eps_decay_frames=80000",
              "training.total_frames=160000", "training.eval_episodes=0", "training.logger=none",
              "training.checkpoint_every=5"),
        episodes=200),
    "uav_seconds": Plan(
        "issue 24: HGAT-VB, HGAT-AC, DQN, DGN, MAPPO and IPPO on UAV recon N = 20 at equal training seconds (20 "
        "minutes each), each at its own defaults (HGAT-VB at its recipe, the HGAT networks egocentric), hidden 128, "
        "fp32, 3 seeds (--seeds 1 first: every method at seed 0), 200 episodes",
        sets=("env=uav_recon", "env.n_uavs=20", "model.hidden=128", "model.dtype=fp32", "env.num_envs=32",
              "training.frames_per_batch=3200", "training.warmup_frames=3200", "training.total_frames=100000000",
              "training.checkpoint_every=5", "training.eval_episodes=0", "training.logger=none"),
        grid=("algo=hgat_vb,hgat_ac,dqn,dgn,mappo,ippo",), seeds=3, seconds=1200, episodes=200),
    "uav_n1000": Plan(
        "issue 22: HGAT-VB egocentric trained at N = 1,000 (6,000 PoIs in 1,414 x 1,414, the paper's density; the "
        "sparse path), its recipe's lr and target copy, 40 updates of 3 worlds per 100 frames, epsilon to 0.3 over "
        "15,000 frames, 2 hours, one seed; then benchmarks/frame_transfer.py at 1,000 and 10,000",
        sets=("env.n_uavs=1000", "env.n_pois=6000", "env.area_size=1414.2", "env.num_envs=1", "model.hidden=128",
              "model.dtype=fp32", "model.frame=egocentric", "training.batch_size=3", "training.buffer_size=4000",
              "training.frames_per_batch=100", "training.updates_per_batch=40", "training.warmup_frames=100",
              "training.total_frames=100000000", "algo.eps_decay_frames=15000", "training.checkpoint_every=20",
              "training.eval_episodes=0", "training.logger=none"),
        seeds=1, seconds=7200, episodes=8),
}
