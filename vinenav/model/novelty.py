"""How unlike its training a frame is to the network: a novelty score that does not come from the
path heatmap.

The network's encoder describes what it sees: each channel of its second residual stage, its mean
and its standard deviation over the image (256 numbers, net.py ``describe``): statistics of
texture and colour, where rendered frames, other looks and real cameras differ. Over the frames
it was trained on (with the looks it was trained with) those descriptions fill a region; a frame
of a kind it never met lands outside it, however confident the heatmap drawn from it. The score
is the Mahalanobis distance of the frame's description from the training frames' (mean and a
Ledoit-Wolf shrunk covariance, scikit-learn), divided by its 95th percentile over the training
frames themselves: about 1 or below for a frame like the training, several for one unlike it.

Why this description (chosen on simulated frames only: the calibration vineyards 800020-800029,
mid-lane and at the lane end, as rendered against in the looks no training drew,
``style.HELD_OUT_LOOKS``; the packaged c4 candidate, 100 frames each, 1360 training frames): the
area under the ROC curve of rendered against held-out looks was 0.85 for the last stage's average
(the first version of this score), 0.77-0.79 for its nearest neighbours (cosine, k 1-20), 0.96
for the third stage's statistics and 0.98 for the second's (docs/perception-results.md).

It is stored beside the weights as ``<weights>.novelty.npz`` (the weights' sha256 in it, so that
retrained weights do not use another network's statistics), made by ``vinenav novelty fit``, and
travels into the calibration as the feature ``novelty`` (model/quality.py): a more novel frame
can only lower p_right.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMAT = "vinenav-novelty/2"  # /1 described the frame by the last stage's average: fit again
DESCRIPTION_DIM = 256  # net.py describe: the second stage's 128 channels, mean and standard deviation
QUANTILE = 0.95  # the training frames' distance at this quantile is a novelty of 1


def novelty_path(weights: str | Path) -> Path:
    w = Path(weights)
    return w.with_name(w.stem + ".novelty.npz")


@dataclass
class Novelty:
    mean: np.ndarray  # (d,)
    precision: np.ndarray  # (d, d)
    scale: float  # the training frames' distance at QUANTILE
    weights_sha256: str = ""
    frames: int = 0
    looks: str = ""

    def __post_init__(self) -> None:  # scored in float64 at every frame: cast once (saved as float32)
        self.mean = np.asarray(self.mean, np.float64)
        self.precision = np.ascontiguousarray(self.precision, np.float64)

    def score(self, description: np.ndarray) -> np.ndarray | float:
        """Novelty of one frame's description (d,) or of several (n, d)."""
        x = np.atleast_2d(np.asarray(description, np.float64)) - self.mean
        m = np.sqrt(np.maximum(((x @ self.precision) * x).sum(axis=1), 0.0)) / self.scale
        return float(m[0]) if np.ndim(description) == 1 else m

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_name(p.name + ".tmp.npz")
        np.savez_compressed(tmp, format=FORMAT, mean=self.mean.astype(np.float32),
                            precision=self.precision.astype(np.float32), scale=self.scale,
                            weights_sha256=self.weights_sha256, frames=self.frames, looks=self.looks)
        tmp.replace(p)
        return p

    @classmethod
    def load(cls, path: str | Path) -> Novelty:
        try:
            z = np.load(path)
        except (OSError, ValueError) as e:
            raise ValueError(f"{path}: not a novelty file ({e})") from None
        for k in ("format", "mean", "precision", "scale"):
            if k not in z.files:
                raise ValueError(f"{path}: field '{k}' missing")
        if str(z["format"]) != FORMAT:
            raise ValueError(f"{path}: field 'format' is {str(z['format'])!r}, not {FORMAT} "
                             "(made for another description of the frame: vinenav novelty fit again)")
        mean, prec = z["mean"].astype(np.float64), z["precision"].astype(np.float64)
        if len(mean) != DESCRIPTION_DIM:
            raise ValueError(f"{path}: field 'mean' has {len(mean)} numbers, not the description's {DESCRIPTION_DIM}")
        if prec.shape != (len(mean), len(mean)):
            raise ValueError(f"{path}: field 'precision' is not {len(mean)}x{len(mean)}")
        if not float(z["scale"]) > 0:
            raise ValueError(f"{path}: field 'scale' is not positive")
        return cls(mean, prec, float(z["scale"]), str(z["weights_sha256"]) if "weights_sha256" in z.files else "",
                   int(z["frames"]) if "frames" in z.files else 0, str(z["looks"]) if "looks" in z.files else "")


def load_for(weights: str | Path) -> Novelty | None:
    """The novelty statistics beside ``weights`` when made for them, else None."""
    from vinenav.model.quality import sha256_of

    p = novelty_path(weights)
    if not p.is_file():
        return None
    nov = Novelty.load(p)
    if nov.weights_sha256 and nov.weights_sha256 != sha256_of(weights):
        import logging

        logging.getLogger("vinenav.novelty").warning("%s was made for other weights: no novelty score", p.name)
        return None
    return nov


def fit(descriptions: np.ndarray) -> Novelty:
    """Mean and shrunk covariance of the training frames' descriptions (n, d)."""
    from sklearn.covariance import LedoitWolf

    x = np.asarray(descriptions, np.float64)
    lw = LedoitWolf().fit(x)
    nov = Novelty(lw.location_, lw.precision_, 1.0)
    d = nov.score(x)
    nov.scale = float(np.quantile(d, QUANTILE))
    nov.frames = len(x)
    return nov


def descriptions_of_cache(model, cache, looks: str, seed: int = 0, batch: int = 64) -> np.ndarray:
    """The descriptions of a FrameCache's frames as training shows them (augmented, with
    ``looks``), through the torch network."""
    import torch

    from vinenav.model.data import augment, to_batch

    rng = np.random.default_rng(seed)
    out = []
    with torch.inference_mode():
        for k in range(0, len(cache), batch):
            parts = [augment(cache.rgb[i], cache.depth[i], cache.label[i], rng, looks)
                     for i in range(k, min(k + batch, len(cache)))]
            x, _ = to_batch(np.stack([p[0] for p in parts]), np.stack([p[1] for p in parts]),
                            np.stack([p[2] for p in parts]))
            out.append(model.description(x).numpy())
    return np.concatenate(out)


def fit_for_datasets(weights: str | Path, datasets: list, looks: str = "train", max_frames: int | None = 40,
                     out: str | Path | None = None, say=print) -> tuple[Novelty, Path]:
    """The novelty statistics of ``weights`` over the training split of ``datasets`` (as training
    showed them, with ``looks``), written beside the weights (or to ``out``)."""
    from vinenav.model.data import FrameCache
    from vinenav.model.quality import sha256_of
    from vinenav.model.train import load_weights
    from vinenav.recording.dataset import Dataset

    model, ck = load_weights(weights)
    model.eval()
    size = tuple(ck.get("input", (160, 120)))
    parts = []
    for k, d in enumerate(datasets, 1):
        cache = FrameCache(Dataset(d), "train", size, max_frames=max_frames)
        parts.append(descriptions_of_cache(model, cache, looks, seed=k))
        if k % 10 == 0 or k == len(datasets):
            say(f"  [{k}/{len(datasets)}] {sum(len(p) for p in parts)} frames described")
    nov = fit(np.concatenate(parts))
    nov.weights_sha256 = sha256_of(weights)
    nov.looks = looks
    dest = Path(out) if out else novelty_path(weights)
    nov.save(dest)
    return nov, dest
