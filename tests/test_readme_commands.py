"""Every command line the README and the documentation pages show is one the command accepts:
each ``hera-sym`` line of their shell blocks parses with the command's own parser (the flags
exist, their values are valid), and the quick ones run and succeed; their Python blocks run."""

from __future__ import annotations

import json
import re
import shlex

import pytest
from readme import DOCS, doc_pages

from hera_sym.cli.main import build_parser, main


def _shown_commands():
    text = "\n".join(p.read_text(encoding="utf-8") for p in doc_pages())
    lines = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = re.split(r"\s#", line, maxsplit=1)[0].strip()
            if line.startswith("hera-sym ") and "[" not in line:  # not a synopsis
                lines.append(line)
    return lines


COMMANDS = _shown_commands()


def test_the_readme_shows_every_subcommand():
    shown = {shlex.split(c)[1] for c in COMMANDS}
    assert shown == {"trim", "envelope", "gains", "sim", "fmu", "mc", "tune", "optimize",
                     "study"}


@pytest.mark.parametrize("line", COMMANDS)
def test_each_readme_command_parses(line):
    args = build_parser().parse_args(shlex.split(line)[1:])  # SystemExit(2) on a bad flag
    assert args.command == shlex.split(line)[1]


@pytest.mark.parametrize("line", [c for c in COMMANDS if c.startswith("hera-sym trim")])
def test_readme_trim_commands_run(line, capsys):
    assert main(shlex.split(line)[1:] + ["--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["residual_norm"] < 1e-9 and 0.0 <= res["throttle"] <= 1.0


def test_the_readme_python_examples_run(tmp_path, monkeypatch):
    """The README's Python blocks, in order, in one namespace (the grid of the trim_batch line
    given here), in a scratch folder (the FMU block writes its file where it runs); each
    makes what it says it makes."""
    import numpy as np

    def python_blocks(path):
        return re.findall(r"```python\n(.*?)```", path.read_text(encoding="utf-8"), flags=re.S)

    start, fmu = DOCS / "getting-started.md", DOCS / "guide" / "fmu.md"
    blocks = python_blocks(start) + python_blocks(fmu)
    assert len(blocks) == 3
    monkeypatch.chdir(tmp_path)
    ns = {"speeds": [100.0, 120.0], "altitudes": [1000.0, 3000.0]}
    exec(compile(blocks[0] + blocks[1], str(start), "exec"), ns)  # noqa: S102 -- the docs' code
    assert ns["res"].error == "" and ns["res2"].error == ""
    assert ns["res2"].setpoint("h_c").shape == ns["res2"].t.shape
    assert all(p.real < 0 for p in ns["poles"])
    exec(compile(blocks[2], str(fmu), "exec"), ns)  # noqa: S102 -- the FMU block
    assert (tmp_path / "hera_closed_loop.fmu").is_file()
    out, res = ns["out"], ns["res"]
    assert abs(out["h"][-1] - np.interp(out["time"][-1], res.t, res.y["h"])) < 50.0
