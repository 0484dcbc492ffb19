"""The ``napari-moire disparity-map`` command, end to end on a synthetic pair."""

import imageio.v3 as iio
import numpy as np
import pytest

from napari_moire.cli import main
from napari_moire.stereo import textured_stereo_pair

tifffile = pytest.importorskip("tifffile")


@pytest.fixture(scope="module")
def pair_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pair")
    left, right = textured_stereo_pair((96, 192), 14.4, seed=7)
    paths = folder / "left.png", folder / "right.png"
    for path, image in zip(paths, (left, right), strict=True):
        iio.imwrite(path, (image * 255).round().astype(np.uint8))
    return paths


def run(pair_files, out, *extra):
    return main(["disparity-map", str(pair_files[0]), str(pair_files[1]), "--tile", "48",
                 "--max-disparity", "30", "--out", str(out), *extra])


def test_writes_a_float32_map_with_a_progress_bar(pair_files, tmp_path, capsys):
    out = tmp_path / "map.tif"
    assert run(pair_files, out) == 0
    captured = capsys.readouterr()
    assert "8/8 tiles" in captured.err and "tiles valid" in captured.out
    disparity = tifffile.imread(out)
    assert disparity.dtype == np.float32 and disparity.shape == (96, 192)
    measured = disparity[np.isfinite(disparity)]
    assert measured.size >= 4 * 48 * 48
    assert np.all(np.abs(measured - 14.4) < 0.3)


def test_refuses_to_overwrite_without_force(pair_files, tmp_path, capsys):
    out = tmp_path / "map.tif"
    out.write_bytes(b"keep me")
    assert run(pair_files, out) == 2
    assert "--force" in capsys.readouterr().err
    assert out.read_bytes() == b"keep me"
    assert run(pair_files, out, "--force") == 0
    assert tifffile.imread(out).shape == (96, 192)


def test_missing_file_and_bad_parameters_exit_2(pair_files, tmp_path, capsys):
    assert main(["disparity-map", str(tmp_path / "nope.png"), str(pair_files[1]),
                 "--out", str(tmp_path / "a.tif")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert run(pair_files, tmp_path / "b.tif", "--tile", "4") == 2
    assert not (tmp_path / "b.tif").exists()


def test_dask_chunks_and_a_scheduler_give_the_same_map(pair_files, tmp_path):
    distributed = pytest.importorskip("distributed")
    assert run(pair_files, tmp_path / "eager.tif") == 0
    assert run(pair_files, tmp_path / "chunked.tif", "--chunks", "96") == 0
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert run(pair_files, tmp_path / "cluster.tif", "--chunks", "96",
                   "--scheduler", cluster.scheduler_address, "--json") == 0
    eager = tifffile.imread(tmp_path / "eager.tif")
    for name in ("chunked.tif", "cluster.tif"):
        np.testing.assert_array_equal(tifffile.imread(tmp_path / name), eager)
