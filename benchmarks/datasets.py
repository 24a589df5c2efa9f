"""The public Freiburg SLAM-benchmark logs and their relations: a registry, and where to
find each file on this machine or on the net.

Each `Dataset` names its CARMEN log and its ``.relations`` file (Kuemmerle et al. 2009),
with the sha256 of the unpacked file, a download URL (a ``.bz2`` is unpacked), the
recording's authors and the citation. `locate` looks for a file, in this order:

1. the mirror folders: ``$CORRIDOR_ENV_DATA/<dataset>/<file>``, then
   ``../shared/data/real/<dataset>/<file>`` beside the repository, where present;
2. the user's cache (``pooch.os_cache("corridor-env")``, or ``$CORRIDOR_ENV_CACHE``);
3. a download with `pooch` into that cache, checked against the registered sha256.

A file whose sha256 is not known here (no public copy was found to take it from) is never
downloaded: put it in a mirror folder. When nothing works, `DataUnavailable` says in one
line what to download and where to put it. A file found with the wrong sha256 is an error,
never used.

The data are not this project's: the logs and relations come from the Freiburg
SLAM-evaluation page (http://ais.informatik.uni-freiburg.de/slamevaluation/datasets.php),
released under Creative Commons Attribution; cite Kuemmerle et al. 2009 and credit the
recording's authors.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DataFile", "Dataset", "DATASETS", "DataUnavailable", "locate", "dataset",
           "mirror_folders", "cache_folder", "CITATION"]

CITATION = ('R. Kuemmerle, B. Steder, C. Dornhege, M. Ruhnke, G. Grisetti, C. Stachniss and '
            'A. Kleiner, "On Measuring the Accuracy of SLAM Algorithms", Autonomous Robots '
            '27(4):387-407, 2009, doi:10.1007/s10514-009-9155-6')
"""The paper the relations come from; cite it with any of these data."""

_MOLA = ("https://raw.githubusercontent.com/MOLAorg/mola_test_datasets/"
         "13a2ed141116bc654e14ffca1d88fb740b3d1253/datasets/radish/")
_XIAOFENG = ("https://raw.githubusercontent.com/xiaofeng419/SLAM-2D-LIDAR-SCAN/"
             "d469252f5b33e574bd239ad2625779497ac1d4cc/DataSet/RawData/")
_FREIBURG = "http://ais.informatik.uni-freiburg.de/slamevaluation/datasets/"
_REPO_MIRROR = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"


class DataUnavailable(ValueError):
    """A data file that is neither on this machine nor downloadable (one-line message)."""


@dataclass(frozen=True)
class DataFile:
    """One file of a dataset: its ``name`` once unpacked, the ``sha256`` of that file
    (None: not known here, so never downloaded), the ``url`` it is published at (a
    ``.bz2`` is unpacked after download) and the sha256 of the downloaded file
    (``download_sha256``; the same as ``sha256`` when it is not compressed)."""

    name: str
    sha256: str | None
    url: str
    download_sha256: str | None = None

    @property
    def compressed(self) -> bool:
        """True when the download is a ``.bz2`` to unpack."""
        return self.url.endswith(".bz2")


@dataclass(frozen=True)
class Dataset:
    """A registered log: ``name`` (the folder name), ``title``, ``recorded_by``, the
    ``log`` and ``relations`` files (relations None: none published) and a ``note``."""

    name: str
    title: str
    recorded_by: str
    log: DataFile
    relations: DataFile | None
    note: str = ""

    @property
    def citation(self) -> str:
        """What to cite when using it."""
        return f"{self.title}, recorded by {self.recorded_by}; {CITATION} (CC BY)"


DATASETS: dict[str, Dataset] = {d.name: d for d in (
    Dataset("intel", "Intel Research Lab, Seattle", "Dirk Haehnel",
            DataFile("intel.clf", "8db0ad6231b48bad4118e6a2dc78e83213b2c306be3b4ed80a90969891abfe7b",
                     _MOLA + "intel.clf.bz2",
                     "d9ce4addefc9405d5e78fd883d2214766552537d262009f8e6f0137885f9f72a"),
            DataFile("intel.relations",
                     "330378f153eeae652d6756c1746f335801f66c3e097d90611548e6c4f593c359",
                     _XIAOFENG + "intel.relations")),
    Dataset("aces", "ACES Building, University of Texas at Austin", "Patrick Beeson",
            DataFile("aces.clf", "1b6a069ebbfe261f2bae8bfe1ee91426932d2b964e8c2c0927b15663a4297390",
                     _MOLA + "aces.clf.bz2",
                     "b663e2976ed0621c2bec0cc20c4e7cc117b88db5bac6f921d3fbaa9685d2232a"),
            DataFile("aces.relations",
                     "11a15800a751b6f9413078a021d49c7cda85a768c2a465433b4fae7ef57b03d5",
                     _MOLA + "aces.relations"),
            note="ipc stamps count from the start of the run (about 70 s), not from 1970"),
    Dataset("fr079", "Freiburg Building 079", "Cyrill Stachniss",
            DataFile("fr079.clf", "d7ef6348cf29c2b71702f3a3ac779cb19a28184e11a031ee4150ec3b5f4696e6",
                     _MOLA + "fr079.clf.bz2",
                     "9c3930e17957889c24986390dc7fe3eeddd3d7019a8172085dbed8a28a0e6b77"),
            DataFile("fr079.relations",
                     "7e7f06b4aca455cb68f1f23d04e7c7316c5e17773e872734c860ed7a274cdfc7",
                     _XIAOFENG + "fr079.relations"),
            note="360 beams at 0.5 deg"),
    Dataset("mit-csail", "MIT CSAIL Building", "Cyrill Stachniss",
            DataFile("mit-csail.clf",
                     "f40f31cf9e561cb2a0cb0ca2f4a809abb319543cd1b2875f6c8c6a0138559ca4",
                     _MOLA + "mit-csail.clf.bz2",
                     "e010703e450a20e71a97b0e8de88d9474040c8106e547ff894d885e67a309b47"),
            DataFile("mit-csail.relations", None, _FREIBURG + "mit-csail.relations"),
            note="361 beams, no ODOM lines; no public copy of the relations with a known "
                 "sha256 was found: download them from the Freiburg page"),
    Dataset("mit-killian", "MIT Killian Court", "Mike Bosse and John Leonard",
            DataFile("mit-killian.clf", None, _FREIBURG + "mit-killian.clf"),
            DataFile("mit-killian.relations",
                     "0b0f8dfc0746f9dee20b9d6d2a47a805674fd2f5be94f0ba11876bc6e97fab4b",
                     _XIAOFENG + "mit-killian.relations"),
            note="no public copy of the log with a known sha256 was found: download it "
                 "from the Freiburg page"),
)}
"""The registered datasets by name."""


def dataset(name: str) -> Dataset:
    """The registered dataset ``name``; unknown names raise `ValueError` listing them."""
    try:
        return DATASETS[name]
    except KeyError:
        raise ValueError(f"unknown dataset {name!r}; registered: {', '.join(DATASETS)}") from None


def mirror_folders() -> list[Path]:
    """The local mirror folders, in the order they are searched."""
    folders = []
    env = os.environ.get("CORRIDOR_ENV_DATA")
    if env:
        folders.append(Path(env).expanduser())
    if _REPO_MIRROR.is_dir():
        folders.append(_REPO_MIRROR)
    return folders


def cache_folder() -> Path:
    """The user's download cache (``$CORRIDOR_ENV_CACHE`` or pooch's OS cache)."""
    env = os.environ.get("CORRIDOR_ENV_CACHE")
    if env:
        return Path(env).expanduser()
    import pooch

    return Path(pooch.os_cache("corridor-env"))


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _checked(path: Path, file: DataFile) -> Path:
    if file.sha256 is not None:
        got = _sha256(path)
        if got != file.sha256:
            raise DataUnavailable(f"{path} has sha256 {got}, expected {file.sha256} for "
                                  f"{file.name}: a different or damaged file (replace it with "
                                  f"{file.url})")
    return path


def locate(data: Dataset, file: DataFile, *, mirrors: list[Path] | None = None,
           cache: Path | None = None, download: bool = True) -> Path:
    """The path of ``file`` of ``data`` on this machine, downloading it into the cache
    when needed and allowed (see the module docstring)."""
    mirrors = mirror_folders() if mirrors is None else mirrors
    for folder in mirrors:
        path = folder / data.name / file.name
        if path.is_file():
            return _checked(path, file)
    cache = cache_folder() if cache is None else cache
    cached = cache / data.name / file.name
    if cached.is_file():
        return _checked(cached, file)
    where = (f"{mirrors[0] / data.name / file.name}" if mirrors
             else f"$CORRIDOR_ENV_DATA/{data.name}/{file.name} or {cached}")
    unpack = " and bunzip2 it" if file.compressed else ""
    hint = f"download {file.url}{unpack} and put it at {where}"
    if file.sha256 is None:
        raise DataUnavailable(f"{data.name}: {file.name} is not on this machine and has no "
                              f"known sha256 to check a download against; {hint}")
    if not download:
        raise DataUnavailable(f"{data.name}: {file.name} is not on this machine; {hint}")
    return _download(data, file, cache / data.name, hint)


def _download(data: Dataset, file: DataFile, folder: Path, hint: str) -> Path:
    import pooch
    import requests

    processor = pooch.Decompress(method="bzip2", name=file.name) if file.compressed else None
    expected = file.download_sha256 or file.sha256
    pooch.get_logger().setLevel("WARNING")  # our own messages say what happens
    try:
        got = pooch.retrieve(file.url, known_hash=f"sha256:{expected}",
                             fname=Path(file.url).name, path=folder, processor=processor,
                             progressbar=False)
    except requests.RequestException as exc:
        raise DataUnavailable(f"{data.name}: cannot download {file.name} "
                              f"({type(exc).__name__}); {hint}") from None
    except ValueError as exc:  # pooch: the download's hash does not match
        if "hash" not in str(exc).lower():
            raise
        raise DataUnavailable(f"{data.name}: the download of {file.url} does not have the "
                              f"registered sha256 {expected}: not used; {hint}") from None
    path = Path(got)
    try:
        return _checked(path, file)
    except DataUnavailable:
        path.unlink()
        raise
