"""Camera factory from the ``[camera]`` config section.

``source``:
  realsense  live D455 (``serial``, ``width``, ``height``, ``fps``, ``timeout_s``)
  bag        RealSense playback of the recording ``path`` (``.bag``; librealsense >= 2.57
             records ROS 2 ``.db3`` files, played the same way)
  folder     folder recording at ``path`` (``rt.camera.folder``)
  mcap       MCAP recording ``path`` (``rt.camera.mcap_source``: Foxglove image channels,
             what ``run --record`` and ``record --out FILE.mcap`` write)
  sim        the SIL camera: the caller passes ``sim_factory`` (``rt.sim`` builds it)
  auto       RealSense when a device is connected; else ``path`` when set (``.bag`` file
             -> bag, ``.mcap`` file -> mcap, folder -> folder); else the "no RealSense
             device found" error
The source is returned unopened (use it as a context manager). ``open_recording(path)``
is the source for a recording path alone (``--recording PATH``: folder, ``.mcap``, ``.bag``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from rt.camera.base import CameraSource
from rt.camera.folder import FolderSource
from rt.camera.mcap_source import McapSource
from rt.camera.realsense import NO_DEVICE, RealSenseSource, list_devices
from rt.errors import CameraError, ConfigError


def _get(section: Any, key: str, default: Any) -> Any:
    if isinstance(section, Mapping):
        return section.get(key, default)
    return getattr(section, key, default)


def open_camera(
    section: Any,
    *,
    sim_factory: Callable[[], CameraSource] | None = None,
    rs_module: Any = None,
) -> CameraSource:
    """Build the configured source (``section``: the validated ``cfg.camera`` or a dict)."""
    source = str(_get(section, "source", "auto"))
    path = str(_get(section, "path", ""))
    width = int(_get(section, "width", 640))
    height = int(_get(section, "height", 480))
    fps = int(_get(section, "fps", 30))
    serial = str(_get(section, "serial", ""))
    timeout_s = float(_get(section, "timeout_s", 1.0))

    def live() -> RealSenseSource:
        return RealSenseSource(width, height, fps, serial=serial, timeout_s=timeout_s, rs_module=rs_module)

    def bag() -> RealSenseSource:
        if not path:
            raise ConfigError("camera.path is empty: set it to the .bag file for camera.source = 'bag'")
        return RealSenseSource(bag_path=path, timeout_s=timeout_s, rs_module=rs_module)

    def folder() -> FolderSource:
        if not path:
            raise ConfigError("camera.path is empty: set it to the recording folder for camera.source = 'folder'")
        return FolderSource(path)

    def mcap() -> McapSource:
        if not path:
            raise ConfigError("camera.path is empty: set it to the .mcap file for camera.source = 'mcap'")
        return McapSource(path)

    if source == "realsense":
        return live()
    if source == "mcap":
        return mcap()
    if source == "bag":
        return bag()
    if source == "folder":
        return folder()
    if source == "sim":
        if sim_factory is None:
            raise CameraError("camera.source = 'sim': the SIL camera is created by the SIL session (prosthand sim …)")
        return sim_factory()
    if source == "auto":
        if list_devices(rs_module):
            return live()
        if path:
            p = Path(path)
            if p.is_dir():
                return folder()
            if p.suffix.lower() in (".bag", ".db3"):
                return bag()
            if p.suffix.lower() == ".mcap":
                return mcap()
            raise CameraError(f"camera.path = {path!r}: neither a recording folder nor a .mcap/.bag/.db3 file")
        raise CameraError(NO_DEVICE)
    raise ConfigError(f"camera.source = {source!r}: must be auto, realsense, bag, folder, mcap or sim")


def recording_kind(path: str | Path) -> str:
    """``folder`` | ``mcap`` | ``bag`` for a recording path (by what it is / its suffix)."""
    p = Path(path)
    if p.is_dir():
        return "folder"
    suffix = p.suffix.lower()
    if suffix == ".mcap":
        return "mcap"
    if suffix in (".bag", ".db3"):
        return "bag"
    return "folder"


def open_recording(path: str | Path, **kw: Any) -> CameraSource:
    """The unopened source of a recording path: a folder, a ``.mcap`` file or a RealSense
    ``.bag`` / ``.db3``."""
    kind = recording_kind(path)
    if kind == "mcap":
        return McapSource(path, **kw)
    if kind == "bag":
        return RealSenseSource(bag_path=str(path), **kw)
    return FolderSource(path, **kw)
