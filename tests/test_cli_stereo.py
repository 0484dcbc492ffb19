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
    return main(["disparity-map", str(pair_files[0]), str(pair_files[1]),
                 "--max-disparity", "31", "--out", str(out), *extra])


def test_writes_a_float32_per_pixel_map_with_a_progress_bar(pair_files, tmp_path, capsys):
    out = tmp_path / "map.tif"
    assert run(pair_files, out) == 0
    captured = capsys.readouterr()
    assert "steps" in captured.err and "of the pixels valid" in captured.out
    disparity = tifffile.imread(out)
    assert disparity.dtype == np.float32 and disparity.shape == (96, 192)
    measured = disparity[np.isfinite(disparity)]
    assert measured.size >= 0.6 * disparity.size
    assert np.median(np.abs(measured - 14.4)) < 0.09  # as the library (test_stereo.py)
    assert np.isnan(disparity[:, :30]).all()  # no room left of max_disparity


def test_confidence_and_depth_outputs(pair_files, tmp_path, capsys):
    out, conf, depth = tmp_path / "d.tif", tmp_path / "c.tiff", tmp_path / "z.tif"
    assert run(pair_files, out, "--confidence", str(conf), "--depth", str(depth),
               "--focal-px", "1000", "--baseline", "100", "--doffs", "5.6", "--json") == 0
    summary = capsys.readouterr().out
    assert '"valid_fraction"' in summary and '"status"' in summary
    d, c, z = (tifffile.imread(p) for p in (out, conf, depth))
    np.testing.assert_array_equal(np.isnan(d), np.isnan(c))
    np.testing.assert_allclose(z, 1000 * 100 / (d.astype(np.float64) + 5.6), rtol=1e-5)
    assert run(pair_files, tmp_path / "e.tif", "--depth", str(tmp_path / "y.tif")) == 2
    assert "--focal-px" in capsys.readouterr().err


def test_wrong_extension_and_missing_folder_are_errors(pair_files, tmp_path, capsys):
    assert run(pair_files, tmp_path / "m.png") == 2
    assert ".tif" in capsys.readouterr().err
    assert not (tmp_path / "m.png").exists()
    missing = tmp_path / "nowhere" / "m.tif"
    assert run(pair_files, missing) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not missing.parent.exists()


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
    assert run(pair_files, tmp_path / "b.tif", "--max-disparity", "1") == 2
    assert not (tmp_path / "b.tif").exists()


def test_an_image_against_itself_at_the_range_end_has_no_valid_pixel(pair_files, tmp_path,
                                                                      capsys):
    out = tmp_path / "same.tif"
    code = main(["disparity-map", str(pair_files[0]), str(pair_files[0]), "--out", str(out)])
    assert code == 3 and "end of the search range" in capsys.readouterr().out
    assert np.isnan(tifffile.imread(out)).all()


def test_tiles_method(pair_files, tmp_path):
    out = tmp_path / "tiles.tif"
    assert run(pair_files, out, "--method", "tiles", "--tile", "48") == 0
    tiles = tifffile.imread(out)
    np.testing.assert_allclose(tiles[np.isfinite(tiles)], 14.4, atol=0.3)


def test_dask_chunks_and_a_scheduler_give_the_same_map(pair_files, tmp_path):
    distributed = pytest.importorskip("distributed")
    assert run(pair_files, tmp_path / "eager.tif", "--chunks", "64") == 0
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert run(pair_files, tmp_path / "cluster.tif", "--chunks", "64",
                   "--scheduler", cluster.scheduler_address, "--json") == 0
    np.testing.assert_array_equal(tifffile.imread(tmp_path / "cluster.tif"),
                                  tifffile.imread(tmp_path / "eager.tif"))
    assert run(pair_files, tmp_path / "whole.tif") == 0  # the default block holds the pair
