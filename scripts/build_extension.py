"""Build the installable extension zips with Blender's own extension tool, the wheels bundled:
one zip per platform of the manifest (`blender_ext.py build --split-platforms`), each with only
its own libusb wheel, each validated.

    python scripts/build_extension.py --output dist     (any Python whose bpy is installed)
"""

import argparse
import importlib.util
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# Third-party wheels, pinned: pyusb and python-osc (the VMC source and sender's OSC) are pure
# Python; libusb-package carries libusb per platform.
WHEELS = ["pyusb==1.3.1", "libusb-package==1.0.30.1", "importlib_resources==7.1.0", "python-osc==1.10.2"]
PLATFORMS = {"linux-x64": "manylinux_2_17_x86_64", "windows-x64": "win_amd64",
             "macos-arm64": "macosx_11_0_arm64", "macos-x64": "macosx_10_9_x86_64"}


def blender_ext():
    """Path of blender_ext.py inside the installed bpy wheel."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        sys.exit("bpy is not installed in this Python: run `make extension`")
    found = sorted(Path(spec.submodule_search_locations[0]).glob(
        "*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        sys.exit("blender_ext.py not found inside the bpy package")
    return found[-1]


def download_wheels(cache):
    """The wheels for every platform, downloaded once into `cache`."""
    cache.mkdir(parents=True, exist_ok=True)
    for tag in PLATFORMS.values():
        subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--no-deps", "--only-binary=:all:",
                        "--platform", tag, "--python-version", "3.11", "-d", str(cache), *WHEELS], check=True)
    return sorted(cache.glob("*.whl"))


def stage(build, wheels):
    """A folder laid out as the zip: manifest, the add-on package's files, wheels/."""
    if build.exists():
        shutil.rmtree(build)
    shutil.copytree(REPO / "zzavatar_addon", build, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copytree(REPO / "sample_assets", build / "sample_assets")
    (build / "wheels").mkdir()
    for wheel in wheels:
        shutil.copy2(wheel, build / "wheels" / wheel.name)
    manifest = (REPO / "blender_manifest.toml").read_text()
    listed = ",\n".join(f'  "./wheels/{w.name}"' for w in wheels)
    manifest = manifest.replace("wheels = []", f"wheels = [\n{listed},\n]")
    (build / "blender_manifest.toml").write_text(manifest)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=str(REPO / "dist"), help="folder for the zip")
    args = parser.parse_args(argv)
    tool = blender_ext()
    wheels = download_wheels(REPO / "build" / "wheels")
    out = Path(args.output).resolve()
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="zzavatar-build-") as tmp:   # builds may run side by side
        source = Path(tmp) / "zzavatar"
        stage(source, wheels)
        subprocess.run([sys.executable, str(tool), "build", "--split-platforms", "--source-dir", str(source),
                        "--output-dir", str(out)], check=True)
    version = tomllib.loads((REPO / "blender_manifest.toml").read_text())["version"]
    zips = [out / f"zzavatar-{version}-{platform.replace('-', '_')}.zip" for platform in PLATFORMS]
    for path in zips:
        subprocess.run([sys.executable, str(tool), "validate", str(path)], check=True)
    print("\n".join(map(str, zips)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
