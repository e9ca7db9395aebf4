"""Reference policies on the BenchMARL benchmark's evaluation worlds: random and constant actions, and the runs that
evaluate to a constant action.

    python -m benchmarks.benchmarl_references [--tasks discovery navigation uav_recon] [--episodes 64]
        [--results KEEP] [--out DIR] [--set SECTION.FIELD=VALUE ...]

A constant-action policy gives every agent the same action at every step, whatever it observes; the random policy
(``heuristics.RandomPolicy``) draws every agent's action uniformly at every step (its own generator, seeded
``EVAL_SEED``). Each of them, the
5 actions (+x, -x, +y, -y, none: ``ACTION_DIRECTIONS``) and random, is evaluated exactly as
``benchmarks.benchmarl_baselines`` evaluates a trained run: the same ``--episodes`` worlds (one episode each, seeded
``EVAL_SEED``) of a fresh BenchMARL Experiment of the task at N and at 2N, ``--set``'s ``task.*`` overrides
applied. Then every finished run in
``--results`` (the benchmark's ``KEEP/NAME.json``, evaluated with the same episodes) is matched against them: a
run whose return and metric at N both equal one action's to 1e-6 (relative) is listed with that action, a
deterministic policy that took that action in every one of those worlds, or acted so that it made no difference.

Writes ``DIR/references.json`` (command, the machine block, the figures per task, size and policy, the matches)
and ``DIR/references.md`` (the table and the matches).
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import torch
from tensordict.nn import TensorDictModuleBase

from benchmarks import benchmarl_baselines as bb  # first: BenchMARL's aliases
from benchmarks.common import command, machine, write_json
from torchrl_hgat.envs import ACTION_DIRECTIONS
from torchrl_hgat.heuristics import RandomPolicy

#: "+x", "-x", "+y", "-y", "none": the name of each action of ``ACTION_DIRECTIONS`` (unit accelerations)
ACTION_NAMES = tuple("none" if dx == dy == 0 else ("+" if dx + dy > 0 else "-") + ("x" if dx else "y")
                     for dx, dy in ACTION_DIRECTIONS)
MATCH_RTOL = 1e-6


class ConstantAction(TensorDictModuleBase):
    """Writes ``action`` (an index into ``ACTION_DIRECTIONS``) for every agent of ``group``: ``[*batch, n]``."""

    def __init__(self, group: str, action: int):
        super().__init__()
        self.group, self.action = group, action
        self.in_keys, self.out_keys = [(group, "observation")], [(group, "action")]

    def forward(self, td):
        shape = td.get((self.group, "observation")).shape[:-1]
        td.set((self.group, "action"), torch.full(shape, self.action, dtype=torch.long, device=td.device))
        return td


class _Evaluated:
    """What :func:`benchmarl_baselines.evaluate` reads of an Experiment, with another policy."""

    def __init__(self, exp, policy):
        self.test_env, self.max_steps, self.policy = exp.test_env, exp.max_steps, policy


def evaluate_references(task: str, n: int | None, episodes: int, sets: dict) -> dict:
    """``{"n", "policies": {name: evaluation}}`` of every constant action (``ACTION_NAMES``) and ``"random"`` in the
    benchmark's worlds of ``task`` at ``n`` agents (None: the task's N)."""
    t = bb.TASKS[task]
    with tempfile.TemporaryDirectory() as tmp:
        exp = bb.make_experiment(bb.Run(task, "mappo", "mlp", 0), bb.BATCH, episodes, sets, Path(tmp), n=n)
        size = exp.task.config[t.n_field]
        policies = {name: ConstantAction(t.group, a) for a, name in enumerate(ACTION_NAMES)}
        policies["random"] = RandomPolicy(t.group, len(ACTION_DIRECTIONS),
                                          torch.Generator().manual_seed(bb.EVAL_SEED))
        evaluations = {name: bb.evaluate(_Evaluated(exp, policy), t.group, t.metric)
                       for name, policy in policies.items()}
        exp.close()
    return {"n": size, "policies": evaluations}


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=MATCH_RTOL, abs_tol=MATCH_RTOL)


def matches(constant: dict, results: list[dict], metric: str | None) -> list[dict]:
    """The runs of ``results`` (the benchmark's result dicts of one task) whose evaluation at N equals a constant
    action's in ``constant`` (:func:`evaluate_references` at N and 2N): ``[{"run", "action", "at_2n"}]``, ``at_2n`` whether
    the run's 2N evaluation equals that action's too (None: no 2N evaluation to compare)."""
    keys = ["return"] + ([metric] if metric else [])
    found = []
    for r in results:
        at_n = r["eval"]["n"]
        for name in ACTION_NAMES:
            ev = constant["n"]["policies"][name]
            if all(_close(at_n[k]["mean"], ev[k]["mean"]) for k in keys):
                at_2n = r["eval"].get("2n", {})
                same_2n = None if "cannot_run" in at_2n or not at_2n else all(
                    _close(at_2n[k]["mean"], constant["2n"]["policies"][name][k]["mean"]) for k in keys)
                found.append({"run": r["run"], "action": name, "at_2n": same_2n})
    return found


def markdown(data: dict) -> str:
    lines = ["# Random and constant actions on the BenchMARL benchmark's evaluation worlds", "",
             f"`{data['command']}`", "",
             f"{data['machine']['cpu']}, {data['machine']['cores']} cores; {data['episodes']} seeded episodes "
             f"(seed {bb.EVAL_SEED}, the benchmark's) at N and 2N. A constant action: every agent takes it at every "
             "step; random: a uniform action for every agent at every step.",
             ""]
    for task, entry in data["tasks"].items():
        metric = bb.TASKS[task].metric
        cols = ["return"] + ([metric] if metric else [])
        n, n2 = entry["n"]["n"], entry["2n"]["n"]
        head = [f"{c} at N = {n}" for c in cols] + [f"{c} at 2N = {n2}" for c in cols]
        lines += [f"## {task}", "", "| policy | " + " | ".join(head) + " |", "|---" * (len(head) + 1) + "|"]
        for name in (*ACTION_NAMES, "random"):
            cells = [f"{entry[s]['policies'][name][c]['mean']:.3f} ± {entry[s]['policies'][name][c]['std']:.3f}"
                     for s in ("n", "2n") for c in cols]
            lines.append(f"| {name if name == 'random' else 'constant ' + name} | " + " | ".join(cells) + " |")
        lines.append("")
        if entry["matches"]:
            lines.append("Runs whose evaluation at N equals a constant action's (to 1e-6):")
            for m in entry["matches"]:
                same = {None: "no 2N evaluation", True: "at 2N too", False: "not at 2N"}[m["at_2n"]]
                lines.append(f"- `{m['run']}`: {m['action']} ({same})")
        else:
            lines.append(f"No run of `{task}` in the results evaluates to a constant action's figures.")
        lines.append("")
    return "\n".join(lines)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=list(bb.TASKS), choices=list(bb.TASKS))
    p.add_argument("--episodes", type=int, default=64, help="evaluation episodes at N and at 2N (the benchmark's)")
    p.add_argument("--results", default="benchmarks/results/benchmarl_baselines/runs", metavar="KEEP",
                   help="folder of the benchmark's finished runs (NAME.json) to match; missing: no matches")
    p.add_argument("--out", default="runs/benchmarl_references", help="folder of the report")
    p.add_argument("--set", nargs="+", action="extend", default=[], metavar="SECTION.FIELD=VALUE",
                   help="the benchmark's overrides (task.* shapes the worlds; the rest only builds the Experiment)")
    return p


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    p = parser()
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"argument --episodes: must be >= 1, got {args.episodes}")
    tasks = list(dict.fromkeys(args.tasks))
    try:
        sets = bb.parse_sets(args.set, tasks, list(bb.ALGORITHMS))
    except ValueError as err:
        p.error(str(err))
    torch.set_num_threads(1)
    out, keep = Path(args.out), Path(args.results)
    out.mkdir(parents=True, exist_ok=True)
    shown = ["DIR" if a == args.out and Path(a).is_absolute() else "KEEP" if a == args.results and
             Path(a).is_absolute() else a for a in argv]
    data = {"command": command("benchmarl_references", shown),
            "machine": machine(bb.PACKAGES), "episodes": args.episodes, "set": list(args.set),
            "tasks": {}}
    for task in tasks:
        print(f"{task}: evaluating {len(ACTION_NAMES)} constant actions and random at N and 2N", flush=True)
        at_n = evaluate_references(task, None, args.episodes, sets)
        entry = {"n": at_n, "2n": evaluate_references(task, 2 * at_n["n"], args.episodes, sets)}
        results = [r for f in sorted(keep.glob(f"{task}_*.json")) if (r := bb._read(f))
                   and r["settings"]["episodes"] == args.episodes and r["settings"]["set"] == list(args.set)]
        entry["matches"] = matches(entry, results, bb.TASKS[task].metric)
        entry["runs_compared"] = [r["run"] for r in results]
        data["tasks"][task] = entry
    md = markdown(data)
    write_json(out / "references.json", data)
    (out / "references.md").write_text(md)
    print(md)
    print(f"wrote {out / 'references.md'}, {out / 'references.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
