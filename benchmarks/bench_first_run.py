"""The first run after an install: what compiling the numba loops costs, and what it saves.

napari-moire's loops are compiled by numba on their first call and kept in numba's
cache on disk (where: README, Install). Each case runs
in fresh processes whose cache is an empty folder (``NUMBA_CACHE_DIR``), as on a
machine that never ran napari-moire:

- **first process**: the first call, which compiles (the first run after an install);
- **next process**: the first call of a second process, which loads them from the cache
  (every later start);
- **same process**: the call once compiled (the median of the calls after the first).

The cases are the core calls a user starts with, the CLI (the whole command, as a shell
runs it, on two PNG files) and :func:`napari_moire._compiled.warm_up` per function, what
a widget compiles in a child process when it opens (every estimator, method and
refinement it offers), and of all of them (``napari-moire warm-up``).

Writes section 'bench_first_run' of docs/benchmarks.md. ``--quick``: the core calls and
the CLI only.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import PACKAGE, core_sources, table, write_section  # noqa: E402

HERE = Path(__file__).resolve().parent
#: The core calls: (label, code making the inputs, the call).
CALLS = {
    "measure_disparity, random dots 256²": (
        "from napari_moire.synthetic import random_dot_stereo_pair\n"
        "a, b = random_dot_stereo_pair((256, 256), 2.5, seed=0)",
        "m.measure_disparity(a, b, 5.0)"),
    "measure_disparity, gray 256²": (
        "a, b = m.textured_stereo_pair((256, 256), 2.5, seed=0)",
        "m.measure_disparity(a, b, 5.0)"),
    "find_ring_centers, Moiré 256²": (
        "from napari_moire.synthetic import random_dot_stereo_pair\n"
        "a = m.Moire.from_dots(*random_dot_stereo_pair((256, 256), 2.5, seed=0), 5.0).image",
        "m.find_ring_centers(a, 1, angle=5.0)"),
    "match, gray 112 × 92": (
        "a, b = m.textured_stereo_pair((112, 92), 1.0, seed=3)",
        "m.match(a, b)"),
    "disparity_map, 240 × 320, range 32": (
        "a, b = m.textured_stereo_pair((240, 320), 14.4, seed=7)",
        "m.disparity_map(a, b, 32)"),
}
CLI_SIZE = 256


def child(case: str) -> dict:
    """In this (fresh) process: the first call of `case` and the calls after it."""
    import napari_moire as m
    from napari_moire._compiled import warm_up

    if case.startswith("warm_up"):
        names = case.split()[1:]
        calls = 2
        run = lambda: warm_up(*names)  # noqa: E731
    else:
        setup, call = CALLS[case]
        scope = {"m": m}
        exec(setup, scope)
        calls = 4
        run = lambda: eval(call, scope)  # noqa: E731
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return {"first": times[0], "same": statistics.median(times[1:])}


def in_fresh_process(case: str, cache: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([str(PACKAGE.parent), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, __file__, "--child", case], env=env, check=True,
                          capture_output=True, text=True)
    return json.loads(done.stdout.splitlines()[-1])


def measure(case: str) -> dict:
    with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
        first = in_fresh_process(case, cache)
        second = in_fresh_process(case, cache)
    return {"first process": first["first"], "next process": second["first"],
            "same process": second["same"]}


def cli_pair(folder: Path) -> list[str]:
    import imageio.v3 as iio
    import numpy as np

    from napari_moire.synthetic import random_dot_stereo_pair

    paths = [folder / "left.png", folder / "right.png"]
    for path, image in zip(paths, random_dot_stereo_pair((CLI_SIZE, CLI_SIZE), 2.5, seed=0),
                           strict=True):
        iio.imwrite(path, (image * 255).astype(np.uint8))
    return [str(p) for p in paths]


def measure_cli() -> dict:
    """Wall time of `napari-moire disparity` on two PNGs, as a shell runs it."""
    with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "OMP_NUM_THREADS": "1",
               "PYTHONPATH": os.pathsep.join([str(PACKAGE.parent),
                                              os.environ.get("PYTHONPATH", "")])}
        command = [sys.executable, "-m", "napari_moire.cli", "disparity",
                   *cli_pair(Path(cache))]
        times = []
        for _ in range(3):
            start = time.perf_counter()
            subprocess.run(command, env=env, check=True, capture_output=True)
            times.append(time.perf_counter() - start)
    return {"first process": times[0], "next process": statistics.median(times[1:]),
            "same process": None}


def seconds(value) -> str:
    if value is None:
        return "—"
    return f"{value:.2f} s" if value >= 0.1 else f"{1000 * value:.1f} ms"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="core calls and the CLI only")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.child)))
        return 0
    from napari_moire._compiled import WARM_UPS

    rows, results = [], {}
    cases = list(CALLS)
    if not args.quick:
        cases += [f"warm_up {name}" for name in WARM_UPS] + ["warm_up"]
    for case in cases:
        results[case] = measure(case)
        print(case, results[case], flush=True)
    results["cli"] = measure_cli()
    print("cli", results["cli"], flush=True)
    labels = {**{case: "`{}`,{}".format(*case.split(",", 1)) for case in CALLS},
              **{f"warm_up {name}": f"`warm_up(\"{name}\")` (a widget's)" for name in WARM_UPS},
              "warm_up": "`warm_up()`, all (`napari-moire warm-up`)",
              "cli": f"`napari-moire disparity` on two {CLI_SIZE}² PNGs (the whole command)"}
    for case, result in results.items():
        rows.append([labels[case], seconds(result["first process"]),
                     seconds(result["next process"]), seconds(result["same process"])])
    body = (
        "The first call of a function compiles its numba loops (**first process**, an empty "
        "numba cache: the first run after an install); numba keeps them on disk, and every "
        "later process loads them (**next process**); once loaded, a call costs what "
        "**same process** says. A dock widget compiles its functions' loops in a child "
        "process when it opens (`warm_up(…)` rows; the child reports each function as it "
        "ends); a Run started before its own functions' warm-up ends waits for that one "
        "(and for a child compiling before it, one at a time), and Cancel ends the wait "
        "at once.\n\n"
        + table(["case", "first process", "next process", "same process"], rows))
    first = results["measure_disparity, random dots 256²"]
    headlines = [("first call after an install, measure_disparity on 256² dots (numba "
                  "compiles; cached for later processes)",
                  f"{seconds(first['first process'])}; next process "
                  f"{seconds(first['next process'])}; then {seconds(first['same process'])}",
                  "none: no compilation")]
    write_section("bench_first_run", "First run: compiling the numba loops", body,
                  sources=core_sources() + ["cli.py"], headlines=headlines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
