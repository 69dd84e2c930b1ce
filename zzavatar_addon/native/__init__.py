"""The compiled kernel (zzkernel.c) through ctypes, where it is built for this platform.

The live tick's solve costs about a hundred numpy calls of a microsecond each; the kernel
does the same arithmetic in one call. Everything works without it (the numpy code is the
reference and stays in use where the library is missing, fails its checks, or
ZZAVATAR_NATIVE=0 is set). Built by `scripts/build_kernel.py` (`make` does it).
"""

import ctypes
import os
import platform
import sys
from pathlib import Path

import numpy as np

ABI = 2
HERE = Path(__file__).resolve().parent
_i64p = ctypes.POINTER(ctypes.c_int64)
_f64p = ctypes.POINTER(ctypes.c_double)


class ZZPlan(ctypes.Structure):
    """The C struct ZZPlan (see zzkernel.c), field for field."""

    _fields_ = [(n, ctypes.c_int64) for n in ("abi", "count", "total", "nb", "nh", "rows", "n_out", "no_flip")] + [
        ("steady", ctypes.c_double), ("half_guard", ctypes.c_double),
        ("g_nnz", ctypes.c_int64), ("g_row", _i64p), ("g_col", _i64p), ("g_val", _f64p),
        ("d_nnz", ctypes.c_int64), ("d_row", _i64p), ("d_col", _i64p), ("d_val", _f64p),
        ("dirs", _f64p), ("hmts", _f64p),
        ("flip", ctypes.POINTER(ctypes.c_uint8)),
        ("bones", _i64p), ("ipr", _i64p), ("ip", _i64p), ("held_state", _i64p), ("held_order", _i64p),
        ("held_parent", _i64p), ("iout", _i64p), ("root_rows", _i64p),
        ("rest_root", _f64p), ("work", _f64p)]


def platform_tag(system=None, machine=None):
    """This platform as Blender's extension manifest names it (linux-x64, macos-arm64, ...)."""
    system = (system or sys.platform).lower()
    machine = (machine or platform.machine()).lower()
    os_name = ("windows" if system.startswith(("win", "cygwin")) else
               "macos" if system.startswith("darwin") else "linux")
    arch = "arm64" if machine in ("arm64", "aarch64") else "x64"
    return f"{os_name}-{arch}"


def library_path(tag=None):
    tag = tag or platform_tag()
    ext = {"windows": ".dll", "macos": ".dylib"}.get(tag.split("-")[0], ".so")
    return HERE / f"zzkernel-{tag}{ext}"


def _load():
    if os.environ.get("ZZAVATAR_NATIVE", "1") == "0":
        return None, "disabled by ZZAVATAR_NATIVE=0"
    path = library_path()
    if not path.is_file():
        return None, f"not built for {platform_tag()} ({path.name} missing)"
    try:
        lib = ctypes.CDLL(str(path))
        lib.zz_abi.restype = ctypes.c_int64
        if lib.zz_abi() != ABI:
            return None, f"{path.name} is ABI {lib.zz_abi()}, expected {ABI}: rebuild it"
        lib.zz_work_size.restype = ctypes.c_int64
        lib.zz_work_size.argtypes = [ctypes.c_int64] * 3
        lib.zz_plan_solve.restype = ctypes.c_int
        lib.zz_plan_solve.argtypes = [ctypes.POINTER(ZZPlan)] + [ctypes.c_void_p] * 6
        lib.zz_euro_positions.restype = ctypes.c_int
        lib.zz_euro_positions.argtypes = [ctypes.c_int64] + [ctypes.c_void_p] * 4 + [ctypes.c_double] * 5 \
            + [ctypes.c_void_p] * 3
    except (OSError, AttributeError) as exc:
        return None, f"{path.name} does not load: {exc}"
    return lib, f"loaded {path.name}"


LIB, STATUS = _load()
_state = {"on": True, "warned": False}


def use(on):
    """Whether solver plans and One Euro filters made from now on use the kernel (where it is
    loaded); returns the old setting. Tests and benchmarks compare the two codes with it."""
    old, _state["on"] = _state["on"], bool(on)
    return old


def active():
    """Whether a new plan or filter should use the kernel."""
    return LIB is not None and _state["on"]


def disagrees(what):
    """Warn, once per process, that the kernel's first result differed from the numpy code's."""
    if not _state["warned"]:
        _state["warned"] = True
        import warnings
        warnings.warn(f"ZZavatar: the compiled kernel ({STATUS}) disagrees with the numpy {what}; using numpy",
                      RuntimeWarning, stacklevel=3)


class Slots:
    """Fresh output arrays for the kernel, with their addresses known without asking numpy
    (about 3 us a time): chunks of `count` frames are allocated at a time, and each frame
    takes the next slot. Whoever keeps a frame's arrays keeps its chunk alive; a slot is
    never written twice, so arrays handed out are never changed afterwards."""

    def __init__(self, shapes, count=64):
        self.shapes = [tuple(s) for s in shapes]     # float64 arrays of a slot
        self.bytes = [8 * int(np.prod(s)) for s in self.shapes]
        self.count = count
        self.next = count

    def __deepcopy__(self, memo):
        return Slots(self.shapes, self.count)     # chunks of its own: addresses are not copied

    def peek(self):
        """The next slot's array addresses (take() hands its arrays out; a failed call takes none)."""
        k = self.next
        if k == self.count:
            self.chunks = [np.empty((self.count,) + s) for s in self.shapes]
            self.bases = [c.ctypes.data for c in self.chunks]
            self.next = k = 0
        return [b + n * k for b, n in zip(self.bases, self.bytes)]

    def take(self):
        """The next slot's arrays, in the order of shapes."""
        k = self.next
        self.next = k + 1
        return [c[k] for c in self.chunks]
