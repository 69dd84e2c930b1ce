"""Benchmark `prepare` end to end (a bare mesh file in, the avatar's files out) on this machine.

Usage: python scripts/bench_prepare.py [--data DIR] [--no-big] [--no-write]   (under the bpy module)
Meshes: MakeHuman's base mesh and its proxy (../shared/data/meshes), the sample humanoid's skin, and
a 2-million-vertex mesh made here from the base mesh (cut into 64 triangles per triangle, an eighth of
them with vertices of their own, as exported meshes split at seams). Writes its section of
docs/benchmarks.md, one per Blender version (`make bench` runs it under each).
"""

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from scripts.benchdoc import data_dir, write_section  # noqa: E402

import bpy  # noqa: E402

from zzavatar_addon.blender.prepare import prepare_file  # noqa: E402
from zzavatar_addon.prepare.mesh import read_obj, subdivided  # noqa: E402

SAMPLE = REPO / "sample_assets" / "humanoid" / "humanoid.obj"


def big_mesh(base, path, levels=3, split_every=8):
    """The base mesh cut `levels` times, every `split_every`-th triangle given its own vertices."""
    mesh = read_obj(base)
    v, t = mesh.vertices, mesh.triangles
    for _ in range(levels):
        v, t = subdivided(v, t)
    own = np.arange(len(t)) % split_every == 0
    extra = v[t[own].ravel()]
    t = t.copy()
    t[own] = len(v) + np.arange(3 * own.sum()).reshape(-1, 3)
    v = np.vstack([v, extra])
    with open(path, "w") as fh:
        fh.write("\n".join(f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in v))
        fh.write("\n")
        fh.write("\n".join(f"f {a + 1} {b + 1} {c + 1}" for a, b, c in t))
        fh.write("\n")
    return path, len(v), len(t)


def run_one(path, out):
    """Prepare one file; (seconds per stage, total seconds, report lines)."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    marks = [("start", time.perf_counter())]
    say = lambda text: marks.append((text, time.perf_counter()))  # noqa: E731
    started = time.perf_counter()
    _, _, _, lines = prepare_file(bpy.context, path, out / Path(path).stem, progress=say)
    total = time.perf_counter() - started
    marks.append(("end", time.perf_counter()))
    stages = {"import": 0.0, "fit": 0.0, "skin": 0.0, "write": 0.0}
    for (text, t0), (_, t1) in zip(marks, marks[1:]):
        key = ("import" if text in ("start", "reading") or text.endswith("vertices") and "skinning" not in text
               else "skin" if text.startswith(("skinning", "weights")) else "write" if text == "writing" else "fit")
        stages[key] += t1 - t0
    return stages, total, lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", help="the shared data folder (default ../shared/data)")
    ap.add_argument("--no-big", action="store_true", help="skip the 2-million-vertex mesh")
    ap.add_argument("--no-write", action="store_true", help="do not update docs/benchmarks.md")
    args = ap.parse_args(argv)
    data = data_dir(args.data)
    version = ".".join(str(v) for v in bpy.app.version[:2])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        files = [(SAMPLE, "sample humanoid skin")]
        for name in ("makehuman_base.obj", "makehuman_proxy741.obj"):
            if (data / "meshes" / name).is_file():
                files.append((data / "meshes" / name, name))
        if not args.no_big and (data / "meshes" / "makehuman_base.obj").is_file():
            made = time.perf_counter()
            path, nv, nt = big_mesh(data / "meshes" / "makehuman_base.obj", tmp / "big.obj")
            print(f"made {path}: {nv} vertices, {nt} triangles in {time.perf_counter() - made:.1f} s", flush=True)
            files.append((path, f"MakeHuman base cut 64-fold ({nv / 1e6:.2f} M vertices)"))
        for path, label in files:
            stages, total, lines = run_one(path, tmp / "out")
            skin = next(line for line in lines if line.startswith("skin: "))[6:]
            kept = next(line for line in lines if line.startswith("kept "))
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            rows.append((label, stages, total, skin, kept, rss))
            print(f"{label}: {total:.1f} s ({', '.join(f'{k} {v:.1f}' for k, v in stages.items())}); {skin}; "
                  f"{kept}; peak memory so far {rss:.0f} MB", flush=True)
    text = [f"<!-- prepare {version}:start -->", f"## Preparing avatars from bare meshes, Blender {version}", "",
            "`scripts/bench_prepare.py`: `prepare` end to end on one file (import, fit the 25 joints, make the",
            "avatar, skin it, write OBJ + MTL + textures + .bvh + .sk), on this shared 2-core machine, one run.",
            "", "| mesh | total s | read (import, arrays) | fit + avatar made | skin | write | skinning | kept | peak RSS MB |",
            "|---|---|---|---|---|---|---|---|---|"]
    for label, stages, total, skin, kept, rss in rows:
        text.append(f"| {label} | {total:.1f} | {stages['import']:.1f} | {stages['fit']:.1f} | {stages['skin']:.1f} | "
                    f"{stages['write']:.1f} | {skin} | {kept.replace('kept ', '')} | {rss:.0f} |")
    text.append(f"<!-- prepare {version}:end -->")
    if not args.no_write:
        write_section(REPO / "docs" / "benchmarks.md", text[0], text[-1], "\n".join(text))
        print("wrote docs/benchmarks.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
