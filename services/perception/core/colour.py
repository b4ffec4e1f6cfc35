"""Per-class H-S colour histograms from the reference textures, and their back-projection.

The histogram of a class is built from its six reference face textures (pixels with S >= 60
and V >= 40, 30 hue x 16 saturation bins), so candidates come from prior object models only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class ColourConfig:
    """Colour-candidate parameters (FACTS.md "Colour candidates")."""

    h_bins: int = 30
    s_bins: int = 16
    s_min: int = 60
    v_min: int = 40
    backproject_threshold: int = 40
    open_px: int = 3
    close_px: int = 7
    min_area_px: int = 20


def hsv_and_mask(image_rgb: np.ndarray, cfg: ColourConfig) -> tuple[np.ndarray, np.ndarray]:
    """HSV image (OpenCV ranges) and the uint8 mask of pixels saturated and bright enough."""
    hsv = cv2.cvtColor(np.ascontiguousarray(image_rgb), cv2.COLOR_RGB2HSV)
    mask = cv2.inRange(hsv, (0, cfg.s_min, cfg.v_min), (180, 256, 256))
    return hsv, mask


def class_histogram(textures_rgb: Sequence[np.ndarray], cfg: ColourConfig) -> np.ndarray:
    """Normalised (max 255) float32 H-S histogram of a class's reference textures."""
    hist = np.zeros((cfg.h_bins, cfg.s_bins), np.float32)
    for tex in textures_rgb:
        hsv, mask = hsv_and_mask(tex, cfg)
        hist += cv2.calcHist([hsv], [0, 1], mask, [cfg.h_bins, cfg.s_bins], [0, 180, 0, 256])
    if hist.max() > 0:
        hist *= 255.0 / hist.max()
    return hist


@dataclass(frozen=True)
class ColourModels:
    """The H-S histogram of every class."""

    hists: Mapping[str, np.ndarray]
    cfg: ColourConfig

    @staticmethod
    def from_textures(
        textures_by_class: Mapping[str, Sequence[np.ndarray]], cfg: ColourConfig | None = None
    ) -> ColourModels:
        """Build every class's histogram from its reference textures."""
        c = cfg or ColourConfig()
        return ColourModels({k: class_histogram(v, c) for k, v in textures_by_class.items()}, c)

    def backproject(self, hsv: np.ndarray, mask: np.ndarray, class_name: str) -> np.ndarray:
        """uint8 back-projection of one class's histogram, zero outside ``mask``."""
        bp = cv2.calcBackProject([hsv], [0, 1], self.hists[class_name], [0, 180, 0, 256], 1.0)
        return cv2.bitwise_and(bp, mask)

    def class_masks(self, image_rgb: np.ndarray) -> dict[str, np.ndarray]:
        """Cleaned binary mask (uint8 0/1) of each class: threshold, open, close."""
        hsv, mask = hsv_and_mask(image_rgb, self.cfg)
        k_open = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (self.cfg.open_px,) * 2)
        k_close = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (self.cfg.close_px,) * 2)
        out = {}
        for name in self.hists:
            bp = self.backproject(hsv, mask, name)
            _, m = cv2.threshold(bp, self.cfg.backproject_threshold, 1, cv2.THRESH_BINARY)
            m = cv2.morphologyEx(m, cv2.MORPH_OPEN, k_open)
            m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, k_close)
            out[name] = m
        return out
