"""One curves file per result folder: the training curves of its runs, and their figures.

    python benchmarks/results/curves.py collect FOLDER   # FOLDER/runs/*/history.jsonl -> FOLDER/curves.json
    python benchmarks/results/curves.py plot FOLDER      # FOLDER/curves.json -> FOLDER/curves_{frames,seconds}.png

``curves.json`` is ``{"source", "curves": {label: rows}}``, each row ``{"frames", "seconds", "episode/<metric>",
...}`` (the training episodes' statistics at the training epsilon). In a sweep's folder (``sweep.json``) a label is a
point, its rows the mean over the point's seeds at each frame count, as ``torchrl-hgat sweep`` draws them; elsewhere
a label is a run. ``plot`` draws the figures the folder's markdown shows from it, so they rebuild from the tree.
"""
import argparse
import json
import sys
from pathlib import Path

from torchrl_hgat.experiments.aggregate import mean_history, varying
from torchrl_hgat.plots import plot_training, read_history


def _kept(row: dict) -> dict:
    return {k: v for k, v in row.items() if k in ("frames", "seconds") or k.startswith("episode/")}


def collect(folder: Path) -> dict:
    """The curves of ``folder``'s runs (``runs/<run>/history.jsonl`` at any depth below it; a run's label is its path
    without the ``runs/`` parts)."""
    sweep = folder / "sweep.json"
    if sweep.exists():
        points = json.loads(sweep.read_text())["points"]
        _, own = varying(points)
        curves = {" ".join(own[p["point"]]) or p["point"]: mean_history([folder / "runs" / r / "history.jsonl"
                                                                         for r in p["runs"]]) for p in points}
        source = "the sweep's runs' history.jsonl, the mean over each point's seeds"
    else:
        curves = {h.parent.relative_to(folder).as_posix().replace("runs/", ""): read_history(h)
                  for h in sorted(folder.glob("**/runs/*/history.jsonl"))}
        source = "each run's history.jsonl"
    return {"source": source, "curves": {label: [_kept(r) for r in rows] for label, rows in curves.items() if rows}}


def plot(folder: Path, curves: dict) -> list[Path]:
    """``curves_frames.png`` and ``curves_seconds.png`` of ``curves`` (:func:`collect`) in ``folder``."""
    return [plot_training(curves["curves"], folder / f"curves_{x}.png", x=x) for x in ("frames", "seconds")]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("action", choices=["collect", "plot"])
    p.add_argument("folder", type=Path)
    args = p.parse_args(argv)
    path = args.folder / "curves.json"
    if args.action == "collect":
        path.write_text(json.dumps(collect(args.folder)) + "\n")
        print(path)
    else:
        print(*plot(args.folder, json.loads(path.read_text())), sep="\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
