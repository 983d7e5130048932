"""Every command, path and link in the documents is checked, so that none goes stale (issue 27).

Documents: README.md, BENCHMARKS.md and docs/**/*.md. Nothing long runs; per document:

- fenced code blocks (bash, sh, shell, console or untagged), one command per line (``\\``
  continues a line, ``#`` starts a comment):
  - ``make TARGET VAR=...``: every target is one of the Makefile's, every VAR one of its variables,
    and ``make -n`` (a dry run) succeeds; each ``dgmrl_sumo`` command it would run is checked as below;
  - ``python -m dgmrl_sumo ...`` (also ``.venv/bin/python``, or the ``dgmrl`` script): parsed by the
    project's own parser (``cli.build_parser``); the methods, scenarios, campaign files and
    ``--set`` keys it names must exist, and so must the input files it names (runs/ and data/ are
    generated, not in the repository, and are not checked);
  - ``.venv/bin/python experiments/scripts/X.py ...``: the script exists;
  - anything else (``$EDITOR``, ``ray start``) is not this project's and is skipped;
- python blocks compile, yaml blocks parse;
- inline code that is a whole make or dgmrl_sumo command gets the same checks (spans with ``|``,
  ``...`` or ``[`` are syntax sketches and are skipped); inline code that names a repository file
  (``dgmrl_sumo/agents/sac_kl.py``, or ``agents/sac_kl.py`` inside the package) must name one that
  exists;
- every relative link and image resolves to a file inside the repository, and its ``#anchor`` to a
  heading of that file; no document points outside the repository;
- a table with ``file`` and ``function`` columns (docs/extending.md): the function is defined there.

Placeholders: an upper-case word (``S``, ``DIR``, ``RUN``) or anything with ``<...>`` stands for a
value the reader fills in; it is parsed as a number-like dummy and not looked up.
"""
from __future__ import annotations

import argparse
import ast
import contextlib
import io
import os
import re
import shlex
import subprocess
from functools import cache
from pathlib import Path

import pytest
import yaml
from helpers import ROOT

from dgmrl_sumo.campaign.spec import campaign_file
from dgmrl_sumo.cli import build_parser
from dgmrl_sumo.core.config import available_algos, load_config, parse_set
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.scenarios.catalogue import scenario_names

DOCS = sorted([ROOT / "README.md", *([ROOT / "BENCHMARKS.md"] if (ROOT / "BENCHMARKS.md").is_file() else []),
               *(ROOT / "docs").rglob("*.md")])
SHELL_LANGS = {"", "bash", "sh", "shell", "console"}
PYTHONS = {"python", "python3", ".venv/bin/python"}
PLACEHOLDER = "31337"  # what a placeholder is parsed as: valid for counts and names alike
# make targets the documents may name before the Makefile has them (another change adds them);
# once the Makefile has one, it is checked like any other
PENDING_TARGETS = {"gpu-check"}
# top-level folders whose files a document may name; generated ones (runs/, data/) are not here
REPO_DIRS = {"dgmrl_sumo", "tests", "experiments", "networks", "routes", "docs", "checkpoints"}
PACKAGES = {p.name for p in (ROOT / "dgmrl_sumo").iterdir() if p.is_dir() and (p / "__init__.py").is_file()}


# ----------------------------------------------------------------------------- the Makefile
@cache
def makefile() -> tuple[set[str], set[str]]:
    """(targets, variables) of the Makefile."""
    text = (ROOT / "Makefile").read_text()
    targets = set(re.findall(r"^([a-z][\w-]*)\s*:(?!=)", text, re.M))
    variables = set(re.findall(r"^([A-Z][A-Z0-9_]*)\s*(?:\?=|:=|=)", text, re.M))
    return targets, variables


@cache
def make_dry_run(args: tuple[str, ...]) -> tuple[int, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    done = subprocess.run(["make", "-n", *args], cwd=ROOT, capture_output=True, text=True, env=env, timeout=60)
    return done.returncode, done.stdout + done.stderr


def check_make(tokens: list[str]) -> list[str]:
    targets, variables = makefile()
    args = tokens[1:]
    named = [a for a in args if "=" not in a and not a.startswith("-")]
    assigned = [a.split("=", 1)[0] for a in args if "=" in a]
    problems = [f"make: no target {t!r} in the Makefile" for t in named
                if t not in targets and t not in PENDING_TARGETS]
    problems += [f"make: no variable {v!r} in the Makefile" for v in assigned if v not in variables]
    if not named:
        problems.append("make: no target named")
    if problems or any(t in PENDING_TARGETS and t not in targets for t in named):
        return problems
    rc, out = make_dry_run(tuple(args))
    if rc != 0:
        return [f"make -n {' '.join(args)}: exit {rc}: {out.strip()[-300:]}"]
    for line in out.splitlines():
        if " -m dgmrl_sumo" in line:
            words = shlex.split(line)
            problems += check_cli(words[words.index("dgmrl_sumo") + 1:])
    return problems


# ----------------------------------------------------------------------------- the CLI
def is_placeholder(word: str) -> bool:
    return bool(re.fullmatch(r"[A-Z][A-Z0-9_]*", word)) or ("<" in word and ">" in word)


def _given(value) -> list[str]:
    values = value if isinstance(value, list) else [value]
    return [str(v) for v in values if v is not None and str(v) != PLACEHOLDER]


def _input_path_problem(option: str, value: str) -> str | None:
    if value.startswith(("runs/", "data/", "/", "~")) or (ROOT / value).exists():
        return None
    return f"{option} {value}: no such file in the repository"


def strict_parser() -> argparse.ArgumentParser:
    """The CLI's parser, refusing abbreviated options (`--episode` for `--episodes`): a document
    spells every option out, so that a new option cannot make it ambiguous."""
    parser = build_parser()
    todo = [parser]
    while todo:
        p = todo.pop()
        p.allow_abbrev = False
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                todo += list(action.choices.values())
    return parser


def check_cli(argv: list[str]) -> list[str]:
    """Parse `python -m dgmrl_sumo ARGV` with the real parser, then look up what it names."""
    if argv and is_placeholder(argv[0]):
        return []  # `dgmrl_sumo <command> --help`: a sketch of every command
    argv = [PLACEHOLDER if is_placeholder(a) else a for a in argv]
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            ns = strict_parser().parse_args(argv)
    except SystemExit as exc:
        return [] if exc.code == 0 else [f"dgmrl_sumo {' '.join(argv)}: {err.getvalue().strip()}"]
    shown = f"dgmrl_sumo {' '.join(argv)}"
    problems = []
    scenarios, methods = set(scenario_names()), set(available_algos())
    for key in ("scenario", "scenarios"):
        problems += [f"{shown}: unknown scenario {s!r}" for s in _given(getattr(ns, key, None)) if s not in scenarios]
    for key in ("algo", "methods"):
        problems += [f"{shown}: unknown method {m!r}" for m in _given(getattr(ns, key, None)) if m not in methods]
    campaigns = _given(getattr(ns, "campaign", None))
    if ns.command == "campaign":
        campaigns += _given(ns.file)
    problems += [f"{shown}: no campaign file {name!r}" for name in campaigns
                 if not (ROOT / campaign_file(name)).is_file()]
    sets = _given(getattr(ns, "set", None))
    if sets:
        algo = getattr(ns, "algo", None)
        try:
            load_config(algo if algo in methods else "dgmrl", parse_set(sets))
        except UserInputError as exc:
            problems.append(f"{shown}: {exc}")
    inputs = {"run": "--run", "prior": "--prior", "config": "--config", "runs": "--runs", "files": "FILE"}
    if ns.command in ("train", "export") and getattr(ns, "run", None) is None:
        inputs.pop("run")
    for key, option in inputs.items():
        for value in _given(getattr(ns, key, None)):
            problem = _input_path_problem(option, value)
            problems += [f"{shown}: {problem}"] if problem else []
    return problems


def check_command(line: str) -> tuple[bool, list[str]]:
    """(whether the line is this project's command, its problems)."""
    first = line.split(maxsplit=1)[0] if line.strip() else ""
    if first not in {"make", "dgmrl", *PYTHONS}:
        return False, []
    try:
        words = shlex.split(line, comments=True)
    except ValueError as exc:
        return True, [f"{line!r}: {exc}"]
    if not words:
        return False, []
    if words[0] == "make":
        return True, check_make(words)
    if words[0] in PYTHONS and words[1:3] == ["-m", "dgmrl_sumo"]:
        return True, check_cli(words[3:])
    if words[0] == "dgmrl":
        return True, check_cli(words[1:])
    if words[0] in PYTHONS and len(words) > 1 and words[1].endswith(".py"):
        return True, [] if (ROOT / words[1]).is_file() else [f"{words[1]}: no such script"]
    return False, []


# ----------------------------------------------------------------------------- markdown
FENCE = re.compile(r"^(\s*)(```|~~~)\s*([\w+-]*)")


def fenced_blocks(text: str) -> list[tuple[str, int, list[str]]]:
    """(language, first line number, lines) of every fenced code block."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, indent, body, start = m.group(2), len(m.group(1)), [], i + 1
        i += 1
        while i < len(lines) and not lines[i].strip().startswith(fence):
            body.append(lines[i][indent:] if lines[i][:indent].strip() == "" else lines[i])
            i += 1
        blocks.append((m.group(3).lower(), start, body))
        i += 1
    return blocks


def prose(text: str) -> str:
    """The text without its fenced blocks (their lines kept blank, so line numbers hold)."""
    out, inside, fence = [], False, ""
    for line in text.splitlines():
        m = FENCE.match(line)
        if not inside and m:
            inside, fence = True, m.group(2)
            out.append("")
        elif inside:
            inside = not line.strip().startswith(fence)
            out.append("")
        else:
            out.append(line)
    return "\n".join(out)


def command_lines(body: list[str]) -> list[str]:
    lines, current = [], ""
    for raw in body:
        current += raw.strip()
        if current.endswith("\\"):
            current = current[:-1] + " "
            continue
        if current:
            lines.append(current)
        current = ""
    return lines + ([current] if current else [])


def slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


@cache
def anchors(path: Path) -> set[str]:
    found, seen = set(), {}
    for heading in re.findall(r"^#{1,6}\s+(.+?)\s*#*\s*$", prose(path.read_text()), re.M):
        base = slug(heading)
        n = seen.get(base, 0)
        found.add(base if n == 0 else f"{base}-{n}")
        seen[base] = n + 1
    return found


def inline_spans(text: str) -> list[str]:
    no_fences = prose(text)
    return [" ".join(s.split()) for s in re.findall(r"(?<!`)`([^`]+)`(?!`)", no_fences)]


INLINE_CLI = re.compile(r"^(?:(?:\.venv/bin/)?python3? -m dgmrl_sumo|dgmrl) ")
INLINE_MAKE = re.compile(r"^make [a-z][\w-]*( |$)")
REPO_PATH = re.compile(r"[\w.-]+(?:/[\w.-]+)+/?")


def _named_file_problem(span: str) -> str | None:
    if not REPO_PATH.fullmatch(span) or span.startswith("."):
        return None
    parts = span.strip("/").split("/")
    if parts[0] == "checkpoints" and parts[1] not in scenario_names():
        return None  # checkpoints/last.pt and the like: inside a run folder
    if parts[0] in REPO_DIRS:
        path = ROOT / span
    elif parts[0] in PACKAGES:
        path = ROOT / "dgmrl_sumo" / span
    else:
        return None
    return None if path.exists() else f"`{span}`: no such file or folder"


def _defined(path: Path, name: str) -> bool:
    tree = ast.parse(path.read_text())
    owner, _, attr = name.rpartition(".")
    for node in tree.body:
        if owner and isinstance(node, ast.ClassDef) and node.name == owner:
            return any(isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.name == attr for n in node.body)
        if not owner and isinstance(node, (ast.FunctionDef, ast.ClassDef)) and node.name == name:
            return True
    return False


def table_function_problems(text: str) -> list[str]:
    problems, header = [], None
    for line in prose(text).splitlines():
        if not line.startswith("|"):
            header = None
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if header is None:
            header = [c.lower() for c in cells]
            continue
        if set(cells) <= {"---", ":---", "---:", ""} or "file" not in header or "function" not in header:
            continue
        file_code = re.findall(r"`([^`]+)`", cells[header.index("file")])
        func_code = re.findall(r"`([^`]+)`", cells[header.index("function")])
        if not file_code or not func_code:
            continue
        path = ROOT / file_code[0]
        if not path.is_file():
            problems.append(f"`{file_code[0]}`: no such file")
        elif not _defined(path, func_code[0]):
            problems.append(f"`{func_code[0]}` is not defined in {file_code[0]}")
    return problems


def link_problems(doc: Path, text: str) -> list[str]:
    problems = []
    body = re.sub(r"`[^`]*`", "", prose(text))
    for target in re.findall(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)", body):
        if re.match(r"[a-z]+:", target):
            continue  # https:, mailto:
        file_part, _, anchor = target.partition("#")
        path = (doc.parent / file_part).resolve() if file_part else doc
        if ROOT not in path.parents and path != ROOT:
            problems.append(f"link {target}: outside the repository")
        elif not path.exists():
            problems.append(f"link {target}: no such file")
        elif anchor and path.suffix == ".md" and anchor not in anchors(path):
            problems.append(f"link {target}: no heading #{anchor} in {path.relative_to(ROOT)}")
    return problems


def _shown(doc: Path) -> str:
    return doc.relative_to(ROOT).as_posix() if ROOT in doc.parents else doc.name


def problems_of(doc: Path, text: str | None = None) -> tuple[list[str], int]:
    """(every problem of a document, the number of commands checked)."""
    text = doc.read_text() if text is None else text
    problems, checked = [], 0
    for lang, start, body in fenced_blocks(text):
        where = f"{_shown(doc)}:{start}"
        if lang in SHELL_LANGS:
            for line in command_lines(body):
                ours, found = check_command(line)
                checked += ours
                problems += [f"{where}: {p}" for p in found]
        elif lang == "python":
            try:
                compile("\n".join(body), where, "exec")
            except SyntaxError as exc:
                problems.append(f"{where}: python block: {exc}")
        elif lang == "yaml":
            try:
                yaml.safe_load("\n".join(body))
            except yaml.YAMLError as exc:
                problems.append(f"{where}: yaml block: {exc}")
    for span in inline_spans(text):
        if INLINE_CLI.match(span) or INLINE_MAKE.match(span):
            if any(s in span for s in ("|", "...", "[")):
                continue
            _, found = check_command(span)
            checked += 1
            problems += [f"{_shown(doc)}: `{span}`: {p}" for p in found]
        else:
            problem = _named_file_problem(span)
            problems += [f"{_shown(doc)}: {problem}"] if problem else []
    problems += [f"{_shown(doc)}: {p}" for p in link_problems(doc, text) + table_function_problems(text)]
    problems += [f"{_shown(doc)}: names {s!r}, outside the repository" for s in ("../shared", "/work/") if s in text]
    return problems, checked


# ----------------------------------------------------------------------------- tests
@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_document_commands_paths_and_links_are_current(doc):
    problems, _ = problems_of(doc)
    assert not problems, "\n".join(problems)


def test_the_readme_and_docs_have_commands_to_check():
    counts = {doc.relative_to(ROOT).as_posix(): problems_of(doc)[1] for doc in DOCS}
    assert counts["README.md"] >= 10, counts
    assert sum(counts.values()) >= 40, counts


BAD = {  # a stale document -> what the problem must say
    "unknown make target": ("```bash\nmake no-such-target\n```", "no target 'no-such-target'"),
    "unknown make variable": ("```bash\nmake train SCENE=left_turn\n```", "no variable 'SCENE'"),
    "bad --set key through make": ('```bash\nmake train SET="sac.no_such_key=1"\n```', "unknown key 'sac.no_such_key'"),
    "unknown option": ("```bash\n.venv/bin/python -m dgmrl_sumo train --no-such-option 1\n```", "unrecognized arguments"),
    "abbreviated option": ("```bash\n.venv/bin/python -m dgmrl_sumo evaluate --episode 20\n```", "unrecognized arguments"),
    "unknown command": ("```bash\npython -m dgmrl_sumo no-such-command\n```", "invalid choice"),
    "unknown method": ("```bash\n.venv/bin/python -m dgmrl_sumo train --algo no_such_method\n```", "unknown method"),
    "unknown scenario": ("```bash\n.venv/bin/python -m dgmrl_sumo bench-train --scenario nowhere\n```", "unknown scenario"),
    "missing input file": ("```bash\n.venv/bin/python -m dgmrl_sumo evaluate --run checkpoints/left_turn/none/seed0\n```",
                           "no such file in the repository"),
    "unknown campaign": ("```bash\n.venv/bin/python -m dgmrl_sumo campaign run no_such_campaign\n```", "no campaign file"),
    "missing script": ("```bash\n.venv/bin/python experiments/scripts/no_such_script.py --help\n```", "no such script"),
    "broken python": ("```python\ndef broken(:\n```", "python block"),
    "stale inline command": ("Run `python -m dgmrl_sumo train --stepz 20` to see.", "unrecognized arguments"),
    "stale inline make": ("Run `make bench EPISODE=20`.", "no variable 'EPISODE'"),
    "stale inline path": ("The loss is in `agents/no_such_module.py`.", "no such file or folder"),
    "missing link target": ("See [there](no/such/file.md).", "no such file"),
    "missing anchor": ("See [there](../README.md#no-such-heading).", "no heading #no-such-heading"),
    "link outside the repository": ("See [there](../../../../elsewhere.md).", "outside the repository"),
    "shared path": ("Copy it from ../shared/runs first.", "outside the repository"),
    "function not in file": ("| loss | file | function |\n|---|---|---|\n| q | `dgmrl_sumo/agents/sac_kl.py` | `SACKL.no_such` |",
                             "not defined in"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_the_checks_catch_a_stale_document(name):
    text, expected = BAD[name]
    problems, _ = problems_of(ROOT / "docs" / "example.md", text)
    assert len(problems) == 1 and expected in problems[0], problems


def test_the_checks_pass_a_current_document():
    good = ("```bash\nmake train SCEN=left_turn STEPS=100 SET=\"sac.batch_size=64\"  # a comment\n"
            ".venv/bin/python -m dgmrl_sumo evaluate --run checkpoints/left_turn/dgmrl/seed0 \\\n"
            "    --episodes 5\n$EDITOR networks/left_turn.edg.xml\n```\n"
            "`python -m dgmrl_sumo prior --scenario S --seed K`, `agents/sac_kl.py`, [a](architecture.md),"
            " [b](../README.md#results)\n")
    problems, checked = problems_of(ROOT / "docs" / "example.md", good)
    assert problems == [] and checked == 3
