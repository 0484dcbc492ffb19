"""The ``napari-moire`` command: the Moiré pipeline from a shell, no napari needed.

Exit codes: 0 done; 2 bad usage or input (missing/unreadable file, bad
parameter, output exists without ``--force``); 3 ran, but no rings were found;
130 interrupted (Ctrl-C). Outputs are written in one step at the end, never over an
existing file without ``--force`` (see :class:`OutputFile`).
"""

from __future__ import annotations

import argparse
import contextlib
import inspect
import json
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from .io import read_image, shown_path

EXIT_OK, EXIT_BAD_INPUT, EXIT_NO_RINGS, EXIT_INTERRUPTED = 0, 2, 3, 130


class CLIError(Exception):
    """A problem the user can fix; printed without a traceback, exit code 2."""


class OutputFile:
    """A new output file: checked before the work, written in one step after it.

    The result is written to a temporary file in the target folder and then linked
    into place only if the name is still free (``os.link`` fails on any existing
    entry, a dangling symbolic link included), or renamed over it with `force`; an
    existing name is never overwritten without `force`, and a run that fails leaves
    no partial file. Folders made for the output are removed again by
    :meth:`discard` when the run fails.
    """

    def __init__(self, path, force: bool):
        self.path, self.force = Path(path), force
        self.name = shown_path(self.path)
        if self.path.is_dir():
            raise CLIError(f"{self.name} is a folder; give a file name for the output")
        if os.path.lexists(self.path) and not force:
            what = ("is a symbolic link (to a missing file)"
                    if self.path.is_symlink() and not self.path.exists() else "exists")
            raise CLIError(f"{self.name} {what}; choose another name or pass --force to "
                           "overwrite it")
        missing = [p for p in (self.path.parent, *self.path.parent.parents) if not p.exists()]
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CLIError(f"cannot create the folder {shown_path(self.path.parent)}: "
                           f"{exc.strerror or exc}") from None
        self.created = missing  # deepest first

    @contextlib.contextmanager
    def writing(self):
        """A temporary path to write the result to; put in place when the block ends."""
        fd, temporary = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.",
                                         suffix=self.path.suffix)
        os.close(fd)
        temporary = Path(temporary)
        try:
            yield temporary
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes it private
            self._place(temporary)
        finally:
            temporary.unlink(missing_ok=True)

    def _place(self, temporary: Path) -> None:
        if self.force:
            os.replace(temporary, self.path)  # replaces a symbolic link, not its target
            return
        try:
            os.link(temporary, self.path)
        except FileExistsError:
            raise CLIError(
                f"{self.name} appeared while this ran and is left alone; the result was not "
                "saved: rerun with another name, or pass --force to overwrite it") from None
        except OSError:  # no hard links on this file system: claim the name, then rename
            try:
                os.close(os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
            except FileExistsError:
                raise CLIError(f"{self.name} appeared while this ran and is left alone; "
                               "rerun with another name or --force") from None
            os.replace(temporary, self.path)

    def discard(self) -> None:
        """Remove the folders made for this output (when they are still empty)."""
        for folder in self.created:
            with contextlib.suppress(OSError):
                folder.rmdir()


def _output(args, path) -> OutputFile:
    """An OutputFile for `path`, discarded by :func:`main` if the run fails."""
    output = OutputFile(path, args.force)
    args.outputs.append(output)
    return output


def _read(path, args, min_side: int = 1) -> np.ndarray:
    """An input image for a command, refused in the user's terms if it cannot be used."""
    image = read_image(path, page=getattr(args, "page", None))
    name = shown_path(path)
    values = np.unique(image)
    if len(values) == 1:
        raise CLIError(f"{name}: the image is blank (every pixel is {values[0]:g}): "
                       "there is nothing to measure in it")
    if min(image.shape[:2]) < min_side:
        raise CLIError(f"{name}: the image is {image.shape[0]}x{image.shape[1]} px; at least "
                       f"{min_side}x{min_side} px is needed")
    return image


def _default(function, parameter: str):
    return inspect.signature(function).parameters[parameter].default


def _number(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _finite(payload):
    """`payload` with NaN and infinities as None: JSON has no NaN (null is its "none")."""
    if isinstance(payload, dict):
        return {k: _finite(v) for k, v in payload.items()}
    if isinstance(payload, (list, tuple)):
        return [_finite(v) for v in payload]
    if isinstance(payload, (float, np.floating)):
        return _number(payload)
    return payload


def _json(payload) -> str:
    return json.dumps(_finite(payload), indent=2, allow_nan=False)


def _print_json(payload) -> None:
    print(_json(payload))


def _dots_or_image(image: np.ndarray) -> np.ndarray:
    """A dot image file (two values: the rarer marks the dots, as in the widgets) as bool
    dots; any other image as it is."""
    from .dots import two_valued_dots

    dots = two_valued_dots(image)
    return image if dots is None else dots


def cmd_disparity(args) -> int:
    from . import measure_disparity

    left, right = (_dots_or_image(_read(path, args)) for path in (args.left, args.right))
    result = measure_disparity(left, right, angle=args.angle, density=args.density,
                               estimator=args.estimator, threshold=args.threshold,
                               average=args.average, equalize=args.equalize)
    if args.json:
        _print_json(result.to_records()[0])
    elif result.found:
        dr, dc = result.vector
        print(f"disparity  {result.disparity:+.3f} px  (vector row {dr:+.3f}, col {dc:+.3f})")
        print(f"centre     row {result.center[0]:.2f}, col {result.center[1]:.2f}")
        print(f"evidence   {result.reason} ({result.estimator}); "
              f"confidence {result.confidence:.2f}")
    else:
        print(result.reason)  # "no rings: …", "ambiguous: …": what was not found, and why
    return EXIT_OK if result.found else EXIT_NO_RINGS


def cmd_center(args) -> int:
    from . import find_ring_centers, to_dots
    from ._validate import as_gray_image, check_fraction

    density = check_fraction(args.density, "density")  # also when the image is a dot image
    image = as_gray_image(_read(args.image, args, min_side=_default(find_ring_centers,
                                                                      "window")),
                          shown_path(args.image))
    dots = _dots_or_image(image)
    if dots.dtype != bool:
        dots = to_dots(image, density=density)
    result = find_ring_centers(dots, max_centers=args.max_centers, threshold=args.threshold,
                               angle=args.angle, estimator=args.estimator)
    if args.json:
        _print_json({"found": result.found, "estimator": result.estimator,
                     "reason": result.reason, "centers": result.to_records()})
    elif result.found:
        for (r, c), s, n in zip(result.centers, result.scores, result.support, strict=True):
            print(f"centre  row {r:8.2f}  col {c:8.2f}  score {s:6.1f} lines  {n} dot pairs")
    else:
        print(result.reason)  # "no rings: …", "ambiguous: …": what was not found, and why
    return EXIT_OK if result.found else EXIT_NO_RINGS


def _map_output(args, path, what: str) -> OutputFile:
    """An output of disparity-map: a .tif/.tiff name in an existing folder."""
    path = Path(path)
    if path.suffix.lower() not in (".tif", ".tiff"):
        raise CLIError(f"{shown_path(path)}: the {what} is written as a float32 TIFF; give a "
                       ".tif name (PNG cannot hold NaN or sub-pixel values)")
    if not path.parent.is_dir():
        raise CLIError(f"{shown_path(path)}: the folder {shown_path(path.parent)} does not exist; "
                       "create it first")
    return _output(args, path)


def cmd_disparity_map(args) -> int:
    from .stereo import depth_map, disparity_map

    left = _read(args.left, args)
    right = _read(args.right, args)
    outs = {"disparity": _map_output(args, args.out, "disparity map")}
    if args.confidence:
        outs["confidence"] = _map_output(args, args.confidence, "confidence map")
    if args.depth:
        if not (args.focal_px and args.baseline):
            raise CLIError("--depth needs the camera: --focal-px and --baseline (and --doffs)")
        outs["depth"] = _map_output(args, args.depth, "depth map")
    if len({out.path.resolve() for out in outs.values()}) < len(outs):
        raise CLIError("--out, --confidence and --depth must be different files")
    options = dict(max_disparity=args.max_disparity, min_disparity=args.min_disparity,
                   method=args.method, refine=args.refine, angle=args.angle,
                   min_confidence=args.min_confidence, tile=args.tile)
    if args.scheduler or args.chunks:
        lazy = disparity_map(left, right, chunks=args.chunks or 768, **options)
        if args.scheduler:
            with _client(args.scheduler) as client:
                futures = client.compute([lazy.disparity, lazy.status])
                if _is_terminal():
                    from distributed import progress

                    progress(futures, file=sys.stderr)
                    print(file=sys.stderr)
                client.gather(futures)
                result = lazy.compute()
        else:
            with _DaskProgress("dask tasks"):
                result = lazy.compute()
    else:
        result = disparity_map(left, right, progress=_text_progress("steps"), **options)
    import tifffile

    arrays = {"disparity": result.disparity, "confidence": result.confidence}
    if args.depth:
        arrays["depth"] = depth_map(result, args.focal_px, args.baseline, args.doffs).depth
    for name, out in outs.items():
        with out.writing() as temporary:
            tifffile.imwrite(temporary, np.asarray(arrays[name], dtype=np.float32))
    valid = np.asarray(result.valid)
    summary = {
        "out": {name: str(out.path) for name, out in outs.items()},
        "pixels": int(valid.size),
        "valid_fraction": float(valid.mean()),
        "median_disparity": _number(np.median(result.disparity[valid]))
        if valid.any() else None,
        "status": result.to_records(),
    }
    if args.json:
        _print_json(summary)
    else:
        median = summary["median_disparity"]
        print(f"{valid.mean():.1%} of the pixels valid"
              + (f", median disparity {median:.2f} px" if median is not None else "")
              + f"; map written to {outs['disparity'].name}")
        if not valid.any():
            worst = max(summary["status"], key=lambda row: row["pixels"])
            print(f"no valid pixel: mostly {worst['status']}")
    return EXIT_OK if valid.any() else EXIT_NO_RINGS


def cmd_demo(args) -> int:
    from ._demo import run_demo
    from ._validate import check_int

    seeds = check_int(args.seeds, "--seeds", minimum=1)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CLIError(f"--out {shown_path(out)} is a file; give a folder for the figure")
    figure = _output(args, out / "moire_demo.png")
    with figure.writing() as temporary:
        run_demo(temporary, seeds=seeds,
                 echo=lambda text: print(text.replace(str(temporary), figure.name)))
    return EXIT_OK


def cmd_gui(args) -> int:
    from ._napari.launch import check_display

    try:
        check_display()  # before Qt: without a display it aborts the process
    except RuntimeError as exc:
        raise CLIError(str(exc)) from None
    try:
        import napari  # noqa: F401

        from ._napari.launch import launch_gui
    except ImportError as exc:
        raise CLIError(f"the GUI needs napari ({exc}); pip install 'napari-moire[all]'") from None
    launch_gui(args.sample)
    return EXIT_OK


def _is_terminal() -> bool:
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


def _text_progress(unit: str):
    """A ``progress(done, total)`` callback for stderr: a bar redrawn in place (``\\r``)
    on a terminal; elsewhere (a log, a pipe) a plain line at every tenth and the end."""
    terminal = _is_terminal()
    shown = [-1]

    def bar(done, total):
        if terminal:
            filled = done * 40 // total
            print(f"\r[{'#' * filled}{'.' * (40 - filled)}] {done}/{total} {unit}", end="",
                  file=sys.stderr, flush=True)
            if done == total:
                print(file=sys.stderr)
            return
        tenth = done * 10 // total
        if tenth > shown[0] and (tenth > 0 or done == total):
            shown[0] = tenth
            print(f"{done}/{total} {unit}", file=sys.stderr, flush=True)

    return bar


class _DaskProgress:
    """dask's local schedulers report finished tasks to a :func:`_text_progress` bar."""

    def __init__(self, unit: str):
        from dask.callbacks import Callback

        bar, counts = _text_progress(unit), {}

        def start_state(dsk, state):
            counts["total"] = sum(len(state[k]) for k in ("ready", "waiting", "running",
                                                          "finished"))

        def posttask(key, result, dsk, state, worker_id):
            bar(len(state["finished"]), max(counts["total"], len(state["finished"])))

        self._callback = Callback(start_state=start_state, posttask=posttask)

    def __enter__(self):
        return self._callback.__enter__()

    def __exit__(self, *exc):
        return self._callback.__exit__(*exc)


#: Seconds to wait for a dask.distributed scheduler to answer before giving up.
SCHEDULER_TIMEOUT = 5


def _client(address: str):
    """A dask.distributed Client for `address`, or a CLIError within SCHEDULER_TIMEOUT s."""
    try:
        from distributed import Client
    except ImportError:
        raise CLIError("--scheduler needs dask.distributed: "
                       "pip install 'napari-moire[distributed]'") from None
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        detail = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise CLIError(f"cannot reach the dask scheduler at {address!r} within "
                       f"{SCHEDULER_TIMEOUT} s ({detail}); check the address and that the "
                       "scheduler runs") from None


def _read_folder(folder, args) -> tuple[list, list]:
    """The images under `folder` (as identify reads a gallery folder) and their names."""
    from .matching import image_files

    folder = Path(folder)
    if not folder.exists():
        raise CLIError(f"{shown_path(folder)}: no such folder")
    files = image_files(folder)
    return ([_read(p, args) for p in files],
            [p.relative_to(folder).as_posix() for p in files])


def _match_options(args) -> dict:
    return dict(method=args.method, average=args.average, tolerance=args.tolerance,
                max_shift=args.max_shift, max_rotation=args.max_rotation, far=args.far,
                threshold=args.threshold, density=args.density)


def _write_ranking(rows: list[dict], args, out: OutputFile | None) -> None:
    """The ranking as CSV, or JSON (--json or an --out ending in .json), to stdout or `out`.

    A score that is not a number (a blank probe) is JSON null and an empty CSV field.
    """
    import csv
    from io import StringIO

    rows = _finite(rows)
    if args.json or (out is not None and out.path.suffix.lower() == ".json"):
        text = _json(rows) + "\n"
    else:
        buffer = StringIO()
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        text = buffer.getvalue()
    if out is None:
        print(text, end="")
        return
    with out.writing() as temporary:
        temporary.write_text(text, encoding="utf-8")


def cmd_identify(args) -> int:
    from . import identify, identify_many

    probe_path = Path(args.probe)
    if (args.workers is not None or args.scheduler) and not probe_path.is_dir():
        raise CLIError("--workers and --scheduler are for a folder of probes; "
                       f"{shown_path(probe_path)} is one file")
    gallery, names = _read_folder(args.gallery, args)
    top = len(names) if args.top is None else args.top
    out = None if args.out is None else _output(args, args.out)  # refused before the work
    if probe_path.is_dir():
        probes, probe_names = _read_folder(probe_path, args)
        options = dict(scheduler="processes", num_workers=args.workers, progress=False,
                       **_match_options(args))
        if args.scheduler:
            with _client(args.scheduler) as client:
                batch = identify_many(probes, gallery, args.angle, client=client, **options)
        else:
            with _DaskProgress("dask tasks"):
                batch = identify_many(probes, gallery, args.angle, **options)
        rows = batch.to_records(top, probe_names, names)
        best = batch.is_match[np.arange(len(probes)), batch.best]
        matched = batch.is_match
    else:
        result = identify(_read(probe_path, args), gallery, args.angle,
                          progress=_text_progress("gallery images"), **_match_options(args))
        rows = result.to_records(top, probe=probe_path.name, names=names)
        best, matched = result.is_match[result.order[:1]], result.is_match
    _write_ranking(rows, args, out)
    if out is not None:
        print(f"{int(best.sum())}/{len(best)} probe(s) matched a gallery image; "
              f"ranking written to {out.name}")
    return EXIT_OK if np.any(matched) else EXIT_NO_RINGS


def cmd_noise_experiment(args) -> int:
    from . import noise_experiment, plot_noise_experiment
    from .matching import SIGMA_PER_PAPER_LEVEL

    if args.gallery is None:
        from .samples import face_set

        faces = face_set()
        gallery, names = faces.gallery, faces.names
    else:
        gallery, names = _read_folder(args.gallery, args)
    try:
        sigmas = [float(v) for v in args.sigmas.split(",") if v.strip()]
    except ValueError:
        raise CLIError(
            f"--sigmas must be numbers separated by commas, got {args.sigmas!r}") from None
    figure = _output(args, args.out)
    result = noise_experiment(gallery, args.probe, sigmas, range(args.seeds), args.angle,
                              progress=_text_progress("noisy probes"), **_match_options(args))
    with figure.writing() as temporary:
        plot_noise_experiment(result, temporary, title=f"{names[args.probe]} + noise vs "
                              f"{len(gallery)} gallery images")
    rows = result.table()
    if args.json:
        _print_json({"probe": names[args.probe], "method": result.method, "levels": rows,
                     "plot": str(figure.path)})
    else:
        print(f"probe {names[args.probe]} against {len(gallery)} images, {args.seeds} seed(s) "
              "per level; paper level = sigma / 1.47 (an assumption)")
        print(" sigma  level  true score  best other  threshold  rank-1  true match")
        for r in rows:
            print(f"{r['sigma']:6.1f} {r['sigma'] / SIGMA_PER_PAPER_LEVEL:6.1f} "
                  f"{r['true_score']:11.3f} {r['best_other_score']:11.3f} "
                  f"{r['threshold']:10.3f} {r['rank1']:6.0%} {r['true_match_rate']:10.0%}")
        print(f"plot written to {figure.name}")
    return EXIT_OK


def _count(minimum: int):
    """An argparse type: an integer of at least `minimum`."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        return value

    return parse


_SCHEDULER_HELP = ("address of a dask.distributed scheduler (tcp://host:8786) to compute on; "
                   "a trust boundary: dask exchanges pickled data, so connect only to a "
                   f"cluster you control (gives up after {SCHEDULER_TIMEOUT} s)")


def _add_page(parser) -> None:
    parser.add_argument("--page", type=_count(0), default=None,
                        help="page of a multi-page TIFF, from 0 (required for one)")


def _add_estimator(parser, function, choices) -> None:
    """``--estimator`` and ``--threshold`` of `function`, with its defaults."""
    from .hough import THRESHOLDS

    parser.add_argument("--estimator", choices=choices, default=_default(function, "estimator"),
                        help="how the ring centre is estimated, from the paper's accumulator "
                             "peak to the fit on dots known apart (default: %(default)s)")
    defaults = ", ".join(f"{name} {value:g}" for name, value in THRESHOLDS.items())
    parser.add_argument("--threshold", type=float, default=_default(function, "threshold"),
                        help="least number of local lines crossing at a centre, for the "
                             f"Hough-based estimators (default: the estimator's: {defaults})")


def _add_match_options(parser) -> None:
    from .matching import DEFAULT_FAR, PAIRS_THRESHOLD, match

    defaults = {name: p.default for name, p in inspect.signature(match).parameters.items()}
    parser.add_argument("--angle", type=float, default=defaults["angle"],
                        help="Moiré rotation, degrees, counter-clockwise (default: %(default)s)")
    parser.add_argument("--method", choices=("pairs", "paper"), default=defaults["method"],
                        help="decision: ring pairs beyond chance as strong as a noisy copy's, "
                        "or the paper's accumulator count (default: %(default)s)")
    parser.add_argument("--far", type=float, default=DEFAULT_FAR,
                        help="false-accept rate of the pairs decision: the largest p-value "
                        "of the rings under the shifted-away null (default: %(default)s)")
    parser.add_argument("--density", type=float, default=defaults["density"],
                        help="dot density (default: %(default)s)")
    parser.add_argument("--average", type=int, default=None,
                        help="mean-filter size before the Laplacian, px (default: 3)")
    parser.add_argument("--tolerance", type=float, default=defaults["tolerance"],
                        help="partner distance scale, px (default: %(default)s)")
    parser.add_argument("--max-shift", type=int, default=defaults["max_shift"],
                        help="largest shift searched, px (default: %(default)s)")
    parser.add_argument("--max-rotation", type=float, default=defaults["max_rotation"],
                        help="largest rotation searched, degrees (default: %(default)s)")
    parser.add_argument("--threshold", type=float, default=None,
                        help=f"least share of a noisy copy's ring pairs for a pairs match "
                        f"(default: {PAIRS_THRESHOLD}), or lines for paper (default: 25 per "
                        "64 windows that hold dots)")


def _add_demo(sub) -> None:
    """`napari-moire demo`."""
    demo = sub.add_parser("demo", help="run the whole pipeline on bundled samples")
    demo.add_argument("--out", default="napari-moire-demo",
                      help="folder for the figure (default: %(default)s)")
    demo.add_argument("--seeds", type=int, default=10,
                      help="random-dot scenes per disparity (default: %(default)s)")
    demo.add_argument("--force", action="store_true", help="overwrite an existing figure")
    demo.set_defaults(run=cmd_demo)


def _add_disparity(sub) -> None:
    """`napari-moire disparity LEFT RIGHT`."""
    from . import measure_disparity, to_dots
    from .hough import ESTIMATORS

    disp = sub.add_parser("disparity", help="disparity of a stereo pair of image files")
    disp.add_argument("left", help="left image file: a dot image (two values, the rarer one "
                      "marks the dots) or any gray or RGB image")
    disp.add_argument("right", help="right image file, of the left one's size")
    disp.add_argument("--angle", type=float, default=_default(measure_disparity, "angle"),
                      help="rotation in degrees, counter-clockwise (default: %(default)s)")
    disp.add_argument("--density", type=float, default=_default(measure_disparity, "density"),
                      help="dot density for gray images (default: %(default)s)")
    disp.add_argument("--average", type=int, default=_default(to_dots, "average"),
                      help="mean-filter size before the Laplacian, px (default: %(default)s, "
                           "off)")
    disp.add_argument("--equalize", action="store_true", help="equalise histograms first")
    _add_estimator(disp, measure_disparity, ESTIMATORS)
    _add_page(disp)
    disp.add_argument("--json", action="store_true", help="print JSON")
    disp.set_defaults(run=cmd_disparity)


def _add_center(sub) -> None:
    """`napari-moire center IMAGE`."""
    from . import find_ring_centers, to_dots
    from .hough import IMAGE_ESTIMATORS

    center = sub.add_parser("center", help="ring centres of a Moiré (superimposed) image file")
    center.add_argument("image", help="a dot image (two values, the rarer one marks the dots, "
                        "e.g. 0/255) or a gray image")
    center.add_argument("--angle", type=float, default=_default(find_ring_centers, "angle"),
                        help="the rotation that made the image, degrees, if known")
    center.add_argument("--max-centers", type=int,
                        default=_default(find_ring_centers, "max_centers"),
                        help="ring systems to report (default: %(default)s)")
    _add_estimator(center, find_ring_centers, IMAGE_ESTIMATORS)
    center.add_argument("--density", type=float, default=_default(to_dots, "density"),
                        help="dot density for gray images (default: %(default)s)")
    _add_page(center)
    center.add_argument("--json", action="store_true", help="print JSON")
    center.set_defaults(run=cmd_center)


def _add_disparity_map(sub) -> None:
    """`napari-moire disparity-map LEFT RIGHT --out MAP.tif`."""
    from .stereo import METHODS, REFINEMENTS, disparity_map

    dmap = sub.add_parser("disparity-map",
                          help="disparity map of a rectified stereo pair (float32 TIFF)")
    dmap.add_argument("left", help="left image file")
    dmap.add_argument("right", help="right image file")
    dmap.add_argument("--out", required=True,
                      help="output .tif: the disparity map (float32, NaN where invalid)")
    dmap.add_argument("--max-disparity", type=int,
                      default=_default(disparity_map, "max_disparity"),
                      help="largest disparity searched, px (default: %(default)s)")
    dmap.add_argument("--min-disparity", type=int,
                      default=_default(disparity_map, "min_disparity"),
                      help="smallest disparity searched, px (default: %(default)s)")
    dmap.add_argument("--method", choices=METHODS, default=_default(disparity_map, "method"),
                      help="per pixel (sgbm) or one Moiré value per tile (default: %(default)s)")
    dmap.add_argument("--refine", choices=REFINEMENTS, default=_default(disparity_map, "refine"),
                      help="sub-pixel refinement of the per-pixel map (default: %(default)s)")
    dmap.add_argument("--angle", type=float, default=_default(disparity_map, "angle"),
                      help="Moiré rotation, degrees, counter-clockwise (default: %(default)s)")
    dmap.add_argument("--min-confidence", type=float,
                      default=_default(disparity_map, "min_confidence"),
                      help="NaN where the confidence (probability of an error under 1 px) is "
                           "below this (default: %(default)s)")
    dmap.add_argument("--tile", type=_count(1), default=_default(disparity_map, "tile"),
                      help="tile side for --method tiles, px (default: %(default)s)")
    dmap.add_argument("--confidence", default=None, help="also write the confidence (.tif)")
    dmap.add_argument("--depth", default=None,
                      help="also write the depth (.tif, unit of --baseline); needs the camera")
    dmap.add_argument("--focal-px", type=float, default=None, help="focal length, px")
    dmap.add_argument("--baseline", type=float, default=None, help="baseline (e.g. mm)")
    dmap.add_argument("--doffs", type=float, default=0.0,
                      help="disparity offset of the principal points, px (default: %(default)s)")
    dmap.add_argument("--chunks", type=_count(1), default=None,
                      help="compute with dask, in blocks of this many px")
    dmap.add_argument("--scheduler", default=None, help=_SCHEDULER_HELP)
    _add_page(dmap)
    dmap.add_argument("--force", action="store_true", help="overwrite an existing output")
    dmap.add_argument("--json", action="store_true", help="print a JSON summary")
    dmap.set_defaults(run=cmd_disparity_map)


def _add_identify(sub) -> None:
    """`napari-moire identify PROBE GALLERY`."""
    ident = sub.add_parser("identify", help="rank a gallery folder by Moiré similarity to a "
                           "probe (CSV or JSON ranking)")
    ident.add_argument("probe", help="probe image file, or a folder of probes (ranked in "
                       "parallel with dask)")
    ident.add_argument("gallery", help="folder of gallery images (sub-folders too), all of "
                       "the probe's size")
    _add_match_options(ident)
    ident.add_argument("--top", type=_count(1), default=None,
                       help="rows per probe (default: the whole gallery)")
    ident.add_argument("--workers", type=_count(1), default=None,
                       help="local processes for a folder of probes (default: one per core)")
    ident.add_argument("--scheduler", default=None,
                       help=f"for a folder of probes: {_SCHEDULER_HELP}")
    ident.add_argument("--out", default=None,
                       help="write the ranking to this file (.json: JSON) instead of stdout")
    ident.add_argument("--force", action="store_true", help="overwrite an existing --out")
    ident.add_argument("--json", action="store_true", help="JSON instead of CSV")
    ident.set_defaults(run=cmd_identify)


def _add_noise_experiment(sub) -> None:
    """`napari-moire noise-experiment [GALLERY]`."""
    noise = sub.add_parser("noise-experiment",
                           help="the paper's Figs. 10-11: scores as a probe gets noisier")
    noise.add_argument("gallery", nargs="?", default=None,
                       help="folder of gallery images (default: the five sample faces)")
    noise.add_argument("--probe", type=int, default=0,
                       help="gallery index of the image made noisy (default: %(default)s)")
    noise.add_argument("--sigmas", default="0,5,10,20,30,40,60,80",
                       help="Gaussian noise levels, gray levels (default: %(default)s)")
    noise.add_argument("--seeds", type=int, default=3,
                       help="noisy probes per level (default: %(default)s)")
    _add_match_options(noise)
    noise.add_argument("--out", default="noise_experiment.png",
                       help="PNG plot (default: %(default)s)")
    noise.add_argument("--force", action="store_true", help="overwrite an existing plot")
    noise.add_argument("--json", action="store_true", help="print the table as JSON")
    noise.set_defaults(run=cmd_noise_experiment)


def cmd_warm_up(args) -> int:
    import time

    from . import _compiled

    _compiled.on_slow_compile = None  # asked for: no notice
    start = time.perf_counter()
    _compiled.warm_up(*args.functions)
    print(f"compiled loops of {', '.join(args.functions) or 'every function'} ready in "
          f"{time.perf_counter() - start:.1f} s (numba's cache keeps them for later runs)")
    return EXIT_OK


def _add_warm_up(sub) -> None:
    """`napari-moire warm-up`."""
    from ._compiled import WARM_UPS

    warm = sub.add_parser(
        "warm-up", help="compile the numba loops now (done once after an install; the "
                        "first run of a command does it otherwise)")
    warm.add_argument("functions", nargs="*", metavar="FUNCTION",
                      help=f"only these: {', '.join(WARM_UPS)} (default: all)")
    warm.set_defaults(run=cmd_warm_up)


def _first_run_notice() -> None:
    """Said on a terminal (as the progress is), not into a script's log."""
    if not _is_terminal():
        return
    print("napari-moire: compiling its numba loops, once after an install (tens of seconds; "
          "`napari-moire warm-up` does it ahead); later runs load them from numba's cache",
          file=sys.stderr, flush=True)


def _add_gui(sub) -> None:
    """`napari-moire gui`."""
    from .samples import SAMPLES

    gui = sub.add_parser("gui", help="open napari with a sample and the pipeline widget docked")
    gui.add_argument("--sample", default="two_regions", choices=[*SAMPLES, "none"],
                     help="sample to load (default: %(default)s)")
    gui.set_defaults(run=cmd_gui)


#: The subcommands, in the order of ``napari-moire --help``: each adds its parser.
COMMANDS = (_add_demo, _add_disparity, _add_center, _add_disparity_map, _add_identify,
            _add_noise_experiment, _add_warm_up, _add_gui)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="napari-moire",
        description="Disparity, depth and matching from circular Moiré patterns.",
        epilog="Exit codes: 0 done, 2 bad input, 3 no rings found, 130 interrupted.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add_command in COMMANDS:
        add_command(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split("\n"))


def _interrupted(exc: BaseException | None) -> bool:
    """Whether `exc` is a Ctrl-C or stems from one: a Ctrl-C that lands while a compiled
    loop calls back into Python (numba unpickling a constant) reaches us as a
    ``SystemError`` caused by the ``KeyboardInterrupt``."""
    while exc is not None:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.outputs = []
    code = EXIT_BAD_INPUT
    from . import _compiled

    _compiled.on_slow_compile = _first_run_notice
    try:
        code = args.run(args)
        return code
    except (KeyboardInterrupt, SystemError) as exc:
        if not _interrupted(exc):
            raise
        print("napari-moire: interrupted; nothing was written", file=sys.stderr)
        code = EXIT_INTERRUPTED
        return code
    except (CLIError, ValueError, TypeError) as exc:
        print(f"napari-moire: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        print("napari-moire: error: not enough memory for these images; crop or downscale "
              "them (or use disparity-map --chunks)", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # e.g. the output folder is read-only or the disk is full
        print(f"napari-moire: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        _compiled.on_slow_compile = None
        if code not in (EXIT_OK, EXIT_NO_RINGS):
            for output in args.outputs:
                output.discard()


if __name__ == "__main__":
    sys.exit(main())
