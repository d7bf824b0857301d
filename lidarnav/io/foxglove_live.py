"""Live view in Foxglove: stream a running simulation's messages over the Foxglove WebSocket protocol.

:class:`LiveView` (``foxglove-sdk``) serves on **127.0.0.1 only**, at the port the user gives (0: a free one), and
is opt-in (``lidarnav record --foxglove PORT``). It has the writer interface of
:class:`~lidarnav.io.ros2bag.BagWriter` (``write(topic, msg, t)``), so the :class:`~lidarnav.io.ros2bag.RunRecorder`
feeds it the very messages it writes to the bag: each topic is a channel with the ROS 2 message definition
(``ros2msg`` schema) and CDR payloads, which Foxglove decodes as it does a ROS 2 bag. ``realtime`` paces the
messages to the simulated clock so a viewer can follow (the simulator is otherwise faster than real time).
"""

from __future__ import annotations

import time

from lidarnav.io import ros2_msgs as M

HOST = "127.0.0.1"


class LiveView:
    def __init__(self, port: int, name: str = "lidarnav", realtime: bool = True) -> None:
        try:
            import foxglove
        except ImportError as e:  # pragma: no cover - optional dependency
            raise ImportError("the Foxglove live view needs foxglove-sdk: pip install 'lidarnav[foxglove]'") from e
        if not 0 <= int(port) <= 65535:
            raise ValueError(f"port must be in 0..65535, got {port}")
        self._fg = foxglove
        self.ctx = foxglove.Context()
        self.server = foxglove.start_server(name=name, host=HOST, port=int(port), context=self.ctx)
        self.realtime = bool(realtime)
        self._ch: dict[str, object] = {}
        self._t0: tuple[float, float] | None = None  # (sim time, wall time) of the first message

    @property
    def port(self) -> int:
        return int(self.server.port)

    def advertise(self, topics: dict[str, str]) -> None:
        """Create the channels (topic -> message type) now, so a client sees them before the first message."""
        for topic, msgtype in topics.items():
            self._channel(topic, msgtype)

    def _channel(self, topic: str, msgtype: str):
        ch = self._ch.get(topic)
        if ch is None:
            text, _ = M.typestore().generate_msgdef(msgtype, ros_version=2)
            schema = self._fg.Schema(name=msgtype, encoding="ros2msg", data=text.encode())
            ch = self._fg.Channel(topic, schema=schema, message_encoding="cdr", context=self.ctx)
            self._ch[topic] = ch
        return ch

    def write(self, topic: str, msg, t: float) -> None:
        if self.realtime:
            now = time.monotonic()
            if self._t0 is None:
                self._t0 = (float(t), now)
            lag = (float(t) - self._t0[0]) - (now - self._t0[1])
            if lag > 0:
                time.sleep(min(lag, 1.0))
        self._channel(topic, msg.__msgtype__).log(M.serialize(msg), log_time=M.time_ns(max(t, 0.0)))

    def close(self) -> None:
        for ch in self._ch.values():
            ch.close()
        self._ch.clear()
        self.server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Tee:
    """Writes every message to a bag writer and to further sinks (a :class:`LiveView`); counts are the bag's."""

    def __init__(self, bag, *sinks) -> None:
        self.bag, self.sinks = bag, sinks

    def write(self, topic: str, msg, t: float) -> None:
        self.bag.write(topic, msg, t)
        for s in self.sinks:
            s.write(topic, msg, t)
