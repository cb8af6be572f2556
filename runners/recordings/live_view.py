"""A run shown while it runs: a Foxglove WebSocket server (the foxglove-sdk package).

It serves what an MCAP log of the same signals holds, on the same topics with the same message
types (runners.recordings.rostopics: /joint_states, the ball as PointStamped and its velocity, scalars as
Float64, /tf, /plate/tilt and the /scene SceneUpdate), so one Foxglove layout serves a live run
and its log. Publishing runs in the tick's slack (an observer at about 30 Hz): the signals'
current values go out as one row (runners.recordings.signallog's plan), a few hundred microseconds of
work per publish (bench/realtime.py measures it), never between a deadline and its tick.

Clients: the SDK's server speaks the `foxglove.sdk.v1` subprotocol, which Foxglove (the desktop
and web app) uses; a client that offers only the older `foxglove.websocket.v1` is refused (HTTP
400) and can open the run's MCAP log instead.
"""

from __future__ import annotations

import numpy as np

from plateflow.graph import Graph

from .signallog import plan, row_slots


class LiveView:
    """Serve the run on ws://host:port; `observer(every)` publishes the current values."""

    def __init__(self, graph: Graph, columns: list[tuple[str, str]], host: str = "127.0.0.1", port: int = 8765):
        import foxglove

        from .rostopics import Topics

        self._plan = plan(graph, columns, scene=True)
        self._context = foxglove.Context()
        self.server = foxglove.start_server(name=f"plateflow {graph.name}", host=host, port=port, context=self._context)
        self.port = self.server.port
        self._topics = Topics(self._plan, self._context)
        self._slots = row_slots(graph, self._plan)
        self._row = np.zeros(self._plan["width"])

    def observer(self, every: int):
        return every, self.publish

    def publish(self, k: int) -> None:
        row = self._row
        row[0] = k
        for place, read in self._slots:
            row[place] = read()
        self._topics.write_row(row)

    def close(self) -> None:
        self.server.stop()
