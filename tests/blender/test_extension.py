"""`make extension`'s zip: Blender's validator accepts it, it installs, enables and imports the avatar."""

import importlib.util
import subprocess
import sys
import tomllib
import zipfile

import pytest

pytest.importorskip("bpy")

from ..conftest import REPO, SAMPLES  # noqa: E402

INSTALLED = """
import sys, bpy, addon_utils
bpy.ops.wm.read_factory_settings(use_empty=True)
repo = bpy.context.preferences.extensions.repos.new(
    name="zztest", module="zztest", custom_directory=sys.argv[1], source="USER")
addon_utils.extensions_refresh(ensure_wheels=True)
assert bpy.ops.preferences.addon_enable(module="bl_ext.zztest.zzavatar") == {"FINISHED"}
import bl_ext.zztest.zzavatar as installed
assert installed.__file__.startswith(sys.argv[1]), installed.__file__
assert bpy.ops.zzavatar.import_avatar(filepath=sys.argv[2]) == {"FINISHED"}
arm = [o for o in bpy.data.objects if o.type == "ARMATURE"][0]
mesh = bpy.data.objects["humanoid"]
assert mesh.parent == arm and mesh.modifiers["Armature"].object == arm
print("bones", len(arm.data.bones), "groups", len(mesh.vertex_groups))
local = bpy.utils.extension_path_user("bl_ext.zztest.zzavatar", path="", create=True)
print("user", local)
import glob, os
site = os.path.join(bpy.utils.user_resource("EXTENSIONS"), ".local", "lib", "python*", "site-packages")
print("wheels", sorted(os.path.basename(p) for p in glob.glob(os.path.join(site, "*"))))
# play and demo as the installed extension runs them: their default avatar and samples
# must come from the installed package, not from a checkout beside it
assert bpy.ops.preferences.addon_disable(module="bl_ext.zztest.zzavatar") == {"FINISHED"}
from bl_ext.zztest.zzavatar.__main__ import main
from bl_ext.zztest.zzavatar.cli import play
assert play.DEFAULT_AVATAR.is_file() and str(play.DEFAULT_AVATAR).startswith(sys.argv[1]), play.DEFAULT_AVATAR
status = main(["play", str(play.SAMPLES / "takes" / "sample_take.zztake"), "--frames", "30"])
print("play status", status)
from bl_ext.zztest.zzavatar.sources.vmc import VmcSource   # python-osc, installed from the zip's wheel
vmc = VmcSource(port=0)
vmc.start()
vmc.stop()
print("vmc", vmc.status)
"""


def test_manifest_is_valid():
    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text())
    assert manifest["id"] == "zzavatar" and manifest["blender_version_min"] == "4.2.0"
    assert "files" in manifest["permissions"] and len(manifest["tagline"]) <= 64
    # the bundled libusb (LGPL) and pyusb are credited, as "YEAR[-YEAR] NAME" (Blender's rule)
    credits = manifest["copyright"]
    assert any("libusb" in c and "LGPL-2.1" in c for c in credits)
    assert any("PyUSB" in c and "BSD-3-Clause" in c for c in credits)
    assert all(c.split(" ", 1)[0].replace("-", "").isdigit() for c in credits)


def test_zips_per_platform_validate_install_and_run_play(tmp_path):
    """One zip per platform, each with only its own libusb wheel; our Python, the samples and
    the wheels, no compiled code of ours (no toolchain needed); installed, the avatar imports
    and play runs on the installed package's own samples."""
    out = tmp_path / "dist"
    built = subprocess.run([sys.executable, str(REPO / "scripts" / "build_extension.py"), "--output", str(out)],
                           capture_output=True, text=True, timeout=900)
    assert built.returncode == 0, built.stdout + built.stderr
    platforms = {"linux_x64": "manylinux", "windows_x64": "win_amd64", "macos_arm64": "macosx_11_0_arm64",
                 "macos_x64": "macosx_10_9_x86_64"}
    zips = {p: out / f"zzavatar-0.1.0-{p}.zip" for p in platforms}
    assert sorted(out.glob("*.zip")) == sorted(zips.values())
    assert built.stdout.strip().splitlines()[-4:] == [str(z) for z in zips.values()]
    for platform, tag in platforms.items():
        names = zipfile.ZipFile(zips[platform]).namelist()
        assert "blender_manifest.toml" in names and "__init__.py" in names
        assert "sample_assets/humanoid/humanoid.obj" in names and "sample_assets/takes/sample_take.zztake" in names
        assert any(n.startswith("wheels/pyusb-") for n in names)
        assert any(n.startswith("wheels/python_osc-") for n in names)
        libusb = [n for n in names if n.startswith("wheels/libusb_package-")]
        assert len(libusb) == 1 and tag in libusb[0], (platform, libusb)
        assert not any("__pycache__" in n for n in names)
        ours = [n for n in names if not n.startswith("wheels/")]
        assert not [n for n in ours if n.endswith((".so", ".dll", ".dylib", ".pyd", ".c", ".h"))], ours
        # the tracker ships; its evaluation tools (synthetic scenes, renderer, scoring) do not;
        # the Kinect emulator ships in its own subpackage (`--emulate`)
        assert "tracker/tracker.py" in names and "tracker/worker.py" in names
        assert not [n for n in names if n.startswith("evaluation/")]
        assert "kinect/emulator/backend.py" in names
    zip_path = zips["linux_x64"]
    repo_dir = tmp_path / "repo"
    repo_dir.mkdir()
    spec = importlib.util.spec_from_file_location("build_extension", REPO / "scripts" / "build_extension.py")
    build_extension = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build_extension)
    blender_ext = build_extension.blender_ext
    installed = subprocess.run([sys.executable, str(blender_ext()), "install-files", str(zip_path),
                                "--local-dir", str(repo_dir)], capture_output=True, text=True, timeout=300)
    assert installed.returncode == 0, installed.stdout + installed.stderr
    env = {"HOME": str(tmp_path / "home"), "PATH": "/usr/bin:/bin"}
    done = subprocess.run([sys.executable, "-c", INSTALLED, str(repo_dir),
                           str(SAMPLES / "humanoid" / "humanoid.obj")],
                          capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "bones 24 groups 24" in done.stdout
    assert "play status 0" in done.stdout and "30 ticks" in done.stdout, done.stdout + done.stderr
    wheels = next(line for line in done.stdout.splitlines() if line.startswith("wheels "))
    assert "'usb'" in wheels and "'libusb_package'" in wheels, wheels   # installed from the zip's wheels
    assert "'pythonosc'" in wheels and "vmc stopped" in done.stdout, done.stdout
