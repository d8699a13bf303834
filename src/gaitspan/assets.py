"""Locate and fetch the data files GaitSpan needs: robot models, their meshes, licences, seed policies.

The files are not shipped with the package. They are looked up, in this order, in
  1. the folder named by the environment variable GAITSPAN_ASSETS (laid out as robots/..., seeds/...),
  2. the user cache, $XDG_CACHE_HOME/gaitspan/assets (default ~/.cache/gaitspan/assets).
`gaitspan assets download` fills the cache from the upstream repositories at pinned commits, and a file missing on
first use is fetched the same way unless GAITSPAN_ASSETS is set or GAITSPAN_AUTO_DOWNLOAD=0. `assets_registry.txt`
lists every file with its sha256 and the pinned URLs; pooch downloads and checks each file.
"""

from __future__ import annotations

import logging
import os
import posixpath
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from urllib.parse import urlparse

from gaitspan.errors import GaitSpanError

log = logging.getLogger(__name__)

ENV_ROOT = "GAITSPAN_ASSETS"
ENV_URL = "GAITSPAN_ASSETS_URL"  # a mirror serving the assets tree, used instead of the upstream URLs
ENV_AUTO_DOWNLOAD = "GAITSPAN_AUTO_DOWNLOAD"  # "0": never download on first use
FIX_COMMAND = "gaitspan assets download"
REGISTRY = Path(__file__).with_name("assets_registry.txt")


class MissingAssetError(GaitSpanError, FileNotFoundError):
    """A needed data file is in none of the assets folders."""


class AssetDownloadError(GaitSpanError, RuntimeError):
    """A file could not be fetched (no network, HTTP status)."""


class AssetChecksumError(AssetDownloadError):
    """A fetched file does not have the sha256 recorded in the registry."""


@dataclass(frozen=True)
class Asset:
    """One file of the assets tree: where it goes, where it comes from (a pinned URL) and its sha256."""
    relpath: str  # posix path inside an assets folder, e.g. "robots/unitree_g1/g1_29dof.xml"
    url: str  # upstream raw URL at a pinned commit
    sha256: str


@lru_cache(maxsize=1)
def manifest() -> dict[str, Asset]:
    """Every file the project needs, keyed by relpath (read from `assets_registry.txt`)."""
    sources: list[tuple[str, str]] = []
    hashes: dict[str, str] = {}
    for line in REGISTRY.read_text().splitlines():
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        if fields[0] == "@":
            sources.append((fields[1], fields[2]))
        else:
            hashes[fields[0]] = fields[1]

    def url(rel: str) -> str:
        prefix, base = max(((p, b) for p, b in sources if rel.startswith(p)), key=lambda s: len(s[0]))
        return base + rel[len(prefix):]

    return {rel: Asset(rel, url(rel), sha) for rel, sha in hashes.items()}


# --------------------------------------------------------------------------- where assets live
def released_seed_asset(robot: str) -> str | None:
    """The assets path of ``robot``'s released Holosoma walking seed, None for a robot that has none."""
    rel = f"seeds/holosoma/fastsac_{robot}.onnx"
    return rel if rel in manifest() else None


def zoo_seeds(robot: str, zoo: Path = Path("zoo")) -> list[Path]:
    """The project's own walking seeds for ``robot`` in the zoo (``zoo/<robot>_seed*/seed.onnx``), sorted."""
    return sorted(zoo.glob(f"{robot}_seed*/seed.onnx")) if zoo.is_dir() else []


def zoo_grown(robot: str, zoo: Path = Path("zoo")) -> list[Path]:
    """The project's grown policies for ``robot`` in the zoo (``zoo/<robot>_gaitspan*/policy.pt``), sorted."""
    return sorted(zoo.glob(f"{robot}_gaitspan*/policy.pt")) if zoo.is_dir() else []


def cache_dir() -> Path:
    """The user cache folder for assets (honours XDG_CACHE_HOME when it is an absolute path)."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "gaitspan" / "assets"


def candidate_roots() -> list[Path]:
    """Folders searched for assets, in priority order."""
    roots = [Path(os.environ[ENV_ROOT]).expanduser().absolute()] if os.environ.get(ENV_ROOT) else []
    return [*roots, cache_dir()]


def _normalise(relpath: str | os.PathLike) -> str:
    return posixpath.normpath(Path(relpath).as_posix())


def referenced_files(model: Path) -> list[Path]:
    """Files an MJCF (<mesh file>, resolved against compiler meshdir) or URDF (<mesh filename>) loads."""
    tree = ET.parse(model).getroot()
    base = model.parent
    if tree.tag == "robot":  # URDF: paths relative to the file
        return [base / m.get("filename") for m in tree.iter("mesh") if m.get("filename")]
    meshdir = assetdir = texturedir = ""
    for compiler in tree.iter("compiler"):
        assetdir = compiler.get("assetdir", assetdir)
        meshdir = compiler.get("meshdir", meshdir)
        texturedir = compiler.get("texturedir", texturedir)
    dirs = {"mesh": meshdir or assetdir, "skin": meshdir or assetdir, "texture": texturedir or assetdir}
    dirs["hfield"] = assetdir
    return [base / dirs[e.tag] / e.get("file") for e in tree.iter() if e.tag in dirs and e.get("file")]


def needed_files(root: Path, relpath: str) -> list[str]:
    """Relpaths the model root/relpath loads (its meshes), read from the model itself; [] for other files."""
    if not relpath.endswith((".xml", ".urdf")):
        return []
    refs = referenced_files(root / relpath)
    return sorted({posixpath.normpath(os.path.relpath(p, root).replace(os.sep, "/")) for p in refs})


def _gap(root: Path, relpath: str) -> str | None:
    """The first file of relpath (or of the meshes it loads) that root lacks; None when all are there."""
    if not (root / relpath).is_file():
        return relpath
    return next((n for n in needed_files(root, relpath) if not (root / n).is_file()), None)


def _missing_message(missing: str, needed_by: str | None, roots: list[Path]) -> str:
    setting = bool(os.environ.get(ENV_ROOT))
    searched = ", ".join(f"{ENV_ROOT}={r}" if setting and i == 0 else str(r) for i, r in enumerate(roots))
    unset = "" if setting else f"{ENV_ROOT} is not set; "
    by = f" (needed by {needed_by})" if needed_by and needed_by != missing else ""
    return (
        f"Missing asset file {missing}{by}; {unset}searched {searched}. "
        f"Set {ENV_ROOT} to a folder laid out as robots/..., seeds/... or run `{FIX_COMMAND}`."
    )


def assets_root(required: Iterable[str | os.PathLike] | None = None) -> Path:
    """The first assets folder holding all `required` relpaths (default: every registry file)."""
    needed = [_normalise(r) for r in required] if required is not None else list(manifest())
    roots = candidate_roots()
    gaps = [next((r for r in needed if not (root / r).is_file()), None) for root in roots]
    for root, gap in zip(roots, gaps):
        if gap is None and root.is_dir():
            return root
    raise MissingAssetError(_missing_message(next(filter(None, gaps), "(no assets folder exists)"), None, roots))


def find_asset(relpath: str | os.PathLike) -> Path:
    """Absolute path of an asset; a model is only taken from a folder that also holds its meshes."""
    rel = _normalise(relpath)
    roots = candidate_roots()
    gaps = []
    for root in roots:
        gap = _gap(root, rel)
        if gap is None:
            return root / rel
        gaps.append(gap)
    if os.environ.get(ENV_AUTO_DOWNLOAD, "1") != "0" and ENV_ROOT not in os.environ and rel in manifest():
        # A user with no assets setting gets them fetched into the cache on first use (pinned, sha256-checked).
        log.info(f"[assets] {rel} not found; downloading it into {cache_dir()} (set {ENV_AUTO_DOWNLOAD}=0 to disable)")
        download(only=[rel])
        return find_asset_offline(rel)
    # Report the gap of the folder that came closest (holds the file itself, lacks a mesh) before any other.
    raise MissingAssetError(_missing_message(next((g for g in gaps if g != rel), rel), rel, roots))


def find_asset_offline(relpath: str | os.PathLike) -> Path:
    """`find_asset` without the automatic download."""
    previous = os.environ.get(ENV_AUTO_DOWNLOAD)
    os.environ[ENV_AUTO_DOWNLOAD] = "0"
    try:
        return find_asset(relpath)
    finally:
        if previous is None:
            del os.environ[ENV_AUTO_DOWNLOAD]
        else:
            os.environ[ENV_AUTO_DOWNLOAD] = previous


# --------------------------------------------------------------------------- status
def status() -> list[tuple[str, Path | None]]:
    """(relpath, path where it was found or None) for every registry file."""
    roots = candidate_roots()
    return [(rel, next((r / rel for r in roots if (r / rel).is_file()), None)) for rel in manifest()]


def format_status() -> str:
    """Human-readable report: searched folders, per-group counts and where files come from."""
    roots = candidate_roots()
    setting = bool(os.environ.get(ENV_ROOT))
    lines = ["Assets folders searched, in order:"] + ([] if setting else [f"  {ENV_ROOT}: not set"])
    for i, root in enumerate(roots):
        label = ENV_ROOT if setting and i == 0 else "user cache"
        lines.append(f"  {label}: {root}{'' if root.is_dir() else ' (does not exist)'}")
    groups: dict[str, list[tuple[str, Path | None]]] = {}
    for rel, path in status():
        groups.setdefault("/".join(rel.split("/")[:2]), []).append((rel, path))  # robots/unitree_g1, ...
    n_missing = 0
    for name, rows in groups.items():
        missing = [rel for rel, path in rows if path is None]
        sources = sorted({str(path.parents[len(Path(rel).parts) - 1]) for rel, path in rows if path})
        where = f" from {', '.join(sources)}" if sources else ""
        lines.append(f"{name:<22} {len(rows) - len(missing):>3}/{len(rows)} found{where}")
        if 0 < len(missing) < len(rows):  # a partly present group: name the gaps
            lines += [f"    missing {rel}" for rel in missing[:5]]
            lines += [f"    ... and {len(missing) - 5} more"] if len(missing) > 5 else []
        n_missing += len(missing)
    total = len(manifest())
    if n_missing:
        lines.append(f"{n_missing} of {total} files missing: run `{FIX_COMMAND}` or set {ENV_ROOT}.")
    else:
        lines.append(f"All {total} asset files found.")
    return "\n".join(lines)


# --------------------------------------------------------------------------- download
def select(only: Iterable[str] | None = None) -> list[Asset]:
    """Registry entries named by `only` (relpaths or folders), plus the licences above them."""
    entries = manifest()
    if only is None:
        return list(entries.values())
    wanted: set[str] = set()
    for item in [only] if isinstance(only, str) else only:
        key = _normalise(item)
        hits = [r for r in entries if r == key or r.startswith(key.rstrip("/") + "/")]
        if not hits:
            raise KeyError(f"{item!r} names no file of the assets registry")
        wanted.update(hits)
    for rel in list(wanted):  # the nearest LICENSE above a file travels with it
        parts = rel.split("/")[:-1]
        while parts and "/".join([*parts, "LICENSE"]) not in entries:
            parts.pop()
        if parts:
            wanted.add("/".join([*parts, "LICENSE"]))
    return [a for r, a in entries.items() if r in wanted]


def download(
    dest: str | os.PathLike | None = None,
    base_url: str | None = None,
    only: Iterable[str] | None = None,
    progress: bool = True,
) -> list[Path]:
    """Fetch missing or corrupt files (and the meshes of the models among them) into `dest` (default: the user
    cache); return the fetched paths.

    Files already valid are skipped, so an interrupted run resumes. With `base_url` (or $GAITSPAN_ASSETS_URL)
    a file is fetched from `{base_url}/{relpath}` instead of its upstream URL.
    """
    import pooch
    from tqdm import tqdm

    dest = Path(dest) if dest is not None else cache_dir()
    base_url = base_url or os.environ.get(ENV_URL) or None
    entries = manifest()
    fetcher = pooch.create(
        path=dest, base_url=base_url.rstrip("/") + "/" if base_url else "",
        registry={rel: f"sha256:{a.sha256}" for rel, a in entries.items()},
        urls={} if base_url else {rel: a.url for rel, a in entries.items()},
    )
    pooch.get_logger().setLevel(logging.WARNING)  # no "Downloading file ..." line per file
    todo, seen, fetched = [a.relpath for a in select(only)], set(), []
    # leave=False: the bar is erased when done or on an error, so an error message stands alone.
    with tqdm(total=len(todo), unit="file", leave=False, disable=None if progress else True) as bar:
        while todo:
            rel = todo.pop(0)
            seen.add(rel)
            target = dest / rel
            if not (target.is_file() and pooch.file_hash(str(target)) == entries[rel].sha256):
                target.unlink(missing_ok=True)  # known bad: never leave it in place
                _fetch(fetcher, rel, target)
                fetched.append(target)
            for need in needed_files(dest, rel):
                if need not in entries:
                    raise AssetDownloadError(f"{rel} loads {need}, which the assets registry does not list")
                if need not in seen and need not in todo:
                    todo.append(need)
                    bar.total += 1
            bar.update(1)
    return fetched


def _fetch(fetcher, rel: str, target: Path) -> None:
    """pooch fetch (temporary file, sha256 check, rename); on failure remove the folders it made."""
    import requests

    made, folder = [], target.parent
    while not folder.exists():
        made.append(folder)
        folder = folder.parent
    url = fetcher.get_url(rel)
    try:
        fetcher.fetch(rel)
    except BaseException as err:
        for folder in made:  # deepest first; never one that existed before
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()
        if isinstance(err, requests.RequestException):
            if isinstance(err, requests.HTTPError) and err.response is not None:
                reason = f"HTTP {err.response.status_code} {err.response.reason}"
            else:
                reason = f"no connection to {urlparse(url).netloc}"
            raise AssetDownloadError(
                f"Could not fetch {rel} from {url} ({reason}). Offline, set {ENV_ROOT} to a folder holding the "
                f"assets (robots/..., seeds/...); online, run `{FIX_COMMAND}` again."
            ) from None
        if isinstance(err, ValueError) and "hash" in str(err).lower():
            raise AssetChecksumError(
                f"sha256 mismatch for {rel} from {url}: expected sha256 {fetcher.registry[rel][7:]}; "
                "the file was not written."
            ) from None
        raise


# --------------------------------------------------------------------------- command line
def assets_main(action: str = "show") -> int:
    """`gaitspan assets` (action "show") and `gaitspan assets download`; returns an exit code."""
    if action == "show":
        print(format_status())
        return 0 if all(path is not None for _, path in status()) else 1
    if action == "download":
        dest = cache_dir()
        try:
            fetched = download(dest)
        except AssetDownloadError as err:
            print(f"error: {err}", file=sys.stderr)
            return 1
        print(f"Fetched {len(fetched)} files into {dest}; the others were already there and valid.")
        return 0
    print(f"error: unknown assets action {action!r}; use 'show' or 'download'.", file=sys.stderr)
    return 2
