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
    """Read a 2-D image file (PNG, TIFF, PGM, JPEG, ...); RGB(A) stays RGB(A)."""
    path = Path(path)
    if not path.exists():
        raise CLIError(f"{path}: no such file")
    if not path.is_file():
        raise CLIError(f"{path}: not a file")
    import imageio.v3 as iio

    try:
        image = np.asarray(iio.imread(path))
    except Exception as exc:  # imageio raises many types for undecodable files
        raise CLIError(f"{path}: cannot read it as an image ({type(exc).__name__}: {exc})") from None
    if image.dtype == object or image.size == 0:
        raise CLIError(f"{path}: not an image with pixel data")
    if image.ndim == 3 and image.shape[-1] not in (3, 4):
        raise CLIError(
            f"{path}: holds a stack of shape {image.shape}; pass one 2-D image"
        )
    if image.ndim not in (2, 3):
        raise CLIError(f"{path}: expected a 2-D image, got shape {image.shape}")
    return image


def new_output(path, force: bool) -> Path:
    """`path` as a Path, refusing to overwrite an existing file unless `force`."""
    path = Path(path)
    if path.exists() and not force:
        raise CLIError(f"{path} exists; choose another name or pass --force to overwrite it")
    path.parent.mkdir(parents=True, exist_ok=True)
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
        print(f"support    {result.score:.1f} lines, {result.support} dot pairs "
              f"(chance {result.chance:.0f})")
    else:
        print(f"no rings found: {result.reason}")
    return EXIT_OK if result.found else EXIT_NO_RINGS


def cmd_center(args) -> int:
    from . import find_ring_centers, to_dots

    image = read_image(args.image)
    values = np.unique(image)
    if len(values) == 1:
        raise CLIError(f"{args.image}: the image is blank (every pixel is {values[0]})")
    binary = image.ndim == 2 and len(values) == 2
    dots = image == values.max() if binary else to_dots(image, density=args.density)
    result = find_ring_centers(dots, max_centers=args.max_centers, threshold=args.threshold,
                               angle=args.angle)
    if args.json:
        _print_json({
            "centers_row_col": result.centers.tolist(),
            "scores": result.scores.tolist(),
            "support": result.support.tolist(),
            "rotations": [_number(v) for v in result.rotations],
            "reason": result.reason,
        })
    elif result.found:
        for (r, c), s, n in zip(result.centers, result.scores, result.support, strict=True):
            print(f"centre  row {r:8.2f}  col {c:8.2f}  score {s:6.1f} lines  {n} dot pairs")
    else:
        print(f"no rings found: {result.reason}")
    return EXIT_OK if result.found else EXIT_NO_RINGS


def cmd_demo(args) -> int:
    from ._demo import run_demo

    out = Path(args.out)
    figure = new_output(out / "moire_demo.png", args.force)
    run_demo(figure, seeds=args.seeds)
    return EXIT_OK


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
    center.add_argument("image", help="a dot image (0/1 or 0/255) or a gray image")
    center.add_argument("--angle", type=float, default=None,
                        help="the rotation that made the image, degrees, if known")
    center.add_argument("--max-centers", type=int, default=1, help="ring systems to report")
    center.add_argument("--threshold", type=float, default=25.0,
                        help="least number of crossing lines (default: %(default)s)")
    center.add_argument("--density", type=float, default=0.05,
                        help="dot density for gray images (default: %(default)s)")
    center.add_argument("--json", action="store_true", help="print JSON")
    center.set_defaults(run=cmd_center)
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


if __name__ == "__main__":
    sys.exit(main())
