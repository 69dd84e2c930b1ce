"""Shared test fixtures: the real recordings in ../shared/data, and Blender availability."""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_assets"


def shared_data_dir():
    """The shared recordings folder, or None when this clone has none beside it."""
    env = os.environ.get("ZZAVATAR_SHARED_DATA")
    path = Path(env) if env else REPO.parent / "shared" / "data"
    return path if path.is_dir() else None


@pytest.fixture
def shared_data():
    """Path of ../shared/data; skips the test when it is absent."""
    path = shared_data_dir()
    if path is None:
        pytest.skip("../shared/data is absent (only the team's machines have it)")
    return path


def shared_file(*parts):
    """A file in ../shared/data, skipping the test when it is absent."""
    base = shared_data_dir()
    path = None if base is None else base.joinpath(*parts)
    if path is None or not path.exists():
        pytest.skip(f"shared data file {'/'.join(parts)} is absent")
    return path


def process_gone(pid):
    """Whether a process has ended (and was reaped: no zombie left)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.fixture
def as_extension(tmp_path):
    """import_module for the add-on installed as an extension: the package is then
    bl_ext.user_default.zzavatar (a name a child process's Python does not have)."""
    import importlib
    import sys
    root = tmp_path / "bl_ext" / "user_default"
    root.mkdir(parents=True)
    (tmp_path / "bl_ext" / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "zzavatar").symlink_to(REPO / "zzavatar_addon", target_is_directory=True)
    sys.path.insert(0, str(tmp_path))
    yield lambda name: importlib.import_module(f"bl_ext.user_default.zzavatar.{name}")
    sys.path.remove(str(tmp_path))
    for name in [m for m in sys.modules if m == "bl_ext" or m.startswith("bl_ext.")]:
        del sys.modules[name]


class StepClock:
    """A clock the test sets by hand (sources and sessions take any clock)."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now
