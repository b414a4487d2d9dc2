"""The extension packages of every platform (``python3 build.py package --platform all``), checked
by the real Blender 4.3's own ``blender --command extension validate``; each holds its own
platform's library and nothing of the others', and Blender installs only the one built for the
platform it runs on (the Linux one is installed and baked by tests/test_real_blender_install.py
and test_addon_real_blender.py).

Skipped unless 'python3 build.py blender' has provisioned the chroot (tools/real_blender.py).
"""
from __future__ import annotations

import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from addon import platforms
from tests.real_blender_support import MARKS as pytestmark  # noqa: F401
from tools import real_blender

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def packages() -> dict[str, Path]:
    sys.path.insert(0, str(ROOT))
    try:
        import build
    finally:
        sys.path.remove(str(ROOT))
    return dict(zip(platforms.PLATFORMS, build.build_packages(list(platforms.PLATFORMS))))


def blender_command(*args, binds=(), env=None):
    result = real_blender.run_in_chroot(["blender", "--command", "extension", *map(str, args)],
                                        binds=[str(ROOT), *map(str, binds)], env=env, timeout=180, network=False)
    return result.returncode, result.stdout + result.stderr


def test_blender_validates_every_platforms_package(packages):
    for platform, package in packages.items():
        assert package.name == f"silhouette_bake-0.1.0-{platforms.package_suffix(platform)}.zip"
        code, output = blender_command("validate", package)
        assert code == 0 and "Success parsing TOML" in output, f"{platform}: {output[-2000:]}"


def test_each_package_holds_its_own_library_and_the_wheels(packages):
    python_files = None
    for platform, package in packages.items():
        with zipfile.ZipFile(package) as archive:
            names = set(archive.namelist())
            manifest = tomllib.loads(archive.read("blender_manifest.toml").decode())
        assert sorted(n for n in names if n.startswith("lib/")) == [f"lib/{platforms.library_file(platform)}"]
        assert manifest["build"]["generated"]["platforms"] == [platform]
        assert manifest["platforms"] == list(platforms.PLATFORMS)
        wheels = manifest["wheels"]
        assert manifest["build"]["generated"]["wheels"] == wheels
        assert {w.removeprefix("./") for w in wheels} <= names
        ours = {n for n in names if n.endswith(".py")}
        python_files = python_files or ours
        assert ours == python_files and "platforms.py" in ours and "dependencies.py" in ours


def test_blender_installs_only_the_package_of_its_platform(packages, tmp_path):
    assert platforms.current() == "linux-x64"
    env = {"BLENDER_USER_RESOURCES": str(tmp_path)}
    for platform in ("windows-x64", "macos-arm64", "macos-x64"):
        code, output = blender_command("install-file", "-r", "user_default", "-e", packages[platform],
                                       binds=[tmp_path], env=env)
        assert f"This platform (linux-x64) isn't one of ({platform})" in output, output[-2000:]
        assert not (tmp_path / "extensions" / "user_default" / "silhouette_bake").exists()
