"""A real Robobo behind :class:`~marl_robobo.robot.interface.IRobobo`, over robobopy.

robobopy (the manufacturer's client, ``pip install 'marl_robobo[robot]'``) calls ``sys.exit``
when a send fails, re-raises errors in its socket thread and waits without timeouts. Here:

- connecting waits at most ``timeout`` seconds, around a race in robobopy 1.5's ``connect()``
  (:func:`wait_connected`), and a failed send is a :class:`RobotLinkError`, never an exit;
  robobopy's prints while it connects and when the link closes are kept out of the output;
- every status is stamped when it arrives, so the age of the IR readings and of the frame is
  known (:meth:`RealRobobo.ir_age`, :meth:`RealRobobo.frame_age`);
- wheels are driven by timed, non-blocking moves only (:meth:`RealRobobo.drive`): a robot whose
  link drops stops by itself when the last one ends;
- the camera is read from the robot's TCP video stream with a small client of our own and
  OpenCV's decoder (robobopy's video package needs ``opencv-python``, which cannot share an
  environment with ``opencv-python-headless``).
"""

from __future__ import annotations

import json
import socket
import threading
import time

import cv2
import numpy as np

from marl_robobo.robot import wire
from marl_robobo.robot.interface import IRobobo


class RobotLinkError(RuntimeError):
    """The link to the robot failed: it could not connect, or a command could not be sent."""


class VideoStream:
    """Reads the robot's video stream in a thread; keeps the latest decoded frame and when it came."""

    def __init__(self, host: str, port: int, timeout: float = 5.0):
        self.host, self.port, self.timeout = host, port, timeout
        self.frame: np.ndarray | None = None
        self.received: float | None = None  # monotonic time of the latest frame
        self.frames = 0
        self.error: BaseException | None = None
        self._socket: socket.socket | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        try:
            self._socket = socket.create_connection((self.host, self.port), timeout=self.timeout)
        except OSError as err:
            raise RobotLinkError(f"cannot reach the video stream at {self.host}:{self.port}: {err}") from None
        self._socket.settimeout(None)
        self._thread = threading.Thread(target=self._read, name="robobo-video", daemon=True)
        self._thread.start()

    def _exactly(self, n: int) -> bytes:
        data = b""
        while len(data) < n:
            chunk = self._socket.recv(n - len(data))
            if not chunk:
                raise ConnectionError("the video stream closed")
            data += chunk
        return data

    def _read(self) -> None:
        try:
            while True:
                length = wire.unpack_length(self._exactly(wire.LENGTH_SIZE))
                jpeg = self._exactly(length)
                self._exactly(wire.TRAILER_SIZE)
                frame = cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_COLOR)
                if frame is not None:
                    self.frame, self.received = frame, time.monotonic()
                    self.frames += 1
        except (OSError, ConnectionError) as err:
            self.error = err

    def close(self) -> None:
        """Close the stream and wait for its thread to end: one left decoding a frame while the
        program exits can abort it ("terminate called without an active exception")."""
        if self._socket is not None:
            try:
                self._socket.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self._socket.close()
        if self._thread is not None:
            self._thread.join(self.timeout)


def wait_connected(remote, connecting: threading.Thread, timeout: float) -> bool:
    """Wait up to ``timeout`` s for robobopy's ``connect()``, running in ``connecting`` on
    ``remote`` (a ``Robobo``'s ``rem``), and say whether the link is up. robobopy 1.5's
    ``wsStartup`` marks the link CONNECTING only after it has started the socket's thread, so
    when the handshake is over first (a fast network, a loaded computer) the CONNECTED that
    its ``on_open`` set is overwritten and ``connect()`` would wait forever. While it waits, a
    link whose handshake has been over for half a second (its socket connected: ``on_open``,
    which sends the password, runs right after the handshake) is marked CONNECTED again, as
    ``on_open`` does."""
    from robobopy.utils.ConnectionState import ConnectionState

    deadline, stuck_since = time.monotonic() + timeout, None
    while connecting.is_alive() and time.monotonic() < deadline:
        connecting.join(0.05)
        ws = getattr(remote, "ws", None)
        if ws is not None and ws.sock is not None and ws.sock.connected and remote.connectionState == ConnectionState.CONNECTING:
            stuck_since = time.monotonic() if stuck_since is None else stuck_since
            if time.monotonic() - stuck_since >= 0.5:
                remote.connectionState = ConnectionState.CONNECTED
    return remote.connectionState == ConnectionState.CONNECTED


class RealRobobo(IRobobo):
    """A Robobo at ``host`` (robot ``robot_id``: ports 40404 + 10 k and 40405 + 10 k)."""

    def __init__(self, host: str, robot_id: int = 0, timeout: float = 5.0, camera: bool = True):
        try:
            from robobopy.Robobo import Robobo
        except ImportError:
            raise ImportError("a real Robobo needs robobopy: pip install 'marl_robobo[robot]'") from None
        self.host, self.robot_id, self.timeout, self.camera = host, robot_id, timeout, camera
        self._robobo = Robobo(host, robot_id=robot_id)
        self._received: dict[str, float] = {}  # status name -> monotonic time it last came
        self.video: VideoStream | None = None
        self._ids = 0

    # ------------------------------------------------------------------ the link

    def connect(self) -> "RealRobobo":
        remote = self._robobo.rem
        if not getattr(remote, "_stamped", False):
            original = remote.processMessage

            def stamped(message):  # robobopy's handler, with the arrival time of every status kept
                try:
                    self._received[json.loads(message)["name"]] = self._received["any"] = time.monotonic()
                except (ValueError, KeyError, TypeError):
                    pass
                original(message)

            remote.processMessage, remote._stamped = stamped, True
        connecting = threading.Thread(target=self._connect_quietly, name="robobo-connect", daemon=True)
        connecting.start()
        if not wait_connected(remote, connecting, self.timeout):
            from robobopy.utils.ConnectionState import ConnectionState

            remote.connectionState = ConnectionState.DISCONNECTED  # ends robobopy's wait loop
            raise RobotLinkError(f"no Robobo answered at {self.host}:{wire.control_port(self.robot_id)} "
                                 f"within {self.timeout:g} s")  # fmt: skip
        remote.ws.on_close = self._closed  # robobopy's prints "### closed connection ###" into the program's output
        # robobopy's enum sends "HIGH", which the app rejects: ask for the 100 ms period by name.
        self._send_raw("SET-SENSOR-FREQUENCY", {"frequency": "FAST"})
        if self.camera:
            self._send_raw("START-STREAM", {})
            self.video = VideoStream(self.host, wire.control_port(self.robot_id) + wire.VIDEO_OFFSET, self.timeout)
            self.video.start()
        return self

    def _closed(self, ws, status_code, message) -> None:
        """The link closed (the socket's thread calls it): disconnected, as robobopy marks it, without its print."""
        from robobopy.utils.ConnectionState import ConnectionState

        self._robobo.rem.connectionState = ConnectionState.DISCONNECTED

    def _connect_quietly(self) -> None:
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):  # robobopy prints "wait" every 0.1 s
            try:
                self._robobo.connect()
            except Exception:  # noqa: BLE001 (a failed connect is reported by connect())
                pass

    def _send(self, call, *args) -> None:
        try:
            call(*args)
        except SystemExit as err:  # robobopy exits the program when a send fails
            raise RobotLinkError(f"the link to the Robobo at {self.host} failed: {str(err).strip()}") from None
        except Exception as err:  # noqa: BLE001
            raise RobotLinkError(f"the link to the Robobo at {self.host} failed: {err}") from None

    def _send_raw(self, name: str, parameters: dict) -> None:
        from robobopy.utils.Message import Message

        self._ids += 1
        self._send(self._robobo.rem.sendMessage, Message(name, parameters, f"m{self._ids}"))

    def close(self) -> None:
        if self.video is not None:
            self.video.close()
        try:
            self._robobo.disconnect()
        except Exception:  # noqa: BLE001 (closing a link that is gone)
            pass

    @property
    def connected(self) -> bool:
        from robobopy.utils.ConnectionState import ConnectionState

        return self._robobo.rem.connectionState == ConnectionState.CONNECTED

    # ------------------------------------------------------------------ IRobobo

    def drive(self, left: int, right: int, seconds: float) -> None:
        """Start a timed move and return at once; the robot stops by itself after ``seconds``."""
        # robobopy takes the right wheel first; its client drops a nonzero move within 10 ms of
        # the last, so the move is sent as a message of its own.
        self._send_raw("MOVE", {"lspeed": int(left), "rspeed": int(right), "time": round(float(seconds), 3)})

    def move(self, left: int, right: int, millis: int) -> None:
        if millis < 0:
            raise ValueError(f"millis must be >= 0, got {millis}")
        self.drive(left, right, millis / 1000.0)
        time.sleep(millis / 1000.0)  # our own clock: the robot's UNLOCK-MOVE comes 100 ms early

    def stop(self) -> None:
        self._send_raw("MOVE", {"lspeed": 0, "rspeed": 0, "time": 0.1})

    def read_irs(self) -> list[float]:
        irs = self._robobo.rem.state.irs
        if not irs:
            return [0.0] * 8  # as robobopy: 0 until the first status
        return wire.readings_of(irs)

    def read_image_front(self) -> np.ndarray | None:
        return None if self.video is None else self.video.frame

    def read_wheels(self) -> tuple[float, float]:
        state = self._robobo.rem.state
        return state.wheelSpeedL / 1000.0, state.wheelSpeedR / 1000.0

    def ir_age(self) -> float:
        """Seconds since the last IR status came (inf before the first)."""
        received = self._received.get("IRS")
        return np.inf if received is None else time.monotonic() - received

    def link_age(self) -> float:
        """Seconds since any status came (inf before the first)."""
        received = self._received.get("any")
        return np.inf if received is None else time.monotonic() - received

    def frame_age(self) -> float:
        """Seconds since the last camera frame came (inf before the first, or without a camera)."""
        received = None if self.video is None else self.video.received
        return np.inf if received is None else time.monotonic() - received
