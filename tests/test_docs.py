"""The documentation: the generated reference pages are current, the CLI page names every command and option,
no tracked file speaks of sessions or issues, and the site builds with warnings as errors."""
import argparse
import dataclasses
import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from torchrl_hgat.cli import build_parser
from torchrl_hgat.config import CollectorConfig, ModelConfig, TrainingConfig, algo_configs, training_defaults
from torchrl_hgat.config.env import ENVS
from torchrl_hgat.config.reference import cli_markdown, config_markdown, pages

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
REGENERATE = "stale: rerun `torchrl-hgat docs` and commit docs/"


def subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices


def test_the_committed_config_reference_is_current():
    assert (DOCS / "config.md").read_text() == config_markdown(), "docs/config.md is " + REGENERATE


def test_the_committed_cli_reference_is_current():
    assert (DOCS / "cli.md").read_text() == cli_markdown(build_parser()), "docs/cli.md is " + REGENERATE


def test_the_generator_writes_both_pages():
    assert sorted(pages(build_parser())) == ["cli.md", "config.md"]


def test_the_cli_reference_has_a_section_per_command_listing_every_option():
    text = (DOCS / "cli.md").read_text()
    sections = dict(re.findall(r"^## (\S+)\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S))
    commands = subcommands()
    assert list(sections) == list(commands)
    assert {"train", "evaluate", "tournament", "export", "reproduce", "sweep", "docs"} <= set(commands)
    for name, parser in commands.items():
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            flag = action.option_strings[0] if action.option_strings else action.dest
            assert f"| `{flag}" in sections[name], f"docs/cli.md, {name}: {flag} missing"


def test_the_config_reference_lists_every_field_of_every_component():
    text = (DOCS / "config.md").read_text()
    algos = {n: c for n, c in algo_configs().items() if c.__module__.startswith("torchrl_hgat.")}  # the built-ins
    for name, cls in [*(("env", c) for c in ENVS.values()), *(("algo", c) for c in algos.values()),
                      ("model", ModelConfig), ("training", TrainingConfig), ("collector", CollectorConfig)]:
        for f in dataclasses.fields(cls):
            if f.name == "name" and name in ("env", "algo"):
                continue
            key = {"model.name": "model", "model.critic": "critic_model"}.get(f"{name}.{f.name}", f"{name}.{f.name}")
            assert f"| `{key}` |" in text, f"docs/config.md: {key} of {cls.__name__} missing"
    assert "| `training.lr` | `float` | `0.001` | > 0 |" in text
    assert "| `env.poi_distribution` | `str` | `uniform` | `uniform`, `clustered` | PoI layout |" in text
    for name, cls in algos.items():
        section = text.split(f"### `algo={name}`\n")[1].split("###")[0]
        own = ", ".join(f"`training.{k}={v!r}`" for k, v in training_defaults(cls).items())
        assert (f"Its training defaults: {own}." in section) == bool(own), name


def test_table_cells_escape_markdown():
    from torchrl_hgat.config.reference import _code, _text

    assert _text("a|b N*(N+n) <M> [x] keep_this _em_") == r"a\|b N\*(N+n) \<M\> \[x\] keep_this \_em\_"
    assert _code("a|b") == r"`a\|b`"


def test_the_docs_command_writes_the_pages(tmp_path, capsys):
    from torchrl_hgat.cli import main

    assert main(["docs", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.startswith("wrote ")
    assert (tmp_path / "config.md").read_text() == config_markdown()
    assert (tmp_path / "cli.md").read_text() == cli_markdown(build_parser())


def test_no_tracked_file_speaks_of_sessions_or_issues():
    """The tree says what things are and do; their history is in CHANGELOG.md, in version terms."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    pattern = "session [0-9]|issue [0-9]|issue " + "#"  # built, so this file does not match itself
    found = subprocess.run(["git", "grep", "-n", "-I", "-i", "-E", pattern], cwd=ROOT, capture_output=True,
                           text=True)
    assert found.returncode in (0, 1), found.stderr
    lines = found.stdout.splitlines()
    assert not lines, f"{len(lines)} lines speak of sessions or issues:\n" + "\n".join(lines[:40])


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("sphinx") is None or importlib.util.find_spec("myst_parser") is None,
                    reason='the docs extra is not installed: pip install -e ".[docs]"')
def test_the_site_builds_with_warnings_as_errors(tmp_path):
    # from tmp_path, so that the package is imported as installed (the checkout's folder has no torchrl_hgat/envs)
    build = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-E", "-b", "html",
                            str(DOCS), str(tmp_path / "html")], cwd=tmp_path, capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-4000:]
    assert (tmp_path / "html" / "index.html").is_file() and (tmp_path / "html" / "api.html").is_file()
