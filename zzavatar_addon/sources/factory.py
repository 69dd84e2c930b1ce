"""The pose source for a file, a kind chosen in the panel, a VMC sender, or the Kinect v1 with its tracker."""

import time
from pathlib import Path

from ..core.errors import ZZError
from .bvh import BvhSource
from .files import AzureSource, KinectCsvSource, TakeSource
from .vmc import VmcSource, address_protocol, is_vmc_address, parse_address

# kind (as the panel names it) -> (file extension, source class)
FILE_KINDS = {"TAKE": (".zztake", TakeSource), "CSV": (".csv", KinectCsvSource), "BVH": (".bvh", BvhSource),
              "AZURE": (".json", AzureSource)}


def file_source(kind, path, **options):
    """A source playing `path` as a file of `kind` (TAKE, CSV, BVH or AZURE)."""
    if kind not in FILE_KINDS:
        raise ZZError(f"the file kind must be one of {', '.join(FILE_KINDS)}, not '{kind}'")
    return FILE_KINDS[kind][1](path, **options)


def source_for_path(path, **options):
    """The pose source for a file by its extension (.zztake, .csv: Kinect v2 or Azure Kinect with a header,
    .bvh, .json: Azure Kinect), or a receiver for vmc://HOST:PORT (a VMC sender) or nimate://HOST:PORT (NI mate)."""
    if is_vmc_address(path):
        return vmc_source(path, clock=options.get("clock", time.monotonic))
    path = Path(path)
    suffix = path.suffix.lower()
    for kind, (extension, _) in FILE_KINDS.items():
        if suffix == extension:
            return file_source(kind, path, **options)
    raise ZZError("the source must be a .zztake take, a Kinect v2 or Azure Kinect .csv, a .bvh, an Azure Kinect "
                  ".json file, vmc://HOST:PORT or nimate://HOST:PORT", path)


def vmc_source(address, clock=time.monotonic, **options):
    """A VMC receiver listening on 'vmc://HOST:PORT' (or 'HOST:PORT'; 127.0.0.1:39539 by default),
    or NI mate's on 'nimate://HOST:PORT' (port 7000 by default)."""
    host, port = parse_address(address)
    return VmcSource(host, port, clock=clock, protocol=address_protocol(address) or "vmc", **options)


def kinect_source(emulate=False, clock=time.monotonic):
    """A Kinect v1 (or the built-in emulator of one) tracked by the depth tracker."""
    from ..tracker.tracker import Tracker
    from .kinect import KinectPoseSource
    return KinectPoseSource(tracker=Tracker(), emulate=emulate, clock=clock)
