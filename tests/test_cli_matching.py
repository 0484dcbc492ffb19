"""``napari-moire identify`` and ``napari-moire noise-experiment`` end to end."""

import csv
import io
import json
import re

import imageio.v3 as iio
import numpy as np
import pytest

from napari_moire.cli import main
from napari_moire.matching import match
from napari_moire.samples import face_set
from napari_moire.similarity import add_noise

FACES = face_set()


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """A gallery folder (five faces, one sub-folder each), a noisy probe, other photos."""
    root = tmp_path_factory.mktemp("faces")
    for name, face in zip(FACES.names, FACES.gallery, strict=True):
        (root / "gallery" / name).mkdir(parents=True)
        iio.imwrite(root / "gallery" / name / "1.pgm", face)
    iio.imwrite(root / "probe.png", add_noise(FACES.gallery[3], 10.0, seed=0))
    (root / "probes").mkdir()
    for k in (0, 2, 4):
        iio.imwrite(root / "probes" / f"p{k}.png", add_noise(FACES.gallery[k], 10.0, seed=k))
    rng = np.random.default_rng(0)
    iio.imwrite(root / "texture.png", (rng.random((100, 100)) * 255).astype(np.uint8))
    iio.imwrite(root / "small.png", FACES.gallery[0][:64, :64])
    return root


def rows_of(text):
    return list(csv.DictReader(io.StringIO(text)))


def test_identify_prints_a_csv_ranking(folders, capsys):
    code = main(["identify", str(folders / "probe.png"), str(folders / "gallery")])
    captured = capsys.readouterr()
    assert code == 0
    rows = rows_of(captured.out)
    assert [r["rank"] for r in rows] == ["1", "2", "3", "4", "5"]
    assert rows[0]["gallery"] == "D/1.pgm" and rows[0]["is_match"] == "True"
    assert rows[0]["probe"] == "probe.png"
    scores = [float(r["score"]) for r in rows]
    assert scores == sorted(scores, reverse=True)
    assert "5/5 gallery images" in captured.err  # the progress bar


def test_identify_json_and_top(folders, capsys):
    code = main(["identify", str(folders / "probe.png"), str(folders / "gallery"), "--json",
                 "--top", "2"])
    rows = json.loads(capsys.readouterr().out)
    assert code == 0 and len(rows) == 2 and rows[0]["gallery"] == "D/1.pgm"
    assert isinstance(rows[0]["is_match"], bool) and rows[0]["score"] > rows[1]["score"]
    clean = str(folders / "gallery" / "A" / "1.pgm")
    code = main(["identify", clean, str(folders / "gallery"), "--json", "--method", "paper"])
    rows = json.loads(capsys.readouterr().out)
    own = next(r for r in rows if r["gallery"] == "A/1.pgm")
    expected = match(FACES.gallery[0], FACES.gallery[0], method="paper")
    assert code == 0 and own["score"] == pytest.approx(expected.score)
    assert own["score"] > 10  # lines, not a share


def test_identify_out_refuses_to_overwrite_without_force(folders, tmp_path, capsys):
    out = tmp_path / "ranking.json"
    argv = ["identify", str(folders / "probe.png"), str(folders / "gallery"), "--out", str(out)]
    assert main(argv) == 0
    assert json.loads(out.read_text())[0]["gallery"] == "D/1.pgm"  # .json: JSON
    assert "ranking written to" in capsys.readouterr().out
    out.write_text("keep me")
    assert main(argv) == 2
    assert "--force" in capsys.readouterr().err and out.read_text() == "keep me"
    assert main([*argv, "--force"]) == 0 and out.read_text() != "keep me"


def test_identify_a_folder_of_probes_with_dask(folders, capsys):
    code = main(["identify", str(folders / "probes"), str(folders / "gallery"), "--top", "1",
                 "--workers", "2"])
    captured = capsys.readouterr()
    rows = rows_of(captured.out)
    assert code == 0
    assert [(r["probe"], r["gallery"]) for r in rows] == [
        ("p0.png", "A/1.pgm"), ("p2.png", "C/1.pgm"), ("p4.png", "E/1.pgm")]
    assert re.search(r"^(\d+)/\1 dask tasks$", captured.err, re.M)  # plain lines in a log


def test_identify_on_a_distributed_scheduler(folders, capsys):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        code = main(["identify", str(folders / "probes"), str(folders / "gallery"), "--top",
                     "1", "--json", "--scheduler", cluster.scheduler_address])
    rows = json.loads(capsys.readouterr().out)  # distributed's bar kept off stdout
    assert code == 0 and [r["gallery"] for r in rows] == ["A/1.pgm", "C/1.pgm", "E/1.pgm"]


def test_identify_exit_3_when_nothing_matches(folders, capsys):
    assert main(["identify", str(folders / "texture.png"), str(folders / "gallery")]) == 3
    rows = rows_of(capsys.readouterr().out)
    assert len(rows) == 5 and not any(r["is_match"] == "True" for r in rows)


@pytest.mark.parametrize("probe, gallery, message", [
    ("missing.png", "gallery", "no such file"),
    ("probe.png", "missing", "no such folder"),
    ("probe.png", "probes/p0.png", "not a folder"),
    ("small.png", "gallery", "same size"),
    ("probe.png", "empty", "no image files"),
])
def test_identify_bad_input_exits_2_with_a_message(folders, probe, gallery, message, capsys):
    (folders / "empty").mkdir(exist_ok=True)
    assert main(["identify", str(folders / probe), str(folders / gallery)]) == 2
    assert message in capsys.readouterr().err


def test_noise_experiment_tabulates_and_plots(tmp_path, capsys):
    out = tmp_path / "noise.png"
    code = main(["noise-experiment", "--sigmas", "0,20", "--seeds", "1", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0 and iio.imread(out).ndim == 3
    lines = captured.out.splitlines()
    assert lines[0].startswith("probe A against 5 images")
    assert [float(line.split()[0]) for line in lines[2:4]] == [0.0, 20.0]
    assert "100%" in lines[2] and f"plot written to {out}" in captured.out
    assert main(["noise-experiment", "--sigmas", "0", "--seeds", "1", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err


def test_noise_experiment_json_on_a_gallery_folder(folders, tmp_path, capsys):
    code = main(["noise-experiment", str(folders / "gallery"), "--probe", "2", "--sigmas",
                 "0,40", "--seeds", "1", "--json", "--out", str(tmp_path / "n.png")])
    payload = json.loads(capsys.readouterr().out)
    assert code == 0 and payload["probe"] == "C/1.pgm" and payload["method"] == "pairs"
    assert [level["sigma"] for level in payload["levels"]] == [0.0, 40.0]
    assert payload["levels"][0]["rank1"] == 1.0


@pytest.mark.parametrize("argv, message", [
    (["--sigmas", "a,b"], "--sigmas"),
    (["--probe", "9"], "probe must be"),
    (["--seeds", "0"], "seed"),
])
def test_noise_experiment_bad_options_exit_2(tmp_path, argv, message, capsys):
    out = tmp_path / "n.png"
    assert main(["noise-experiment", *argv, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err and not out.exists()
