"""What a user types is tested: every command in the code blocks of README.md and docs/*.md.

Conventions of the pages (README.md, "Conventions of these pages", says the same):

* every line of a ```bash block that runs one of the project's commands (``.venv/bin/amb-*``,
  ``amb-*``, ``make <target>``) is checked: its ``--help`` (with its subcommand) exits 0 and names
  every ``--option`` the line uses; a ``make`` target must exist (``make -n``);
* a block whose first line is ``# not run: <reason>`` is not checked (shown as a skip with the
  reason: commands of a ROS 2 install, a cluster, a long run);
* a block whose first line is ``# run:`` is also run for real, line by line, in a fresh directory
  (``.venv/bin/`` resolved to this checkout's), and each line must exit 0;
* a path of the repository on a line (``docs/...``, ``sim_node/...``) must exist;
* a ```python block's imports run (the names it imports exist); a ```yaml block parses.

Any other command in a bash block fails the test: mark its block, or make it the project's.
"""
from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from amb_control.lti import load_controller_file

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
TOOLS = ("amb-drop", "amb-qualify", "amb-campaign", "amb-bench", "amb-analyze", "amb-bag-repair", "amb-calibrate")
SUBCOMMANDS = {"amb-bench": ("up", "fail", "restore", "demo", "qualify"), "amb-campaign": ("run", "status", "report")}
# a real run is a command that takes seconds; generous for a loaded machine
RUN_TIMEOUT_S = 900
HELP_TIMEOUT_S = 300


def _blocks():
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for m in FENCE.finditer(text):
            line = text[:m.start()].count("\n") + 1
            yield pytest.param(m.group(1), m.group(2), id=f"{page.relative_to(REPO)}:{line}")


def _commands(body: str):
    """The command lines of a bash block: comments and continuation lines joined."""
    lines, cur = [], ""
    for raw in body.splitlines():
        s = raw.split(" #", 1)[0].rstrip() if not raw.lstrip().startswith("#") else ""
        if s.endswith("\\"):
            cur += s[:-1] + " "
            continue
        cur += s
        if cur.strip():
            lines.append(cur.strip())
        cur = ""
    return lines


def _tool(tokens):
    """(tool, subcommand or None, the tokens after them) of a command line, or None."""
    while tokens and re.match(r"^[A-Z_][A-Z0-9_]*=", tokens[0]):
        tokens = tokens[1:]                      # VAR=value prefixes
    if not tokens:
        return None
    name = tokens[0].removeprefix(".venv/bin/")
    if name not in TOOLS:
        return None
    sub = tokens[1] if len(tokens) > 1 and tokens[1] in SUBCOMMANDS.get(name, ()) else None
    return name, sub, tokens[1 + (sub is not None):]


def _help(tool, sub):
    args = [str(BIN / tool)] + ([sub] if sub else []) + ["--help"]
    p = subprocess.run(args, capture_output=True, text=True, timeout=HELP_TIMEOUT_S, cwd=REPO)
    assert p.returncode == 0, f"{' '.join(args[1:])} --help exited {p.returncode}: {p.stderr[-500:]}"
    return p.stdout


def _check_line(line, helps):
    tokens = shlex.split(line.replace("<", "'<").replace(">", ">'"))
    if tokens[0] == "make":
        target = tokens[1] if len(tokens) > 1 else "all"
        p = subprocess.run(["make", "-n", target], cwd=REPO, capture_output=True, text=True, timeout=HELP_TIMEOUT_S)
        assert p.returncode == 0, f"`{line}`: no make target {target!r}: {p.stderr}"
        return
    found = _tool(tokens)
    assert found is not None, (f"`{line}` is not one of the project's commands: mark its block "
                               f"`# not run: <reason>` or change it")
    tool, sub, rest = found
    for t in rest:
        if re.match(r"(docs|amb_common|sim_node|controller_node|daq_node|bench|tests)/", t):
            assert (REPO / t).exists(), f"`{line}`: {t} is not in the repository"
    key = (tool, sub)
    if key not in helps:
        helps[key] = _help(tool, sub)
    for opt in (t.split("=", 1)[0] for t in rest if t.startswith("--")):
        assert re.search(rf"(?<![\w-]){re.escape(opt)}(?![\w-])", helps[key]), (
            f"`{line}`: {tool}{' ' + sub if sub else ''} has no option {opt}")


@pytest.mark.parametrize("lang,body", list(_blocks()))
def test_code_block(lang, body, tmp_path):
    first = body.splitlines()[0].strip() if body.strip() else ""
    if first.startswith("# not run:"):
        pytest.skip(first[2:])
    if lang == "yaml":
        assert yaml.safe_load(body) is not None
        return
    if lang == "python":
        imports = "\n".join(line for line in body.splitlines() if re.match(r"(from \S+ )?import ", line))
        p = subprocess.run([sys.executable, "-c", imports], capture_output=True, text=True, timeout=HELP_TIMEOUT_S)
        assert p.returncode == 0, p.stderr
        return
    if lang not in ("bash", "sh", "console"):
        pytest.skip(f"```{lang} block: not commands")
    helps: dict = {}
    lines = _commands(body)
    assert lines, "an empty command block"
    for line in lines:
        _check_line(line, helps)
    if first.startswith("# run:"):
        env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"}
        for line in lines:
            cmd = line.replace(".venv/bin/", f"{BIN}/")
            p = subprocess.run(cmd, shell=True, cwd=tmp_path, capture_output=True, text=True, timeout=RUN_TIMEOUT_S,
                               env=env)
            assert p.returncode == 0, f"`{line}` exited {p.returncode}: {p.stderr[-2000:]}"


def test_the_pages_have_command_blocks():
    """The test above sees the pages' blocks (a broken fence pattern would make it pass vacuously)."""
    langs = [p.values[0] for p in _blocks()]
    assert langs.count("bash") >= 8 and "python" in langs and "yaml" in langs


def test_the_example_controller_file_is_the_papers_pid():
    """docs/examples/paper_pid_tf.yaml, which the README qualifies, loads as a transfer function and
    has the PID's frequency response: G_a (Kp + Ki/s + Kd s/(1 + tau_d s)) at 200 Hz, Table 1's gains."""
    design = load_controller_file(REPO / "docs" / "examples" / "paper_pid_tf.yaml", 1e-5, "transfer_function")
    assert design is not None
    tree = yaml.safe_load((REPO / "docs" / "examples" / "paper_pid_tf.yaml").read_text())
    s = 2j * np.pi * 200.0
    law = np.polyval(tree["num"], s) / np.polyval(tree["den"], s)
    pid = 0.4 * (2.3 + 10.0 / s + 1.4e-3 * s / (1 + 7e-5 * s))
    assert abs(law - pid) / abs(pid) < 1e-3      # the file's coefficients are rounded to 4 digits
