"""The tracked tree: no absolute path of the machine it was made on, in any text file (issue 19)."""
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ABSOLUTE = re.compile(r"(?<![\w.~/-])/(work|tmp|root|home|Users|mnt|opt|var/folders)/[\w.+-]")


def tracked_text_files():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    names = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    for name in filter(None, names.split("\0")):
        path = ROOT / name
        try:
            yield name, path.read_text()
        except (UnicodeDecodeError, FileNotFoundError, IsADirectoryError):
            continue  # binary (checkpoints, PNGs) or deleted in the work tree


def test_no_tracked_text_file_holds_an_absolute_machine_path():
    found = [f"{name}:{text[:m.start()].count(chr(10)) + 1}: {m.group(0)}"
             for name, text in tracked_text_files() for m in [ABSOLUTE.search(text)] if m]
    assert not found, "absolute paths (write them relative to the repo or the out dir):\n" + "\n".join(found[:20])


def test_the_pattern_catches_machine_paths_and_leaves_others():
    machine = "/" + "work/repro320/runs/a"  # built, so this file holds no such path itself
    assert ABSOLUTE.search(f'"out_dir": "{machine}"') and ABSOLUTE.search("--out " + "/" + "tmp/x")
    assert not ABSOLUTE.search("benchmarks/results/runs/a") and not ABSOLUTE.search("https://x.org/home/a")
    assert not ABSOLUTE.search("training.out_dir=/proc/x")  # the tests' unwritable folder, on every Linux


def test_the_library_never_calls_the_cli():
    """The CLI is a leaf: the library calls library functions (train_from_overrides, evaluate_checkpoint, ...)."""
    package = ROOT / "torchrl_hgat"
    pattern = re.compile(r"^\s*(from\s+(\.+|torchrl_hgat\.)cli\s+import|import\s+torchrl_hgat\.cli|from\s+\.+\s+import\s+cli\b)",
                         re.MULTILINE)
    offenders = [str(p.relative_to(ROOT)) for p in package.rglob("*.py")
                 if p.name not in ("cli.py", "__main__.py") and pattern.search(p.read_text())]
    assert not offenders, offenders
