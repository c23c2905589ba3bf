"""On-the-fly training augmentation (Sec. III-A, App. C.2): random horizontal and vertical flips,
each with probability 0.25, and with probability 0.25 a brightness/contrast change I = a*I0 + b,
a in {0.8, 0.9, ..., 1.2}, b in {-6, ..., 6}. No cropping: most label pixels are unlabelled, so a
crop would often hold no terrain at all (App. C.2).

Flips move the image and every per-pixel target (labels, roughness, validity mask) together; the
photometric change touches the image only. Everything is drawn from a caller's NumPy Generator, so
a sample's augmentation is fixed by the generator's state."""

from __future__ import annotations

import cv2
import numpy as np

from src.core.config.data import AugmentationSettings

__all__ = ["AugmentationSettings", "adjust", "augment", "draw", "flip"]

# dtypes cv2.flip handles directly; bool goes through a uint8 view, anything else through NumPy
_CV_DTYPES = {np.dtype(t) for t in (np.uint8, np.int8, np.uint16, np.int16, np.int32, np.float32, np.float64)}


def draw(rng: np.random.Generator, settings: AugmentationSettings) -> dict:
    """One sample's random choices: {hflip, vflip, photometric, a, b} (a, b are None without photometric).

    Five values are taken from `rng` every time, whatever comes out, so draws stay aligned."""
    u_h, u_v, u_p = rng.random(3)
    i_a = int(rng.integers(len(settings.contrast_values)))
    i_b = int(rng.integers(len(settings.brightness_values)))
    photometric = bool(u_p < settings.photometric_probability)
    return {"hflip": bool(u_h < settings.flip_probability), "vflip": bool(u_v < settings.flip_probability),
            "photometric": photometric,
            "a": float(settings.contrast_values[i_a]) if photometric else None,
            "b": int(settings.brightness_values[i_b]) if photometric else None}


def flip(array: np.ndarray, horizontal: bool, vertical: bool) -> np.ndarray:
    """Mirror an HxW or HxWxC array along its columns (horizontal) and/or rows (vertical), with cv2.flip."""
    if not (horizontal or vertical):
        return np.ascontiguousarray(array)
    code = -1 if horizontal and vertical else (1 if horizontal else 0)
    if array.dtype == np.bool_:
        return flip(array.view(np.uint8), horizontal, vertical).view(np.bool_)
    if array.dtype not in _CV_DTYPES or (array.ndim == 3 and array.shape[2] > 4):
        axes = tuple(axis for axis, on in ((1, horizontal), (0, vertical)) if on)
        return np.ascontiguousarray(np.flip(array, axis=axes))
    flipped = cv2.flip(np.ascontiguousarray(array), code)
    return flipped.reshape(array.shape)        # cv2 drops a trailing channel axis of size 1


def adjust(image: np.ndarray, a: float, b: float) -> np.ndarray:
    """I = a*I0 + b on a uint8 image, rounded and clipped to 0..255 (never wrapped, never mirrored at 0).

    Computed once per level as a 256-entry table and applied with cv2.LUT."""
    table = np.clip(np.rint(np.arange(256, dtype=np.float64) * a + b), 0, 255).astype(np.uint8)
    return cv2.LUT(np.ascontiguousarray(image), table).reshape(image.shape)


def augment(image: np.ndarray, targets: list[np.ndarray], rng: np.random.Generator,
            settings: AugmentationSettings) -> tuple[np.ndarray, list[np.ndarray]]:
    """Augment one sample (App. C.2): image HxWx3 uint8, targets any HxW(xC) per-pixel maps.

    The same flips go to the image and every target; a*I+b goes to the image only. Returns
    contiguous arrays; with `settings.enabled` false the inputs come back unchanged and rng is not used."""
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be HxWx3 uint8, got {image.dtype} {image.shape}")
    for target in targets:
        if target.shape[:2] != image.shape[:2]:
            raise ValueError(f"target of shape {target.shape} does not match the image's {image.shape[:2]}")
    if not settings.enabled:
        return np.ascontiguousarray(image), [np.ascontiguousarray(t) for t in targets]
    choice = draw(rng, settings)
    image = flip(image, choice["hflip"], choice["vflip"])
    targets = [flip(t, choice["hflip"], choice["vflip"]) for t in targets]
    if choice["photometric"]:
        image = adjust(image, choice["a"], choice["b"])
    return image, targets
