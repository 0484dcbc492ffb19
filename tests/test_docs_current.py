"""Every benchmark table in docs/benchmarks.md was written by its script from the current code.

Each section records a digest of its script and of the package modules its figures rest
on (benchmarks/_report.py); when either changed, the table may be stale and this test
names the script to run again.
"""

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import _report  # noqa: E402

TEXT = _report.REPORT.read_text(encoding="utf-8")
SECTIONS = re.findall(r"<!-- begin (\S+) -->(.*?)<!-- end \1 -->", TEXT, re.S)


def test_every_benchmark_script_has_a_section():
    scripts = {p.stem for p in (ROOT / "benchmarks").glob("bench_*.py")}
    assert scripts <= {name for name, _ in SECTIONS}


@pytest.mark.parametrize("name, body", SECTIONS, ids=[name for name, _ in SECTIONS])
def test_section_is_current(name, body):
    match = re.search(r"<!-- digest (\w+) of ([^>]*) -->", body)
    assert match, f"section {name} records no digest: run python benchmarks/{name}.py"
    sources = match.group(2).split()
    missing = [s for s in sources if not (_report.PACKAGE / s).exists()]
    assert not missing, (f"section {name} rests on modules that are gone ({missing}): "
                         f"run python benchmarks/{name}.py")
    assert match.group(1) == _report.digest(name + ".py", sources), (
        f"docs/benchmarks.md section {name} is stale (its script or the code it measures "
        f"changed): run python benchmarks/{name}.py")


def test_every_table_row_has_its_header_s_cells():
    """A bare ``|`` in a cell (say ``|error|``) would split it and shift the columns."""
    for text in (TEXT, _report.README.read_text(encoding="utf-8")):
        for block in re.findall(r"(?:^\|.*\|\n)+", text, re.M):
            lines = block.splitlines()
            widths = {len(re.split(r"(?<!\\)\|", line)) for line in lines}
            assert len(widths) == 1, f"a table row has more or fewer cells: {lines[0]}"


def test_readme_table_is_the_rendering_of_the_sections():
    readme = _report.README.read_text(encoding="utf-8")
    assert _report.render_headlines(TEXT) in readme, (
        "README's table of figures is not what the benchmark sections say: "
        "run any benchmark script (each renders it again)")


def test_architecture_lists_every_module():
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    for path in _report.PACKAGE.rglob("*.py"):
        inner = path.name == "__init__.py" and path.parent != _report.PACKAGE
        name = path.parent.name if inner else path.stem
        assert f"`{name}" in text or f"{name}`" in text or f"{name}.py" in text, (
            f"docs/architecture.md does not say where {path.relative_to(_report.PACKAGE)} "
            "fits: add it to its table")
