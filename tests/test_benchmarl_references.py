"""benchmarks/benchmarl_references.py: the action names, the matching of runs against constant actions, and an
end-to-end report on VMAS navigation, where standing still earns exactly 0 (its reward is the change of the
distance to the goal, and no agents touch at spawn) and the seeded random policy repeats itself."""
import importlib.util
import json

import pytest

if importlib.util.find_spec("benchmarl") is None:  # not importorskip: a failing `import benchmarl` must fail here
    pytest.skip("BenchMARL is not installed (pip install --no-deps benchmarl==1.5.2)", allow_module_level=True)
pytest.importorskip("vmas")

from benchmarks import benchmarl_references as ca  # noqa: E402


def _ev(ret, covered=None):
    out = {"episodes": 2, "return": {"mean": ret, "std": 0.0}}
    if covered is not None:
        out["covered"] = {"mean": covered, "std": 0.0}
    return out


def test_action_names_follow_the_action_table():
    assert ca.ACTION_NAMES == ("+x", "-x", "+y", "-y", "none")


def test_matches_needs_return_and_metric_and_reports_2n():
    constant = {size: {"policies": {**{name: _ev(i + k, 0.1 * i + k) for i, name in enumerate(ca.ACTION_NAMES)},
                                    "random": _ev(2.5, 0.2)}}  # random is never matched
                for size, k in (("n", 0.0), ("2n", 10.0))}
    results = [
        {"run": "same_both", "eval": {"n": _ev(2.0, 0.2), "2n": _ev(12.0, 10.2)}},  # +y at N and 2N
        {"run": "same_n_only", "eval": {"n": _ev(1.0, 0.1), "2n": _ev(5.0, 0.0)}},  # -x at N
        {"run": "no_2n", "eval": {"n": _ev(4.0, 0.4), "2n": {"n": 40, "cannot_run": "size mismatch"}}},  # none
        {"run": "metric_differs", "eval": {"n": _ev(2.0, 0.25), "2n": _ev(12.0, 10.2)}},
        {"run": "return_differs", "eval": {"n": _ev(2.5, 0.2), "2n": _ev(12.0, 10.2)}},
    ]
    assert ca.matches(constant, results, "covered") == [
        {"run": "same_both", "action": "+y", "at_2n": True},
        {"run": "same_n_only", "action": "-x", "at_2n": False},
        {"run": "no_2n", "action": "none", "at_2n": None},
    ]
    # without a metric the return alone decides
    assert [m["run"] for m in ca.matches(constant, results, None)] == ["same_both", "same_n_only", "no_2n",
                                                                        "metric_differs"]


@pytest.mark.slow
def test_navigation_report_standing_still_earns_zero(tmp_path):
    keep = tmp_path / "keep"
    keep.mkdir()
    settings = {"frames": 162000, "episodes": 2, "set": []}
    still = {"n": {"n": 3, **_ev(0.0)}, "2n": {"n": 6, **_ev(0.0)}}
    (keep / "navigation_mappo_mlp_s0.json").write_text(json.dumps(
        {"run": "navigation_mappo_mlp_s0", "settings": settings, "eval": still}))
    (keep / "navigation_iql_mlp_s0.json").write_text(json.dumps(
        {"run": "navigation_iql_mlp_s0", "settings": settings, "eval": {"n": {"n": 3, **_ev(0.5)}, "2n": still["2n"]}}))
    (keep / "navigation_iql_gnn_s0.json").write_text(json.dumps(  # other episodes: not compared
        {"run": "navigation_iql_gnn_s0", "settings": {**settings, "episodes": 64}, "eval": still}))
    out = tmp_path / "out"
    assert ca.main(["--tasks", "navigation", "--episodes", "2", "--results", str(keep), "--out", str(out)]) == 0

    data = json.loads((out / "references.json").read_text())
    nav = data["tasks"]["navigation"]
    assert (nav["n"]["n"], nav["2n"]["n"]) == (3, 6)
    for size in ("n", "2n"):
        assert set(nav[size]["policies"]) == {*ca.ACTION_NAMES, "random"}
        assert nav[size]["policies"]["none"]["return"] == {"mean": 0.0, "std": 0.0}
        assert nav[size]["policies"]["none"]["episodes"] == 2
        assert all(nav[size]["policies"][a]["return"]["mean"] != 0.0 for a in (*ca.ACTION_NAMES[:4], "random"))
    again = ca.evaluate_references("navigation", None, 2, ca.bb.parse_sets([], ["navigation"], ["mappo"]))
    assert again["policies"]["random"] == nav["n"]["policies"]["random"]  # seeded: the same worlds, the same draws
    assert nav["runs_compared"] == ["navigation_iql_mlp_s0", "navigation_mappo_mlp_s0"]
    assert nav["matches"] == [{"run": "navigation_mappo_mlp_s0", "action": "none", "at_2n": True}]
    assert "--results KEEP --out DIR" in data["command"] and str(tmp_path) not in json.dumps(data)
    md = (out / "references.md").read_text()
    assert "| constant none | 0.000 ± 0.000 | 0.000 ± 0.000 |" in md and "| random | " in md and "`navigation_mappo_mlp_s0`: none (at 2N too)" in md


def test_bad_arguments_name_the_argument(capsys):
    with pytest.raises(SystemExit) as err:
        ca.main(["--tasks", "balance"])
    assert err.value.code == 2 and "--tasks" in capsys.readouterr().err
    with pytest.raises(SystemExit) as err:
        ca.main(["--episodes", "0"])
    assert err.value.code == 2 and "--episodes" in capsys.readouterr().err
    with pytest.raises(SystemExit) as err:
        ca.main(["--set", "nosuch.field=1"])
    assert err.value.code == 2 and "--set" in capsys.readouterr().err
