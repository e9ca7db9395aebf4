"""The tracked tree: no absolute path of the machine it was made on, in any text file; every committed result a
committed file names is in the tree; the import structure (the CLI is a leaf, config and modules import no algorithm
or env, benchmarks use public names)."""
import ast
import fnmatch
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ABSOLUTE = re.compile(r"(?<![\w.~/-])/(work|tmp|root|home|Users|mnt|opt|var/folders)/[\w.+-]")


def tracked_names(*patterns: str) -> list[str]:
    """The tracked files (matching git pathspecs ``patterns``); the test is skipped outside a git checkout."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    names = subprocess.run(["git", "ls-files", "-z", *patterns], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout
    return list(filter(None, names.split("\0")))


def tracked_text_files():
    for name in tracked_names():
        path = ROOT / name
        try:
            yield name, path.read_text()
        except (UnicodeDecodeError, FileNotFoundError, IsADirectoryError):
            continue  # binary (checkpoints, PNGs) or deleted in the work tree


def test_no_tracked_text_file_holds_an_absolute_machine_path():
    found = [f"{name}:{text[:m.start()].count(chr(10)) + 1}: {m.group(0)}"
             for name, text in tracked_text_files() for m in [ABSOLUTE.search(text)] if m]
    assert not found, "absolute paths (write them relative to the repo or the out dir):\n" + "\n".join(found[:20])


def test_no_tracked_checkpoint_holds_an_absolute_machine_path():
    """Checkpoints and exported policies are zip archives whose pickled config is stored uncompressed."""
    found = []
    for name in tracked_names("*.pt"):
        with zipfile.ZipFile(ROOT / name) as archive:
            text = "".join(archive.read(member).decode("latin-1") for member in archive.namelist())
        found += [f"{name}: {m.group(0)}" for m in [ABSOLUTE.search(text)] if m]
    assert not found, "absolute paths (export again, or rewrite training.out_dir relative):\n" + "\n".join(found)


def test_the_pattern_catches_machine_paths_and_leaves_others():
    machine = "/" + "work/repro320/runs/a"  # built, so this file holds no such path itself
    assert ABSOLUTE.search(f'"out_dir": "{machine}"') and ABSOLUTE.search("--out " + "/" + "tmp/x")
    assert not ABSOLUTE.search("benchmarks/results/runs/a") and not ABSOLUTE.search("https://x.org/home/a")
    assert not ABSOLUTE.search("training.out_dir=/proc/x")  # the tests' unwritable folder, on every Linux


def tracked_python(*folders: str):
    """``(path, ast tree)`` of every tracked ``.py`` file under ``folders`` (paths relative to the repo)."""
    for name in tracked_names("--", *folders):
        if name.endswith(".py") and (ROOT / name).exists():
            yield name, ast.parse((ROOT / name).read_text(), filename=name)


def module_name(path: str) -> str:
    """The dotted name the file ``path`` is imported as (``envs/`` is installed as ``torchrl_hgat.envs``)."""
    parts = list(Path(path).with_suffix("").parts)
    if parts[0] == "envs":
        parts.insert(0, "torchrl_hgat")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: str, tree: ast.AST):
    """``(line, module, names)`` of every import statement of ``path``, at any depth (function-local ones
    included), relative modules made absolute; ``names`` are those of ``from module import names``."""
    package = module_name(path).split(".")
    if not path.endswith("__init__.py"):
        package = package[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, ()
        elif isinstance(node, ast.ImportFrom):
            base = ".".join(package[:len(package) - node.level + 1]) if node.level else ""
            module = ".".join(filter(None, (base, node.module)))
            yield node.lineno, module, tuple(alias.name for alias in node.names)


def offending_imports(folders, forbidden, skip=()):
    """``"path:line: import"`` of every import, in the tracked files under ``folders`` but ``skip``, of a module
    in ``forbidden`` or inside one (``from torchrl_hgat import cli`` imports ``torchrl_hgat.cli``)."""
    found = []
    for path, tree in tracked_python(*folders):
        if path in skip:
            continue
        for line, module, names in imports(path, tree):
            targets = [module, *(f"{module}.{name}" for name in names)]
            if any(t == f or t.startswith(f + ".") for t in targets for f in forbidden):
                found.append(f"{path}:{line}: from {module} import {', '.join(names)}" if names
                             else f"{path}:{line}: import {module}")
    return found


def test_the_import_resolver_reads_relative_and_nested_imports():
    tree = ast.parse("from ..algorithms import ALGORITHMS\ndef f():\n    from . import cli\n    import torchrl_hgat.envs")
    assert list(imports("torchrl_hgat/config/env.py", tree)) == [
        (1, "torchrl_hgat.algorithms", ("ALGORITHMS",)), (3, "torchrl_hgat.config", ("cli",)),
        (4, "torchrl_hgat.envs", ())]
    assert module_name("envs/neighbours.py") == "torchrl_hgat.envs.neighbours"
    assert [m for _, m, _ in imports("envs/__init__.py", ast.parse("from .neighbours import Edges"))] == [
        "torchrl_hgat.envs.neighbours"]


def test_the_cli_is_a_leaf():
    """The library and the benchmarks call library functions (train_from_overrides, evaluate_checkpoint, ...),
    never the CLI; only its own entry point (``python -m torchrl_hgat``) imports it."""
    found = offending_imports(("torchrl_hgat", "envs", "benchmarks"), ["torchrl_hgat.cli"],
                              skip=("torchrl_hgat/cli.py", "torchrl_hgat/__main__.py"))
    assert not found, "imports of the CLI (call the library function it calls):\n" + "\n".join(found)


def test_the_config_imports_no_algorithm_and_no_env():
    """The algorithms register their config dataclasses (config.ALGO_CONFIGS); the env configs reach their envs by
    ``"module:name"`` paths; so the config imports neither, not even inside a function."""
    found = offending_imports(("torchrl_hgat/config",), ["torchrl_hgat.algorithms", "torchrl_hgat.envs"])
    assert not found, "the config imports an algorithm or an env:\n" + "\n".join(found)


def test_the_modules_import_no_env_and_no_algorithm():
    """The networks read keys and neighbour lists (torchrl_hgat.edges, shared with the envs), never an env or an
    algorithm (docs/contract.md §1)."""
    found = offending_imports(("torchrl_hgat/modules",), ["torchrl_hgat.envs", "torchrl_hgat.algorithms"])
    assert not found, "the modules import an env or an algorithm:\n" + "\n".join(found)


def test_benchmarks_import_no_private_name_of_the_package():
    found = []
    for path, tree in tracked_python("benchmarks"):
        for line, module, names in imports(path, tree):
            if module.split(".")[0] != "torchrl_hgat":
                continue
            private = [part for part in (*module.split("."), *names) if part.startswith("_") and not part.endswith("__")]
            if private:
                found.append(f"{path}:{line}: from {module} import {', '.join(names)} ({', '.join(private)} is private)")
    assert not found, "benchmarks importing private names (make them public, with a docstring):\n" + "\n".join(found)


# --- every committed result a committed file names is in the tree ---------------------------------------------------

RESULT_PATH = re.compile(r"benchmarks/results/[\w.{},*?/+=-]*")
IN_BENCHMARKS_README = re.compile(r"(?<![\w./-])results/[\w.{},*?/+=-]*")  # benchmarks/README.md: relative to benchmarks/
IN_A_COMMIT = re.compile(r"\b[0-9a-f]{7,40}:$")  # `git show REV:path` names a file of a past commit, not of the tree
RUN_TIME_OUTPUTS = re.compile(r"(checkpoint[\w.-]*\.pt|history\.jsonl|train\.log)")  # a run writes them; see below


def expand_braces(pattern: str) -> list[str]:
    """``a_s{0,1}.{json,png}`` -> the four names, innermost-first, as the shell does (no nesting needed here)."""
    m = re.search(r"\{([^{}]*)\}", pattern)
    if not m:
        return [pattern]
    return [x for part in m.group(1).split(",") for x in expand_braces(pattern[:m.start()] + part + pattern[m.end():])]


def result_references():
    """``(file, path)`` of every repo-relative path under benchmarks/results/ that a tracked markdown file, or a
    tracked JSON file under benchmarks/results, names (in benchmarks/README.md also as ``results/...``)."""
    for name, text in tracked_text_files():
        if not (name.endswith(".md") or (name.startswith("benchmarks/results/") and name.endswith(".json"))):
            continue
        found = [(m.start(), m.group(0)) for m in RESULT_PATH.finditer(text)]
        if name == "benchmarks/README.md":
            found += [(m.start(), "benchmarks/" + m.group(0)) for m in IN_BENCHMARKS_README.finditer(text)]
        for start, path in found:
            if not IN_A_COMMIT.search(text[max(0, start - 41):start]):
                yield name, path.rstrip(".,")


def in_the_tree(path: str, files: list[str]) -> bool:
    """A tracked file or folder; with ``*``/``?``, at least one tracked match; else an output stem (a script's
    ``--out STEM`` writes ``STEM.json``, ``STEM_frames.png``, ...), or what a committed run wrote at run time
    (``<benchmark>/runs/<run>/checkpoint.pt``, ``history.jsonl``: the tree keeps the run's ``summary.json``)."""
    path = path.rstrip("/")
    if any(c in path for c in "*?"):
        return any(fnmatch.fnmatchcase(f, path) or fnmatch.fnmatchcase(f, path + "/*") for f in files)
    if path in files or any(f.startswith(path + "/") for f in files):
        return True
    if any(f.startswith(path + ".") or f.startswith(path + "_") for f in files if "/" not in f[len(path):]):
        return True
    folder, _, name = path.rpartition("/")
    return bool(RUN_TIME_OUTPUTS.fullmatch(name)) and "/runs/" in path and folder + "/summary.json" in files


def tracked_files() -> list[str]:
    return [n for n in tracked_names() if (ROOT / n).exists()]


def test_every_result_a_committed_file_names_is_in_the_tree():
    files = tracked_files()
    missing = sorted({f"{name}: {path}" for name, path in result_references()
                      if not all(in_the_tree(p, files) for p in expand_braces(path))})
    assert not missing, "named but not in the tree (git mv it there, or fix the path):\n" + "\n".join(missing)


def test_the_reference_check_expands_braces_and_globs_and_knows_run_outputs():
    files = ["benchmarks/results/a/x_s0.json", "benchmarks/results/a/x_s1.json", "benchmarks/results/a/curves_frames.png",
             "benchmarks/results/a/runs/r/summary.json"]
    assert expand_braces("x_s{0,1}.{json,png}") == ["x_s0.json", "x_s0.png", "x_s1.json", "x_s1.png"]
    assert all(in_the_tree(p, files) for p in expand_braces("benchmarks/results/a/x_s{0,1}.json"))
    assert in_the_tree("benchmarks/results/a/x_s*.json", files) and in_the_tree("benchmarks/results/a/", files)
    assert in_the_tree("benchmarks/results/a/curves", files)  # an --out stem
    assert in_the_tree("benchmarks/results/a/runs/r/checkpoint.pt", files)  # written by a committed run
    assert not in_the_tree("benchmarks/results/a/runs/q/checkpoint.pt", files)
    assert not in_the_tree("benchmarks/results/x_s0.json", files) and not in_the_tree("benchmarks/results/b/*", files)
    text = "`git show 9637a88:benchmarks/results/runs/a/history.jsonl`"
    assert IN_A_COMMIT.search(text[:RESULT_PATH.search(text).start()])
