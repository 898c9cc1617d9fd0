"""The Robobo remote protocol, as the robot app and robobopy speak it (see the reference notes).

- Control: a WebSocket on port ``40404 + 10 * robot_id``. The client's first text frame is
  ``PASSWORD: <password>``; commands are JSON ``{"name", "parameters", "id"}`` with every
  parameter a string; the robot pushes statuses ``{"name": STATUS, "value": {key: str}}``.
- Video: a TCP stream on port ``40405 + 10 * robot_id``: per frame a 4-byte big-endian length,
  the JPEG bytes, then 24 bytes of timestamp (ms), sync id and frame id (big-endian int64s).
"""

from __future__ import annotations

import json
import struct

from marl_robobo.sim.geometry import IR_NAMES

CONTROL_PORT = 40404
VIDEO_OFFSET = 1  # the video port is the control port plus this
ROBOT_PORT_STEP = 10  # robot k listens on CONTROL_PORT + 10 k

#: The robot's IR ids by our sensor names.
IR_IDS: dict[str, str] = {
    "FrontLL": "Front-LL", "FrontL": "Front-L", "FrontC": "Front-C", "FrontR": "Front-R", "FrontRR": "Front-RR",
    "BackL": "Back-L", "BackC": "Back-C", "BackR": "Back-R",
}  # fmt: skip
assert set(IR_IDS) == set(IR_NAMES)

#: SET-SENSOR-FREQUENCY values the app accepts, and their status periods in seconds.
STATUS_PERIODS: dict[str, float] = {"LOW": 1.0, "NORMAL": 0.333, "FAST": 0.1, "MAX": 0.01}
UNLOCK_EARLY = 0.1  # s: the app sends UNLOCK-MOVE this long before a blocking move ends
IR_BAND = 15  # raw units: an IRS status is sent only when a reading moved by more than this
_TRAILER = struct.Struct(">qqq")  # timestamp (ms), sync id, frame id
_LENGTH = struct.Struct(">I")


def control_port(robot_id: int) -> int:
    return CONTROL_PORT + ROBOT_PORT_STEP * robot_id


def command(name: str, parameters: dict, id_: int) -> str:
    """A command as robobopy encodes it: every parameter value a string."""
    return json.dumps({"name": name, "parameters": {k: str(v) for k, v in parameters.items()}, "id": str(id_)})


def status(name: str, value: dict) -> str:
    """A status as the robot pushes it: every value a string."""
    return json.dumps({"name": name, "value": {k: str(v) for k, v in value.items()}})


def irs_value(readings) -> dict[str, str]:
    """An IRS status's value from eight readings in IR_NAMES order: integer strings."""
    return {IR_IDS[name]: str(int(round(float(r)))) for name, r in zip(IR_NAMES, readings)}


def readings_of(irs: dict) -> list[float]:
    """Eight readings in IR_NAMES order from an IRS status's value (robobopy's ``state.irs``)."""
    return [float(irs[IR_IDS[name]]) for name in IR_NAMES]


def pack_frame(jpeg: bytes, timestamp_ms: int, sync_id: int, frame_id: int) -> bytes:
    return _LENGTH.pack(len(jpeg)) + jpeg + _TRAILER.pack(timestamp_ms, sync_id, frame_id)


LENGTH_SIZE, TRAILER_SIZE = _LENGTH.size, _TRAILER.size


def unpack_length(header: bytes) -> int:
    return _LENGTH.unpack(header)[0]


def unpack_trailer(trailer: bytes) -> tuple[int, int, int]:
    return _TRAILER.unpack(trailer)
