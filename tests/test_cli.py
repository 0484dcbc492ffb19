"""The ``napari-moire`` command end to end: demo, disparity, center; exit codes 0 / 2 / 3."""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from napari_moire import random_dots, superimpose
from napari_moire.cli import CLIError, main, new_output, read_image
from napari_moire.geometry import fixed_point_from_disparity, image_center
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
    assert out["vector_row_col"][1] == pytest.approx(3.0, abs=0.1)
    c = image_center((128, 128))
    np.testing.assert_allclose(out["center_row_col"], fixed_point_from_disparity((0, 3), 5, c),
                               atol=1.5)


def test_disparity_prints_a_readable_answer(files, capsys):
    assert main(["disparity", str(files / "left.png"), str(files / "right.png")]) == 0
    out = capsys.readouterr().out
    match = re.match(r"disparity\s+([+-]\d+\.\d{3}) px", out)
    assert match and float(match.group(1)) == pytest.approx(3.0, abs=0.1)
    assert "centre     row" in out and "dot pairs" in out


def test_center_of_a_moire_file(files, capsys):
    code, out = run_json(["center", str(files / "moire.png"), "--angle", "5"], capsys)
    assert code == 0 and out["reason"] == ""
    np.testing.assert_allclose(out["centers_row_col"][0], [50.0, 80.0], atol=0.5)
    assert out["support"][0] > out["chance"][0]


def test_no_rings_exit_3_with_json(files, capsys):
    code, out = run_json(["disparity", str(files / "left.png"), str(files / "other.png")], capsys)
    assert code == 3 and out["found"] is False and out["disparity"] is None and out["reason"]
    code, out = run_json(["center", str(files / "left.png")], capsys)
    assert code == 3 and out["centers_row_col"] == [] and out["reason"]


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


def test_new_output_refuses_existing_files_and_folders(tmp_path):
    taken = tmp_path / "taken.png"
    taken.write_bytes(b"mine")
    with pytest.raises(CLIError, match="exists"):
        new_output(taken, force=False)
    assert new_output(taken, force=True) == taken and taken.read_bytes() == b"mine"
    with pytest.raises(CLIError, match="is a folder"):
        new_output(tmp_path, force=True)
    assert new_output(tmp_path / "a" / "b.png", force=False).parent.is_dir()


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_read_image_keeps_gray_and_rgb_and_drops_alpha_of_gray(tmp_path, channels):
    image = (np.random.default_rng(0).random((20, 30, channels)) * 255).astype(np.uint8)
    iio.imwrite(tmp_path / "im.png", image if channels > 1 else image[..., 0])
    got = read_image(tmp_path / "im.png")
    expected = {1: (20, 30), 2: (20, 30), 3: (20, 30, 3), 4: (20, 30, 4)}[channels]
    assert got.shape == expected


def test_read_image_turns_planar_rgb_tiff_to_rgb_and_refuses_stacks(tmp_path):
    planes = (np.random.default_rng(0).random((3, 20, 30)) * 255).astype(np.uint8)
    tifffile.imwrite(tmp_path / "planar.tif", planes, photometric="rgb", planarconfig="separate")
    np.testing.assert_array_equal(read_image(tmp_path / "planar.tif"), np.moveaxis(planes, 0, -1))
    tifffile.imwrite(tmp_path / "pages.tif", planes, photometric="minisblack")
    with pytest.raises(CLIError, match=r"holds a stack of shape \(3, 20, 30\)"):
        read_image(tmp_path / "pages.tif")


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
