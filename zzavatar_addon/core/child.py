"""Child processes running a module of this package (the tracker, the VMC receiver), and the
length-prefixed pickled messages they exchange with Blender over their stdin and stdout.

The child is the same Python (Blender's bundled one inside Blender), started with `python -c`,
the package imported under its own dotted name (zzavatar_addon, or bl_ext.user_default.zzavatar
when installed as an extension), so a pickled object's class means the same in both."""

import json
import os
import pickle
import struct
import subprocess
import sys
from pathlib import Path

PACKAGE = __package__.rpartition(".")[0]          # zzavatar_addon, or bl_ext.user_default.zzavatar
PACKAGE_DIR = Path(__file__).resolve().parents[1]
SIZE = struct.Struct("<I")                         # length of the pickled message that follows
# The couriers in Blender's process (threads passing a child's messages on) run below its UI
# thread: measured, fewer of its ticks waited for a core (Kinect v1, 4.2: p95 2.4-2.6 -> 1.9-2.0 ms)
COURIER_NICE = 10

_BOOT = (
    "import importlib, importlib.util, json, sys, types\n"
    "cfg = json.loads(sys.argv[1])\n"
    "sys.path[:0] = cfg['path']\n"
    "parts = cfg['package'].split('.')\n"
    "for k in range(1, len(parts)):\n"
    "    name = '.'.join(parts[:k])\n"
    "    if name not in sys.modules:\n"
    "        mod = types.ModuleType(name); mod.__path__ = []; sys.modules[name] = mod\n"
    "spec = importlib.util.spec_from_file_location(cfg['package'], cfg['init'],\n"
    "                                              submodule_search_locations=[cfg['dir']])\n"
    "pkg = importlib.util.module_from_spec(spec); sys.modules[cfg['package']] = pkg\n"
    "spec.loader.exec_module(pkg)\n"
    "importlib.import_module(cfg['package'] + '.' + cfg['module']).main()\n"
)


def spawn(module, env=None, pass_fds=()):
    """Start `python -c` running PACKAGE.module's main(), with pipes on its stdin and stdout."""
    cfg = {"path": [p for p in sys.path if p], "package": PACKAGE, "dir": str(PACKAGE_DIR),
           "init": str(PACKAGE_DIR / "__init__.py"), "module": module}
    flags = getattr(subprocess, "CREATE_NO_WINDOW", 0)
    return subprocess.Popen([sys.executable, "-c", _BOOT, json.dumps(cfg)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, creationflags=flags, env={**os.environ, **(env or {})},
                            pass_fds=pass_fds)


def lower_priority(nice, thread=False):
    """Lower this process's priority (nice), or with thread=True only the calling thread's
    (Linux, where nice is per thread; a no-op elsewhere): Blender's UI thread goes first."""
    try:
        if thread:
            import threading
            if sys.platform.startswith("linux"):
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
        elif hasattr(os, "nice"):
            os.nice(nice)
    except OSError:
        pass        # not permitted here: the default priority is no error


def read_message(stream):
    """One length-prefixed block from a pipe."""
    (size,) = SIZE.unpack(_read_exactly(stream, SIZE.size))
    return _read_exactly(stream, size)


def write_message(stream, blob):
    stream.write(SIZE.pack(len(blob)) + blob)
    stream.flush()


def send(stream, obj):
    """Pickle an object into one message."""
    write_message(stream, pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))


def receive(stream):
    """The object of the next message."""
    return pickle.loads(read_message(stream))


def _read_exactly(stream, size):
    data = stream.read(size) if size else b""
    if data is None or len(data) != size:
        raise EOFError("the child process closed its output")
    return data


def end(child, wait=0.5):
    """The child's exit code, killing it if it has not ended within `wait` s."""
    try:
        return child.wait(wait)
    except subprocess.TimeoutExpired:
        child.kill()
        return child.wait()


def finish(child, wait=0.5):
    """End a child for good: its input closed (which ends it), killed if it lingers past
    `wait` s, its output closed; returns its exit code."""
    close(child.stdin)
    code = end(child, wait)
    close(child.stdout)
    return code


def close(stream):
    try:
        stream.close()
    except OSError:
        pass
