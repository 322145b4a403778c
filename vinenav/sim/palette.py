"""The base colours of a vineyard (linear RGB 0..1): the spec's ``colors``, which each seed
perturbs and each random vineyard draws around."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Colors(BaseModel):
    """Base colours (linear RGB 0..1); each seed perturbs them."""

    model_config = ConfigDict(extra="forbid")
    soil: tuple[float, float, float] = (0.42, 0.33, 0.24)
    grass: tuple[float, float, float] = (0.33, 0.42, 0.18)
    wood: tuple[float, float, float] = (0.36, 0.27, 0.19)
    post: tuple[float, float, float] = (0.55, 0.50, 0.44)
    leaf: tuple[float, float, float] = (0.22, 0.40, 0.12)
    sky: tuple[float, float, float] = (0.62, 0.74, 0.90)
