"""The documentation cannot rot: its ``kat`` commands, its example script and its links all work.

Every command line of a ```` ```console ```` block (after ``$ ``) or a ```` ```sh ```` block of
``docs/*.md`` that starts with ``kat `` is run, in order, one folder per page, with the
repository's input files it names (``scenes/...``) copied in, so paths in the docs are relative
to the repository root and nothing is written into the repository.
"""

from __future__ import annotations

import math
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from .conftest import ROOT

DOCS = sorted((ROOT / "docs").glob("*.md"))
KAT = [sys.executable, "-c", "import sys; from kat_ompl.cli import main; sys.exit(main())"]
LONG = ("kat plan", "kat bench")
"""Commands that plan: their pages are marked slow."""
_FENCE = re.compile(r"^```(console|sh)[ \t]*\n(.*?)^```", re.MULTILINE | re.DOTALL)


def kat_commands(text: str) -> list[str]:
    """The ``kat ...`` command lines of the console and sh blocks of a Markdown text, in order."""
    commands = []
    for kind, body in _FENCE.findall(text):
        for line in body.replace("\\\n", " ").splitlines():
            if kind == "console":
                if not line.startswith("$ "):
                    continue  # output
                line = line[2:]
            line = line.strip()
            if line.startswith("kat "):
                commands.append(line)
    return commands


def _pages() -> list[Any]:
    params = []
    for page in DOCS:
        commands = kat_commands(page.read_text(encoding="utf-8"))
        if commands:
            slow = any(c.startswith(LONG) for c in commands)
            params.append(pytest.param(page, commands, id=page.name, marks=[pytest.mark.slow] if slow else []))
    return params


def _copy_inputs(argv: list[str], work: Path) -> None:
    """Copy the repository folder of every argument naming a repository file (e.g. all of ``scenes/``)."""
    for arg in argv:
        path = Path(arg)
        if not path.is_absolute() and len(path.parts) > 1 and (ROOT / path).is_file():
            top = path.parts[0]
            if not (work / top).exists():
                shutil.copytree(ROOT / top, work / top)


def test_the_usage_page_shows_the_three_commands() -> None:
    commands = kat_commands((ROOT / "docs" / "usage.md").read_text(encoding="utf-8"))
    for name in ("scene", "plan", "view"):
        assert any(c.startswith(f"kat {name} ") for c in commands), name


@pytest.mark.slow
@pytest.mark.parametrize(("page", "commands"), _pages())
def test_every_kat_command_in_the_docs_succeeds(page: Path, commands: list[str], tmp_path: Path) -> None:
    for command in commands:
        argv = shlex.split(command, comments=True)
        assert not {"|", "||", "&&", ";", ">", "<"} & set(argv), f"{page.name}: not a plain command: {command}"
        _copy_inputs(argv, tmp_path)
        run = subprocess.run([*KAT, *argv[1:]], cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, f"{page.name}: `{command}` exited with {run.returncode}: {run.stderr[-1500:]}"


@pytest.mark.slow
def test_the_example_script_solves(tmp_path: Path) -> None:
    run = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "simple_setup.py")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stdout + run.stderr[-1500:]
    assert "status: Exact solution" in run.stdout
    found = re.search(r"final position: \(([-\d.]+), ([-\d.]+), ([-\d.]+)\) m", run.stdout)
    assert found, run.stdout
    # the goal hover (16, 0, 2.5) within half the scene's goal tolerance (0.25 m), where the flight ends
    assert math.dist([float(v) for v in found.groups()], (16.0, 0.0, 2.5)) < 0.125


@pytest.mark.parametrize("page", DOCS, ids=[p.name for p in DOCS])
def test_relative_links_and_images_exist(page: Path) -> None:
    text = re.sub(r"^```.*?^```", "", page.read_text(encoding="utf-8"), flags=re.MULTILINE | re.DOTALL)
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue  # a URL
        path = target.split("#", 1)[0]
        if path:
            assert (page.parent / path).exists(), f"{page.name}: broken link {target}"


_BACKTICKED = re.compile(r"`([^`\n]+)`")
_TOPS = ("kat_ompl/", "docs/", "tests/", "benchmarks/", "scenes/", "examples/", ".ci/")


def stale_names(text: str) -> list[str]:
    """The repository paths and ``kat_ompl.`` Python names written in backticks that do not exist.

    A path is a backticked word that starts with a top folder of the repository (``kat_ompl/``,
    ``docs/``, ``tests/``, ...), less a ``:line`` or ``::name`` suffix; a name is a dotted word that
    starts with ``kat_ompl.`` (a module, then attributes). Words with spaces, wildcards or
    placeholders (``<``, ``{``, ``N``) are commands or patterns, not names.
    """
    import importlib

    stale = []
    for word in _BACKTICKED.findall(text):
        word = word.strip().rstrip(".,;")
        if " " in word or any(c in word for c in "*<>{}[]|$="):
            continue
        if word.startswith(_TOPS):
            path = word.split("::")[0].split(":")[0].split("#")[0]
            if not (ROOT / path).exists():
                stale.append(word)
        elif re.fullmatch(r"kat_ompl(\.[A-Za-z_][A-Za-z0-9_]*)+", word):
            parts = word.split(".")
            for k in range(len(parts), 0, -1):  # the longest importable module, then attributes
                try:
                    obj: Any = importlib.import_module(".".join(parts[:k]))
                except ImportError:
                    continue
                for attr in parts[k:]:
                    if not hasattr(obj, attr):
                        stale.append(word)
                        break
                    obj = getattr(obj, attr)
                break
    return stale


@pytest.mark.parametrize("page", [*DOCS, ROOT / "README.md"], ids=lambda p: p.name)
def test_no_stale_paths_or_names(page: Path) -> None:
    assert stale_names(page.read_text(encoding="utf-8")) == []


def test_the_stale_name_check_catches_a_stale_path_and_name() -> None:
    text = (
        "see `kat_ompl/scene.py`, `kat_ompl.world.scene.load_scene`, `kat_ompl.stages.nothing_here` "
        "and `scenes/two_walls_50.toml`"
    )
    assert stale_names(text) == ["kat_ompl/scene.py", "kat_ompl.stages.nothing_here"]
