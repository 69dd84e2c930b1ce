"""A pyusb backend that emulates Kinect v1 devices at the USB level (for tests and demos).

`usb.core.find(backend=EmulatedBackend(kinect))` finds the emulated camera,
motor and audio devices; descriptors, string descriptors, control transfers
(the camera's GM/RB commands, the motor's requests) and isochronous reads
behave like the hardware's. Streams are generated on an emulated bus
(emulator/bus.py) at 30 fps from a frame source. For multi-transfer streaming the
driver gets `iso_transport(dev)`, the same interface as the libusb transport.
Fault injection: dropped, garbage and reordered packets, a stalled endpoint,
unplug and replug, garbage command replies, permission errors.
"""

import errno
import os
import threading
from pathlib import Path
from types import SimpleNamespace

import usb.backend
import usb.core

from ..ids import (BCD_MODEL_1414, EP_DEPTH, EP_VIDEO, ISO_PKT_BUFFER, PID_AUDIO, PID_CAMERA,
                   PID_MOTOR, TRANSFER_COMPLETED, TRANSFER_NO_DEVICE, TRANSFER_STALL, VENDOR_MICROSOFT)
from ..iso import StreamHandle, TransportBase
from ..protocol import REG_INFO_FIELDS
from .bus import EmuClock, EmuTransfer, Faults, IsoBus
from .camera import DEFAULT_REG_INFO, DEFAULT_ZERO_PLANE, EmulatedCamera, EmulatedMotor
from .frames import SyntheticScene, WireCache


def shared_inits_path():
    """../shared/data/kinect_v1/inits.txt (or under $ZZAVATAR_SHARED_DATA) if it exists."""
    env = os.environ.get("ZZAVATAR_SHARED_DATA")
    roots = [Path(env)] if env else []
    roots.append(Path(__file__).resolve().parents[3] / ".." / "shared" / "data")
    for root in roots:
        p = root / "kinect_v1" / "inits.txt"
        if p.is_file():
            return p
    return None


def _usb_error(msg, code, err):
    return usb.core.USBError(msg, code, err)


def _nodev():
    return _usb_error("No such device (it may have been disconnected)", -4, errno.ENODEV)


class _EmuDevice:
    """One USB device of an emulated Kinect."""

    def __init__(self, kinect, pid, product, serial, port, interfaces):
        self.kinect = kinect
        self.pid = pid
        self.product = product
        self.serial = serial
        self.port = port
        self.interfaces = interfaces  # list of (number, class, [endpoint descriptors])
        self.address = 0
        self.configuration = 0
        self.kernel_driver = False

    def strings(self):
        return {1: "Microsoft", 2: self.product, 3: self.serial}


class EmulatedKinect:
    """One Kinect v1 (model 1414): camera, motor and audio devices behind an internal hub."""

    def __init__(self, source=None, *, serial="A00366A08793039A", clock=None, inits="shared",
                 bus_number=1, port=1, seed=0, zero_plane=None):
        self.clock = clock or EmuClock()
        self.source = source or SyntheticScene()
        self.wire = WireCache(self.source)
        self.faults = Faults(seed)
        self.bus = IsoBus(self.clock, self.faults)
        self.zero_plane = zero_plane or DEFAULT_ZERO_PLANE
        self.reg_info = DEFAULT_REG_INFO
        if inits == "shared":
            inits = shared_inits_path()
        self.inits = inits
        self.camera = EmulatedCamera(self, inits)
        self.motor = EmulatedMotor(self.clock)
        self.bus_number = bus_number
        self.plugged = True
        self.permission_denied = False
        self.generation = 0
        iso = 0x01  # isochronous, no synchronisation
        cam_eps = [SimpleNamespace(bLength=7, bDescriptorType=5, bEndpointAddress=ep,
                                   bmAttributes=iso, wMaxPacketSize=0x0BC0, bInterval=1,
                                   bRefresh=0, bSynchAddress=0, extra_descriptors=[])
                   for ep in (EP_VIDEO, EP_DEPTH)]
        audio_eps = [SimpleNamespace(bLength=7, bDescriptorType=5, bEndpointAddress=ep,
                                     bmAttributes=0x02, wMaxPacketSize=512, bInterval=0,
                                     bRefresh=0, bSynchAddress=0, extra_descriptors=[])
                     for ep in (0x01, 0x81)]
        self.devices = [
            _EmuDevice(self, PID_MOTOR, "Xbox NUI Motor", "", (port, 1), [(0, 0xFF, [])]),
            _EmuDevice(self, PID_AUDIO, "Xbox NUI Audio", serial, (port, 2), [(0, 0xFF, audio_eps)]),
            _EmuDevice(self, PID_CAMERA, "Xbox NUI Camera", serial, (port, 3), [(0, 0xFF, cam_eps)]),
        ]
        self._assign_addresses()

    def _assign_addresses(self):
        base = 10 + 4 * self.generation + 20 * (self.bus_number - 1)
        for i, d in enumerate(self.devices):
            d.address = base + i

    @property
    def camera_device(self):
        return self.devices[2]

    # --- faults -----------------------------------------------------------
    def _ppf(self, stream):
        from ..ids import BAYER_BYTES, DEPTH_11BIT_PACKED_BYTES, DEPTH_PKT_DATA, VIDEO_PKT_DATA
        if stream == "depth":
            return -(-DEPTH_11BIT_PACKED_BYTES // DEPTH_PKT_DATA)
        return -(-BAYER_BYTES // VIDEO_PKT_DATA)

    def drop_packet(self, stream, frame, packet):
        """Lose packet `packet` of frame `frame` of 'depth' or 'video'."""
        self.faults.planned[(stream, frame, packet)] = "drop"

    def garbage_packet(self, stream, frame, packet):
        """Send that packet with a broken header."""
        self.faults.planned[(stream, frame, packet)] = "garbage"

    def reorder_packets(self, stream, frame, packet):
        """Swap that packet with the next one on the wire (possibly the next frame's first)."""
        ppf = self._ppf(stream)
        a = (frame, packet)
        b = (frame, packet + 1) if packet + 1 < ppf else (frame + 1, 0)
        self.faults.swaps[(stream,) + a] = b
        self.faults.swaps[(stream,) + b] = a
        self.faults.corrupted[stream].update({a[0], b[0]})

    def drop_rate(self, p):
        """Lose each packet with probability p."""
        self.faults.drop_rate = p

    def stall_endpoint(self, stream, frame):
        """Halt the stream's endpoint when `frame` starts; the host must clear the halt."""
        ep = EP_DEPTH if stream == "depth" else EP_VIDEO
        with self.bus.lock:
            self.bus.stall_plans[(stream, frame)] = ep

    def garbage_replies(self, n):
        """Corrupt the next n command replies (bad magic, wrong tag, wrong length in turn)."""
        self.camera.garbage = n

    def unplug(self):
        """Pull the cable: devices vanish, transfers fail with TRANSFER_NO_DEVICE."""
        self.plugged = False
        self.bus.unplug()
        self.camera.reset()

    def replug(self):
        """Plug back in: the devices re-enumerate at new addresses, streams off."""
        self.generation += 1
        self._assign_addresses()
        for d in self.devices:
            d.configuration = 0
        self.bus.replug()
        self.plugged = True

    def frames_sent(self, stream):
        """Frames whose every packet slot has passed on the wire since the stream started."""
        ep = EP_DEPTH if stream == "depth" else EP_VIDEO
        s = self.bus.schedules[ep]
        return 0 if s is None else s.frames_sent

    def close(self):
        self.bus.close()


class _Handle:
    def __init__(self, dev):
        self.dev = dev
        self.generation = dev.kinect.generation
        self.claimed = set()


class _Waiter:
    def __init__(self):
        self.event = threading.Event()

    def deliver(self, t):
        self.event.set()


class EmuIsoTransport(TransportBase):
    """Multi-transfer transport on the emulated bus (same interface as LibusbIsoTransport)."""

    def __init__(self, dev, kinect):
        super().__init__(dev)
        self.kinect = kinect
        self.cond = threading.Condition()
        self.done = []

    def deliver(self, t):
        with self.cond:
            self.done.append(t)
            self.cond.notify()

    def start_stream(self, ep, num_xfers, pkts, stride, on_packets):
        h = StreamHandle(ep, num_xfers, pkts, stride, on_packets)
        for _ in range(num_xfers):
            t = EmuTransfer(ep, pkts, stride, self, h)
            h.xfers.append(t)
            self.kinect.bus.submit(t)
        return h

    def handle_events(self, timeout):
        with self.cond:
            if not self.done:
                self.cond.wait(timeout)
            items, self.done = self.done, []
        bus = self.kinect.bus
        for t in items:
            def resubmit(t=t):
                bus.submit(t)
                return True
            self._complete(t.handle, t.status, memoryview(t.buf), t.lengths, resubmit)

    def _cancel(self, t):
        self.kinect.bus.cancel(t)


class EmulatedBackend(usb.backend.IBackend):
    """pyusb backend whose devices are emulated Kinects."""

    def __init__(self, *kinects):
        super().__init__()
        self.kinects = list(kinects) or [EmulatedKinect()]

    def iso_transport(self, dev):
        """The multi-transfer isochronous transport for a pyusb Device of this backend."""
        d = dev._ctx.dev
        return EmuIsoTransport(dev, d.kinect)

    def close(self):
        for k in self.kinects:
            k.close()

    # --- enumeration and descriptors --------------------------------------
    def enumerate_devices(self):
        for k in self.kinects:
            if k.plugged:
                yield from k.devices

    def get_parent(self, dev):
        return None

    def get_device_descriptor(self, dev):
        return SimpleNamespace(
            bLength=18, bDescriptorType=1, bcdUSB=0x0200, bDeviceClass=0, bDeviceSubClass=0,
            bDeviceProtocol=0, bMaxPacketSize0=64, idVendor=VENDOR_MICROSOFT,
            idProduct=dev.pid, bcdDevice=BCD_MODEL_1414, iManufacturer=1, iProduct=2,
            iSerialNumber=3 if dev.serial else 0, bNumConfigurations=1,
            address=dev.address, bus=dev.kinect.bus_number, port_number=dev.port[-1],
            port_numbers=dev.port, speed=3)

    def get_configuration_descriptor(self, dev, config):
        if config != 0:
            raise IndexError("configuration index out of range")
        return SimpleNamespace(bLength=9, bDescriptorType=2, wTotalLength=32,
                               bNumInterfaces=len(dev.interfaces), bConfigurationValue=1,
                               iConfiguration=0, bmAttributes=0x80, bMaxPower=250,
                               extra_descriptors=[])

    def get_interface_descriptor(self, dev, intf, alt, config):
        if intf >= len(dev.interfaces) or alt != 0:
            raise IndexError("interface index out of range")
        num, cls, eps = dev.interfaces[intf]
        return SimpleNamespace(bLength=9, bDescriptorType=4, bInterfaceNumber=num,
                               bAlternateSetting=0, bNumEndpoints=len(eps), bInterfaceClass=cls,
                               bInterfaceSubClass=0xFF, bInterfaceProtocol=0xFF, iInterface=0,
                               extra_descriptors=[])

    def get_endpoint_descriptor(self, dev, ep, intf, alt, config):
        return dev.interfaces[intf][2][ep]

    # --- handles ----------------------------------------------------------
    def _check(self, h):
        k = h.dev.kinect
        if not k.plugged or h.generation != k.generation:
            raise _nodev()

    def open_device(self, dev):
        if not dev.kinect.plugged:
            raise _nodev()
        if dev.kinect.permission_denied:
            raise _usb_error("Access denied (insufficient permissions)", -3, errno.EACCES)
        return _Handle(dev)

    def close_device(self, dev_handle):
        pass

    def set_configuration(self, dev_handle, config_value):
        self._check(dev_handle)
        dev_handle.dev.configuration = config_value

    def get_configuration(self, dev_handle):
        self._check(dev_handle)
        return dev_handle.dev.configuration

    def set_interface_altsetting(self, dev_handle, intf, altsetting):
        self._check(dev_handle)

    def claim_interface(self, dev_handle, intf):
        self._check(dev_handle)
        if dev_handle.dev.kernel_driver:
            raise _usb_error("Resource busy", -6, errno.EBUSY)
        dev_handle.claimed.add(intf)

    def release_interface(self, dev_handle, intf):
        dev_handle.claimed.discard(intf)

    def is_kernel_driver_active(self, dev_handle, intf):
        self._check(dev_handle)
        return dev_handle.dev.kernel_driver

    def detach_kernel_driver(self, dev_handle, intf):
        self._check(dev_handle)
        dev_handle.dev.kernel_driver = False

    def attach_kernel_driver(self, dev_handle, intf):
        pass

    def clear_halt(self, dev_handle, ep):
        self._check(dev_handle)
        dev_handle.dev.kinect.bus.clear_halt(ep)

    def reset_device(self, dev_handle):
        self._check(dev_handle)

    # --- transfers --------------------------------------------------------
    def ctrl_transfer(self, dev_handle, bmRequestType, bRequest, wValue, wIndex, data, timeout):
        self._check(dev_handle)
        dev = dev_handle.dev
        k = dev.kinect
        if bmRequestType == 0x80 and bRequest == 6 and wValue >> 8 == 3:  # string descriptor
            idx = wValue & 0xFF
            if idx == 0:
                raw = bytes([4, 3, 0x09, 0x04])
            else:
                s = dev.strings().get(idx)
                if s is None:
                    raise _usb_error("Pipe error", -9, errno.EPIPE)
                enc = s.encode("utf-16-le")
                raw = bytes([2 + len(enc), 3]) + enc
            return self._fill(data, raw)
        if dev.pid == PID_CAMERA and bRequest == 0 and bmRequestType == 0x40:
            k.camera.command(bytes(data))
            return len(data)
        if dev.pid == PID_CAMERA and bRequest == 0 and bmRequestType == 0xC0:
            return self._fill(data, k.camera.read_reply(len(data)))
        if dev.pid == PID_MOTOR:
            if bmRequestType == 0x40 and bRequest == 0x31:
                k.motor.set_tilt(wValue)
                return 0
            if bmRequestType == 0x40 and bRequest == 0x06:
                k.motor.led = wValue
                return 0
            if bmRequestType == 0xC0 and bRequest == 0x32:
                return self._fill(data, k.motor.state())
            if bmRequestType == 0xC0 and bRequest == 0x10:
                return self._fill(data, b"\x22")
        raise _usb_error("Pipe error", -9, errno.EPIPE)

    @staticmethod
    def _fill(buff, raw):
        n = min(len(buff) * buff.itemsize, len(raw))
        memoryview(buff).cast("B")[:n] = raw[:n]
        return n

    def iso_read(self, dev_handle, ep, intf, buff, timeout):
        self._check(dev_handle)
        k = dev_handle.dev.kinect
        length = len(buff) * buff.itemsize
        n = -(-length // ISO_PKT_BUFFER)
        waiter = _Waiter()
        t = EmuTransfer(ep, n, ISO_PKT_BUFFER, waiter)
        k.bus.submit(t)
        if not waiter.event.wait(max(timeout, 1) / 1000.0 + n / 8000.0 / k.clock.rate):
            k.bus.cancel(t)
            raise _usb_error("Operation timed out", -7, errno.ETIMEDOUT)
        if t.status == TRANSFER_NO_DEVICE:
            raise _nodev()
        if t.status == TRANSFER_STALL:
            raise _usb_error("Pipe error", -9, errno.EPIPE)
        if t.status != TRANSFER_COMPLETED:
            raise _usb_error("Input/Output Error", -1, errno.EIO)
        memoryview(buff).cast("B")[:length] = t.buf[:length]
        return sum(t.lengths)

    def bulk_read(self, dev_handle, ep, intf, buff, timeout):
        self._check(dev_handle)
        raise _usb_error("Operation timed out", -7, errno.ETIMEDOUT)

    def bulk_write(self, dev_handle, ep, intf, data, timeout):
        self._check(dev_handle)
        raise _usb_error("Pipe error", -9, errno.EPIPE)


__all__ = ["EmulatedBackend", "EmulatedKinect", "EmuClock", "shared_inits_path", "REG_INFO_FIELDS"]


def emulated_backend(frames=None, **options):
    """A backend with one emulated Kinect showing `frames` (an emulator frame source; None: the
    synthetic scene); picklable as a reference, for the Kinect process (kinect/process.py)."""
    return EmulatedBackend(EmulatedKinect(frames, **options))
