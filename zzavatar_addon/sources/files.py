"""Sources playing files: our own takes, Kinect v2 CSV and Azure Kinect body-tracking recordings."""

import os
from pathlib import Path

import numpy as np

from ..core.errors import ZZError
from ..core.skeleton import JOINTS
from ..motion.azure_kinect import is_azure_header, read_azure_csv, read_azure_json
from ..motion.kinect_csv import TICKS_PER_SECOND, read_kinect_csv
from ..takes.format import read_take
from .base import FileSource, Recording


class _PathSource(FileSource):
    """A FileSource reading one path."""

    def __init__(self, path, **options):
        super().__init__(**options)
        self.path = Path(path)

    def available(self):
        if not os.access(self.path, os.R_OK):
            self.problem = ZZError("file not found or not readable", self.path)
            self.status = f"error: {self.problem}"
            return False
        return super().available()


class TakeSource(_PathSource):
    """Plays a take file (ours, .zztake) at its own timestamps; unfinished takes play up to their last intact sample."""

    kind = "take"

    def load(self):
        take = read_take(self.path)
        if len(take) == 0:
            raise ZZError("the take has no samples", self.path)
        if take.joints != JOINTS:
            raise ZZError("the take's joints are not the template's 25 Kinect v2 joints", self.path)
        self.take = take
        self.take_layout = {key: names for key, names in (("bones", take.bone_names),
                                                          ("blend_shapes", take.blend_shape_names)) if names}
        return Recording(take.timestamps, take.positions, take.states, take.orientations,
                         take.user_ids, take.bones, take.blends)

    def _pull(self):
        samples = super()._pull()
        names = self.take_layout.get("blend_shapes")
        if samples and names:
            values = samples[-1].blends
            self.blends = {name: float(v) for name, v in zip(names, values) if np.isfinite(v)}
        return samples


class KinectCsvSource(_PathSource):
    """Plays a Kinect v2 joints CSV at its own timestamps (the file's 100 ns ticks as seconds)."""

    kind = "kinect_v2_csv"

    def __init__(self, path, user_id=0, **options):
        super().__init__(path, **options)
        self.user_id = user_id

    def load(self):
        if is_azure_header(_first_line(self.path)):
            self.kind = AzureSource.kind
            return AzureSource.recording_of(read_azure_csv(self.path))
        rec = read_kinect_csv(self.path)
        times = rec.times + rec.start_ticks / TICKS_PER_SECOND
        users = [self.user_id] * len(rec)
        return Recording(times, rec.positions, rec.states, None, users)


def _first_line(path):
    """The first non-empty line of a text file ('' when unreadable: the reader then says why)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.strip():
                    return line
    except OSError:
        pass
    return ""


class AzureSource(_PathSource):
    """Plays an Azure Kinect / Orbbec Femto body-tracking file: offline_processor's JSON, or a CSV with a header."""

    kind = "azure_kinect"

    def load(self):
        rec = read_azure_csv(self.path) if self.path.suffix.lower() == ".csv" else read_azure_json(self.path)
        return self.recording_of(rec)

    @staticmethod
    def recording_of(rec):
        order = np.argsort(rec.timestamps, kind="stable")     # bodies of one frame stay in file order
        return Recording(rec.timestamps[order], rec.positions[order], rec.states[order],
                         None if rec.orientations is None else rec.orientations[order], rec.user_ids[order])
