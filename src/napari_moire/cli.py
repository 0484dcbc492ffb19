"""The ``napari-moire`` command: the Moiré pipeline from a shell, no napari needed.

Exit codes: 0 done; 2 bad usage or input (missing/unreadable file, bad
parameter, output exists without ``--force``); 3 ran, but no rings were found.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

EXIT_OK, EXIT_BAD_INPUT, EXIT_NO_RINGS = 0, 2, 3


class CLIError(Exception):
    """A problem the user can fix; printed without a traceback, exit code 2."""


def read_image(path) -> np.ndarray:
    """Read a 2-D image file (PNG, TIFF, PGM, JPEG, ...); RGB(A) stays RGB(A).

    Gray + alpha images (two channels) give their gray channel. Anything that is
    not one decodable 2-D image raises :class:`CLIError` with the reason.
    """
    path = Path(path)
    if not path.exists():
        raise CLIError(f"{path}: no such file")
    if not path.is_file():
        raise CLIError(f"{path}: not a file")
    import imageio.v3 as iio

    if path.stat().st_size == 0:
        raise CLIError(f"{path}: the file is empty (0 bytes)")
    try:
        image = np.asarray(iio.imread(path))
    except Exception as exc:  # imageio raises many types for undecodable files
        detail = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        if "Could not find a backend" in detail:  # imageio's words for "unknown contents"
            detail = "no image reader recognises its contents"
        raise CLIError(
            f"{path}: cannot read it as an image; is it damaged, or not an image file? "
            f"({detail})"
        ) from None
    if image.dtype == object or image.size == 0:
        raise CLIError(f"{path}: not an image with pixel data")
    if image.ndim == 3 and image.shape[0] in (3, 4) and _samples_first(path):
        image = np.moveaxis(image, 0, -1)  # a TIFF with separate colour planes is RGB(A)
    if image.ndim == 3 and image.shape[-1] == 2:  # gray + alpha
        image = image[..., 0]
    if image.ndim == 3 and image.shape[-1] not in (3, 4):
        raise CLIError(
            f"{path}: holds a stack of shape {image.shape}; pass one 2-D image"
        )
    if image.ndim not in (2, 3):
        raise CLIError(f"{path}: expected a 2-D image, got shape {image.shape}")
    return image


def _samples_first(path: Path) -> bool:
    """Whether a TIFF stores colour samples as separate planes before rows and columns."""
    if path.suffix.lower() not in (".tif", ".tiff"):
        return False
    import tifffile

    try:
        with tifffile.TiffFile(path) as tif:
            return tif.series[0].axes.startswith("S")
    except Exception:  # not readable by tifffile: imageio read it, so keep its layout
        return False


def new_output(path, force: bool) -> Path:
    """`path` as a Path, refusing to overwrite an existing file unless `force`."""
    path = Path(path)
    if path.is_dir():
        raise CLIError(f"{path} is a folder; give a file name for the output")
    if path.exists() and not force:
        raise CLIError(f"{path} exists; choose another name or pass --force to overwrite it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CLIError(f"cannot create the folder {path.parent}: {exc.strerror or exc}") from None
    return path


def _number(value) -> float | None:
    value = float(value)
    return None if math.isnan(value) else value


def _print_json(payload) -> None:
    print(json.dumps(payload, indent=2))


def _disparity_payload(result) -> dict:
    payload = {
        "disparity": _number(result.disparity),
        "vector_row_col": [_number(v) for v in result.vector],
        "center_row_col": [_number(v) for v in result.center],
        "score": _number(result.score),
        "support": result.support,
        "chance": _number(result.chance),
        "significance": _number(result.significance),
        "confidence": _number(result.confidence),
        "found": result.found,
        "reason": result.reason,
        "angle": result.angle,
    }
    return payload


def cmd_disparity(args) -> int:
    from . import measure_disparity

    left = read_image(args.left)
    right = read_image(args.right)
    result = measure_disparity(left, right, angle=args.angle, density=args.density,
                               average=args.average, equalize=args.equalize)
    if args.json:
        _print_json(_disparity_payload(result))
    elif result.found:
        dr, dc = result.vector
        print(f"disparity  {result.disparity:+.3f} px  (vector row {dr:+.3f}, col {dc:+.3f})")
        print(f"centre     row {result.center[0]:.2f}, col {result.center[1]:.2f}")
        print(f"support    {result.support} dot pairs, {result.chance:.0f} by chance "
              f"({result.significance:.0f} sd); confidence {result.confidence:.2f}")
    else:
        print(f"no rings found: {result.reason}")
    return EXIT_OK if result.found else EXIT_NO_RINGS


def cmd_center(args) -> int:
    from . import find_ring_centers, to_dots
    from ._validate import as_gray_image

    image = as_gray_image(read_image(args.image), str(args.image))
    values, counts = np.unique(image, return_counts=True)
    if len(values) == 1:
        raise CLIError(f"{args.image}: the image is blank (every pixel is {values[0]:g})")
    if len(values) == 2:  # a dot image: the rarer value marks the dots (white or black dots)
        dots = image == values[np.argmin(counts)]
    else:
        dots = to_dots(image, density=args.density)
    result = find_ring_centers(dots, max_centers=args.max_centers, threshold=args.threshold,
                               angle=args.angle)
    if args.json:
        _print_json({
            "centers_row_col": result.centers.tolist(),
            "scores": result.scores.tolist(),
            "support": result.support.tolist(),
            "chance": result.chance.tolist(),
            "rotations": [_number(v) for v in result.rotations],
            "reason": result.reason,
        })
    elif result.found:
        for (r, c), s, n in zip(result.centers, result.scores, result.support, strict=True):
            print(f"centre  row {r:8.2f}  col {c:8.2f}  score {s:6.1f} lines  {n} dot pairs")
    else:
        print(f"no rings found: {result.reason}")
    return EXIT_OK if result.found else EXIT_NO_RINGS


def cmd_disparity_map(args) -> int:
    from .stereo import disparity_map

    left = read_image(args.left)
    right = read_image(args.right)
    out = new_output(args.out, args.force)
    options = dict(tile=args.tile, max_disparity=args.max_disparity,
                   min_disparity=args.min_disparity, angle=args.angle, dots=args.dots,
                   min_confidence=args.min_confidence)

    if args.scheduler or args.chunks:
        chunks = args.chunks or 4 * args.tile
        lazy = disparity_map(left, right, chunks=chunks, **options)
        if args.scheduler:
            from distributed import Client, progress

            with Client(args.scheduler) as client:
                futures = client.compute([lazy.disparity, lazy.tile_valid])
                progress(futures, file=sys.stderr)
                print(file=sys.stderr)
                client.gather(futures)
                result = lazy.compute()
        else:
            from dask.diagnostics import ProgressBar

            with ProgressBar(out=sys.stderr):
                result = lazy.compute()
    else:
        result = disparity_map(left, right, progress=_text_progress("tiles"), **options)
    import tifffile

    tifffile.imwrite(out, np.asarray(result.disparity, dtype=np.float32))
    valid = np.asarray(result.tile_valid)
    summary = {
        "out": str(out),
        "tiles": int(valid.size),
        "valid_tiles": int(valid.sum()),
        "median_disparity": _number(np.median(result.tile_disparity[valid]))
        if valid.any() else None,
    }
    if args.json:
        _print_json(summary)
    else:
        median = summary["median_disparity"]
        print(f"{summary['valid_tiles']}/{summary['tiles']} tiles valid"
              + (f", median disparity {median:.2f} px" if median is not None else "")
              + f"; map written to {out}")
    return EXIT_OK if valid.any() else EXIT_NO_RINGS


def cmd_demo(args) -> int:
    from ._demo import run_demo
    from ._validate import check_int

    seeds = check_int(args.seeds, "--seeds", minimum=1)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CLIError(f"--out {out} is a file; give a folder for the figure")
    figure = new_output(out / "moire_demo.png", args.force)
    run_demo(figure, seeds=seeds)
    return EXIT_OK


def cmd_gui(args) -> int:
    from ._widgets._launch import check_display

    try:
        check_display()  # before Qt: without a display it aborts the process
    except RuntimeError as exc:
        raise CLIError(str(exc)) from None
    try:
        import napari  # noqa: F401

        from ._widgets._launch import launch_gui
    except ImportError as exc:
        raise CLIError(f"the GUI needs napari ({exc}); pip install 'napari-moire[all]'") from None
    launch_gui(args.sample)
    return EXIT_OK


def _text_progress(unit: str):
    """A ``progress(done, total)`` callback drawing a bar on stderr."""

    def bar(done, total):
        filled = done * 40 // total
        print(f"\r[{'#' * filled}{'.' * (40 - filled)}] {done}/{total} {unit}", end="",
              file=sys.stderr, flush=True)
        if done == total:
            print(file=sys.stderr)

    return bar


def _read_folder(folder) -> tuple[list, list]:
    """The images under `folder` (as identify reads a gallery folder) and their names."""
    from .similarity import image_files

    folder = Path(folder)
    if not folder.exists():
        raise CLIError(f"{folder}: no such folder")
    files = image_files(folder)
    return [read_image(p) for p in files], [p.relative_to(folder).as_posix() for p in files]


def _match_options(args) -> dict:
    return dict(method=args.method, average=args.average, tolerance=args.tolerance,
                max_shift=args.max_shift, max_rotation=args.max_rotation,
                threshold=args.threshold, density=args.density)


def _write_ranking(rows: list[dict], args) -> None:
    """The ranking as CSV, or JSON (--json or an --out ending in .json), to stdout or --out."""
    import csv
    import io

    as_json = args.json or (args.out is not None and Path(args.out).suffix.lower() == ".json")
    if as_json:
        text = json.dumps(rows, indent=2) + "\n"
    else:
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        text = buffer.getvalue()
    if args.out is None:
        print(text, end="")
        return
    out = new_output(args.out, args.force)
    out.write_text(text, encoding="utf-8")


def cmd_identify(args) -> int:
    from . import identify, identify_many

    gallery, names = _read_folder(args.gallery)
    top = len(names) if args.top is None else args.top
    if top < 1:
        raise CLIError("--top must be at least 1")
    if args.out is not None:
        new_output(args.out, args.force)  # refuse before the work, not after it
    probe_path = Path(args.probe)
    if probe_path.is_dir():
        probes, probe_names = _read_folder(probe_path)
        batch = identify_many(probes, gallery, args.angle, scheduler="processes",
                              num_workers=args.workers, client=args.scheduler, progress=True,
                              **_match_options(args))
        rankings = [(probe_names[i], batch.order[i], batch.scores[i], batch.is_match[i])
                    for i in range(len(probes))]
    else:
        result = identify(read_image(probe_path), gallery, args.angle,
                          progress=_text_progress("gallery images"), **_match_options(args))
        rankings = [(probe_path.name, result.order, result.scores, result.is_match)]
    rows = [{"probe": probe, "rank": rank + 1, "gallery": names[k],
             "score": round(float(scores[k]), 6), "is_match": bool(matched[k])}
            for probe, order, scores, matched in rankings
            for rank, k in enumerate(order[:top])]
    _write_ranking(rows, args)
    if args.out is not None:
        identified = sum(bool(matched[order[0]]) for _, order, _, matched in rankings)
        print(f"{identified}/{len(rankings)} probe(s) matched a gallery image; "
              f"ranking written to {args.out}")
    any_match = any(bool(np.any(matched)) for *_, matched in rankings)
    return EXIT_OK if any_match else EXIT_NO_RINGS


def cmd_noise_experiment(args) -> int:
    from . import noise_experiment, plot_noise_experiment
    from .similarity import SIGMA_PER_PAPER_LEVEL

    if args.gallery is None:
        from .samples import face_set

        faces = face_set()
        gallery, names = faces.gallery, faces.names
    else:
        gallery, names = _read_folder(args.gallery)
    try:
        sigmas = [float(v) for v in args.sigmas.split(",") if v.strip()]
    except ValueError:
        raise CLIError(
            f"--sigmas must be numbers separated by commas, got {args.sigmas!r}") from None
    figure = new_output(args.out, args.force)
    result = noise_experiment(gallery, args.probe, sigmas, range(args.seeds), args.angle,
                              progress=_text_progress("noisy probes"), **_match_options(args))
    plot_noise_experiment(result, figure,
                          title=f"{names[args.probe]} + noise vs {len(gallery)} gallery images")
    rows = result.table()
    if args.json:
        _print_json({"probe": names[args.probe], "method": result.method, "levels": rows,
                     "plot": str(figure)})
    else:
        print(f"probe {names[args.probe]} against {len(gallery)} images, {args.seeds} seed(s) "
              "per level; paper level = sigma / 1.47 (an assumption)")
        print(" sigma  level  true score  best other  threshold  rank-1  true match")
        for r in rows:
            print(f"{r['sigma']:6.1f} {r['sigma'] / SIGMA_PER_PAPER_LEVEL:6.1f} "
                  f"{r['true_score']:11.3f} {r['best_other_score']:11.3f} "
                  f"{r['threshold']:10.3f} {r['rank1']:6.0%} {r['true_match_rate']:10.0%}")
        print(f"plot written to {figure}")
    return EXIT_OK


def _add_match_options(parser) -> None:
    parser.add_argument("--angle", type=float, default=3.0,
                        help="Moiré rotation, degrees, counter-clockwise (default: %(default)s)")
    parser.add_argument("--method", choices=("pairs", "paper"), default="pairs",
                        help="score: ring pairs beyond chance, or the paper's accumulator "
                        "count (default: %(default)s)")
    parser.add_argument("--density", type=float, default=0.05,
                        help="dot density (default: %(default)s)")
    parser.add_argument("--average", type=int, default=None,
                        help="mean-filter size before the Laplacian, px (default: 3 for "
                        "pairs, 0 for paper)")
    parser.add_argument("--tolerance", type=float, default=1.5,
                        help="partner distance scale, px (default: %(default)s)")
    parser.add_argument("--max-shift", type=int, default=2,
                        help="largest shift searched, px (default: %(default)s)")
    parser.add_argument("--max-rotation", type=float, default=2.0,
                        help="largest rotation searched, degrees (default: %(default)s)")
    parser.add_argument("--threshold", type=float, default=None,
                        help="least score for a match (default: 0.3 for pairs; 25 lines "
                        "per 64 windows for paper)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="napari-moire",
        description="Disparity, depth and matching from circular Moiré patterns.",
        epilog="Exit codes: 0 done, 2 bad input, 3 no rings found.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    demo = sub.add_parser("demo", help="run the whole pipeline on bundled samples")
    demo.add_argument("--out", default="napari-moire-demo",
                      help="folder for the figure (default: %(default)s)")
    demo.add_argument("--seeds", type=int, default=10,
                      help="random-dot scenes per disparity (default: %(default)s)")
    demo.add_argument("--force", action="store_true", help="overwrite an existing figure")
    demo.set_defaults(run=cmd_demo)

    disp = sub.add_parser("disparity", help="disparity of a stereo pair of image files")
    disp.add_argument("left", help="left image file")
    disp.add_argument("right", help="right image file")
    disp.add_argument("--angle", type=float, default=5.0,
                      help="rotation in degrees, counter-clockwise (default: %(default)s)")
    disp.add_argument("--density", type=float, default=0.05,
                      help="dot density for gray images (default: %(default)s)")
    disp.add_argument("--average", type=int, default=0,
                      help="mean-filter size before the Laplacian, px (default: off)")
    disp.add_argument("--equalize", action="store_true", help="equalise histograms first")
    disp.add_argument("--json", action="store_true", help="print JSON")
    disp.set_defaults(run=cmd_disparity)

    center = sub.add_parser("center", help="ring centres of a Moiré (superimposed) image file")
    center.add_argument("image", help="a dot image (two values, the rarer one marks the dots, "
                        "e.g. 0/255) or a gray image")
    center.add_argument("--angle", type=float, default=None,
                        help="the rotation that made the image, degrees, if known")
    center.add_argument("--max-centers", type=int, default=1, help="ring systems to report")
    center.add_argument("--threshold", type=float, default=5.0,
                        help="least number of crossing lines for a candidate centre; the dots "
                             "then confirm it (default: %(default)s; the paper's 25 misses "
                             "centres near the border)")
    center.add_argument("--density", type=float, default=0.05,
                        help="dot density for gray images (default: %(default)s)")
    center.add_argument("--json", action="store_true", help="print JSON")
    center.set_defaults(run=cmd_center)

    dmap = sub.add_parser("disparity-map",
                          help="disparity map of a rectified stereo pair (float32 TIFF)")
    dmap.add_argument("left", help="left image file")
    dmap.add_argument("right", help="right image file")
    dmap.add_argument("--out", required=True, help="output TIFF (float32, NaN where invalid)")
    dmap.add_argument("--tile", type=int, default=48, help="tile side, px (default: %(default)s)")
    dmap.add_argument("--max-disparity", type=int, default=64,
                      help="largest disparity searched, px (default: %(default)s)")
    dmap.add_argument("--min-disparity", type=int, default=0,
                      help="smallest disparity searched, px (default: %(default)s)")
    dmap.add_argument("--angle", type=float, default=5.0,
                      help="Moiré rotation, degrees, counter-clockwise (default: %(default)s)")
    from .stereo import DOT_METHODS

    dmap.add_argument("--dots", choices=DOT_METHODS, default=DOT_METHODS[0],
                      help="gray-to-dots conversion (default: %(default)s)")
    dmap.add_argument("--min-confidence", type=float, default=3.0,
                      help="least Moiré confidence for a valid tile (default: %(default)s)")
    dmap.add_argument("--chunks", type=int, default=None,
                      help="process with dask in chunks of about this many px")
    dmap.add_argument("--scheduler", default=None,
                      help="address of a dask.distributed scheduler to compute on")
    dmap.add_argument("--force", action="store_true", help="overwrite an existing output")
    dmap.add_argument("--json", action="store_true", help="print a JSON summary")
    dmap.set_defaults(run=cmd_disparity_map)

    ident = sub.add_parser("identify", help="rank a gallery folder by Moiré similarity to a "
                           "probe (CSV or JSON ranking)")
    ident.add_argument("probe", help="probe image file, or a folder of probes (ranked in "
                       "parallel with dask)")
    ident.add_argument("gallery", help="folder of gallery images (sub-folders too), all of "
                       "the probe's size")
    _add_match_options(ident)
    ident.add_argument("--top", type=int, default=None,
                       help="rows per probe (default: the whole gallery)")
    ident.add_argument("--workers", type=int, default=None,
                       help="local processes for a folder of probes (default: one per core)")
    ident.add_argument("--scheduler", default=None,
                       help="address of a dask.distributed scheduler, for a folder of probes")
    ident.add_argument("--out", default=None,
                       help="write the ranking to this file (.json: JSON) instead of stdout")
    ident.add_argument("--force", action="store_true", help="overwrite an existing --out")
    ident.add_argument("--json", action="store_true", help="JSON instead of CSV")
    ident.set_defaults(run=cmd_identify)

    noise = sub.add_parser("noise-experiment",
                           help="the paper's Figs. 10-11: scores as a probe gets noisier")
    noise.add_argument("gallery", nargs="?", default=None,
                       help="folder of gallery images (default: the five bundled ORL faces)")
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

    from .samples import SAMPLES

    gui = sub.add_parser("gui", help="open napari with a sample and the pipeline widget docked")
    gui.add_argument("--sample", default="two_regions", choices=[*SAMPLES, "none"],
                     help="sample to load (default: %(default)s)")
    gui.set_defaults(run=cmd_gui)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except CLIError as exc:
        print(f"napari-moire: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, TypeError) as exc:
        print(f"napari-moire: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        print("napari-moire: error: not enough memory for these images; crop or downscale "
              "them (or use disparity-map --chunks)", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # e.g. the output folder is read-only or the disk is full
        print(f"napari-moire: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
