"""README.md and docs/*.md name only commands, flags, make targets and launch arguments
that exist, and their relative links resolve.

Commands are read from code: fenced blocks (not python ones) and inline code spans. In
each, a ``smach-introspection SUBCOMMAND`` must be a subcommand of the CLI's parser and
its ``--flags`` that subcommand's; a span that is only flags must name flags of some
subcommand; ``make TARGET`` must be a target of the Makefile; ``name:=value`` must be an
``<arg>`` of the launch file named in the same command (of ``demo.launch`` for
``smach-introspection demo``, of any launch file otherwise). A Markdown table whose first
header cell is "argument" lists the args of the launch file named in the heading above it.
"""
from __future__ import annotations

import argparse
import re
import shlex
import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path

import pytest

from smach_introspection import cli

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
PROG = "smach-introspection"

FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```", re.S | re.M)
INLINE = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)|!\[[^\]]*\]\(([^)\s]+)\)")
LAUNCH_ARG = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*):=")
SEPARATORS = re.compile(r"&&|\|\||[|;]|(?<=\s)&(?=\s|$)")
#: make variables whose value is more arguments of a command
NESTED = {"DEMO_ARGS": "smach-introspection demo ",
          "EXAMPLE_ARGS": "roslaunch smach_introspection example.launch "}


@lru_cache(maxsize=None)
def subcommand_flags() -> dict[str, frozenset[str]]:
    """Subcommand -> its option strings (with the global ones)."""
    parser = cli.build_parser()
    common = {s for a in parser._actions for s in a.option_strings}
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {name: frozenset(common | {s for a in p._actions for s in a.option_strings})
            for name, p in sub.choices.items()}


@lru_cache(maxsize=None)
def make_targets() -> frozenset[str]:
    text = (ROOT / "Makefile").read_text()
    return frozenset(m.group(1) for m in re.finditer(r"^([A-Za-z0-9_.-]+)\s*:(?!=)", text, re.M))


@lru_cache(maxsize=None)
def launch_args() -> dict[str, frozenset[str]]:
    """Launch file name -> its <arg> names."""
    return {path.name: frozenset(a.get("name") for a in ET.parse(path).getroot().iter("arg")
                                 if a.get("name"))
            for path in sorted((ROOT / "launch").glob("*.launch"))}


def _strip_fences(text: str) -> str:
    return FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)


def commands(text: str) -> list[str]:
    """Every command-like piece of code in a Markdown text (continued lines joined)."""
    found = []
    for match in FENCE.finditer(text):
        if match.group(1).strip().lower() in ("python", "py", "yaml", "json", "xml"):
            continue
        body = match.group(2).replace("\\\n", " ")
        found += [line for line in body.splitlines() if line.strip()]
    found += INLINE.findall(_strip_fences(text))
    return found


def _tokens(segment: str) -> list[str]:
    try:
        return shlex.split(segment, comments=True)
    except ValueError:  # an unbalanced quote in prose code: plain words are enough
        return segment.split()


def problems_in(command: str) -> list[str]:
    """What a command names that does not exist."""
    out = []
    segments = [s for s in SEPARATORS.split(command) if s.strip()]
    for segment in segments:
        tokens = _tokens(segment)
        if not tokens:
            continue
        launch = next((Path(t).name for t in tokens if t.endswith(".launch")), None)
        for i, token in enumerate(tokens):
            if Path(token).name == PROG:
                out += _check_cli(tokens[i + 1:])
                if tokens[i + 1:i + 2] == ["demo"]:
                    launch = launch or "demo.launch"
                break
        else:
            if tokens[0].startswith("--"):
                known = set().union(*subcommand_flags().values())
                out += [f"flag {t.split('=')[0]}" for t in tokens
                        if t.startswith("--") and t.split("=")[0] not in known]
        if tokens[0] == "make":
            out += [f"make target {t}" for t in tokens[1:]
                    if not t.startswith("-") and "=" not in t and t not in make_targets()]
            for t in tokens[1:]:
                variable, _, value = t.partition("=")
                if variable in NESTED:
                    out += problems_in(NESTED[variable] + value)
        for token in tokens:
            match = LAUNCH_ARG.match(token)
            if not match:
                continue
            name = match.group(1)
            if launch is not None and launch not in launch_args():
                out.append(f"launch file {launch}")
            allowed = (launch_args()[launch] if launch in launch_args()
                       else set().union(*launch_args().values()))
            if name not in allowed:
                out.append(f"launch argument {name}:= (of {launch or 'any launch file'})")
    return out


def _check_cli(rest: list[str]) -> list[str]:
    if not rest or rest[0].startswith("-"):
        known = subcommand_flags()["version"]  # the global options only (and -h)
        return [f"flag {t}" for t in rest if t.startswith("--") and t.split("=")[0] not in known]
    name = rest[0]
    if name.isupper():  # a placeholder, as in "smach-introspection COMMAND --help"
        return []
    if name not in subcommand_flags():
        return [f"subcommand {PROG} {name}"]
    known = subcommand_flags()[name]
    return [f"flag {PROG} {name} {t.split('=')[0]}" for t in rest[1:]
            if t.startswith("-") and not t.startswith("---") and len(t) > 1
            and not LAUNCH_ARG.match(t) and t.split("=")[0] not in known]


def table_problems(text: str) -> list[str]:
    """Launch-argument tables: each backticked name of the first column is an arg of the
    launch file named in the nearest heading above the table."""
    out, heading, in_table = [], "", False
    for line in _strip_fences(text).splitlines():
        if line.startswith("#"):
            heading, in_table = line, False
            continue
        if not line.startswith("|"):
            in_table = False
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if not in_table:
            in_table = cells[0].lower() == "argument"
            if in_table:
                launch = next(iter(re.findall(r"([\w-]+\.launch)", heading)), None)
                if launch not in launch_args():
                    out.append(f"argument table under {heading!r} names no launch file of launch/")
                    in_table = False
            continue
        if set(cells[0]) <= set("-: "):
            continue
        out += [f"launch argument {name} (of {launch})" for name in INLINE.findall(cells[0])
                if name not in launch_args()[launch]]
    return out


def _slug(heading: str) -> str:
    text = heading.strip().lstrip("#").strip().lower()
    return re.sub(r"\s", "-", re.sub(r"[^\w\- ]", "", text))


def link_problems(doc: Path) -> list[str]:
    out = []
    text = _strip_fences(doc.read_text())
    for match in LINK.finditer(text):
        target = match.group(1) or match.group(2)
        if re.match(r"^[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        resolved = (doc.parent / path).resolve() if path else doc
        if not resolved.exists():
            out.append(f"link {target}: {resolved.relative_to(ROOT) if ROOT in resolved.parents else resolved} does not exist")
            continue
        if anchor and resolved.suffix == ".md":
            slugs = {_slug(line) for line in _strip_fences(resolved.read_text()).splitlines()
                     if line.startswith("#")}
            if anchor not in slugs:
                out.append(f"link {target}: no heading #{anchor} in {resolved.name}")
    return out


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_named_commands_flags_targets_and_launch_args_exist(doc):
    text = doc.read_text()
    unknown = sorted({p for c in commands(text) for p in problems_in(c)} | set(table_problems(text)))
    assert not unknown, f"{doc.relative_to(ROOT)} names what does not exist: " + "; ".join(unknown)


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(doc):
    broken = link_problems(doc)
    assert not broken, f"{doc.relative_to(ROOT)}: " + "; ".join(broken)


def test_the_docs_folder_is_there():
    assert len(DOCS) > 1, "docs/*.md is missing"


@pytest.mark.parametrize("command, problem", [
    ("smach-introspection nosuch --out x", "subcommand smach-introspection nosuch"),
    ("smach-introspection record --task kitting --nosuch 3", "flag smach-introspection record --nosuch"),
    ("make nosuch QUICK=1", "make target nosuch"),
    ("roslaunch smach_introspection sim.launch nosuch:=1", "launch argument nosuch:= (of sim.launch)"),
    ("roslaunch smach_introspection viewer.launch gui:=true", "launch argument gui:= (of viewer.launch)"),
    ("smach-introspection demo nosuch:=1", "launch argument nosuch:= (of demo.launch)"),
    ("--nosuch-flag 3", "flag --nosuch-flag"),
    ("make demo DEMO_ARGS='--nosuch 2'", "flag smach-introspection demo --nosuch"),
    ("make example EXAMPLE_ARGS='nosuch:=2'", "launch argument nosuch:= (of example.launch)"),
])
def test_the_checker_finds_what_does_not_exist(command, problem):
    assert problem in problems_in(command)


@pytest.mark.parametrize("command", [
    "smach-introspection experiment --task kitting --config config/experiment.yaml --out runs/kitting",
    "make demo QUICK=1 DEMO_ARGS='--runs 4 gui:=true'",
    "roslaunch smach_introspection demo.launch experiment:=$PWD/runs/demo reset_service:=",
    "smach-introspection demo --runs 4 gui:=true",
    ". tools/env.sh && roslaunch smach_introspection example.launch steps:=20 &",
    "--until models",
])
def test_the_checker_accepts_what_exists(command):
    assert problems_in(command) == []


def test_argument_tables_and_links_are_checked(tmp_path):
    text = "### `sim.launch`\n\n| argument | default |\n|---|---|\n| `seed`, `nosuch` | 1 |\n"
    assert table_problems(text) == ["launch argument nosuch (of sim.launch)"]
    doc = tmp_path / "a.md"
    doc.write_text("# Top\n[ok](a.md#top) [gone](b.md) [anchor](#nowhere) [web](https://x.org)\n")
    assert link_problems(doc) == [f"link b.md: {tmp_path / 'b.md'} does not exist",
                                  "link #nowhere: no heading #nowhere in a.md"]
