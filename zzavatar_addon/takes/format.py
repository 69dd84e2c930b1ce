"""The ZZavatar take format (.zztake), versions 1 and 2: raw pose samples as captured.

Layout (all binary numbers little-endian):

1. Header: one line of UTF-8 text, ``ZZTAKE `` then a JSON object then ``\\n``.
   Keys: ``format`` ("zztake"), ``version`` (1), ``source_kind`` (for example
   "kinect_v2", "take", "bvh"), ``joints`` (joint names in record order; the
   template's 25 Kinect v2 joints), ``units`` ("m"), ``axes`` (text naming the
   coordinate frame), ``time_unit`` ("s"), ``orientations`` (bool: whether records
   carry them), ``record_size`` (bytes), ``created`` (ISO 8601 UTC) and ``meta``
   (free JSON object: name, sensor, notes).
2. Records, one per sample, each exactly ``record_size`` bytes:
   ``b"ZR"`` magic (2), user id uint16 (2), sequence number uint32 (4, counting from 0),
   timestamp float64 seconds (8), positions float32 J x 3 (12 J), states uint8 J
   (0 not tracked, 1 inferred, 2 tracked), orientations float32 J x 4 (w, x, y, z;
   only when the header says so), CRC-32 uint32 of all preceding bytes of the record (4).
   For 25 joints a record is 345 bytes (745 with orientations).
   Version 2 (written only for takes that have them; docs/take_format.md) adds the header
   keys ``bones`` and ``blend_shapes`` (names) and per record, before the CRC, the sender's
   bones float32 B x 7 (world position xyz, rotation wxyz; NaN where not sent) and its
   blend-shape values float32 S (NaN where not set).
3. Footer: ``ZZEND `` then a JSON object (``samples``, ``duration``, ``recovered``)
   then ``\\n``. A file without it was not closed (a crash); it still reads, and
   :func:`recover` truncates any torn tail and writes the footer.

Durability: the writer issues one unbuffered ``write`` per sample, so once
``append`` returns the sample is in the operating system and survives the
process being killed. ``fsync_every=N`` also asks the disk to persist every N
samples (surviving power loss or an OS crash, at a cost of 0.1-10 ms per fsync
depending on the disk); the default 0 never fsyncs until ``close``.
"""

import datetime
import json
import os
import struct
import zlib
from pathlib import Path

import numpy as np

from ..core.errors import ZZError
from ..core.files import read_bytes
from ..core.skeleton import JOINTS

VERSION = 1             # takes of the template's joints only: read by every version of the add-on
EXTRAS_VERSION = 2      # takes with the sender's own bones or blend shapes too
MAX_NAMES = 256         # bones or blend shapes a take may name
MAX_NAME = 64           # characters in one name
MAGIC = b"ZZTAKE "
FOOTER = b"ZZEND "
RECORD_MAGIC = b"ZR"
EXTENSION = ".zztake"
AXES = "kinect_camera: x to the sensor's left, y up, z away from the sensor"
_PREFIX = struct.Struct("<2sHId")


def record_dtype(joint_count, orientations, bones=0, blends=0):
    """The numpy structured dtype of one record."""
    fields = [("magic", "S2"), ("user", "<u2"), ("seq", "<u4"), ("t", "<f8"),
              ("pos", "<f4", (joint_count, 3)), ("state", "u1", (joint_count,))]
    if orientations:
        fields.append(("ori", "<f4", (joint_count, 4)))
    if bones:
        fields.append(("bone", "<f4", (bones, 7)))
    if blends:
        fields.append(("blend", "<f4", (blends,)))
    fields.append(("crc", "<u4"))
    return np.dtype(fields)


class Take:
    """A take read into arrays: timestamps (N,), positions (N,J,3), states (N,J) and more;
    `bones` (N,B,7) and `blends` (N,S) where the take has them (else None)."""

    def __init__(self, header, timestamps, positions, states, orientations, user_ids,
                 finished, torn_bytes=0, path=None, bones=None, blends=None):
        self.header = header
        self.bones = bones
        self.blends = blends
        self.timestamps = timestamps
        self.positions = positions
        self.states = states
        self.orientations = orientations
        self.user_ids = user_ids
        self.finished = finished
        self.torn_bytes = torn_bytes
        self.path = path

    @property
    def joints(self):
        return tuple(self.header["joints"])

    @property
    def bone_names(self):
        return tuple(self.header.get("bones", ()))

    @property
    def blend_shape_names(self):
        return tuple(self.header.get("blend_shapes", ()))

    @property
    def source_kind(self):
        return self.header["source_kind"]

    @property
    def name(self):
        return self.header.get("meta", {}).get("name") or (Path(self.path).stem if self.path else "take")

    @property
    def duration(self):
        return float(self.timestamps[-1] - self.timestamps[0]) if len(self.timestamps) else 0.0

    def __len__(self):
        return len(self.timestamps)

    def __repr__(self):
        state = "finished" if self.finished else "unfinished"
        return f"<Take {self.name!r} {len(self)} samples, {self.duration:.2f} s, {state}>"


class TakeWriter:
    """Append pose samples to a new take file, one unbuffered write per sample.

    bones, blend_shapes: names of the sender's own bones and blend shapes to keep too (a
    version 2 take), taken from each sample's `bones` and `blends` (RichSample; NaN when a
    sample has none)."""

    def __init__(self, path, source_kind, joints=JOINTS, orientations=False, meta=None,
                 fsync_every=0, overwrite=False, created=None, bones=(), blend_shapes=()):
        self.path = Path(path)
        self.joints = tuple(joints)
        self.orientations = bool(orientations)
        self.bones = tuple(bones)
        self.blend_shapes = tuple(blend_shapes)
        for kind, names in (("bones", self.bones), ("blend_shapes", self.blend_shapes)):
            problem = _names_problem(names)
            if problem:
                raise ZZError(f"take {kind}: {problem}", self.path)
        self.fsync_every = int(fsync_every)
        self.dtype = record_dtype(len(self.joints), self.orientations, len(self.bones), len(self.blend_shapes))
        self.count = 0
        self.first_time = None
        self.last_time = None
        extras = bool(self.bones or self.blend_shapes)
        self.header = {"format": "zztake", "version": EXTRAS_VERSION if extras else VERSION,
                       "source_kind": str(source_kind),
                       "joints": list(self.joints), "units": "m", "axes": AXES, "time_unit": "s",
                       "orientations": self.orientations, "record_size": self.dtype.itemsize,
                       "created": created or datetime.datetime.now(datetime.timezone.utc).isoformat(),
                       "meta": dict(meta or {})}
        if self.bones:
            self.header["bones"] = list(self.bones)
        if self.blend_shapes:
            self.header["blend_shapes"] = list(self.blend_shapes)
        mode = "wb" if overwrite else "xb"
        try:
            self._file = open(self.path, mode, buffering=0)
        except FileExistsError:
            raise ZZError("take file already exists", self.path) from None
        except OSError as exc:
            raise ZZError(f"cannot create take file: {exc}", self.path) from None
        self._file.write(MAGIC + json.dumps(self.header).encode() + b"\n")
        self._record = np.zeros((), dtype=self.dtype)
        self._record["magic"] = RECORD_MAGIC
        self._buf = self._record.reshape(1).view(np.uint8)
        self._body = self.dtype.itemsize - 4

    @property
    def closed(self):
        return self._file is None

    def append(self, sample=None, *, timestamp=None, positions=None, states=None,
               orientations=None, user_id=0):
        """Write one sample (a PoseSample or the fields given by keyword) and push it to the OS."""
        if self._file is None:
            raise ZZError("take is closed", self.path)
        if sample is not None:
            timestamp, positions, states = sample.timestamp, sample.positions, sample.states
            orientations, user_id = sample.orientations, sample.user_id
        rec = self._record
        rec["user"] = user_id
        rec["seq"] = self.count
        rec["t"] = timestamp
        rec["pos"] = positions
        rec["state"] = 2 if states is None else states
        if self.orientations:
            rec["ori"] = (1.0, 0.0, 0.0, 0.0) if orientations is None else orientations
        if self.bones:
            bones = getattr(sample, "bones", None)
            rec["bone"] = np.nan if bones is None or len(bones) != len(self.bones) else bones
        if self.blend_shapes:
            blends = getattr(sample, "blends", None)
            rec["blend"] = np.nan if blends is None or len(blends) != len(self.blend_shapes) else blends
        data = self._buf.data
        rec["crc"] = zlib.crc32(data[:self._body])
        self._file.write(data)
        self.count += 1
        if self.first_time is None:
            self.first_time = float(timestamp)
        self.last_time = float(timestamp)
        if self.fsync_every and self.count % self.fsync_every == 0:
            os.fsync(self._file.fileno())

    def close(self):
        """Write the footer and persist the file; safe to call twice."""
        if self._file is None:
            return
        self._file.write(_footer(self.count, self.first_time, self.last_time, False))
        os.fsync(self._file.fileno())
        self._file.close()
        self._file = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _footer(count, first, last, recovered):
    duration = 0.0 if first is None else last - first
    return FOOTER + json.dumps({"samples": count, "duration": duration,
                                "recovered": recovered}).encode() + b"\n"


def _read_header(data, path):
    end = data.find(b"\n")
    if not data.startswith(MAGIC) or end < 0:
        raise ZZError("not a ZZavatar take (no 'ZZTAKE' header line)", path, 1)
    try:
        header = json.loads(data[len(MAGIC):end].decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ZZError(f"take header is not valid JSON: {exc}", path, 1) from None
    if not isinstance(header, dict) or header.get("format") != "zztake":
        raise ZZError("take header lacks format 'zztake'", path, 1)
    if header.get("version") not in (VERSION, EXTRAS_VERSION):
        raise ZZError(f"take format version {header.get('version')} is not supported "
                      f"(this build reads versions {VERSION} and {EXTRAS_VERSION})", path, 1)
    for key in ("source_kind", "joints", "record_size", "orientations"):
        if key not in header:
            raise ZZError(f"take header lacks '{key}'", path, 1)
    counts = []
    for key in ("bones", "blend_shapes"):
        names = header.get(key, [])
        if key in header and header["version"] == VERSION:
            raise ZZError(f"take header names '{key}' but says version {VERSION} (extras are version "
                          f"{EXTRAS_VERSION})", path, 1)
        problem = _names_problem(names)
        if problem:
            raise ZZError(f"take header '{key}': {problem}", path, 1)
        counts.append(len(names))
    dtype = record_dtype(len(header["joints"]), header["orientations"], *counts)
    if dtype.itemsize != header["record_size"]:
        raise ZZError(f"record_size {header['record_size']} does not match "
                      f"{len(header['joints'])} joints, {counts[0]} bones and {counts[1]} blend shapes "
                      f"(expected {dtype.itemsize})", path, 1)
    return header, dtype, end + 1


def _names_problem(names):
    """Why a list of bone or blend-shape names is unusable ('' when it is fine)."""
    if not isinstance(names, (list, tuple)):
        return "not a list of names"
    if len(names) > MAX_NAMES:
        return f"{len(names)} names, more than {MAX_NAMES}"
    for name in names:
        if not isinstance(name, str) or not 0 < len(name) <= MAX_NAME or not name.isprintable():
            return f"{str(name)[:MAX_NAME]!r} is not a name (1 to {MAX_NAME} printable characters)"
    if len(set(names)) != len(names):
        return "a name comes twice"
    return ""


def _check_extras(recs, start, path):
    """Refuse a take whose bones or blend shapes hold infinities or bones whose rotation is not
    a unit quaternion (NaN, not sent, is fine), naming the first bad record and its byte."""
    size = recs.dtype.itemsize
    for field, what in (("bone", "bone"), ("blend", "blend-shape value")):
        if field not in recs.dtype.names or not len(recs):
            continue
        values = recs[field].reshape(len(recs), -1).astype(np.float64)
        bad = np.isinf(values).any(axis=1)
        if field == "bone":
            q = recs[field][..., 3:].astype(np.float64)
            norm = np.linalg.norm(q, axis=-1)
            bad |= (np.abs(norm - 1.0) > 1e-3).any(axis=1)       # NaN compares False: not sent
        if bad.any():
            i = int(np.argmax(bad))
            raise ZZError(f"record {i} (byte {start + i * size}) holds a malformed {what}: infinite, or a "
                          f"rotation that is not a unit quaternion", path)


def _scan(data, path, strict=True):
    """Header, good records, footer dict or None, and the byte offset where good data ends."""
    header, dtype, start = _read_header(data, path)
    size = dtype.itemsize
    count = (len(data) - start) // size
    records = np.frombuffer(data, dtype=dtype, count=count, offset=start) if count else \
        np.zeros(0, dtype=dtype)
    good = 0
    body = size - 4
    for i in range(count):
        rec = records[i]
        if rec["magic"] != RECORD_MAGIC or rec["seq"] != i:
            break
        off = start + i * size
        if zlib.crc32(data[off:off + body]) != rec["crc"]:
            break
        good += 1
    end = start + good * size
    footer_at = start + count * size if data.startswith(FOOTER, start + count * size) else end
    footer = None
    if data.startswith(FOOTER, footer_at):
        line_end = data.find(b"\n", footer_at)
        try:
            footer = json.loads(data[footer_at + len(FOOTER):line_end].decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            footer = None
    if footer is not None and (footer_at != end or footer.get("samples") != good):
        if strict:
            raise ZZError(f"take footer says {footer.get('samples')} samples but only {good} "
                          f"records are intact (record {good} at byte {end} is damaged); "
                          f"recover() keeps the intact ones", path)
        footer = None
    return header, records[:good], footer, end


def read_take(path):
    """Read a take, finished or not (an unfinished one stops at its last intact record)."""
    path = Path(path)
    data = read_bytes(path)
    header, recs, footer, end = _scan(data, path)
    _check_extras(recs, data.find(b"\n") + 1, path)
    ori = recs["ori"].astype(np.float64) if header["orientations"] else None
    bones = recs["bone"].astype(np.float64) if "bone" in recs.dtype.names else None
    blends = recs["blend"].astype(np.float64) if "blend" in recs.dtype.names else None
    torn = 0 if footer is not None else len(data) - end
    return Take(header, recs["t"].astype(np.float64), recs["pos"].astype(np.float64),
                recs["state"].astype(np.int8), ori, recs["user"].astype(np.int64),
                footer is not None, torn, path, bones, blends)


class Recovery:
    """What recover() did: samples kept, bytes of torn tail cut, whether it was finished."""

    def __init__(self, kept, torn_bytes, was_finished):
        self.kept = kept
        self.torn_bytes = torn_bytes
        self.was_finished = was_finished

    def __repr__(self):
        return f"<Recovery kept {self.kept} samples, cut {self.torn_bytes} bytes>"


def recover(path):
    """Make an unfinished (or damaged) take a clean finished file: keep the intact records, add the footer."""
    path = Path(path)
    data = read_bytes(path)
    header, recs, footer, end = _scan(data, path, strict=False)
    if footer is not None:
        return Recovery(len(recs), 0, True)
    first = float(recs["t"][0]) if len(recs) else None
    last = float(recs["t"][-1]) if len(recs) else None
    with open(path, "r+b") as f:
        f.truncate(end)
        f.seek(end)
        f.write(_footer(len(recs), first, last, True))
        f.flush()
        os.fsync(f.fileno())
    return Recovery(len(recs), len(data) - end, False)
