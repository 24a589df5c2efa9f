"""ROS ``map_server`` maps: an occupancy grid, read from and written to image + YAML.

The format is the one of ROS ``map_server`` / ``map_saver`` (and nav2's ``map_io``):
a YAML file with ``image`` (path, relative to the YAML's folder), ``resolution`` [m/cell],
``origin`` [x, y, yaw] (the pose of the lower-left cell's corner [m, m, rad]),
``negate``, ``occupied_thresh``, ``free_thresh`` and an optional ``mode``
(``trinary``, the default; ``scale``; ``raw``). Image row 0 is the TOP of the map
(largest y). A pixel ``v`` (channel average; ``255 - v`` if ``negate``) has occupancy
``p = (255 - v) / 255``; ``p > occupied_thresh`` is occupied (100), ``p < free_thresh``
free (0), anything between is unknown (-1) in ``trinary`` mode and ``1 + 98 * ratio`` in
``scale`` mode (unknown there too where the pixel is fully transparent); ``raw`` keeps
``v`` (0..100, 255 unknown).
These are ROS 1 ``map_server``'s rules. Note that ``map_saver``'s unknown pixel 205 has
``p = 0.196``: unknown under ``free_thresh: 0.196``, free under nav2's ``0.25``.

`OccupancyGrid` holds the cells in the ``nav_msgs/OccupancyGrid`` layout: int8, -1 unknown,
0..100 occupancy, row 0 the row at the origin (smallest y). `write_map` writes them as
``map_saver`` does: trinary 0 (occupied) / 205 (unknown) / 254 (free) pixels, in PGM (P5,
written by hand) or PNG (Pillow). Numpy and PyYAML only: no gymnasium, no pymunk.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from corridor_env.geometry import Pose2D

__all__ = [
    "OccupancyGrid",
    "MapFileError",
    "read_map",
    "write_map",
    "OCCUPIED_MIN",
    "FREE_MAX",
]

OCCUPIED_MIN = 65
"""Cells with occupancy >= this [0..100] are occupied (``map_saver``'s default)."""
FREE_MAX = 25
"""Cells with 0 <= occupancy <= this [0..100] are free (``map_saver``'s default)."""

_MODES = ("trinary", "scale", "raw")
_PIXEL_OCCUPIED, _PIXEL_UNKNOWN, _PIXEL_FREE = 0, 205, 254
_PGM_TOKEN = re.compile(rb"\s*(?:#[^\n]*\n\s*)*(\S+)")


class MapFileError(ValueError):
    """A map file that cannot be read; the message names the file and the field."""


@dataclass(frozen=True)
class OccupancyGrid:
    """An occupancy grid in the ``nav_msgs/OccupancyGrid`` layout.

    ``data`` (height, width) int8: -1 unknown, 0..100 occupancy; row 0 is the row at the
    origin (smallest y), column 0 the smallest x. ``resolution`` is the cell side [m];
    ``origin`` the pose of cell (0, 0)'s outer corner in the world [m, rad]. ``data`` is
    stored as a read-only copy.
    """

    data: NDArray[np.int8]
    resolution: float
    origin: Pose2D = Pose2D()

    def __post_init__(self) -> None:
        arr = np.asarray(self.data)
        if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
            raise ValueError(f"OccupancyGrid.data must be a non-empty 2-D array; got shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"OccupancyGrid.data must be integers (-1, 0..100); got dtype {arr.dtype}")
        if arr.size and (arr.min() < -1 or arr.max() > 100):
            raise ValueError(
                f"OccupancyGrid.data values must be -1 (unknown) or 0..100; got {arr.min()}..{arr.max()}")
        data = arr.astype(np.int8, copy=True)
        data.flags.writeable = False
        object.__setattr__(self, "data", data)
        res = float(self.resolution)
        if not (math.isfinite(res) and res > 0.0):
            raise ValueError(f"OccupancyGrid.resolution must be a finite number > 0 [m]; got {self.resolution!r}")
        object.__setattr__(self, "resolution", res)
        if not isinstance(self.origin, Pose2D):
            object.__setattr__(self, "origin", Pose2D(*self.origin))

    @property
    def height(self) -> int:
        """Number of rows (along y)."""
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        """Number of columns (along x)."""
        return int(self.data.shape[1])

    def occupied(self, threshold: int = OCCUPIED_MIN) -> NDArray[np.bool_]:
        """Cells with occupancy >= ``threshold`` (0..100)."""
        return self.data >= threshold

    def free(self, threshold: int = FREE_MAX) -> NDArray[np.bool_]:
        """Known cells with occupancy <= ``threshold`` (0..100)."""
        return (self.data >= 0) & (self.data <= threshold)

    def unknown(self) -> NDArray[np.bool_]:
        """Cells with no information (-1)."""
        return self.data < 0

    def cell_to_world(self, row: ArrayLike, col: ArrayLike) -> NDArray[np.float64]:
        """World coordinates [m] of the centres of cells (row, col): shape (..., 2)."""
        r = np.asarray(row, dtype=np.float64)
        c = np.asarray(col, dtype=np.float64)
        lx, ly = (c + 0.5) * self.resolution, (r + 0.5) * self.resolution
        ct, st = math.cos(self.origin.theta), math.sin(self.origin.theta)
        return np.stack([self.origin.x + ct * lx - st * ly, self.origin.y + st * lx + ct * ly], axis=-1)

    def world_to_cell(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(row, col) of the cells holding the world points (x, y) [m]; may be outside."""
        dx = np.asarray(x, dtype=np.float64) - self.origin.x
        dy = np.asarray(y, dtype=np.float64) - self.origin.y
        ct, st = math.cos(self.origin.theta), math.sin(self.origin.theta)
        lx, ly = ct * dx + st * dy, -st * dx + ct * dy
        return (np.floor(ly / self.resolution).astype(np.int64),
                np.floor(lx / self.resolution).astype(np.int64))


# -- reading ------------------------------------------------------------------------------
def read_map(yaml_path: str | Path) -> OccupancyGrid:
    """Read a ``map_server`` map (YAML + image); errors name the file and the field."""
    path = Path(yaml_path)
    if not path.is_file():
        raise MapFileError(f"{path}: no such map file")
    try:
        meta = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise MapFileError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(meta, dict):
        raise MapFileError(f"{path}: expected a YAML mapping with image, resolution, origin, ...")
    image = meta.get("image")
    if not isinstance(image, str) or not image:
        raise MapFileError(f"{path}: image must be the path of the map image")
    resolution = _number(path, meta, "resolution", lambda v: v > 0.0, "> 0 [m/cell]")
    origin = meta.get("origin")
    if (not isinstance(origin, list | tuple) or len(origin) != 3
            or not all(_is_number(v) and math.isfinite(float(v)) for v in origin)):
        raise MapFileError(f"{path}: origin must be [x, y, yaw] (three numbers); got {origin!r}")
    negate = meta.get("negate")
    if negate not in (0, 1) or isinstance(negate, float):  # True/False are 1/0 too
        raise MapFileError(f"{path}: negate must be 0 or 1; got {negate!r}")
    occ_th = _number(path, meta, "occupied_thresh", lambda v: 0.0 <= v <= 1.0, "in [0, 1]")
    free_th = _number(path, meta, "free_thresh", lambda v: 0.0 <= v <= 1.0, "in [0, 1]")
    if free_th > occ_th:
        raise MapFileError(f"{path}: free_thresh ({free_th}) must not exceed occupied_thresh ({occ_th})")
    mode = meta.get("mode", "trinary")
    if mode not in _MODES:
        raise MapFileError(f"{path}: mode must be one of {', '.join(_MODES)}; got {mode!r}")
    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    pixels, has_alpha = _read_image(image_path, path)
    data = _pixels_to_cells(pixels, has_alpha, bool(negate), occ_th, free_th, mode, image_path)
    return OccupancyGrid(data=data[::-1], resolution=resolution,
                         origin=Pose2D(float(origin[0]), float(origin[1]), float(origin[2])))


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _number(path: Path, meta: dict, key: str, ok, what: str) -> float:
    value = meta.get(key)
    if not _is_number(value) or not math.isfinite(float(value)) or not ok(float(value)):
        raise MapFileError(f"{path}: {key} must be a number {what}; got {value!r}")
    return float(value)


def _pixels_to_cells(image: NDArray[np.float64], has_alpha: bool, negate: bool,
                     occ_th: float, free_th: float, mode: str, where: Path) -> NDArray[np.int8]:
    """Image (rows top first, channels last if any) -> cells, by map_server's rules.

    As in map_server, trinary mode averages every channel (alpha included) and the other
    modes every channel but alpha; in scale mode a fully transparent pixel is unknown.
    """
    if image.ndim == 2:
        colour, alpha = image, None
    else:
        alpha = image[..., -1] if has_alpha else None
        colour = image if (mode == "trinary" or not has_alpha) else image[..., :-1]
        colour = colour.mean(axis=-1)
    v = 255.0 - colour if negate else colour
    if mode == "raw":
        value = np.rint(v).astype(np.int64)
        bad = ~(((value >= 0) & (value <= 100)) | (value == 255))
        if bad.any():
            raise MapFileError(f"{where}: mode raw needs pixel values 0..100 or 255 (unknown); "
                               f"found {int(value[bad][0])}")
        return np.where(value == 255, -1, value).astype(np.int8)
    occ = (255.0 - v) / 255.0
    cells = np.full(v.shape, -1, dtype=np.int8)
    if mode == "scale":
        ratio = (occ - free_th) / (occ_th - free_th) if occ_th > free_th else np.zeros_like(occ)
        scaled = np.clip(1.0 + 98.0 * ratio, 1.0, 99.0).astype(np.int8)  # map_server truncates
        opaque = np.ones(v.shape, dtype=bool) if alpha is None else alpha > 0.0
        cells[opaque] = scaled[opaque]
    cells[occ > occ_th] = 100
    cells[occ < free_th] = 0
    return cells


def _read_image(image_path: Path, yaml_path: Path) -> tuple[NDArray[np.float64], bool]:
    """The image's pixels (rows top first; (H, W) or (H, W, channels)) and whether the
    last channel is alpha."""
    if not image_path.is_file():
        raise MapFileError(f"{yaml_path}: image {image_path} does not exist")
    raw = image_path.read_bytes()
    if raw[:2] in (b"P5", b"P2"):
        return _read_pgm(raw, image_path), False
    try:
        from PIL import Image
    except ImportError:
        raise MapFileError(
            f"{yaml_path}: image {image_path.name} is not a PGM; reading it needs Pillow "
            "(pip install pillow)") from None
    try:
        with Image.open(image_path) as img:
            img.load()
            if img.mode not in ("L", "LA", "RGB", "RGBA"):
                img = img.convert("RGBA" if "A" in img.getbands() else "RGB")
            has_alpha = "A" in img.getbands()
            arr = np.asarray(img, dtype=np.float64)
    except (OSError, ValueError) as exc:
        raise MapFileError(f"{yaml_path}: image {image_path}: cannot read ({exc})") from None
    return arr, has_alpha


def _read_pgm(raw: bytes, image_path: Path) -> NDArray[np.float64]:
    """A binary (P5) or ASCII (P2) PGM, scaled to 0..255."""
    tokens: list[bytes] = []
    pos = 0
    for _ in range(4):
        m = _PGM_TOKEN.match(raw, pos)
        if m is None:
            raise MapFileError(f"{image_path}: PGM header is truncated")
        tokens.append(m.group(1))
        pos = m.end()
    magic = tokens[0]
    try:
        width, height, maxval = (int(t) for t in tokens[1:])
    except ValueError:
        raise MapFileError(f"{image_path}: PGM header width/height/maxval are not integers") from None
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise MapFileError(f"{image_path}: PGM header has width {width}, height {height}, maxval {maxval}")
    n = width * height
    if magic == b"P5":
        body = raw[pos + 1:]  # exactly one whitespace byte after maxval
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        if len(body) < n * dtype.itemsize:
            raise MapFileError(f"{image_path}: PGM data is truncated ({len(body)} bytes for {width}x{height})")
        values = np.frombuffer(body, dtype=dtype, count=n).astype(np.float64)
    else:
        try:
            values = np.array(raw[pos:].split()[:n], dtype=np.float64)
        except ValueError:
            raise MapFileError(f"{image_path}: PGM (P2) data has a non-number") from None
        if values.size < n:
            raise MapFileError(f"{image_path}: PGM data is truncated ({values.size} of {n} values)")
    if maxval != 255:
        values = np.rint(values * (255.0 / maxval))
    return values.reshape(height, width)


# -- writing ------------------------------------------------------------------------------
def write_map(grid: OccupancyGrid, out: str | Path,
              image_format: Literal["pgm", "png"] = "pgm", overwrite: bool = False) -> Path:
    """Write ``grid`` as ``map_saver`` does (trinary image + YAML); returns the YAML path.

    ``out`` is a YAML path (``*.yaml``/``*.yml``; the image goes beside it with the same
    stem) or a folder (``map.yaml`` + ``map.pgm``/``map.png`` in it, created if needed).
    Existing files raise `FileExistsError` unless ``overwrite``.
    """
    if image_format not in ("pgm", "png"):
        raise ValueError(f"image_format must be 'pgm' or 'png'; got {image_format!r}")
    out = Path(out)
    yaml_path = out if out.suffix.lower() in (".yaml", ".yml") else out / "map.yaml"
    image_path = yaml_path.with_suffix("." + image_format)
    if not overwrite:
        for p in (yaml_path, image_path):
            if p.exists():
                raise FileExistsError(f"{p} exists (pass overwrite=True to replace it)")
    yaml_path.parent.mkdir(parents=True, exist_ok=True)
    pixels = np.full(grid.data.shape, _PIXEL_UNKNOWN, dtype=np.uint8)
    pixels[grid.free()] = _PIXEL_FREE
    pixels[grid.occupied()] = _PIXEL_OCCUPIED
    pixels = np.ascontiguousarray(pixels[::-1])  # image row 0 = top of the map
    if image_format == "pgm":
        header = (f"P5\n# CREATOR: corridor_env.mapfile {grid.resolution:.3f} m/pix\n"
                  f"{grid.width} {grid.height}\n255\n").encode("ascii")
        image_path.write_bytes(header + pixels.tobytes())
    else:
        try:
            from PIL import Image
        except ImportError:
            raise RuntimeError("writing a PNG map needs Pillow (pip install pillow); "
                               "or use image_format='pgm'") from None
        Image.fromarray(pixels, mode="L").save(image_path)
    o = grid.origin
    yaml_path.write_text(
        f"image: {image_path.name}\n"
        "mode: trinary\n"
        f"resolution: {grid.resolution!r}\n"
        f"origin: [{o.x!r}, {o.y!r}, {o.theta!r}]\n"
        "negate: 0\n"
        "occupied_thresh: 0.65\n"
        "free_thresh: 0.196\n")
    return yaml_path
