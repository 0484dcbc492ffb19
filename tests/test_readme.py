"""The README's promises: the two quick-start commands, CI calling the second, the examples."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def quick_start_commands() -> list[str]:
    match = re.search(r"^#+\s*Quick start.*?^```[a-z]*\n(.*?)^```", README, re.I | re.M | re.S)
    assert match, "README has no Quick start code block"
    lines = [re.sub(r"\s+#.*$", "", line).strip() for line in match.group(1).splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


def python_blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", README, re.M | re.S)


def test_quick_start_is_two_commands_and_ci_runs_the_second():
    commands = quick_start_commands()
    assert len(commands) == 2, commands
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert commands[1] in ci
    for command in commands:
        script = ROOT / command.split()[1]
        assert script.exists(), f"{command}: {script} is missing"


@pytest.mark.skipif(not (ROOT / ".venv" / "bin" / "python").exists() and not os.environ.get("CI"),
                    reason="the demo command installs into .venv; run through scripts/test.sh")
def test_demo_command_runs_and_reports_the_paper_tables(tmp_path):
    demo = quick_start_commands()[0]
    proc = subprocess.run(demo, shell=True, cwd=ROOT, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "Single region (paper Table 1)" in proc.stdout
    assert "Two regions" in proc.stdout
    figure = ROOT / "napari-moire-demo" / "moire_demo.png"
    assert figure.exists() and figure.stat().st_size > 10_000
    rows = re.findall(r"^\s+([1-5]) \|.*\|\s+([0-9.]+)\s+\|\s+([0-9.]+) \| (\d+)/(\d+)$",
                      proc.stdout, re.M)
    assert len(rows) == 5, proc.stdout
    for shift, measured, error, found, total in rows:
        assert abs(float(measured) - int(shift)) < 0.1
        assert float(error) < 0.1
        assert found == total


@pytest.mark.parametrize("block", range(len(python_blocks())))
def test_python_examples_run(block, tmp_path, monkeypatch):
    code = python_blocks()[block]
    if "napari.Viewer" in code:
        pytest.importorskip("napari")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"README block {block}", "exec"), {"__name__": "__readme__"})


def printed_examples() -> list[tuple[str, str]]:
    """The python blocks followed by "prints" and a text block: (code, what it prints)."""
    examples = []
    for block in re.finditer(r"^```python\n(.*?)^```\n", README, re.M | re.S):
        printed = re.compile(r"\s*prints\s*\n\s*```text\n(.*?)^```", re.M | re.S).match(
            README, block.end())
        if printed:
            examples.append((block.group(1), printed.group(1)))
    return examples


def test_readme_has_printed_examples():
    assert printed_examples()


@pytest.mark.parametrize("block", range(len(printed_examples())))
def test_printed_values_are_what_the_code_prints(block, tmp_path, monkeypatch, capsys):
    code, expected = printed_examples()[block]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"README printed example {block}", "exec"), {"__name__": "__readme__"})
    assert capsys.readouterr().out == expected


def test_cli_help_lists_the_readme_commands():
    proc = subprocess.run([sys.executable, "-m", "napari_moire.cli", "--help"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0
    for command in re.findall(r"^napari-moire (\S+)", README, re.M):
        assert command in proc.stdout, command
