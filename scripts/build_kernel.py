"""Build the compiled kernel (zzavatar_addon/native/zzkernel.c) as a shared library.

    python scripts/build_kernel.py                  this platform, with the C compiler found (CC, cc, gcc, clang)
    python scripts/build_kernel.py --target all     every platform the manifest lists, with zig (pip install ziglang)

Without a compiler it says so and exits 0: the numpy code is used instead. Rebuilds only
when the library is older than its source.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from zzavatar_addon.native import library_path, platform_tag  # noqa: E402

SOURCE = REPO / "zzavatar_addon" / "native" / "zzkernel.c"
FLAGS = ["-O2", "-shared", "-std=c99", "-fvisibility=hidden", "-ffp-contract=off", "-Wall", "-Wextra"]
ZIG_TARGETS = {"linux-x64": "x86_64-linux-gnu.2.17", "linux-arm64": "aarch64-linux-gnu.2.17",
               "windows-x64": "x86_64-windows-gnu", "macos-arm64": "aarch64-macos", "macos-x64": "x86_64-macos"}


def manifest_platforms():
    text = (REPO / "blender_manifest.toml").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("platforms"))
    return [p.strip().strip('"') for p in line.split("=", 1)[1].strip(" []").split(",") if p.strip()]


def host_compiler():
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return [cand]
    return None


def zig():
    try:
        import ziglang  # noqa: F401
    except ImportError:
        return None
    return [sys.executable, "-m", "ziglang", "cc"]


def build(tag, compiler, cross, force=False):
    """Compile the library for `tag`; returns its path (None when up to date is not needed)."""
    out = library_path(tag)
    if not force and out.is_file() and out.stat().st_mtime >= SOURCE.stat().st_mtime:
        print(f"{out.relative_to(REPO)} is up to date")
        return out
    cmd = [*compiler, *FLAGS]
    if cross:
        cmd += ["-target", ZIG_TARGETS[tag], "-s"]      # stripped: what the extension ships
    if not tag.startswith("windows"):
        cmd += ["-fPIC"]
    if tag.startswith("macos"):
        cmd += [f"-Wl,-install_name,@rpath/{out.name}"]     # not the build folder's path
    with tempfile.TemporaryDirectory(prefix="zzkernel-") as tmp:
        # built under its own name in a folder of its own (zig's Windows import library and
        # debug database stay there), then moved into place whole
        built = Path(tmp) / out.name
        cmd += ["-o", str(built), str(SOURCE)]
        if not tag.startswith(("windows", "macos")):
            cmd += ["-lm"]
        subprocess.run(cmd, check=True, cwd=tmp)
        shutil.move(str(built), str(out.with_name(out.name + ".new")))
        out.with_name(out.name + ".new").replace(out)
    print(f"built {out.relative_to(REPO)}")
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--target", default="host", help="host, all, or a platform (linux-x64, macos-arm64, ...)")
    parser.add_argument("--force", action="store_true", help="rebuild even when up to date")
    args = parser.parse_args(argv)
    if args.target == "host":
        cc = host_compiler()
        if cc is None:
            print("WARNING: no C compiler found (CC, cc, gcc, clang): the compiled kernel is not built, "
                  "ZZavatar uses its numpy code (slower live ticks)")
            return 0
        build(platform_tag(), cc, cross=False, force=args.force)
        return 0
    tags = manifest_platforms() if args.target == "all" else [args.target]
    cc = zig()
    if cc is None:
        sys.exit("cross-compiling needs zig: pip install ziglang (make extension installs it)")
    for tag in tags:
        if tag not in ZIG_TARGETS:
            sys.exit(f"unknown platform '{tag}' (known: {', '.join(ZIG_TARGETS)})")
        build(tag, cc, cross=True, force=args.force)
    return 0


if __name__ == "__main__":
    sys.exit(main())
