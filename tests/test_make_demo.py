"""`make demo` draws the overlay picture with the Blender 5.x venv when the demo's Blender (4.2) cannot."""

import shutil
import subprocess

import pytest

from .conftest import REPO

DEMO = "-m zzavatar_addon demo -o out"
OVERLAY = "-m zzavatar_addon overlay -o out"


def _commands(**pythons):
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    done = subprocess.run(["make", "-n", "demo", *(f"{k}={v}" for k, v in pythons.items())], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return [line for line in done.stdout.splitlines() if "-m zzavatar_addon" in line]


def test_both_blenders_the_demo_on_4_2_the_picture_on_5_x():
    assert _commands(PY311="/usr/bin/python3.11", PY313="/usr/bin/python3.13") == [
        f".venv/py311/bin/python {DEMO}", f".venv/py313/bin/python {OVERLAY}"]


def test_only_5_x_the_demo_draws_it_itself():
    assert _commands(PY311="", PY313="/usr/bin/python3.13") == [f".venv/py313/bin/python {DEMO}"]


def test_only_4_2_the_demo_says_it_cannot():
    assert _commands(PY311="/usr/bin/python3.11", PY313="") == [f".venv/py311/bin/python {DEMO}"]
