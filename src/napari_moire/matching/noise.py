"""The paper's noise experiment (its Figs. 10–11): a noisier and noisier probe against a gallery."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import check_int, check_options, check_positive
from ._settings import MATCH_OPTIONS, settings
from .gallery import as_collection
from .identify import references, score_probe
from .score import image_shape

__all__ = ["NoiseExperimentResult", "noise_experiment", "plot_noise_experiment", "add_noise",
           "DEFAULT_SIGMAS", "SIGMA_PER_PAPER_LEVEL"]


@dataclass(frozen=True, kw_only=True, eq=False)
class NoiseExperimentResult:
    """Scores as a probe gets noisier (the paper's Figs. 10–11).

    Attributes
    ----------
    sigmas : ndarray (L,)
        Standard deviations of the added Gaussian noise, in gray levels of the image.
    seeds : tuple of int (S,)
        Seeds of the noise generator, one noisy probe per seed and level.
    true_scores : ndarray (L, S)
        Score of the noisy probe against its own (clean) gallery image.
    best_other_scores : ndarray (L, S)
        Best score against any other gallery image.
    true_is_match : ndarray of bool (L, S)
        Whether the true pair is declared a match.
    false_matches : ndarray of int (L, S)
        Other gallery images declared a match.
    thresholds : ndarray (L, S)
        Score the true pair needed.
    probe : int
        Gallery index of the probe image.
    method : str
    """

    sigmas: np.ndarray
    seeds: tuple
    true_scores: np.ndarray
    best_other_scores: np.ndarray
    true_is_match: np.ndarray
    false_matches: np.ndarray
    thresholds: np.ndarray
    probe: int
    method: str

    @property
    def rank1(self) -> np.ndarray:
        """Fraction of noisy probes whose own image scores highest, per noise level."""
        return (self.true_scores > self.best_other_scores).mean(axis=1)

    def table(self) -> list[dict]:
        """One row per noise level: means over the seeds, for printing or JSON."""
        return [
            {
                "sigma": float(s),
                "true_score": float(self.true_scores[k].mean()),
                "best_other_score": float(self.best_other_scores[k].mean()),
                "threshold": float(self.thresholds[k].mean()),
                "rank1": float(self.rank1[k]),
                "true_match_rate": float(self.true_is_match[k].mean()),
                "false_matches": float(self.false_matches[k].mean()),
            }
            for k, s in enumerate(self.sigmas)
        ]


#: Noise levels of :func:`noise_experiment`: Gaussian σ in gray levels (8-bit images).
DEFAULT_SIGMAS = (0.0, 5.0, 10.0, 20.0, 30.0, 40.0, 60.0, 80.0)

#: The paper's noise levels 1-20 come from an image editor's "add noise" with no
#: calibration given. Read as uniform noise of ±level % of 255, a level is
#: 2.55 / sqrt(3) = 1.47 gray levels of standard deviation (an assumption, see
#: docs/matching.md): the paper's limit, level 14, is then σ ≈ 21.
SIGMA_PER_PAPER_LEVEL = 2.55 / math.sqrt(3.0)


def add_noise(image, sigma: float, seed: int) -> np.ndarray:
    """`image` plus Gaussian noise of `sigma` gray levels; integer images stay in range.

    Examples
    --------
    >>> noisy = add_noise(np.full((4, 4), 250, np.uint8), 20.0, seed=0)
    >>> noisy.dtype, int(noisy.max()) <= 255
    (dtype('uint8'), True)
    """
    arr = np.asarray(image)
    sigma = check_positive(sigma, "sigma", allow_zero=True)
    noisy = arr.astype(np.float64) + np.random.default_rng(seed).normal(0.0, sigma, arr.shape)
    if np.issubdtype(arr.dtype, np.integer):
        info = np.iinfo(arr.dtype)
        return np.clip(np.rint(noisy), info.min, info.max).astype(arr.dtype)
    return noisy


def noise_experiment(
    gallery,
    probe: int = 0,
    sigmas=DEFAULT_SIGMAS,
    seeds=(0, 1, 2),
    angle: float = 3.0,
    *,
    progress=None,
    **options,
) -> NoiseExperimentResult:
    """Score a noisier and noisier copy of one gallery image against the whole gallery.

    The paper's Figs. 10–11: the probe is gallery image `probe` plus Gaussian noise;
    the score of the true pair should stay above that of every other image.

    Parameters
    ----------
    gallery : array_like (G, rows, cols), list of images, or folder path
        At least two images.
    probe : int, optional
        Gallery index of the image that is made noisy.
    sigmas : sequence of float, optional
        Noise standard deviations, gray levels of the image (0–255 for 8-bit).
        ``SIGMA_PER_PAPER_LEVEL`` (1.47) relates them to the paper's levels 1–20
        under an assumption spelt out in docs/matching.md.
    seeds : sequence of int, optional
        One noisy probe per seed and level.
    angle : float, optional
        Moiré rotation θ, degrees, counter-clockwise positive.
    progress : callable, optional
        ``progress(done, total)`` after each noisy probe.
    **options
        Any keyword option of :func:`match`.

    Returns
    -------
    NoiseExperimentResult
        ``.true_scores`` and ``.best_other_scores`` (levels × seeds), ``.rank1``,
        ``.table()``; plot it with :func:`plot_noise_experiment`.

    Examples
    --------
    >>> from napari_moire.samples import face_set
    >>> result = noise_experiment(face_set().gallery, probe=1, sigmas=(0, 20), seeds=(0,))
    >>> result.rank1
    array([1., 1.])
    """
    check_options(options, MATCH_OPTIONS, "noise_experiment")
    items, names = as_collection(gallery, "gallery")
    if len(items) < 2:
        raise ValueError("the gallery needs at least two images (the probe's and another)")
    probe = check_int(probe, "probe", minimum=0)
    if probe >= len(items):
        raise ValueError(f"probe must be a gallery index below {len(items)}, got {probe}")
    sigmas = np.array([check_positive(v, "sigma", allow_zero=True) for v in np.ravel(sigmas)])
    # Python ints: seeds beyond 64 bits are valid for numpy's generator.
    seeds = tuple(check_int(v, "seed", minimum=0) for v in np.ravel(np.asarray(seeds, object)))
    if not len(sigmas) or not len(seeds):
        raise ValueError("give at least one noise level (sigmas) and one seed")
    s = settings(image_shape(items[probe], "probe"), angle, **options)
    refs = references(items, names, s)
    shape = (len(sigmas), len(seeds))
    true_scores, others, thresholds = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    true_match, false_matches = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.int64)
    rest = np.arange(len(items)) != probe
    done = 0
    for i, sigma in enumerate(sigmas):
        for j, seed in enumerate(seeds):
            noisy = add_noise(items[probe], sigma, int(seed))
            row = score_probe(noisy, refs, s, label="noisy probe")
            true_scores[i, j] = row.scores[probe]
            others[i, j] = np.nan_to_num(row.scores[rest], nan=-np.inf).max()
            thresholds[i, j] = row.thresholds[probe]
            true_match[i, j] = row.is_match[probe]
            false_matches[i, j] = int(row.is_match[rest].sum())
            done += 1
            if progress is not None:
                progress(done, sigmas.size * len(seeds))
    return NoiseExperimentResult(sigmas=sigmas, seeds=seeds, true_scores=true_scores,
                                 best_other_scores=others, true_is_match=true_match,
                                 false_matches=false_matches, thresholds=thresholds,
                                 probe=probe, method=s.method)


def plot_noise_experiment(result: NoiseExperimentResult, path=None, title: str | None = None):
    """Plot the true-pair and best-other scores against the noise level.

    Uses matplotlib's Agg canvas directly (no pyplot, no GUI backend).

    Parameters
    ----------
    result : NoiseExperimentResult
    path : str or Path, optional
        Write the figure there (PNG by the suffix).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> from napari_moire.samples import face_set
    >>> result = noise_experiment(face_set().gallery, sigmas=(0, 40), seeds=(0,))
    >>> figure = plot_noise_experiment(result)
    >>> figure.axes[0].get_xlabel()
    'Gaussian noise σ (gray levels)'
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not isinstance(result, NoiseExperimentResult):
        raise TypeError(f"result must be a NoiseExperimentResult, got {type(result).__name__}")
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    x = result.sigmas
    for values, label, color in ((result.true_scores, "true pair", "tab:green"),
                                 (result.best_other_scores, "best other image", "tab:red")):
        ax.plot(x, values.mean(axis=1), "o-", color=color, label=label)
        if values.shape[1] > 1:
            ax.fill_between(x, values.min(axis=1), values.max(axis=1), color=color, alpha=0.2)
    if result.method == "paper":  # the pairs decision rests on the share, not on this score
        ax.plot(x, result.thresholds.mean(axis=1), "--", color="0.4", label="match threshold")
    ax.set_xlabel("Gaussian noise σ (gray levels)")
    unit = ("share of a noisy copy's ring pairs" if result.method == "pairs"
            else "lines at the centre")
    ax.set_ylabel(f"score ({unit})")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    top = ax.secondary_xaxis("top", functions=(lambda v: v / SIGMA_PER_PAPER_LEVEL,
                                               lambda v: v * SIGMA_PER_PAPER_LEVEL))
    top.set_xlabel("paper's noise level (if level = uniform ±level % of 255)")
    n = result.true_scores.shape[1]
    ax.set_title(title or f"Moiré matching ({result.method}) vs noise, {n} seed(s) per level")
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
