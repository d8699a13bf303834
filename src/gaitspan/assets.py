"""Locate and fetch the data files GaitSpan needs: robot models, their meshes, licences, seed policies.

The files are not shipped with the package. They are looked up, in this order, in
  1. the folder named by the environment variable GAITSPAN_ASSETS (laid out as robots/..., seeds/...),
  2. the user cache, $XDG_CACHE_HOME/gaitspan/assets (default ~/.cache/gaitspan/assets),
and `gaitspan assets download` fills the cache from the upstream repositories at pinned commits
(every file is checked against the sha256 recorded in `gaitspan._manifest`).

`python -m gaitspan.assets --write-manifest [--from DIR]` regenerates that manifest from a complete
assets folder (default: $GAITSPAN_ASSETS).
"""

from __future__ import annotations

import argparse
import hashlib
import http.client
import json
import os
import posixpath
import sys
import tempfile
import urllib.error
import urllib.parse
import urllib.request
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from gaitspan.errors import GaitSpanError

ENV_ROOT = "GAITSPAN_ASSETS"
ENV_URL = "GAITSPAN_ASSETS_URL"
ENV_AUTO_DOWNLOAD = "GAITSPAN_AUTO_DOWNLOAD"  # "0": never download on first use (explicit setting wins)
FIX_COMMAND = "gaitspan assets download"
_CHUNK = 1 << 20


class MissingAssetError(GaitSpanError, FileNotFoundError):
    """A needed data file is in none of the assets folders."""


class AssetDownloadError(GaitSpanError, RuntimeError):
    """A file could not be fetched (network, HTTP status)."""


class AssetChecksumError(AssetDownloadError):
    """A fetched file does not match the size or sha256 recorded in the manifest."""


@dataclass(frozen=True)
class Asset:
    relpath: str  # posix path inside an assets folder, e.g. "robots/unitree_g1/g1_29dof.xml"
    url: str  # upstream raw URL at a pinned commit
    size: int  # bytes
    sha256: str
    needs: tuple[str, ...] = ()  # files that must sit in the same folder tree (meshes of a model)


@lru_cache(maxsize=1)
def manifest() -> dict[str, Asset]:
    """Every file the project needs, keyed by relpath."""
    from gaitspan._manifest import ASSETS

    return {row[0]: Asset(*row[:4], tuple(row[4])) for row in ASSETS}


# --------------------------------------------------------------------------- where assets live


def cache_dir() -> Path:
    """The user cache folder for assets (honours XDG_CACHE_HOME when it is an absolute path)."""
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "gaitspan" / "assets"


def candidate_roots() -> list[Path]:
    """Folders searched for assets, in priority order."""
    roots = []
    if os.environ.get(ENV_ROOT):
        roots.append(Path(os.environ[ENV_ROOT]).expanduser().absolute())
    roots.append(cache_dir())
    return roots


def _normalise(relpath: str | os.PathLike) -> str:
    return posixpath.normpath(Path(relpath).as_posix())


def _first_missing(root: Path, relpaths: Iterable[str]) -> str | None:
    return next((r for r in relpaths if not (root / r).is_file()), None)


def _missing_message(missing: str, needed_by: str | None, roots: list[Path]) -> str:
    searched = ", ".join(
        f"{ENV_ROOT}={r}" if os.environ.get(ENV_ROOT) and i == 0 else str(r) for i, r in enumerate(roots)
    )
    unset = "" if os.environ.get(ENV_ROOT) else f"{ENV_ROOT} is not set; "
    by = f" (needed by {needed_by})" if needed_by and needed_by != missing else ""
    return (
        f"Missing asset file {missing}{by}; {unset}searched {searched}. "
        f"Set {ENV_ROOT} to a folder laid out as robots/..., seeds/... or run `{FIX_COMMAND}`."
    )


def assets_root(required: Iterable[str | os.PathLike] | None = None) -> Path:
    """The first assets folder holding all `required` relpaths (default: the whole manifest)."""
    needed = [_normalise(r) for r in required] if required is not None else list(manifest())
    roots = candidate_roots()
    first_gap = None
    for root in roots:
        gap = _first_missing(root, needed)
        if gap is None and root.is_dir():
            return root
        first_gap = first_gap or gap
    raise MissingAssetError(_missing_message(first_gap or "(no assets folder exists)", None, roots))


def find_asset(relpath: str | os.PathLike) -> Path:
    """Absolute path of an asset; a model is only taken from a folder that also holds its meshes."""
    rel = _normalise(relpath)
    entry = manifest().get(rel)
    needed = [rel, *(entry.needs if entry else ())]
    roots = candidate_roots()
    first_gap = None
    for root in roots:
        gap = _first_missing(root, needed)
        if gap is None:
            return root / rel
        # Report the gap of the folder that came closest (has the file itself) before any other.
        if first_gap is None or (first_gap == rel and gap != rel):
            first_gap = gap
    if os.environ.get(ENV_AUTO_DOWNLOAD, "1") != "0" and ENV_ROOT not in os.environ and entry is not None:
        # A user with no assets setting gets them fetched into the cache on first use (pinned, sha256-checked).
        print(f"[assets] {rel} not found; downloading it into {cache_dir()} (set {ENV_AUTO_DOWNLOAD}=0 to disable)")
        download(only=[rel])
        return find_asset_offline(rel)
    raise MissingAssetError(_missing_message(first_gap or rel, rel, roots))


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
    """(relpath, path where it was found or None) for every manifest file."""
    roots = candidate_roots()
    found = []
    for rel in manifest():
        found.append((rel, next((r / rel for r in roots if (r / rel).is_file()), None)))
    return found


def _group(relpath: str) -> str:
    return "/".join(relpath.split("/")[:2])  # robots/unitree_g1, seeds/holosoma, ...


def format_status() -> str:
    """Human-readable report: searched folders, per-group counts and where files come from."""
    roots = candidate_roots()
    lines = ["Assets folders searched, in order:"]
    if not os.environ.get(ENV_ROOT):
        lines.append(f"  {ENV_ROOT}: not set")
    for i, root in enumerate(roots):
        label = ENV_ROOT if os.environ.get(ENV_ROOT) and i == 0 else "user cache"
        lines.append(f"  {label}: {root}{'' if root.is_dir() else ' (does not exist)'}")
    groups: dict[str, list[tuple[str, Path | None]]] = {}
    for rel, path in status():
        groups.setdefault(_group(rel), []).append((rel, path))
    n_missing = 0
    for name, rows in groups.items():
        missing = [rel for rel, path in rows if path is None]
        sources = sorted({str(path.parents[len(Path(rel).parts) - 1]) for rel, path in rows if path})
        where = f" from {', '.join(sources)}" if sources else ""
        lines.append(f"{name:<22} {len(rows) - len(missing):>3}/{len(rows)} found{where}")
        if 0 < len(missing) < len(rows):  # a partly present group: name the gaps
            lines += [f"    missing {rel}" for rel in missing[:5]]
            if len(missing) > 5:
                lines.append(f"    ... and {len(missing) - 5} more")
        n_missing += len(missing)
    total = len(manifest())
    if n_missing:
        lines.append(f"{n_missing} of {total} files missing: run `{FIX_COMMAND}` or set {ENV_ROOT}.")
    else:
        lines.append(f"All {total} asset files found.")
    return "\n".join(lines)


# --------------------------------------------------------------------------- download


def select(only: Iterable[str] | None = None) -> list[Asset]:
    """Manifest entries named by `only` (relpaths or folders), plus the meshes and licences they need."""
    entries = manifest()
    if only is None:
        return list(entries.values())
    wanted: set[str] = set()
    for item in [only] if isinstance(only, str) else only:
        key = _normalise(item)
        hits = [r for r in entries if r == key or r.startswith(key.rstrip("/") + "/")]
        if not hits:
            raise KeyError(f"{item!r} names no file of the assets manifest")
        wanted.update(hits)
    for rel in list(wanted):
        wanted.update(entries[rel].needs)
        licence = _licence_for(rel)
        if licence:
            wanted.add(licence)
    return [a for r, a in entries.items() if r in wanted]


def _licence_for(relpath: str) -> str | None:
    """The nearest LICENSE in the manifest above a file (its licence travels with it)."""
    parts = relpath.split("/")[:-1]
    while parts:
        candidate = "/".join([*parts, "LICENSE"])
        if candidate in manifest():
            return candidate
        parts.pop()
    return None


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def file_is_valid(path: Path, asset: Asset) -> bool:
    return path.is_file() and path.stat().st_size == asset.size and sha256_of(path) == asset.sha256


def download(
    dest: str | os.PathLike | None = None,
    base_url: str | None = None,
    only: Iterable[str] | None = None,
    progress: bool = True,
) -> list[Path]:
    """Fetch missing or corrupt files into `dest` (default: the user cache); return the fetched paths.

    Files already valid are skipped, so an interrupted run resumes. With `base_url` (or $GAITSPAN_ASSETS_URL)
    a file is fetched from `{base_url}/{relpath}` instead of its upstream URL.
    """
    from tqdm import tqdm

    dest = Path(dest) if dest is not None else cache_dir()
    base_url = base_url or os.environ.get(ENV_URL) or None
    todo = []
    for asset in select(only):
        target = dest / asset.relpath
        if file_is_valid(target, asset):
            continue
        target.unlink(missing_ok=True)  # known bad: never leave it in place
        todo.append(asset)
    fetched = []
    with tqdm(total=sum(a.size for a in todo), unit="B", unit_scale=True, disable=not progress) as bar:
        for asset in todo:
            url = f"{base_url.rstrip('/')}/{urllib.parse.quote(asset.relpath)}" if base_url else asset.url
            bar.set_description(Path(asset.relpath).name)
            fetched.append(_fetch(url, dest / asset.relpath, asset, bar))
    return fetched


def _fetch(url: str, target: Path, asset: Asset, bar) -> Path:
    """Stream `url` into a temporary file beside `target`, check it, then rename it into place."""
    target.parent.mkdir(parents=True, exist_ok=True)
    for stale in target.parent.glob(f".{target.name}.*.part"):  # left by an interrupted run
        stale.unlink(missing_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".part")
    tmp = Path(tmp_name)
    digest, size = hashlib.sha256(), 0
    try:
        with os.fdopen(fd, "wb") as out:
            try:
                with urllib.request.urlopen(url, timeout=60) as response:
                    while chunk := response.read(_CHUNK):
                        size += len(chunk)
                        if size > asset.size:
                            break  # larger than recorded: wrong file, stop reading
                        digest.update(chunk)
                        out.write(chunk)
                        bar.update(len(chunk))
            except (urllib.error.URLError, http.client.HTTPException, OSError) as err:
                raise AssetDownloadError(f"Could not fetch {asset.relpath} from {url}: {err}") from err
        if size != asset.size or digest.hexdigest() != asset.sha256:
            got = f"{size} bytes" if size != asset.size else f"sha256 {digest.hexdigest()}"
            raise AssetChecksumError(
                f"sha256/size mismatch for {asset.relpath} from {url}: expected {asset.size} bytes with "
                f"sha256 {asset.sha256}, got {got}; the file was not written."
            )
        os.chmod(tmp, 0o644)  # mkstemp makes it owner-only; a cache file is ordinary data
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target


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
        kept = len(manifest()) - len(fetched)
        print(f"Fetched {len(fetched)} files into {dest} ({kept} were already there and valid).")
        return 0
    print(f"error: unknown assets action {action!r}; use 'show' or 'download'.", file=sys.stderr)
    return 2


# --------------------------------------------------------------------------- manifest generation

# Upstream repositories @ pinned commits (see robots/README.md and seeds/README.md of the assets folder).
SOURCES = {
    "unitree_mujoco": ("unitreerobotics/unitree_mujoco", "c598f103acb87a5fd3de7c9037f4dab6aa7f232b"),
    "booster_assets": ("BoosterRobotics/booster_assets", "486da0f864016676de6dab724fd60a8a551655d1"),
    "holosoma": ("amazon-far/holosoma", "fc600e7db2de580509eedaa656ca6c601bd3af9b"),
}
_HOLOSOMA_LOCO = "src/holosoma_inference/holosoma_inference/models/loco"
# Local file or folder/ -> (source, path there). Exact files win over folders; licences sit at repo roots.
UPSTREAM_PATHS = {
    "robots/unitree_g1/LICENSE": ("unitree_mujoco", "LICENSE"),
    "robots/unitree_g1/": ("unitree_mujoco", "unitree_robots/g1/"),
    "robots/booster_t1/LICENSE": ("booster_assets", "LICENSE"),
    "robots/booster_t1/": ("booster_assets", "robots/T1/"),
    "robots/booster_k1/LICENSE": ("booster_assets", "LICENSE"),
    "robots/booster_k1/": ("booster_assets", "robots/K1/"),
    "robots/holosoma/LICENSE": ("holosoma", "LICENSE"),
    "robots/holosoma/g1/": ("holosoma", "src/holosoma/holosoma/data/robots/g1/"),
    "robots/holosoma/t1/": ("holosoma", "src/holosoma/holosoma/data/robots/t1/"),
    "seeds/holosoma/LICENSE": ("holosoma", "LICENSE"),
    "seeds/holosoma/fastsac_g1_29dof.onnx": ("holosoma", f"{_HOLOSOMA_LOCO}/g1_29dof/fastsac_g1_29dof.onnx"),
    "seeds/holosoma/fastsac_t1_29dof.onnx": ("holosoma", f"{_HOLOSOMA_LOCO}/t1_29dof/fastsac_t1_29dof.onnx"),
}
_MANIFEST_PATH = Path(__file__).with_name("_manifest.py")


def upstream_url(relpath: str) -> str:
    """raw.githubusercontent.com URL of a local asset relpath at its pinned commit."""
    if relpath in UPSTREAM_PATHS:
        source, path = UPSTREAM_PATHS[relpath]
    else:
        folders = [k for k in UPSTREAM_PATHS if k.endswith("/") and relpath.startswith(k)]
        if not folders:
            raise KeyError(f"no upstream source is known for {relpath}")
        folder = max(folders, key=len)
        source, prefix = UPSTREAM_PATHS[folder]
        path = prefix + relpath[len(folder) :]
    repo, commit = SOURCES[source]
    return f"https://raw.githubusercontent.com/{repo}/{commit}/{path}"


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


def build_manifest(root: Path) -> list[Asset]:
    """Manifest entries for every file under root/robots and root/seeds (the READMEs excepted)."""
    rows = []
    for path in sorted(p for top in ("robots", "seeds") for p in (root / top).rglob("*") if p.is_file()):
        rel = path.relative_to(root).as_posix()
        if path.name == "README.md":  # written for this project, not an upstream file
            continue
        needs: list[str] = []
        if path.suffix in (".xml", ".urdf"):
            for ref in referenced_files(path):
                ref_rel = posixpath.normpath(os.path.relpath(ref, root).replace(os.sep, "/"))
                if not (root / ref_rel).is_file():
                    raise FileNotFoundError(f"{rel} references {ref_rel}, which is not in {root}")
                needs.append(ref_rel)
        rows.append(Asset(rel, upstream_url(rel), path.stat().st_size, sha256_of(path), tuple(sorted(set(needs)))))
    return rows


def write_manifest(root: Path, out: Path = _MANIFEST_PATH) -> int:
    """Write the manifest module for the files in `root`; return how many files it lists."""
    assets = build_manifest(root)
    lines = [
        '"""Every data file GaitSpan needs.',
        "",
        'Generated by `python -m gaitspan.assets --write-manifest --from DIR`; do not edit by hand."""',
        "",
        "# (relpath, upstream url at a pinned commit, size in bytes, sha256, files needed in the same folder tree)",
        "ASSETS = (",
    ]
    q = json.dumps  # double-quoted string literals
    for a in assets:
        lines += ["    (", *(f"        {v}," for v in (q(a.relpath), q(a.url), a.size, q(a.sha256)))]
        lines += ["        (" + ("" if a.needs else "),")]
        if a.needs:
            lines += [f"            {q(n)}," for n in a.needs] + ["        ),"]
        lines.append("    ),")
    lines += [")", ""]
    out.write_text("\n".join(lines))
    manifest.cache_clear()
    return len(assets)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m gaitspan.assets", description=__doc__.splitlines()[0])
    parser.add_argument("action", nargs="?", default="show", choices=["show", "download"])
    parser.add_argument("--write-manifest", action="store_true", help="regenerate gaitspan/_manifest.py")
    parser.add_argument("--from", dest="source", default=os.environ.get(ENV_ROOT), help="complete assets folder")
    args = parser.parse_args(argv)
    if args.write_manifest:
        if not args.source:
            parser.error(f"--write-manifest needs --from DIR or {ENV_ROOT}")
        count = write_manifest(Path(args.source))
        print(f"wrote {_MANIFEST_PATH} ({count} files)")
        return 0
    return assets_main(args.action)


if __name__ == "__main__":
    sys.exit(main())
