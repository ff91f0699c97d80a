"""The dashboard service: subscribes to the cell's keys and writes one Rerun recording.

It is off the control path by construction: Zenoh callbacks only put the raw sample on a
bounded queue (dropping, and counting, when it is full rather than ever blocking), and one
worker thread decodes and logs. It takes the arms' states from ``<arm>/telemetry`` (every 10
ticks), not from the 1 kHz ``<arm>/state`` stream the controllers use: receiving that alone
cost the lockstep cell 15-25 % of its rate on 2 cores (measured, bench/lockstep.py).
"""

from __future__ import annotations

import logging
import queue
import re
import sys
import threading
from urllib.parse import quote

import rerun as rr

from ..protocol import TOPICS, BadMessage, Node, decode
from ..protocol.errors import UserError
from .blueprint import blueprint
from .bridge import DashboardConfig, RerunBridge

__all__ = ["DashboardService", "open_recording", "web_viewer_url", "WEB_PORT", "GRPC_PORT",
           "MEMORY_LIMIT"]

log = logging.getLogger("compliant_cell.dashboard")

#: Per-tick topics: a sample of a tick the rate limits skip is dropped before it is decoded.
_PER_TICK = {"telemetry", "status", "truth"}
_TICK = re.compile(rb'"tick":(\d+)')

_HANDLERS = {"telemetry": "on_state", "status": "on_status",
             "params": "on_params", "params_ack": "on_ack", "events": "on_event",
             "truth": "on_truth"}


class DashboardService:
    PUBLISHES = ()
    SUBSCRIBES = tuple(t for t in TOPICS if t.name in _HANDLERS)

    def __init__(self, node: Node, rec: rr.RecordingStream,
                 config: DashboardConfig | None = None, max_queue: int = 200_000):
        self.node = node
        self.bridge = RerunBridge(rec, config)
        self.dropped = 0
        self._queue: queue.Queue = queue.Queue(maxsize=max_queue)
        self._routes = {}
        for topic in self.SUBSCRIBES:
            node.subscribes.add((topic.name, topic.message))
            for key in topic.keys(node.cell_id):
                self._routes[key] = topic
                node.transport.subscribe(key, self._on_sample)
        self._worker = threading.Thread(target=self._run, name="dashboard", daemon=True)
        self._worker.start()
        node.announce()

    def _on_sample(self, key: str, data: bytes) -> None:
        topic = self._routes.get(key)
        if topic is None:
            return
        if len(data) > topic.max_bytes:  # refused unread: the queue holds only small samples
            self.node.rejections.reject("too_large", key, f"{len(data)} bytes")
            return
        if topic.name in _PER_TICK:  # the header comes first: a cheap look at the tick
            m = _TICK.search(data, 0, 120)
            c = self.bridge.config
            if m is not None and int(m.group(1)) % c.every and int(m.group(1)) % c.every_3d:
                return
        try:
            self._queue.put_nowait((key, data))
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            key, data = item
            topic = self._routes[key]
            try:
                msg = decode(data, topic.message)
            except BadMessage as bad:
                self.node.rejections.reject(bad.reason, key, bad.detail)
                continue
            try:
                getattr(self.bridge, _HANDLERS[topic.name])(msg)
            except Exception:  # a logging bug must not stop the dashboard
                log.exception("dashboard: could not log a sample of %s", key)

    def close(self, timeout: float = 30.0) -> None:
        """Log everything queued, then flush the recording."""
        self._queue.put(None)
        self._worker.join(timeout)
        self.bridge.flush()
        self.bridge.rec.flush()


#: Rerun's default ports of the web viewer (HTTP) and of the data server (gRPC) it reads.
WEB_PORT, GRPC_PORT = 9090, 9876
#: The viewer's (and the web viewer's data server's) memory limit.
MEMORY_LIMIT = "1GB"


def web_viewer_url(web_port: int, grpc_url: str) -> str:
    """The address to open: the viewer's page, told where the data is."""
    return f"http://127.0.0.1:{web_port}/?url={quote(grpc_url, safe='')}"


def open_recording(cell_id: str, save: str | None = None, spawn: bool = False,
                   serve_web: bool = False, memory_limit: str = MEMORY_LIMIT,
                   web_port: int = WEB_PORT, grpc_port: int = GRPC_PORT) -> rr.RecordingStream:
    """A recording stream for cell ``cell_id`` with the layout of :func:`blueprint`, written to
    ``save`` (``.rrd``), shown in a spawned viewer, and/or served to a web viewer on localhost
    (page on ``web_port``, data on ``grpc_port``; the address to open is printed).
    ``memory_limit`` caps the viewer's (and the web server's) memory: the server keeps
    everything logged until then, so a viewer opened later sees the whole episode."""
    if not (save or spawn or serve_web):
        raise UserError("the dashboard needs a sink: --save FILE.rrd, --spawn or --serve-web")
    # Few, large chunks: the default batcher flushes every few ms, and with a 1 kHz cell the
    # per-chunk overhead would dominate the file (measured: 20 MB for a 10 s episode).
    batching = rr.ChunkBatcherConfig(flush_tick=2.0, flush_num_bytes=8 << 20,
                                     flush_num_rows=100_000)
    rec = rr.RecordingStream("compliant_cell", recording_id=f"cell-{cell_id}",
                             batcher_config=batching)
    bp = blueprint()
    if serve_web:
        if save or spawn:
            raise UserError("--serve-web cannot be combined with --save or --spawn")
        url = rec.serve_grpc(grpc_port=grpc_port, server_memory_limit=memory_limit,
                             default_blueprint=bp)
        rr.serve_web_viewer(web_port=web_port, open_browser=False)
        # The page does not know the data server unless the address says so (connect_to only
        # applies when rerun opens the browser itself).
        print(f"dashboard: web viewer at {web_viewer_url(web_port, url)}", file=sys.stderr,
              flush=True)
        return rec
    sinks = []
    if spawn:
        rec.spawn(memory_limit=memory_limit, connect=False)
        sinks.append(rr.GrpcSink())  # the spawned viewer's default address
    if save:
        sinks.append(rr.FileSink(save))
    rec.set_sinks(*sinks, default_blueprint=bp)
    return rec
