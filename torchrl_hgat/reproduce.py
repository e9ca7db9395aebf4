"""``torchrl-hgat reproduce``: every method of the paper's comparison at equal frames and seeds, one report.

    torchrl-hgat reproduce --frames F --seeds S --out DIR [--seconds T] [--only METHOD ...] [--episodes E]
                           [--workers 2] [--set key=value ...] [--bound TABLE.md] [--backend ray --ray-address A]

A plan on :mod:`torchrl_hgat.experiments`: the runs (below, :func:`plan`) are experiments ``Run``s in
``DIR/runs/NAME``, trained by its launcher (``--workers`` subprocesses at a time, one thread each; ``--workers 0``
runs everything in this process, one after the other; ``--backend ray``: one Ray actor per run on the nodes of a
cluster, docs/ray.md; a finished run is skipped, an interrupted or shorter one
resumes from its checkpoint), evaluated by its grid under the paper's protocol (epsilon = 0.3, and epsilon = 0
beside it; ``DIR/evals/NAME_atN_epsE.json``, the evaluated N in the name), then the predator–prey cross-play
(``DIR/tournament.json``), and ``DIR/REPORT.md`` with PNGs and ``DIR/report.json``; the report opens with the
paper's claims (HGAT-VB above every baseline at N = 20, the ablation's order, the cross-play, Table A1 in the named
setting), each marked met, missed or not run from its own tables. Everything finished is reused, so a report can
be built over several sittings and a second call with the same arguments trains and evaluates nothing. A run
continued in a later sitting keeps its checkpoint's epsilon schedule (``KEEP``); any other setting that differs
from the folder's run is refused up front (give another ``--out``). A run trained now loses its evaluations (and a
predator–prey run the cross-play), which are redone. A run, evaluation or cross-play that fails is listed at the
end of the report, the others go on, and the command exits 1. ``--bound TABLE.md`` includes a placement-bound table
in the report (e.g. ``benchmarks/results/uav_placement_bound/uav_placement_bound_grid.md`` of a checkout, which
``benchmarks/uav_placement_bound.py --grid`` writes); without it the report has none.

``--seconds T`` gives every run a budget of ``T`` training seconds as well (``training.time_limit_minutes = T/60``:
collection and updates count, evaluation and checkpoint writing do not): a run stops at ``F`` frames or ``T``
seconds, whichever comes first, and one that spent its seconds counts as finished (a larger ``--seconds`` later
continues it); the report's title gives the budget in seconds and ``report.json`` holds ``"seconds"``.

The runs (``uav`` = UAV recon, Table 1 rules; seeds ``0..S-1`` at N = 20, seed 0 elsewhere):

- Figure 5: HGAT-VB and HGAT-AC trained at N = 20 and evaluated at N = 10, 20, 30, 40; the baselines
  (DGN, DQN, HAMA, MADDPG) trained and evaluated at each N;
- Figure 6: HGAT-VB trained at N = 10, 30, 40 beside the N = 20 policy transferred there;
- Table A1: HGAT-VB without H (``model.obs_hgat=false``), without G (``model.gru=false``), without C
  (``model.comm=false``) at N = 20; and HGAT-VB in the authors' earlier setting (``env=uav_recon_drgn``);
- Table 3: every method on predator–prey, both sides learning, then every predator against every prey.

Every run trains its method at the method's own defaults (its learning rate, updates per batch, target copy and
input frame: HGAT-VB at its recipe, the HGAT networks egocentric) within one budget (:func:`recipe`): hidden 128, 32
worlds, 3,200 frames per batch, epsilon 0.9 -> 0.3 over ``min(200K, F/2)`` frames, ``--dtype`` (fp32 by default, so
figures do not depend on the CPU); ``--set`` overrides any of it for every run (e.g. ``--set model.hidden=64``; an
``env.*`` item applies to the runs whose env has that field) but what the launcher sets (the seed, the folder, one
thread).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from . import experiments
from .bookkeeping import versions
from .experiments import Case, Run, evaluate_cases
from .experiments.launch import CLI, read_json, run_python
from .experiments.plan import RESERVED, override_key, time_limit
from .tournament import tournament
from .tournament import write as write_tournament

METHODS = ("hgat_vb", "hgat_ac", "dgn", "dqn", "hama", "maddpg")
LABELS = {"hgat_vb": "HGAT-VB", "hgat_ac": "HGAT-AC", "dgn": "DGN", "dqn": "DQN", "hama": "HAMA", "maddpg": "MADDPG",
          "hgat_vb_no_h": "without H", "hgat_vb_no_g": "without G", "hgat_vb_no_c": "without C"}
TRANSFERRED = ("hgat_vb", "hgat_ac")  # trained at N = 20 and transferred (the paper's Figure 5)
ABLATIONS = {"hgat_vb_no_h": ["model.obs_hgat=false"], "hgat_vb_no_g": ["model.gru=false"],
             "hgat_vb_no_c": ["model.comm=false"]}
SIZES = (10, 20, 30, 40)
EPSILONS = (0.3, 0.0)
METRICS = ("coverage", "fairness", "energy")
#: the paper's figures (Table A1 at N = 20; Table 3: predator row, prey column)
PAPER_A1 = {"hgat_vb": (0.466, 0.784, 0.665), "hgat_vb_no_h": (0.103, 0.696, 0.710),
            "hgat_vb_no_g": (0.349, 0.726, 0.730), "hgat_vb_no_c": (0.412, 0.749, 0.668)}
PAPER_T3 = {("hgat_vb", "hgat_vb"): 0.331, ("hgat_vb", "dgn"): 0.535, ("hgat_vb", "dqn"): 0.591,
            ("dgn", "hgat_vb"): 0.051, ("dgn", "dgn"): 0.271, ("dgn", "dqn"): 0.386,
            ("dqn", "hgat_vb"): 0.014, ("dqn", "dgn"): 0.173, ("dqn", "dqn"): 0.120,
            ("hgat_vb", "hama"): 0.787, ("hgat_vb", "maddpg"): 0.472, ("hama", "hgat_vb"): 0.051,
            ("hama", "hama"): 0.351, ("hama", "maddpg"): 0.403, ("maddpg", "hgat_vb"): 0.038,
            ("maddpg", "hama"): 0.239, ("maddpg", "maddpg"): 0.051}


@dataclass(frozen=True)
class MethodRun(Run):
    """A run of the report: an experiments :class:`~torchrl_hgat.experiments.plan.Run` with what its tables group
    it by, the method (``METHODS``, ``ABLATIONS``), the env and its N (0 on predator–prey)."""

    method: str
    env: str
    n: int

    @property
    def algo(self) -> str:
        return algo_of(self.method)


def algo_of(method: str) -> str:
    """The ``algo=`` of ``method`` (an ablation is HGAT-VB's)."""
    return "hgat_vb" if method in ABLATIONS else method


#: fields a run trained in an earlier sitting keeps from it: its epsilon schedule (``min(200K, F/2)`` of its first)
KEEP = ("algo.eps_decay_frames",)
EVAL_SEED = 1000  # the evaluate CLI's default


def eps_decay(frames: int) -> int:
    """The recipe's epsilon schedule at ``frames`` per run: ``min(200K, F/2)`` frames, at least one batch."""
    return max(3200, min(200_000, frames // 2))


def recipe(method: str, env: str, n: int, seed: int, frames: int, dtype: str = "fp32", extra=(),
           seconds: float | None = None) -> list[str]:
    """The ``torchrl-hgat train`` overrides of a run but its ``training.out_dir`` (the recipe, a
    ``training.time_limit_minutes`` of ``seconds``, then ``extra``; an ``env.*`` item of ``extra`` applies to the
    runs whose env has that field); a bad ``seconds`` raises :class:`~torchrl_hgat.config.ConfigError`."""
    from .config.env import ENVS

    if env in ENVS:
        fields = ENVS[env].__dataclass_fields__
        extra = [o for o in extra if not o.startswith("env.") or o.split("=", 1)[0][4:] in fields]
    limit = time_limit(seconds, extra)
    return [f"env={env}", *([f"env.n_uavs={n}"] if env != "predator_prey" else []), f"algo={algo_of(method)}",
            *ABLATIONS.get(method, []), "model.hidden=128", f"model.dtype={dtype}", "env.num_envs=32",
            "training.frames_per_batch=3200", "training.warmup_frames=3200",
            f"algo.eps_decay_frames={eps_decay(frames)}", f"training.total_frames={frames}", *limit,
            f"training.seed={seed}", "training.threads=1", "training.progress=false", "training.eval_episodes=0",
            "training.checkpoint_every=10", "training.logger=none", *extra]


def method_run(method: str, env: str, n: int, seed: int, frames: int, dtype: str = "fp32", extra=(),
               seconds: float | None = None) -> MethodRun:
    """The run of ``method`` on ``env`` at ``n`` and ``seed`` (``uav_n20_hgat_vb_s0``, ``pp_dgn_s0``,
    ``drgn_n20_hgat_vb_s1``), its overrides the :func:`recipe`'s but what the launcher sets."""
    point = {"uav_recon": f"uav_n{n}", "predator_prey": "pp", "uav_recon_drgn": f"drgn_n{n}"}[env] + f"_{method}"
    overrides = tuple(o for o in recipe(method, env, n, seed, frames, dtype, extra, seconds)
                      if override_key(o) not in RESERVED)
    return MethodRun(f"{point}_s{seed}", point, overrides, seed, method, env, n)


def plan(seeds: int, frames: int, only=None, dtype: str = "fp32", extra=(), seconds: float | None = None
         ) -> list[MethodRun]:
    """Every run of the report (see the module docstring), restricted to the methods in ``only``."""
    wanted = set(only or [*METHODS, *ABLATIONS])
    settings = []  # (method, env, N, seed)
    for method in [*METHODS, *ABLATIONS]:
        if method not in wanted:
            continue
        settings += [(method, "uav_recon", 20, s) for s in range(seeds)]
        if method in ABLATIONS:
            continue
        sizes = (10, 30, 40) if method not in TRANSFERRED or method == "hgat_vb" else ()
        settings += [(method, "uav_recon", n, 0) for n in sizes]
        settings.append((method, "predator_prey", 0, 0))
    if "hgat_vb" in wanted:
        settings += [("hgat_vb", "uav_recon_drgn", 20, s) for s in range(seeds)]
    return [method_run(*setting, frames, dtype, extra, seconds) for setting in settings]


def eval_sizes(run: MethodRun) -> tuple[int, ...]:
    """The N at which the report evaluates ``run``: N = 10, 20, 30, 40 for HGAT-VB and HGAT-AC trained at 20 on UAV
    recon, its own N elsewhere, none on predator–prey (the cross-play plays those)."""
    if run.env == "predator_prey":
        return ()
    return SIZES if run.method in TRANSFERRED and run.n == 20 and run.env == "uav_recon" else (run.n,)


def eval_path(run: MethodRun, out: Path, n: int, epsilon: float) -> Path:
    return Path(out) / "evals" / f"{run.name}_at{n}_eps{epsilon:g}.json"


def eval_cases(run: MethodRun, out: Path) -> list[Case]:
    """Every evaluation of ``run`` the report needs: at each of :func:`eval_sizes` and ``EPSILONS``."""
    return [Case(run.folder(out) / "checkpoint.pt", eps, eval_path(run, out, n, eps), (f"env.n_uavs={n}",))
            for n in eval_sizes(run) for eps in EPSILONS]


def train_runs(runs: list[MethodRun], out: Path, workers: int, backend: str = "local",
               ray_address: str | None = None) -> dict[str, str]:
    """Train the unfinished runs, ``workers`` at a time or as Ray actors (``backend``, ``ray_address``:
    :func:`torchrl_hgat.experiments.train_runs`, keeping ``KEEP``); a run trained now loses its evaluations, and a
    predator–prey run the cross-play. Returns ``{name: failure}``."""
    from .config import parse_overrides

    def stale(run: MethodRun) -> list[Path]:
        cross_play = [out / "tournament.json"] if run.env == "predator_prey" else []
        return [c.path for c in eval_cases(run, out)] + cross_play

    configs = {run.point: parse_overrides(list(run.overrides)) for run in runs}
    return experiments.train_runs(runs, configs, out, workers, stale=stale, keep=KEEP, backend=backend,
                                  ray_address=ray_address)


def run_evaluations(runs: list[MethodRun], episodes: int, out: Path, workers: int) -> dict[str, str]:
    """Every case of :func:`eval_cases` without its JSON (seed 1000, as ``torchrl-hgat evaluate``); returns
    ``{case: failure}``."""
    cases = [case for run in runs for case in eval_cases(run, out)]
    return evaluate_cases(cases, episodes, EVAL_SEED, workers, what="run/N/epsilon")


def run_tournament(runs: list[MethodRun], episodes: int, out: Path, workers: int) -> tuple[dict | None, str | None]:
    """The cross-play of the predator–prey runs, each policy as predators against each as prey
    (``out/tournament.json``, reused): ``torchrl-hgat tournament`` in a subprocess, in this process with
    ``workers=0``. Returns the result (None without such runs, or where it failed) and the failure or None."""
    sides = [f"{r.method}={r.folder(out) / 'checkpoint.pt'}" for r in runs if r.env == "predator_prey"]
    if not sides:
        return None, None
    path = out / "tournament.json"
    if not path.exists():
        print(f"cross-play of {len(sides)} predator and prey policies ({episodes} episodes per pair)", flush=True)
        argv = ["tournament", "--predators", *sides, "--prey", *sides, "--episodes", str(episodes), "--out", str(path)]
        if workers:
            failure = run_python([*CLI, *argv], out / "tournament.log")
        else:
            try:
                result = tournament(sides, sides, episodes)
                result["command"], result["versions"] = "torchrl-hgat " + " ".join(argv), versions()
                write_tournament(result, path)
                failure = None
            except Exception as err:  # noqa: BLE001 - reported with the failed runs, the report goes on
                failure = f"{type(err).__name__}: {err}"
        if failure:
            return None, failure
    return json.loads(path.read_text()), None


def aggregate(runs: list[MethodRun], out: Path) -> dict:
    """``{(method, trained env, trained N, evaluated N, eps): {metric: {"mean", "std", "seeds", "episodes_std"}}}``
    with key strings ``"method|env|trainedN|evalN|eps"``; mean and std over seeds of each run's mean."""
    groups: dict[str, list[dict]] = {}
    for run in runs:
        for n in eval_sizes(run):
            for eps in EPSILONS:
                data = read_json(eval_path(run, out, n, eps))
                if data is not None:
                    groups.setdefault(f"{run.method}|{run.env}|{run.n}|{n}|{eps:g}", []).append(data["metrics"])
    table = {}
    for key, results in groups.items():
        table[key] = {}
        for m in METRICS:
            means = [r[m]["mean"] for r in results]
            mu = sum(means) / len(means)
            sd = (sum((x - mu) ** 2 for x in means) / len(means)) ** 0.5 if len(means) > 1 else results[0][m]["std"]
            table[key][m] = {"mean": mu, "std": sd, "seeds": len(means), "episodes": results[0][m]["n"]}
    return table


def replay_bytes(n_uavs: int = 20) -> dict:
    """Bytes per stored transition at ``n_uavs`` UAVs: HGAT's layout (entity states, boolean masks, GRU states)
    against the padded vector of the baselines (DQN's buffer entries)."""
    import torch

    from .algorithms import get_algorithm
    from .config import parse_overrides

    out = {}
    for algo in ("hgat_vb", "dqn"):
        cfg = parse_overrides([f"algo={algo}", f"env.n_uavs={n_uavs}", "model.hidden=128", "model.dtype=fp32",
                               "model.frame=absolute"])
        a = get_algorithm(cfg)
        nets = a.build_networks(cfg.env.make(num_envs=1))
        env = a.make_env(nets, num_envs=2, seed=0)
        with torch.no_grad():
            data = env.rollout(2, a.collection_policy(nets, 0.3), break_when_any_done=False)
        data = data.exclude(*[("uav", k) for k in a.scratch_keys], ("uav", "episode_reward"),
                            ("next", "uav", "episode_reward"), "metrics", ("next", "metrics"), "collector")
        if algo == "dqn":  # the baseline stores its padded vectors; the entity states ride along here but are not needed
            data = data.exclude(("uav", "state"), ("poi", "state"), ("next", "uav", "state"), ("next", "poi", "state"),
                                ("uav", "obs_mask"), ("next", "uav", "obs_mask"))
        out[algo] = sum(v.element_size() * v[0, 0].numel() for v in data.values(True, True))
    return {"n_uavs": n_uavs, "hgat_bytes": out["hgat_vb"], "padded_bytes": out["dqn"],
            "padded_over_hgat": out["dqn"] / out["hgat_vb"]}


def mean_std_cell(entry: dict | None, metric: str) -> str:
    """``"mean ± std"`` of ``metric`` in an :func:`aggregate` entry, for a markdown table; ``"–"`` without one."""
    if entry is None:
        return "–"
    e = entry[metric]
    return f"{e['mean']:.3f} ± {e['std']:.3f}"


def _curve_figure(table: dict, methods: list[str], path: Path, title: str, trained_at: bool = False) -> Path:
    """Coverage, fairness, energy against N (eps 0.3) for ``methods``; ``trained_at`` draws HGAT-VB trained
    at each N beside the N = 20 policy transferred."""
    from matplotlib.figure import Figure

    from .plots import save_figure

    fig = Figure(figsize=(13, 3.6))
    axes = fig.subplots(1, 3)
    lines = {}
    for method in methods:
        if method in TRANSFERRED:
            lines[f"{LABELS[method]} (trained at 20)"] = [(n, table.get(f"{method}|uav_recon|20|{n}|0.3")) for n in SIZES]
        if method not in TRANSFERRED or trained_at:
            label = LABELS[method] + (" (trained at N)" if trained_at else "")
            lines[label] = [(n, table.get(f"{method}|uav_recon|{n}|{n}|0.3")) for n in SIZES]
    for ax, metric in zip(axes, METRICS):
        for label, pts in lines.items():
            pts = [(n, e[metric]) for n, e in pts if e is not None]
            if pts:
                ax.errorbar([n for n, _ in pts], [e["mean"] for _, e in pts], yerr=[e["std"] for _, e in pts],
                            marker="o", capsize=3, label=label)
        ax.set_title(metric)
        ax.set_xlabel("number of UAVs N")
        ax.set_xticks(SIZES)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


BASELINES = ("dgn", "dqn", "hama", "maddpg")


def claims(table: dict, tournament: dict | None) -> list[str]:
    """The paper's claims held against ``table`` (see :func:`aggregate`) and the cross-play, one markdown bullet
    each, ending in **met**, **missed** or **not run**. "Above by more than the seeds' spread" means HGAT-VB's
    mean minus its std exceeds the other's mean plus its std."""
    def at20(method: str, env: str = "uav_recon") -> dict | None:
        return table.get(f"{method}|{env}|20|20|0.3")

    def verdict(ok: bool) -> str:
        return "**met**" if ok else "**missed**"

    lines = []
    vb = at20("hgat_vb")
    baselines = [b for b in BASELINES if at20(b) is not None]
    if vb is None or not baselines:
        lines.append("- HGAT-VB above every baseline at N = 20: **not run**.")
    else:
        for metric in ("coverage", "fairness"):
            low = vb[metric]["mean"] - vb[metric]["std"]
            parts, ok = [], True
            for b in baselines:
                e = at20(b)[metric]
                clear = low > e["mean"] + e["std"]
                ok &= clear
                parts.append(f"{LABELS[b]} {e['mean']:.3f} ± {e['std']:.3f}{'' if clear else ' (not clear)'}")
            lines.append(f"- HGAT-VB's {metric} at N = 20 ({vb[metric]['mean']:.3f} ± {vb[metric]['std']:.3f}) above "
                         f"every baseline's by more than the seeds' spread: " + ", ".join(parts) + f": {verdict(ok)}.")
    order = ["hgat_vb", "hgat_vb_no_c", "hgat_vb_no_g", "hgat_vb_no_h"]
    if all(at20(m) is not None for m in order):
        cov = [at20(m)["coverage"] for m in order]
        ok = all(a["mean"] > b["mean"] for a, b in zip(cov, cov[1:]))
        clear = all(a["mean"] - a["std"] > b["mean"] + b["std"] for a, b in zip(cov, cov[1:]))
        lines.append("- The ablation keeps the paper's order on coverage (full > without C > without G > without H): "
                     + f"{LABELS[order[0]]} {cov[0]['mean']:.3f} ± {cov[0]['std']:.3f}"
                     + "".join(f" {'>' if a['mean'] > b['mean'] else '≤'} {LABELS[m]} {b['mean']:.3f} ± {b['std']:.3f}"
                               for m, a, b in zip(order[1:], cov, cov[1:]))
                     + f": {verdict(ok)}" + (" (every step by more than the seeds' spread)." if clear else
                                             (" (not every step by more than the seeds' spread)." if ok else ".")))
    else:
        lines.append("- The ablation's order on coverage: **not run**.")
    scores = (tournament or {}).get("scores", {})
    if "hgat_vb" in scores and len(scores) > 1:
        prey = list(scores["hgat_vb"])
        misses = [f"{LABELS[q]} prey ({LABELS[best]} predators {scores[best][q]['mean']:.3f} > "
                  f"{scores['hgat_vb'][q]['mean']:.3f})" for q in prey
                  for best in [max(scores, key=lambda p: scores[p][q]["mean"])]
                  if scores[best][q]["mean"] > scores["hgat_vb"][q]["mean"]]
        lines.append("- HGAT-VB predators score at least as high as any other method's predators against each prey: "
                     + (f"behind on {len(misses)} of {len(prey)}: " + "; ".join(misses) if misses else "on every prey")
                     + f": {verdict(not misses)}.")
        misses = [f"{LABELS[p]} predators (against {LABELS[low]} prey {row[low]['mean']:.3f} < "
                  f"{row['hgat_vb']['mean']:.3f})" for p, row in scores.items()
                  for low in [min(row, key=lambda q: row[q]["mean"])] if row[low]["mean"] < row["hgat_vb"]["mean"]]
        lines.append("- HGAT-VB prey hold each predator lowest: "
                     + (f"not against {len(misses)} of {len(scores)}: " + "; ".join(misses) if misses
                        else "against every predator") + f": {verdict(not misses)}.")
    else:
        lines.append("- The cross-play claims: **not run**.")
    drgn = at20("hgat_vb", "uav_recon_drgn")
    if drgn is None:
        lines.append("- HGAT-VB in the named setting reaches Table A1: **not run**.")
    else:
        c, f, e = (drgn[m]["mean"] for m in METRICS)
        pc, pf, pe = PAPER_A1["hgat_vb"]
        lines.append(f"- HGAT-VB in the named setting (`env=uav_recon_drgn`) reaches Table A1 (C ≥ {pc}, F ≥ {pf}, "
                     f"E ≤ {pe}): C {c:.3f}, F {f:.3f}, E {e:.3f}: {verdict(c >= pc and f >= pf and e <= pe)}.")
    return lines


def write_report(runs: list[MethodRun], table: dict, tournament: dict | None, replay: dict, args: ReproduceOptions,
                 out: Path, bound_md: str | None, failed: dict[str, str]) -> Path:
    """``out/REPORT.md`` with ``fig5.png``, ``fig6.png``, ``tournament.png`` and ``report.json`` (``failed``: the
    runs, evaluations and cross-play that failed, with why)."""

    present = [m for m in METHODS if any(r.method == m for r in runs)]
    frames = {r.name: (read_json(r.folder(out) / "summary.json") or {}).get("counters", {}) for r in runs}
    seconds = sum(c.get("train_seconds", 0.0) for c in frames.values())
    budget = (f"{args.frames:,} frames per run" if args.seconds is None else
              f"{args.seconds:g} training seconds per run (at most {args.frames:,} frames)")
    pace = "one Ray actor each" if args.backend == "ray" else f"{args.workers} at a time"
    lines = [f"# Reproduction report: {budget}, seeds 0..{args.seeds - 1} at N = 20 (seed 0 "
             f"elsewhere), {args.episodes} evaluation episodes", "",
             f"Command: `{args.command}`. {len(runs)} runs, {seconds / 3600:.2f} h of training in all "
             f"({pace}, one thread each); versions: {json.dumps(versions())}. Every entry is the mean ± "
             "std over seeds of the runs' mean over the evaluation episodes (with one seed: ± the std over "
             "episodes). Protocol: epsilon = 0.3 at test (the paper's); epsilon = 0 beside it. Each run's own "
             "command is in `runs/NAME/summary.json`.", ""]
    verdicts = claims(table, tournament)
    lines += ["## The paper's claims at this budget", "", *verdicts, ""]
    lines += ["## Figure 5: every method against N (UAV recon, eps = 0.3)", "",
              "HGAT-VB and HGAT-AC trained at N = 20 and transferred; the baselines trained at each N.", "",
              "![fig5](fig5.png)", "", "| method | N | coverage | fairness | energy | coverage (eps = 0) |",
              "|---|---|---|---|---|---|"]
    for m in present:
        for n in SIZES:
            trained = 20 if m in TRANSFERRED else n
            e = table.get(f"{m}|uav_recon|{trained}|{n}|0.3")
            if e is not None:
                e0 = table.get(f"{m}|uav_recon|{trained}|{n}|0")
                lines.append(f"| {LABELS[m]}{' (from 20)' if trained != n else ''} | {n} | "
                             + " | ".join(mean_std_cell(e, k) for k in METRICS)
                             + f" | {mean_std_cell(e0, 'coverage')} |")
    _curve_figure(table, present, out / "fig5.png", "UAV recon, eps = 0.3: every method against N")
    lines += ["", "## Figure 6: HGAT-VB transferred from N = 20 against trained at N", "", "![fig6](fig6.png)", "",
              "| N | transferred from 20: coverage | trained at N: coverage |", "|---|---|---|"]
    for n in SIZES:
        lines.append(f"| {n} | {mean_std_cell(table.get(f'hgat_vb|uav_recon|20|{n}|0.3'), 'coverage')} | "
                     f"{mean_std_cell(table.get(f'hgat_vb|uav_recon|{n}|{n}|0.3'), 'coverage')} |")
    _curve_figure(table, ["hgat_vb"], out / "fig6.png", "HGAT-VB: transferred from N = 20 and trained at N",
                  trained_at=True)
    lines += ["", "## Table A1: ablation at N = 20 (eps = 0.3), next to the paper", "",
              "| model | coverage | fairness | energy | paper (C / F / E) |", "|---|---|---|---|---|"]
    for m in ("hgat_vb", *ABLATIONS):
        e = table.get(f"{m}|uav_recon|20|20|0.3")
        if e is not None:
            lines.append(f"| {LABELS[m]} | " + " | ".join(mean_std_cell(e, k) for k in METRICS)
                         + " | " + " / ".join(f"{v:.3f}" for v in PAPER_A1[m]) + " |")
    e = table.get("hgat_vb|uav_recon_drgn|20|20|0.3")
    if e is not None:
        lines.append("| HGAT-VB, `env=uav_recon_drgn` | " + " | ".join(mean_std_cell(e, k) for k in METRICS)
                     + " | " + " / ".join(f"{v:.3f}" for v in PAPER_A1["hgat_vb"]) + " |")
    if tournament is not None:
        from .plots import score_heatmap

        score_heatmap(tournament, out / "tournament.png")
        scores = tournament["scores"]
        prey = list(next(iter(scores.values())))
        lines += ["", "## Table 3: predator–prey cross-play (score S, predators in rows), the paper's figure in "
                  "brackets", "", "![tournament](tournament.png)", "",
                  "| predator \\ prey | " + " | ".join(LABELS[q] for q in prey) + " |", "|---" * (len(prey) + 1) + "|"]
        for p, row in scores.items():
            cells = [f"{row[q]['mean']:.3f} ± {row[q]['std']:.3f}" + (f" ({PAPER_T3[(p, q)]:.3f})" if (p, q) in PAPER_T3
                                                                       else "") for q in prey]
            lines.append(f"| {LABELS[p]} | " + " | ".join(cells) + " |")
    if bound_md:
        lines += ["", "## What the rules allow: an omniscient hold-the-best-placement controller (N = 20)", "",
                  "From `benchmarks/uav_placement_bound.py --grid`:", "", bound_md.strip()]
    lines += ["", "## Replay memory per transition (N = 20, n = 120)", "",
              f"HGAT's layout (entity states, boolean masks, GRU states): {replay['hgat_bytes']:,} bytes; the "
              f"baselines' padded vectors: {replay['padded_bytes']:,} bytes ({replay['padded_over_hgat']:.1f}x).", ""]
    lines += ["## Runs", "", "| run | method | env | N | seed | frames | wall-clock (s) |", "|---|---|---|---|---|---|---|"]
    for r in runs:
        c = frames[r.name]
        lines.append(f"| {r.name} | {LABELS[r.method]} | {r.env} | {r.n or '5v5'} | {r.seed} | {c.get('frames', '–')} | "
                     f"{c.get('train_seconds', 0.0):.0f} |")
    line = " ".join([*recipe("ALGO", "ENV", 0, 0, args.frames, args.dtype, args.sets, args.seconds),
                     f"training.out_dir={out / 'runs' / 'RUN'}"])
    first = read_json(runs[0].folder(out) / "summary.json") if runs else None
    if first is not None:  # runs continued over sittings keep the epsilon schedule of their first sitting (KEEP)
        line = line.replace(f"algo.eps_decay_frames={eps_decay(args.frames)}",
                            f"algo.eps_decay_frames={first['config']['algo']['eps_decay_frames']}")
    lines += ["", "Recipe of every run (`torchrl-hgat train` overrides, `RUN`, `ALGO`, `N` and `SEED` filled in; "
              "a run continued over several sittings keeps the epsilon schedule of its first): `"
              + line.replace("env=ENV env.n_uavs=0", "env=ENV env.n_uavs=N").replace("training.seed=0",
                                                                                       "training.seed=SEED")
              + "`", ""]
    if failed:
        lines += ["## Failed", ""] + [f"- {name}: {why}" for name, why in failed.items()] + [""]
    path = out / "REPORT.md"
    path.write_text("\n".join(lines) + "\n")
    (out / "report.json").write_text(json.dumps({"command": args.command, "frames": args.frames,
                                                 "seconds": args.seconds, "seeds": args.seeds,
                                                 "episodes": args.episodes, "claims": verdicts, "table": table,
                                                 "tournament": tournament, "replay_bytes": replay, "runs": frames,
                                                 "failed": failed, "versions": versions()}, indent=2))
    return path


@dataclass(frozen=True)
class ReproduceOptions:
    """What ``torchrl-hgat reproduce`` is asked for (each field is the option of its name, ``sets`` is ``--set``).

    frames: frames per run (the cap where ``seconds`` is given too).
    out: folder of the runs, evaluations and the report (reused).
    seeds: seeds ``0..seeds-1`` of the N = 20 runs (seed 0 elsewhere).
    seconds: every run's budget in training seconds, or None.
    only: the methods (``METHODS``, ``ABLATIONS``) to include; None: all.
    episodes: evaluation episodes per case and per cross-play pair.
    workers: runs and evaluations at once (subprocesses); 0: in this process; with ``backend="ray"`` the
        evaluations only.
    backend: where the runs train: ``"local"`` (``workers`` subprocesses) or ``"ray"`` (one Ray actor each).
    ray_address: the Ray cluster of ``backend="ray"`` (``HEAD:6379``); None: a new local instance.
    dtype: ``model.dtype`` of every run.
    sets: overrides of every run.
    bound: a markdown table of the placement bound to include in the report (what
        ``benchmarks/uav_placement_bound.py --grid`` writes), or None.
    command: the command line, for the report.
    """

    frames: int
    out: Path
    seeds: int = 3
    seconds: float | None = None
    only: tuple[str, ...] | None = None
    episodes: int = 200
    workers: int = 2
    backend: str = "local"
    ray_address: str | None = None
    dtype: str = "fp32"
    sets: tuple[str, ...] = ()
    bound: Path | None = None
    command: str = ""


def reproduce(options: ReproduceOptions) -> tuple[Path, dict[str, str]]:
    """Train, evaluate and report; returns the report's path and ``{run, evaluation or "tournament": failure}``."""
    out = Path(options.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = plan(options.seeds, options.frames, options.only, options.dtype, options.sets, options.seconds)
    failed = train_runs(runs, out, options.workers, options.backend, options.ray_address)
    done = [run for run in runs if run.name not in failed]
    failed.update(run_evaluations(done, options.episodes, out, options.workers))
    tournament, failure = run_tournament(done, options.episodes, out, options.workers)
    if failure:
        failed["tournament"] = failure
    bound_md = Path(options.bound).read_text() if options.bound is not None else None
    path = write_report(runs, aggregate(runs, out), tournament, replay_bytes(), options, out, bound_md, failed)
    return path, failed
