"""Run every benchmark script in turn; each rewrites its own section of docs/benchmarks.md.

``python benchmarks/run_all.py [--quick]``; ``--quick`` is passed on to the scripts
that take it. Scripts run one after another (the machine's cores are shared).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = sorted(HERE.glob("bench_*.py")) + [HERE / "reproduce_paper.py"]


def main(argv: list[str]) -> int:
    failed = []
    for script in SCRIPTS:
        print(f"== {script.name}", flush=True)
        args = argv if "--quick" in script.read_text(encoding="utf-8") else []
        if subprocess.run([sys.executable, str(script), *args]).returncode != 0:
            failed.append(script.name)
    if failed:
        print("failed: " + ", ".join(failed), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
