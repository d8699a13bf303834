"""Assets layer: where data files are found, the registry, and the verified download (local servers only)."""

import contextlib
import dataclasses
import functools
import hashlib
import os
import posixpath
import re
import shutil
import socket
import threading
import tomllib
import xml.etree.ElementTree as ET
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from gaitspan import assets
from gaitspan.assets import (
    AssetChecksumError,
    AssetDownloadError,
    MissingAssetError,
    assets_main,
    assets_root,
    cache_dir,
    download,
    find_asset,
    format_status,
    manifest,
    status,
)
from gaitspan.cli import main

SHARED = Path(os.environ.get("GAITSPAN_ASSETS", "/work/shared"))
pytestmark = pytest.mark.skipif(not (SHARED / "robots").is_dir(), reason="needs the shared assets folder")

SEED = "seeds/holosoma/fastsac_g1_29dof.onnx"
T1_MODEL = "robots/booster_t1/T1_23dof.xml"
PINNED = {
    "unitreerobotics/unitree_mujoco": "c598f103acb87a5fd3de7c9037f4dab6aa7f232b",
    "BoosterRobotics/booster_assets": "486da0f864016676de6dab724fd60a8a551655d1",
    "amazon-far/holosoma": "fc600e7db2de580509eedaa656ca6c601bd3af9b",
}


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def env(tmp_path, monkeypatch):
    """No GAITSPAN_ASSETS, an empty private cache, no proxy for the local server."""
    monkeypatch.delenv("GAITSPAN_ASSETS", raising=False)
    monkeypatch.delenv("GAITSPAN_ASSETS_URL", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("NO_PROXY", "127.0.0.1")
    monkeypatch.setenv("no_proxy", "127.0.0.1")
    return monkeypatch


def put(root: Path, relpath: str, data: bytes | None = None) -> Path:
    """Place a file (a copy of the shared one unless data is given) at root/relpath."""
    target = root / relpath
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(data if data is not None else (SHARED / relpath).read_bytes())
    return target


class QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@contextlib.contextmanager
def serve(directory: Path):
    server = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(QuietHandler, directory=str(directory)))
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_port}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join()


# --------------------------------------------------------------------------- resolution


def test_gaitspan_assets_folder_is_used_first(env, tmp_path):
    put(cache_dir(), SEED)  # a cache copy must not shadow the explicit setting
    env.setenv("GAITSPAN_ASSETS", str(SHARED))
    assert assets_root() == SHARED
    assert find_asset(SEED) == SHARED / SEED
    assert find_asset(Path("robots") / "unitree_g1" / ".." / "unitree_g1" / "g1_29dof.xml") == (
        SHARED / "robots/unitree_g1/g1_29dof.xml"
    )


def test_cache_follows_xdg_then_home(env, tmp_path):
    assert cache_dir() == tmp_path / "xdg" / "gaitspan" / "assets"
    env.delenv("XDG_CACHE_HOME")
    env.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "gaitspan" / "assets"
    env.setenv("XDG_CACHE_HOME", "relative/dir")  # the XDG spec says ignore relative paths
    assert cache_dir() == tmp_path / "home" / ".cache" / "gaitspan" / "assets"


def test_cache_is_used_when_setting_is_absent_or_lacks_the_file(env, tmp_path):
    cached = put(cache_dir(), SEED)
    assert find_asset(SEED) == cached
    assert assets_root(required=[SEED]) == cache_dir()
    env.setenv("GAITSPAN_ASSETS", str(tmp_path / "empty"))
    assert find_asset(SEED) == cached
    with pytest.raises(MissingAssetError):
        assets_root()  # the whole manifest is in neither folder


def test_model_is_only_found_together_with_its_meshes(env, tmp_path):
    env.setenv("GAITSPAN_ASSETS", str(tmp_path / "partial"))
    put(tmp_path / "partial", "robots/booster_k1/K1_22dof.xml")  # meshes absent
    with pytest.raises(MissingAssetError, match=r"robots/booster_k1/meshes/\S+\.STL \(needed by robots/booster_k1"):
        find_asset("robots/booster_k1/K1_22dof.xml")
    for mesh in mesh_files_of("robots/booster_k1/K1_22dof.xml"):
        put(tmp_path / "partial", mesh)
    assert find_asset("robots/booster_k1/K1_22dof.xml") == tmp_path / "partial/robots/booster_k1/K1_22dof.xml"


def test_missing_asset_error_is_one_actionable_line(env):
    with pytest.raises(MissingAssetError) as info:
        find_asset(SEED)
    message = str(info.value)
    assert isinstance(info.value, FileNotFoundError)
    assert "\n" not in message
    assert SEED in message and "GAITSPAN_ASSETS" in message and "gaitspan assets download" in message
    assert str(cache_dir()) in message


# --------------------------------------------------------------------------- manifest


def test_manifest_matches_the_shared_files_and_pinned_sources():
    listed = manifest()
    on_disk = {
        p.relative_to(SHARED).as_posix()
        for top in ("robots", "seeds")
        for p in (SHARED / top).rglob("*")
        if p.is_file() and p.name != "README.md"
    }
    assert set(listed) == on_disk
    for rel, entry in listed.items():
        assert sha256(SHARED / rel) == entry.sha256, rel
        match = re.fullmatch(r"https://raw\.githubusercontent\.com/([^/]+/[^/]+)/([0-9a-f]{40})/(.+)", entry.url)
        assert match and PINNED[match[1]] == match[2], entry.url
        upstream_path = match[3]
        assert posixpath.basename(upstream_path) == posixpath.basename(rel)
        if rel.endswith("/LICENSE"):
            assert upstream_path == "LICENSE"  # the licences sit at the repository roots
    assert listed["robots/unitree_g1/meshes/pelvis.STL"].url.endswith("/unitree_robots/g1/meshes/pelvis.STL")
    assert listed["robots/holosoma/t1/t1_29dof.xml"].url.endswith("/src/holosoma/holosoma/data/robots/t1/t1_29dof.xml")
    assert listed["seeds/holosoma/fastsac_t1_29dof.onnx"].url.endswith(
        "/src/holosoma_inference/holosoma_inference/models/loco/t1_29dof/fastsac_t1_29dof.onnx"
    )


def test_registry_ships_as_package_data():
    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert assets.REGISTRY.name in pyproject["tool"]["setuptools"]["package-data"]["gaitspan"]
    assert assets.REGISTRY.parent == Path(assets.__file__).parent and assets.REGISTRY.is_file()


def mesh_files_of(model: str) -> set[str]:
    """Independent reading of the mesh paths a model loads (MJCF meshdir + file, URDF filename)."""
    root = ET.parse(SHARED / model).getroot()
    folder = posixpath.dirname(model)
    if root.tag == "robot":
        return {posixpath.normpath(f"{folder}/{m.get('filename')}") for m in root.iter("mesh")}
    meshdir = next((c.get("meshdir") for c in root.iter("compiler") if c.get("meshdir")), "")
    return {posixpath.normpath(f"{folder}/{meshdir}/{m.get('file')}") for m in root.iter("mesh") if m.get("file")}


def test_manifest_covers_every_mesh_the_models_reference():
    listed = manifest()
    models = [rel for rel in listed if rel.endswith((".xml", ".urdf"))]
    assert len(models) == 7
    for model in models:
        meshes = mesh_files_of(model)
        assert len(meshes) > 10, model
        assert meshes <= set(listed), model
        assert set(assets.needed_files(SHARED, model)) == meshes, model
    assert len(mesh_files_of("robots/unitree_g1/g1_29dof.xml")) == 36  # spot check: 36 <mesh> assets


# --------------------------------------------------------------------------- download


def test_download_subset_from_local_server_verifies_and_resumes(env, tmp_path):
    import mujoco

    dest = tmp_path / "dest"
    expected = {"seeds/holosoma/LICENSE", SEED, "seeds/holosoma/fastsac_t1_29dof.onnx", T1_MODEL}
    expected |= {"robots/booster_t1/LICENSE", *mesh_files_of(T1_MODEL)}
    with serve(SHARED) as url:
        fetched = download(dest, base_url=url, only=["seeds/holosoma", T1_MODEL], progress=False)
        assert {p.relative_to(dest).as_posix() for p in fetched} == expected
        on_disk = {p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file()}
        assert on_disk == expected  # nothing else (no URDF-only meshes, no .part leftovers)
        for rel in expected:
            assert sha256(dest / rel) == manifest()[rel].sha256

        assert download(dest, base_url=url, only=["seeds/holosoma", T1_MODEL], progress=False) == []
        (dest / SEED).write_bytes(b"truncated")
        env.setenv("GAITSPAN_ASSETS_URL", url)  # the environment variable works like base_url
        assert download(dest, only=[T1_MODEL, SEED], progress=False) == [dest / SEED]
        assert sha256(dest / SEED) == manifest()[SEED].sha256

    env.setenv("GAITSPAN_ASSETS", str(dest))
    model = mujoco.MjModel.from_xml_path(str(find_asset(T1_MODEL)))
    assert model.nu == 23


def test_corrupt_served_file_raises_and_leaves_nothing(env, tmp_path):
    served, dest = tmp_path / "served", tmp_path / "dest"
    licence = "seeds/holosoma/LICENSE"
    good = (SHARED / licence).read_bytes()
    put(served, licence, good[:-1] + bytes([good[-1] ^ 1]))  # same size, one bit flipped
    put(dest, licence, b"an old broken copy")
    with serve(served) as url, pytest.raises(AssetChecksumError) as info:
        download(dest, base_url=url, only=[licence], progress=False)
    message = str(info.value)
    assert "sha256" in message and licence in message and manifest()[licence].sha256 in message
    assert list((dest / "seeds/holosoma").iterdir()) == []


def test_unreachable_file_raises_download_error_naming_the_url(env, tmp_path):
    put(tmp_path / "served", "seeds/holosoma/LICENSE")  # the seed's licence is there, the seed is not
    with serve(tmp_path / "served") as url, pytest.raises(AssetDownloadError, match="404") as info:
        download(tmp_path / "dest", base_url=url, only=[SEED], progress=False)
    assert f"{url}/{SEED}" in str(info.value)
    assert not (tmp_path / "dest" / SEED).exists()


def test_unknown_selection_is_rejected(env, tmp_path):
    with pytest.raises(KeyError, match="robots/nao"):
        download(tmp_path, only=["robots/nao"], progress=False)


# --------------------------------------------------------------------------- status and command line


def test_status_and_show_report_found_and_missing(env, tmp_path, capsys):
    env.setenv("GAITSPAN_ASSETS", str(tmp_path / "partial"))
    put(tmp_path / "partial", SEED)
    rows = dict(status())
    assert len(rows) == len(manifest())
    assert rows[SEED] == tmp_path / "partial" / SEED
    assert rows["seeds/holosoma/LICENSE"] is None
    text = format_status()
    assert "seeds/holosoma" in text and "1/3 found" in text and "missing seeds/holosoma/LICENSE" in text
    assert "gaitspan assets download" in text
    assert assets_main("show") == 1
    assert "1/3 found" in capsys.readouterr().out

    env.setenv("GAITSPAN_ASSETS", str(SHARED))
    assert assets_main("show") == 0
    assert f"All {len(manifest())} asset files found." in capsys.readouterr().out
    assert assets_main("bogus") == 2


def test_cli_download_fills_the_cache(env, tmp_path, capsys):
    served = tmp_path / "served"
    shutil.copytree(SHARED / "seeds", served / "seeds")
    env.setattr(assets, "select", lambda only=None: [manifest()[r] for r in manifest() if r.startswith("seeds/")])
    with serve(served) as url:
        env.setenv("GAITSPAN_ASSETS_URL", url)
        assert assets_main("download") == 0
    assert "Fetched 3 files" in capsys.readouterr().out
    assert find_asset(SEED) == cache_dir() / SEED


def closed_port_url() -> str:
    """A localhost URL nobody listens on: what an offline machine sees for every upstream host."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return f"http://127.0.0.1:{sock.getsockname()[1]}"


def test_offline_download_is_one_error_line_naming_both_fixes_and_leaves_no_folders(env, tmp_path, capsys):
    real, dead = manifest(), closed_port_url()
    offline = {r: dataclasses.replace(a, url=a.url.replace("https://raw.githubusercontent.com", dead))
               for r, a in real.items()}
    env.setattr(assets, "manifest", lambda: offline)
    env.setenv("GAITSPAN_AUTO_DOWNLOAD", "1")  # conftest turns it off; every URL here is the dead port
    # A readable policy file (it is read before the robot), so eval gets as far as the robot's model.
    policy = str(Path(__file__).resolve().parents[1] / "zoo" / "g1_23dof_seed_cpu" / "seed.onnx")
    for argv, code in ((["assets", "download"], 1), (["eval", "--robot", "k1_22dof", "--policy", policy], 2)):
        assert main(argv) == code  # explicit download, then the automatic one on first use
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: Could not fetch robots/"), err
        assert "GAITSPAN_ASSETS" in err[0] and "gaitspan assets download" in err[0] and dead in err[0]
        assert not (tmp_path / "xdg" / "gaitspan").exists()  # no empty cache folders left behind
