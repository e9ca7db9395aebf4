"""benchmarks/results/curves.py: a result folder's runs' histories become one curves.json, its figures drawn from it."""
import importlib.util
import json
from pathlib import Path

SPEC = importlib.util.spec_from_file_location("curves", Path(__file__).parents[1] / "benchmarks/results/curves.py")
curves = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(curves)


def write_history(folder: Path, rows: list[dict]) -> None:
    folder.mkdir(parents=True)
    (folder / "history.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_a_sweep_folder_gets_each_points_mean_over_seeds(tmp_path):
    points = [{"point": p, "overrides": ["env=uav_recon", f"training.lr={lr}"],
               "runs": [f"{p}__seed-0", f"{p}__seed-1"]} for p, lr in (("a", "1e-3"), ("b", "3e-3"))]
    (tmp_path / "sweep.json").write_text(json.dumps({"points": points}))
    for i, run in enumerate(r for p in points for r in p["runs"]):
        write_history(tmp_path / "runs" / run, [{"frames": 100, "seconds": 1.0 + i, "episode/coverage": 0.1 * i,
                                                  "loss": 5.0}])
    result = curves.collect(tmp_path)
    assert list(result["curves"]) == ["training.lr=1e-3", "training.lr=3e-3"]
    assert result["curves"]["training.lr=3e-3"] == [{"frames": 100, "seconds": 3.5, "episode/coverage": 0.25}]
    paths = curves.plot(tmp_path, result)
    assert [p.name for p in paths] == ["curves_frames.png", "curves_seconds.png"] and all(p.exists() for p in paths)


def test_another_folder_gets_one_curve_per_run_at_any_depth(tmp_path):
    write_history(tmp_path / "runs" / "x", [{"frames": 10, "seconds": 2.0, "episode/score": 0.5, "loss": 1.0}])
    write_history(tmp_path / "task" / "runs" / "y", [{"frames": 20, "seconds": 4.0, "episode/score": 0.7}])
    assert curves.collect(tmp_path)["curves"] == {"x": [{"frames": 10, "seconds": 2.0, "episode/score": 0.5}],
                                                  "task/y": [{"frames": 20, "seconds": 4.0, "episode/score": 0.7}]}
