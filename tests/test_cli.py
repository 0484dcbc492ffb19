"""The ``napari-moire`` command end to end: demo, disparity, center; exit codes 0 / 2 / 3."""

import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from napari_moire import random_dots, superimpose
from napari_moire.cli import CLIError, OutputFile, main
from napari_moire.geometry import fixed_point_from_disparity, image_center
from napari_moire.io import ImageFileError, read_image
from napari_moire.synthetic import random_dot_stereo_pair

tifffile = pytest.importorskip("tifffile")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A stereo pair (PNG and float TIFF), a Moiré image, and an unrelated image."""
    folder = tmp_path_factory.mktemp("images")
    left, right = random_dot_stereo_pair((128, 128), 3, seed=1)
    iio.imwrite(folder / "left.png", (left * 255).astype(np.uint8))
    iio.imwrite(folder / "right.png", (right * 255).astype(np.uint8))
    tifffile.imwrite(folder / "left.tif", left.astype(np.float32))
    tifffile.imwrite(folder / "right.tif", right.astype(np.float32))
    dots = random_dots((128, 128), seed=2)
    iio.imwrite(folder / "moire.png", (superimpose(dots, dots, 5.0, (50.0, 80.0)) * 255)
                .astype(np.uint8))
    iio.imwrite(folder / "other.png", (random_dots((128, 128), seed=12345) * 255)
                .astype(np.uint8))
    return folder


def run_json(argv, capsys):
    code = main([*argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("ext", ["png", "tif"])
def test_disparity_of_a_pair_of_files(files, ext, capsys):
    code, out = run_json(["disparity", str(files / f"left.{ext}"), str(files / f"right.{ext}")],
                         capsys)
    assert code == 0 and out["found"] is True and out["reason"].startswith("rings:")
    assert out["disparity"] == pytest.approx(3.0, abs=0.1)
    assert abs(out["vertical"]) < 0.1 and out["estimator"] == "pairs"
    c = image_center((128, 128))
    np.testing.assert_allclose([out["center_row"], out["center_col"]],
                               fixed_point_from_disparity((0, 3), 5, c), atol=1.5)


def test_disparity_prints_a_readable_answer(files, capsys):
    assert main(["disparity", str(files / "left.png"), str(files / "right.png")]) == 0
    out = capsys.readouterr().out
    match = re.match(r"disparity\s+([+-]\d+\.\d{3}) px", out)
    assert match and float(match.group(1)) == pytest.approx(3.0, abs=0.1)
    assert "centre     row" in out and "dots paired" in out


def test_center_of_a_moire_file(files, capsys):
    code, out = run_json(["center", str(files / "moire.png"), "--angle", "5"], capsys)
    assert code == 0 and out["reason"] == ""
    (centre,) = out["centers"]
    np.testing.assert_allclose([centre["center_row"], centre["center_col"]], [50.0, 80.0],
                               atol=0.5)
    assert centre["support"] > centre["chance"] and out["found"] is True


def test_no_rings_exit_3_with_json(files, capsys):
    code, out = run_json(["disparity", str(files / "left.png"), str(files / "other.png")], capsys)
    assert code == 3 and out["found"] is False and out["disparity"] is None and out["reason"]
    code, out = run_json(["center", str(files / "left.png")], capsys)
    assert code == 3 and out["centers"] == [] and out["reason"] and out["found"] is False


def test_center_of_large_random_dots_is_no_rings(tmp_path, capsys):
    # 512 px of random dots collect a chance accumulator peak above 25 lines; the CLI
    # still says "no rings" because the peak's dots pair no better than chance.
    iio.imwrite(tmp_path / "noise.png", (random_dots((512, 512), seed=11) * 255)
                .astype(np.uint8))
    assert main(["center", str(tmp_path / "noise.png")]) == 3
    assert "not significantly more" in capsys.readouterr().out


def test_missing_file_exit_2_with_a_clear_message(files, capsys):
    assert main(["disparity", str(files / "left.png"), str(files / "nope.png")]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"napari-moire: error: {files / 'nope.png'}: no such file"


def test_unreadable_file_exit_2(tmp_path, capsys):
    (tmp_path / "notes.png").write_text("not an image")
    assert main(["center", str(tmp_path / "notes.png")]) == 2
    err = capsys.readouterr().err
    assert "cannot read it as an image" in err and "Traceback" not in err


def test_demo_writes_the_figure_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--seeds", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "Single region (paper Table 1)" in printed and "figure:" in printed
    figure = iio.imread(out / "moire_demo.png")
    assert figure.ndim == 3 and figure.shape[0] > 200
    before = (out / "moire_demo.png").stat().st_mtime_ns
    assert main(["demo", "--seeds", "1", "--out", str(out)]) == 2
    assert "exists; choose another name or pass --force" in capsys.readouterr().err
    assert (out / "moire_demo.png").stat().st_mtime_ns == before  # untouched


def test_output_file_refuses_existing_files_and_folders(tmp_path):
    taken = tmp_path / "taken.png"
    taken.write_bytes(b"mine")
    with pytest.raises(CLIError, match="exists"):
        OutputFile(taken, force=False)
    assert OutputFile(taken, force=True).path == taken and taken.read_bytes() == b"mine"
    with pytest.raises(CLIError, match="is a folder"):
        OutputFile(tmp_path, force=True)
    assert OutputFile(tmp_path / "a" / "b.png", force=False).path.parent.is_dir()


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_read_image_keeps_gray_and_rgb_and_drops_alpha_of_gray(tmp_path, channels):
    image = (np.random.default_rng(0).random((20, 30, channels)) * 255).astype(np.uint8)
    iio.imwrite(tmp_path / "im.png", image if channels > 1 else image[..., 0])
    got = read_image(tmp_path / "im.png")
    expected = {1: (20, 30), 2: (20, 30), 3: (20, 30, 3), 4: (20, 30, 4)}[channels]
    assert got.shape == expected


def test_read_image_turns_planar_rgb_tiff_to_rgb_and_asks_for_a_page(tmp_path):
    planes = (np.random.default_rng(0).random((3, 20, 30)) * 255).astype(np.uint8)
    tifffile.imwrite(tmp_path / "planar.tif", planes, photometric="rgb", planarconfig="separate")
    np.testing.assert_array_equal(read_image(tmp_path / "planar.tif"), np.moveaxis(planes, 0, -1))
    tifffile.imwrite(tmp_path / "pages.tif", planes, photometric="minisblack")
    with pytest.raises(ImageFileError, match=r"holds 3 pages .*--page N .*0 to 2"):
        read_image(tmp_path / "pages.tif")
    np.testing.assert_array_equal(read_image(tmp_path / "pages.tif", page=2), planes[2])
    with pytest.raises(ImageFileError, match="page 3 does not exist"):
        read_image(tmp_path / "pages.tif", page=3)


def test_bad_arguments_exit_2(files, capsys):
    assert main(["center", str(files / "moire.png"), "--threshold", "-1"]) == 2
    assert "threshold must be >= 0" in capsys.readouterr().err
    with pytest.raises(SystemExit) as usage:
        main(["disparity", str(files / "left.png")])  # argparse: missing RIGHT
    assert usage.value.code == 2


def installed_command() -> str | None:
    beside = Path(sys.executable).with_name("napari-moire")
    return str(beside) if beside.exists() else shutil.which("napari-moire")


def test_installed_entry_point_runs_the_demo(tmp_path):
    command = installed_command()
    if command is None:
        pytest.skip("the napari-moire command is not installed beside this Python")
    run = subprocess.run([command, "demo", "--seeds", "1", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "Two regions split at row 64" in run.stdout
    assert (tmp_path / "moire_demo.png").stat().st_size > 10_000
    again = subprocess.run([command, "demo", "--seeds", "1", "--out", str(tmp_path)],
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "pass --force" in again.stderr


# --- outputs: written in one step, never over another file, nothing left on failure ----------


def disparity_map_args(files, out, *extra):
    return ["disparity-map", str(files / "left.png"), str(files / "right.png"), "--tile", "64",
            "--max-disparity", "8", "--out", str(out), *extra]


def test_outputs_are_complete_files_with_the_usual_permissions(files, tmp_path):
    out = tmp_path / "map.tif"
    assert main(disparity_map_args(files, out)) in (0, 3)
    assert tifffile.imread(out).shape == (128, 128)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.tif"]  # no temporary file
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask


def test_force_replaces_a_symbolic_link_not_its_target(files, tmp_path):
    target = tmp_path / "precious.tif"
    target.write_bytes(b"keep")
    (tmp_path / "link.tif").symlink_to(target)
    assert main(disparity_map_args(files, tmp_path / "link.tif")) == 2
    assert main(disparity_map_args(files, tmp_path / "link.tif", "--force")) in (0, 3)
    assert target.read_bytes() == b"keep" and not (tmp_path / "link.tif").is_symlink()


def test_an_interrupted_write_leaves_no_partial_file(files, tmp_path, monkeypatch, capsys):
    def half_written(path, data, **options):
        Path(path).write_bytes(b"II*\x00 half")
        raise KeyboardInterrupt

    monkeypatch.setattr(tifffile, "imwrite", half_written)
    out = tmp_path / "maps" / "map.tif"
    out.parent.mkdir()
    assert main(disparity_map_args(files, out)) == 130
    err = capsys.readouterr().err
    assert err.splitlines()[-1] == "napari-moire: interrupted; nothing was written"
    assert "Traceback" not in err and not any(out.parent.iterdir())


def test_ctrl_c_ends_with_one_line_and_exit_130(tmp_path):
    import signal
    import time

    command = [sys.executable, "-m", "napari_moire.cli", "demo", "--seeds", "50",
               "--out", str(tmp_path / "demo")]
    # a shell without job control starts background jobs with SIGINT ignored, which
    # Python would keep: give the command the default a terminal gives it
    run = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert run.stdout.readline().startswith("napari-moire demo:")  # it is working
    time.sleep(0.5)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=60)
    assert (run.returncode, err.strip()) == (130, "napari-moire: interrupted; nothing was "
                                                  "written"), err
    assert not (tmp_path / "demo").exists()


@pytest.mark.parametrize("wrapped", [False, True])
def test_a_ctrl_c_inside_a_compiled_loop_ends_as_one(wrapped, tmp_path, monkeypatch, capsys):
    """A Ctrl-C that lands while a compiled loop calls back into Python comes out of the
    loop as a SystemError caused by the KeyboardInterrupt (seen in CI): still exit 130,
    one line, nothing written; any other SystemError is not swallowed."""
    from napari_moire import cli

    def interrupted(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            if wrapped:
                raise SystemError("CPUDispatcher(<function rotation_fits>) returned a result "
                                  "with an exception set") from exc
            raise

    monkeypatch.setattr(cli, "cmd_demo", interrupted)
    assert main(["demo", "--out", str(tmp_path / "demo")]) == 130
    assert capsys.readouterr().err.strip() == "napari-moire: interrupted; nothing was written"
    assert not (tmp_path / "demo").exists()

    def broken(args):
        raise SystemError("something else")

    monkeypatch.setattr(cli, "cmd_demo", broken)
    with pytest.raises(SystemError, match="something else"):
        main(["demo", "--out", str(tmp_path / "demo")])


def test_an_unreachable_scheduler_fails_within_its_stated_timeout(files, tmp_path, capsys):
    import time

    from napari_moire.cli import SCHEDULER_TIMEOUT

    start = time.perf_counter()
    assert main(disparity_map_args(files, tmp_path / "m.tif", "--scheduler",
                                   "tcp://127.0.0.1:9")) == 2
    assert time.perf_counter() - start < SCHEDULER_TIMEOUT + 5
    assert f"within {SCHEDULER_TIMEOUT} s" in capsys.readouterr().err
    assert not (tmp_path / "m.tif").exists()


def test_scheduler_help_says_it_is_a_trust_boundary(capsys):
    for command in ("disparity-map", "identify"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert "trust boundary" in " ".join(capsys.readouterr().out.split())


# --- progress: a bar redrawn in place on a terminal, plain lines in a log --------------------


class Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.parametrize("terminal", [False, True])
def test_progress_redraws_only_on_a_terminal(files, tmp_path, monkeypatch, terminal):
    err = Terminal() if terminal else io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    assert main(disparity_map_args(files, tmp_path / "m.tif", "--method", "tiles",
                                   "--tile", "32")) in (0, 3)
    text = err.getvalue()
    if terminal:
        assert text.count("\r") == 16 and text.endswith("16/16 steps\n")
    else:
        assert "\r" not in text
        assert text.splitlines() == [f"{k}/16 steps" for k in (2, 4, 5, 7, 8, 10, 12, 13, 15,
                                                               16)]


# --- reading images ----------------------------------------------------------------------


def test_the_reader_limit_is_pillows_decompression_bomb_limit():
    from PIL import Image

    from napari_moire.io import MAX_PIXELS

    assert MAX_PIXELS == 2 * Image.MAX_IMAGE_PIXELS


def test_json_is_valid_when_a_number_is_not_finite(files, capsys, monkeypatch):
    import dataclasses
    import functools

    import napari_moire

    real = napari_moire.measure_disparity

    @functools.wraps(real)
    def no_score(*args, **kwargs):
        return dataclasses.replace(real(*args, **kwargs), score=np.inf)

    monkeypatch.setattr(napari_moire, "measure_disparity", no_score)
    code = main(["disparity", str(files / "left.png"), str(files / "right.png"), "--json"])
    text = capsys.readouterr().out
    assert code == 0 and "Infinity" not in text and json.loads(text)["score"] is None


# -- the estimator ladder, with the core's defaults ------------------------------------------
def test_defaults_and_choices_are_the_cores(files):
    import inspect

    from napari_moire import find_ring_centers, measure_disparity, to_dots
    from napari_moire.cli import build_parser
    from napari_moire.hough import ESTIMATORS, IMAGE_ESTIMATORS

    parser = build_parser()
    pair = [str(files / "left.png"), str(files / "right.png")]
    for argv, core, choices in ((["disparity", *pair], measure_disparity, ESTIMATORS),
                                (["center", pair[0]], find_ring_centers, IMAGE_ESTIMATORS)):
        args = parser.parse_args(argv)
        defaults = inspect.signature(core).parameters
        for name in ("angle", "estimator", "threshold"):
            assert getattr(args, name) == defaults[name].default, (argv[0], name)
        sub = parser._subparsers._group_actions[0].choices[argv[0]]
        action = next(a for a in sub._actions if a.dest == "estimator")
        assert tuple(action.choices) == choices
    assert parser.parse_args(["center", pair[0]]).density == \
        inspect.signature(to_dots).parameters["density"].default
    from napari_moire import disparity_map

    args = parser.parse_args(["disparity-map", *pair, "--out", "m.tif"])
    defaults = inspect.signature(disparity_map).parameters
    for name in ("max_disparity", "min_disparity", "method", "refine", "angle",
                 "min_confidence", "tile"):
        assert getattr(args, name) == defaults[name].default, name


@pytest.mark.parametrize("estimator, threshold", [("pairs", None), ("moire", None),
                                                  ("subpixel-peak", "0"), ("paper", "0")])
def test_disparity_runs_the_estimator_asked_for(files, estimator, threshold, capsys):
    from napari_moire import measure_disparity

    argv = ["disparity", str(files / "left.png"), str(files / "right.png"),
            "--estimator", estimator]
    code, out = run_json(argv + (["--threshold", threshold] if threshold else []), capsys)
    from napari_moire.dots import two_valued_dots

    left, right = (two_valued_dots(read_image(files / f"{side}.png")) for side in ("left", "right"))
    expected = measure_disparity(left, right, estimator=estimator,  # the files are dot images
                                 threshold=None if threshold is None else float(threshold))
    assert code == 0 and out["estimator"] == estimator
    assert out["disparity"] == pytest.approx(expected.disparity, abs=1e-9)


def test_center_estimators_and_refusals(files, capsys):
    moire = str(files / "moire.png")
    code, out = run_json(["center", moire, "--estimator", "paper", "--threshold", "0"], capsys)
    assert code == 0 and out["estimator"] == "paper"
    with pytest.raises(SystemExit) as exit_:  # argparse: not a choice for a Moiré image
        main(["center", moire, "--estimator", "pairs"])
    assert exit_.value.code == 2
    assert "invalid choice: 'pairs'" in capsys.readouterr().err
    code = main(["disparity", str(files / "left.png"), str(files / "right.png"),
                 "--threshold", "10"])  # pairs takes no threshold
    assert code == 2 and "threshold applies to the Hough-based" in capsys.readouterr().err


def test_warm_up_compiles_the_functions_named_and_refuses_others(capsys):
    assert main(["warm-up", "match"]) == 0
    assert re.fullmatch(r"compiled loops of match ready in \d+\.\d s \(.*\)\n",
                        capsys.readouterr().out)
    assert main(["warm-up", "match", "disparity"]) == 2
    error = capsys.readouterr().err
    assert "no warm-up for 'disparity'" in error and "disparity_map" in error


def test_a_slow_compilation_is_announced_once_on_a_terminal(files, monkeypatch):
    """On a fresh install the first command compiles for tens of seconds: it says so."""
    import time

    from napari_moire import _compiled

    err = Terminal()
    monkeypatch.setattr(sys, "stderr", err)

    monkeypatch.setattr(_compiled, "_spent", [0.0])
    monkeypatch.setattr(_compiled, "SLOW_COMPILE", 0.2)
    loop = _compiled.kernels("napari_moire").count_paired
    # as numba's dispatcher does on a call it has no compiled version for: compile
    monkeypatch.setattr(loop, "_compile_for_args",
                        _compiled._holding_interrupts(lambda *args: time.sleep(0.3)))
    real, compiled = _compiled.kernels, []

    def compiling(package):  # the first two lookups compile for 0.3 s each
        if len(compiled) < 2:
            compiled.append(loop._compile_for_args())
        return real(package)

    monkeypatch.setattr("napari_moire.rings.kernels", compiling)
    assert main(["disparity", str(files / "left.png"), str(files / "right.png")]) == 0
    error = err.getvalue()
    assert error.count("compiling its numba loops") == 1, error
    assert "napari-moire warm-up" in error
    assert _compiled.on_slow_compile is None  # only while a command runs
