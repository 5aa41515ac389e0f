"""The observation b = [F; W] of Eq. 7 and the W side information of Algorithm 1.

F is the binary foreground mask, W the frame's ring image (the sum over devices of their rings,
from the radio pipeline). Besides b, the cascade needs the antenna subset of every device (which
incomplete atoms occur) and N, the number of devices that reach W.

N. Algorithm 1 takes N, the number of device ids heard in the window, as the ℓ1 budget of the
RGB-W Lasso. A device whose every antenna was classified noisy is heard but draws no ring; an
RGB-W atom for it would predict ring mass that W does not have. We therefore count in N only the
devices with at least one clean ring (``n_w``), and leave the others to the foreground step
(step 3), like people without a phone. ``n_heard`` keeps the paper's count.

Per-device images. Besides the summed W, the observation may carry every device's own ring image
(``device_images``, same order as ``kinds``) for the per-device ring blocks of the cascade, and
its W-only position (``device_xy``: the centre of mass of its ring intersection, paper
footnote 1) for ``rgbw-complete``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.localize.dictionary import Dictionary


@dataclass(frozen=True)
class Observation:
    """One frame's b and W side information.

    Attributes
    ----------
    F : bool ndarray of shape (H, W), the foreground mask
    W : float ndarray of shape (ny, nx), the ring image (zeros without W data)
    kinds : antenna-subset bit mask of each device with at least one clean ring
    n_heard : number of device ids heard in the window
    device_images : the ring image of each device of ``kinds`` (same order), each a float ndarray
        of shape (ny, nx); empty when only the summed W is known
    device_xy : the W-only position (x, y) in metres of each device of ``kinds`` (same order),
        None where it has fewer than two rings; empty when not known
    """

    F: np.ndarray
    W: np.ndarray
    kinds: tuple[int, ...]
    n_heard: int
    device_images: tuple[np.ndarray, ...] = ()
    device_xy: tuple[tuple[float, float] | None, ...] = ()

    @property
    def n_w(self) -> int:
        """N of Algorithm 1 as used here: devices with at least one clean ring."""
        return len(self.kinds)

    @property
    def distinct_kinds(self) -> tuple[int, ...]:
        """The incomplete-atom kinds that occur, sorted."""
        return tuple(sorted(set(self.kinds)))


def make_observation(
    dictionary: Dictionary,
    mask: np.ndarray,
    W: np.ndarray | None = None,
    device_antennas: Sequence[Sequence[str]] = (),
    n_heard: int | None = None,
    device_images: Sequence[np.ndarray] | None = None,
    device_positions: Sequence[tuple[float, float] | None] | None = None,
) -> Observation:
    """Validate a frame's inputs against the dictionary and build its :class:`Observation`.

    Parameters
    ----------
    dictionary : the site's dictionary
    mask : ndarray of shape (H, W), the foreground mask (bool, or 0/1)
    W : ndarray of shape (ny, nx), the ring image; None for no W data
    device_antennas : for each device heard, the ids of its clean antennas (may be empty)
    n_heard : devices heard (default ``len(device_antennas)``)
    device_images : the ring image of each device of ``device_antennas`` (same order), each of
        shape (ny, nx); enables the per-device ring blocks of the cascade
    device_positions : the W-only position of each device of ``device_antennas`` (same order),
        metres, or None for a device without one

    Raises
    ------
    InputError
        On a mask or ring image of the wrong shape, non-finite or negative values, or an
        antenna the site does not have.
    """
    shape = dictionary.foreground.shape
    F = np.asarray(mask)
    if F.shape != shape:
        raise InputError(
            f"mask: expected shape {shape} (height, width) of the camera, got {F.shape}"
        )
    if F.dtype != bool:
        if not np.all(np.isin(F, (0, 1))):
            raise InputError("mask: expected a binary image (bool or 0/1)")
        F = F.astype(bool)
    kinds = tuple(dictionary.kind_of(a) for a in device_antennas if len(a) > 0)
    if dictionary.rings is None:
        if kinds:
            raise InputError("device rings given, but the dictionary has no ring atoms")
        Wf = np.zeros((0, 0))
    else:
        grid_shape = dictionary.rings.grid.shape
        if W is None:
            Wf = np.zeros(grid_shape)
        else:
            Wf = np.asarray(W, dtype=np.float64)
            if Wf.shape != grid_shape:
                raise InputError(f"W: expected shape {grid_shape}, got {Wf.shape}")
            if not np.all(np.isfinite(Wf)) or (Wf < 0).any():
                raise InputError("W: expected finite, nonnegative ring counts")
    per_dev: tuple[np.ndarray, ...] = ()
    if device_images is not None:
        if dictionary.rings is None:
            raise InputError("device_images given, but the dictionary has no ring atoms")
        if len(device_images) != len(device_antennas):
            raise InputError("device_images: expected one ring image per device_antennas entry")
        grid_shape = dictionary.rings.grid.shape
        imgs = []
        for a, img in zip(device_antennas, device_images, strict=True):
            if len(a) == 0:
                continue
            Di = np.asarray(img, dtype=np.float64)
            if Di.shape != grid_shape:
                raise InputError(f"device_images: expected shape {grid_shape}, got {Di.shape}")
            if not np.all(np.isfinite(Di)) or (Di < 0).any():
                raise InputError("device_images: expected finite, nonnegative ring counts")
            imgs.append(Di)
        per_dev = tuple(imgs)
    xy: tuple[tuple[float, float] | None, ...] = ()
    if device_positions is not None:
        if len(device_positions) != len(device_antennas):
            raise InputError(
                "device_positions: expected one position (or None) per device_antennas entry, "
                f"got {len(device_positions)} for {len(device_antennas)}"
            )
        kept: list[tuple[float, float] | None] = []
        for a, pos in zip(device_antennas, device_positions, strict=True):
            if len(a) == 0:
                continue
            if pos is not None:
                if len(pos) != 2:
                    raise InputError(f"device_positions: expected (x, y) in metres, got {pos!r}")
                q = (float(pos[0]), float(pos[1]))
                if not (np.isfinite(q[0]) and np.isfinite(q[1])):
                    raise InputError(f"device_positions: expected finite metres, got {pos!r}")
                pos = q
            kept.append(pos)
        xy = tuple(kept)
    heard = len(device_antennas) if n_heard is None else int(n_heard)
    if heard < 0:
        raise InputError(f"n_heard: expected a number of devices ≥ 0, got {n_heard}")
    return Observation(F=F, W=Wf, kinds=kinds, n_heard=heard, device_images=per_dev, device_xy=xy)
