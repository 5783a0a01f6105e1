"""Component metadata (MAVLink's component information service): the parameters' metadata
for ground stations, as QGroundControl fetches it.

A ground station asks for COMPONENT_METADATA (397; the deprecated COMPONENT_INFORMATION 395
too) with MAV_CMD_REQUEST_MESSAGE. Its ``uri`` names the general metadata file on this
vehicle's MAVLink FTP server (fcu.links.ground.ftp), ``mftp://`` then the path; that file
lists the parameter metadata file (COMP_METADATA_TYPE_PARAMETER) with its own uri and CRC;
the parameter file describes every parameter in QGroundControl's schema (MAVLink's
component_metadata/parameter.schema.json): name, type, label and description, units, min,
max, default, decimal places, reboot-required, read-only, the values of an enum.

What QGroundControl's sources require, and so what is written here:
- the general file: ``version`` 1 and ``metadataTypes``; a type without ``fileCrc`` is
  skipped (CompInfoGeneral.cc: "the CRC is optional for dynamically updated metadata"
  is not yet supported), so every entry carries its CRC;
- the parameter file: ``version`` 1 (CompInfoParam.cc refuses any other, whatever the
  schema's minimum of 3 says; PX4's jsonout.py writes 1), ``parameters`` an array of objects
  with ``name`` and ``type``; a missing ``decimalPlaces`` reads as 0 (FactMetaData.cc), so
  every float carries one;
- the CRCs are only cache keys to QGC (the file is cached under its CRC and not fetched
  again while the CRC stays): MAVLink's CRC-32 (PX4's generate_crc.py, ArduPilot's and
  PX4's CalcFileCRC32: the reflected 0xEDB88320 polynomial, no initial or final inversion);
- xz compression and translations are optional: the files are plain JSON, no
  ``translationUri``.

The metadata is what the vehicle is from boot (the message definition: "static from boot"):
the defaults are the start-up values (what PREFLIGHT_STORAGE param1 = 2 restores), the
ranges are those PARAM_SET checks on this airframe and preset (fcu.params.range_of). A
parameter whose option is off (its value NaN) has no ``default``: the schema's way to say
there is none.
"""

from __future__ import annotations

import json
import math
import struct
import zlib

from contract.codec import mavlink
from fcu.links.ground import param_pack
from fcu.param_docs import doc_of
from fcu.params import ParamSpec, range_of, value_of

M = mavlink
COMP_METADATA_TYPE_GENERAL, COMP_METADATA_TYPE_PARAMETER = 0, 1  # MAVLink's COMP_METADATA_TYPE
MSG_ID_COMPONENT_INFORMATION, MSG_ID_COMPONENT_METADATA = 395, 397  # not in pymavlink 2.4's common
MFTP_SCHEME = "mftp://"  # QGC's FTPManager::mavlinkFTPScheme
GENERAL_PATH = "/etc/extras/component_general.json"  # where PX4 keeps its own (there .json.xz)
PARAMETER_PATH = "/etc/extras/parameters.json"
MAX_DECIMAL_PLACES = 7  # the schema's default for decimalPlaces
GROUPS = {  # the group a parameter editor files a parameter under, by config path head / owner
    "position": "Position control", "thrust": "Thrust and mass", "angle": "Attitude control",
    "rate": "Rate control", "sysid": "System identification", "vehicle": "Airframe",
    "inner_rate_hz": "Airframe", "outer_rate_hz": "Airframe", "delay_steps": "Airframe",
    "commander": "Vehicle", "fixed": "Vehicle", "link": "Ground link",
}


def mavlink_crc32(data: bytes, crc: int = 0) -> int:
    """MAVLink's CRC-32 of ``data`` (continuing from ``crc``): the reflected 0xEDB88320
    polynomial without zlib's initial and final inversion, as PX4's crc32part and
    ArduPilot's crc_crc32 compute it for CalcFileCRC32 and the metadata's fileCrc. zlib's C
    loop with its two inversions undone (zlib inverts the start value and the result)."""
    return zlib.crc32(data, crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


def decimal_places(*values: float) -> int:
    """Enough decimals to show each of ``values`` (the bounds, the default) with three
    significant digits, at most MAX_DECIMAL_PLACES: 0.02 -> 4, 2.5 -> 2, 300 -> 0."""
    places = 0
    for v in values:
        if math.isfinite(v) and v != 0.0:
            places = max(places, 2 - math.floor(math.log10(abs(v))))
    return min(places, MAX_DECIMAL_PLACES)


def _choice_label(choice) -> str:
    if isinstance(choice, bool):
        return "Enabled" if choice else "Disabled"  # PX4's labels of a boolean parameter
    return str(choice)


def _group(spec: ParamSpec) -> str:
    key = spec.path.split(".", 1)[0] if spec.owner == "flight" else spec.owner
    return GROUPS.get(key, "Other")


def _number(x: float) -> float | int:
    """A JSON number: a whole number as an integer, else the float as is (QGC converts it
    to the parameter's type, Float, exactly as PARAM_VALUE's float32 carries it)."""
    return int(x) if x == int(x) and abs(x) < 2**53 else x


def _field(config, path: str):
    for part in path.split("."):
        config = getattr(config, part)
    return config


def parameter_entry(spec: ParamSpec, config) -> dict:
    """One parameter in QGC's schema. ``config``: its owner's config object at start-up."""
    doc = doc_of(spec)
    lo, hi = range_of(spec, config)
    default = value_of(config, spec)
    entry = {"name": spec.id, "type": "Float", "shortDesc": doc.short, "longDesc": doc.long,
             "group": _group(spec), "category": "Standard"}
    if spec.unit and spec.unit != "enum":
        entry["units"] = spec.unit
    entry["min"], entry["max"] = _number(lo), _number(hi)
    if math.isfinite(default):
        entry["default"] = _number(default)
    if spec.choices:
        entry["decimalPlaces"] = 0
        entry["values"] = [{"value": i, "description": _choice_label(c)} for i, c in enumerate(spec.choices)
                           if lo <= i <= hi]
    elif isinstance(_field(config, spec.path), int):
        entry["decimalPlaces"] = 0  # a count (QS_DELAY_STEPS)
        entry["increment"] = 1
    else:
        entry["decimalPlaces"] = decimal_places(lo, hi, default)
    if not spec.live:
        entry["rebootRequired"] = True
    if spec.owner == "fixed":
        entry["readOnly"] = True
    return entry


def parameter_metadata(specs: tuple[ParamSpec, ...], configs: dict) -> dict:
    """The parameter metadata file's content. ``configs``: owner name -> its config object."""
    return {"version": 1, "parameters": [parameter_entry(s, configs[s.owner]) for s in specs]}


def general_metadata(files: dict[int, tuple[str, bytes]]) -> dict:
    """The general metadata file's content: ``files`` maps a COMP_METADATA_TYPE to (FTP
    path, content) of a file on this vehicle; each entry gets its mftp uri and CRC."""
    types = [{"type": t, "uri": mftp_uri(path), "fileCrc": mavlink_crc32(data)}
             for t, (path, data) in sorted(files.items())]
    return {"version": 1, "vendorName": "quadsitl", "modelName": "quadsitl SITL quadrotor",
            "metadataTypes": types}


def mftp_uri(path: str) -> str:
    """``mftp://`` and the path without its leading slash, as PX4 writes it
    (mftp://etc/extras/...): QGC's FTPManager::_parseURI keeps the scheme's last slash,
    so the path it opens is /etc/extras/..."""
    return MFTP_SCHEME + path.lstrip("/")


def to_json(obj: dict) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()


# -- the two messages pymavlink 2.4's common dialect no longer generates ---------------------
class _UriMessage(M.MAVLink_message):
    """A message of uint32 fields, then char[100] uris, packed as a generated one would be."""

    id = 0
    msgname = ""
    fieldnames: list = []
    crc_extra = 0
    unpacker = struct.Struct("<")

    def __init__(self, *values) -> None:
        super().__init__(self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field, self._instance_offset = None, -1
        for name, v in zip(self.fieldnames, values, strict=True):
            setattr(self, name, v)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        values = [v.encode() if isinstance(v, str) else v for v in (getattr(self, n) for n in self.wire_order)]
        return self._pack(mav, self.crc_extra, self.unpacker.pack(*values), force_mavlink1=force_mavlink1)


class ComponentMetadataMessage(_UriMessage):
    """COMPONENT_METADATA (397): time_boot_ms, file_crc (of the general metadata file), uri
    (char[100], MAVLink FTP). CRC extra 182, 108 bytes (common.xml through pymavlink's mavparse)."""

    id = MSG_ID_COMPONENT_METADATA
    msgname = "COMPONENT_METADATA"
    fieldnames = ["time_boot_ms", "file_crc", "uri"]
    wire_order = fieldnames
    crc_extra = 182
    unpacker = struct.Struct("<II100s")


class ComponentInformationMessage(_UriMessage):
    """COMPONENT_INFORMATION (395, deprecated for 397; QGC asks for it when 397 fails, older
    QGC only for it). CRC extra 0, 212 bytes: the uint32 fields come first on the wire."""

    id = MSG_ID_COMPONENT_INFORMATION
    msgname = "COMPONENT_INFORMATION"
    fieldnames = ["time_boot_ms", "general_metadata_file_crc", "general_metadata_uri",
                  "peripherals_metadata_file_crc", "peripherals_metadata_uri"]
    wire_order = ["time_boot_ms", "general_metadata_file_crc", "peripherals_metadata_file_crc",
                  "general_metadata_uri", "peripherals_metadata_uri"]
    crc_extra = 0
    unpacker = struct.Struct("<III100s100s")


def encode_component_metadata(mav, time_boot_ms: int, file_crc: int, uri: str) -> bytes:
    """COMPONENT_METADATA packed: ``uri`` (at most 99 bytes, NUL-terminated) of the general
    metadata file and its CRC."""
    return ComponentMetadataMessage(time_boot_ms & 0xFFFFFFFF, file_crc, uri[:99]).pack(mav)


def encode_component_information(mav, time_boot_ms: int, file_crc: int, uri: str) -> bytes:
    """COMPONENT_INFORMATION packed: the same pointer, no peripherals file."""
    return ComponentInformationMessage(time_boot_ms & 0xFFFFFFFF, file_crc, uri[:99], 0, "").pack(mav)


class ComponentMetadata:
    """The metadata files of one vehicle and the messages that point to them.

    ``link``: the ground link (its clock, for time_boot_ms); ``params``: its ParamProtocol
    (the specs it serves and the owners' configs at start-up). ``files`` is what the FTP
    server serves: path -> content, the metadata files and the parameters packed as
    ArduPilot's ``@PARAM/param.pck`` (fcu.links.ground.param_pack: made when opened).
    """

    def __init__(self, link, params) -> None:
        self.link = link
        configs = params.configs()
        parameters = to_json(parameter_metadata(params.specs, configs))
        general = to_json(general_metadata({COMP_METADATA_TYPE_PARAMETER: (PARAMETER_PATH, parameters)}))
        self.files: dict = {GENERAL_PATH: general, PARAMETER_PATH: parameters,
                            param_pack.PATH: param_pack.ParamPackFile(params)}
        self.general_crc = mavlink_crc32(general)

    def encode_component_metadata(self) -> list[bytes]:
        link = self.link
        return [encode_component_metadata(link.codec.mav, link.now_us // 1000, self.general_crc,
                                          mftp_uri(GENERAL_PATH))]

    def encode_component_information(self) -> list[bytes]:
        link = self.link
        return [encode_component_information(link.codec.mav, link.now_us // 1000, self.general_crc,
                                             mftp_uri(GENERAL_PATH))]
