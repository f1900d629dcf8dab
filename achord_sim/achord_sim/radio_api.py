"""
The simulated radios' management interface: what a real mesh radio's HTTP/JSON API offers.

GET /<member> answers the member's neighbour table from the current mesh snapshot, in the
schema `achord_comms_model.link_sources.RadioApiLinkSource` reads: exactly the SNR and loss the
channel applies to each hop, so the comms model measures the mesh the datagrams cross. Member
ids may contain '/' (dropped radios: 'r1/radio0'); path segments may be percent-encoded.
Unknown members get 404, malformed paths 400, a failing snapshot 503, any other method 501
and a malformed or oversized request line or header 400/414/431, each with a JSON error body;
a client that sends nothing for `request_timeout_s` is disconnected. The server never dies of
a request. No rclpy; counters instead of request logs.
"""

from __future__ import annotations

from collections import Counter
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
import json
import math
import threading
from typing import Any, Callable
from urllib.parse import unquote, urlsplit

from achord_sim.mesh_channel import MeshSnapshot

# Seconds a client may send nothing before it is disconnected (the world's
# radio_api_request_timeout_s).
DEFAULT_REQUEST_TIMEOUT_S = 5.0


class _Server(ThreadingHTTPServer):
    """Counts a failed request (e.g. the client hung up) instead of printing a traceback."""

    daemon_threads = True
    on_error: Callable[[], None] = staticmethod(lambda: None)

    def handle_error(self, request: Any, client_address: Any) -> None:
        self.on_error()


class RadioApiServer:
    """Serves every member's neighbour table over HTTP from a daemon thread."""

    def __init__(self, snapshot: Callable[[], MeshSnapshot | None], *,
                 host: str = '127.0.0.1', port: int = 0,
                 request_timeout_s: float = DEFAULT_REQUEST_TIMEOUT_S) -> None:
        if not request_timeout_s > 0.0:
            raise ValueError(f'request_timeout_s = {request_timeout_s} must be > 0')
        self.request_timeout_s = request_timeout_s
        self._snapshot = snapshot
        self.counters: Counter[str] = Counter()
        self._lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            # A client that connects and goes quiet must not hold its thread and socket forever.
            timeout = request_timeout_s

            def do_GET(self) -> None:  # noqa: N802 (the name http.server calls)
                status, body = server._answer(self.path)
                self._reply(status, body)

            def send_error(self, code: int, message: str | None = None,
                           explain: str | None = None) -> None:
                # http.server's own refusals (a method other than GET, a malformed or oversized
                # request line or header): JSON like every other answer, and counted.
                server._count('requests')
                server._count('bad_requests')
                reason = message or self.responses.get(code, ('error',))[0]
                self.close_connection = True
                self._reply(code, {'error': f'{reason}: expected GET /<member>'})

            def _reply(self, status: int, body: dict[str, Any]) -> None:
                payload = json.dumps(body).encode()
                self.send_response(status)
                self.send_header('Content-Type', 'application/json')
                self.send_header('Content-Length', str(len(payload)))
                if self.close_connection:
                    self.send_header('Connection', 'close')
                self.end_headers()
                if getattr(self, 'command', None) != 'HEAD':
                    self.wfile.write(payload)

            def log_error(self, format: str, *args: Any) -> None:  # noqa: A002
                # send_error above does not call it: http.server does for a request that timed
                # out, and nothing else.
                server._count('timeouts' if format.startswith('Request timed out')
                              else 'handler_errors')

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
                pass  # counted in RadioApiServer.counters instead

        self._httpd = _Server((host, port), Handler)
        self._httpd.on_error = lambda: self._count('handler_errors')
        self.address: tuple[str, int] = self._httpd.server_address[:2]
        self._thread = threading.Thread(target=self._httpd.serve_forever, name='radio-api',
                                        daemon=True)

    def url(self, member: str) -> str:
        """Return the URL of member's neighbour table (what link_source.url should be)."""
        return f'http://{self.address[0]}:{self.address[1]}/{member}'

    def start(self) -> 'RadioApiServer':
        """Start serving in a daemon thread."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the listening socket."""
        if self._thread.is_alive():
            self._httpd.shutdown()
            self._thread.join(timeout=5.0)
        self._httpd.server_close()

    def counts(self) -> dict[str, int]:
        """Return a copy of the counters (the serving threads keep counting)."""
        with self._lock:
            return dict(self.counters)

    def _count(self, what: str) -> None:
        with self._lock:
            self.counters[what] += 1

    def _answer(self, path: str) -> tuple[int, dict[str, Any]]:
        """Return the status and JSON body for a GET of path."""
        self._count('requests')
        try:
            member = unquote(urlsplit(path).path, errors='strict')[1:]
        except (ValueError, UnicodeDecodeError):
            member = ''
        if not path.startswith('/') or not member or member.endswith('/'):
            self._count('bad_requests')
            return 400, {'error': f'expected GET /<member>, got {path!r}'}
        try:
            snapshot = self._snapshot()
        except Exception as error:  # noqa: B902 (whatever the world did, answer, do not die)
            snapshot = None
            self._count('snapshot_errors')
            message = f'no mesh snapshot: {error}'
        else:
            message = 'no mesh snapshot yet'
        if snapshot is None:
            self._count('unavailable')
            return 503, {'error': message}
        if member not in snapshot.members:
            self._count('not_found')
            return 404, {'error': f"no mesh member '{member}'"}
        neighbours = [{'id': other, 'snr_db': hop.snr_db, 'loss': hop.loss, 'age_s': 0.0}
                      for other, hop in sorted(snapshot.neighbours(member).items())
                      if math.isfinite(hop.snr_db)]
        self._count('ok')
        return 200, {'node': member, 'neighbors': neighbours}
