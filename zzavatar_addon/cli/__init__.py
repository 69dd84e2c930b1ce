"""Command-line subcommands of `python -m zzavatar_addon`."""

from pathlib import Path

# The bundled avatars, skeletons and takes: beside the package in the repository, inside it in
# the extension zip (scripts/build_extension.py puts them there), so the installed extension has them.
_PACKAGE = Path(__file__).resolve().parents[1]
SAMPLES = next((d for d in (_PACKAGE / "sample_assets", _PACKAGE.parent / "sample_assets") if d.is_dir()),
               _PACKAGE.parent / "sample_assets")
