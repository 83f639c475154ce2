"""Prometheus metrics of the console (``GET /metrics``, text exposition format 0.0.4).

One :class:`~prometheus_client.CollectorRegistry` per app (tests run several apps in one process).
Two kinds of series:

- read at scrape time from the latest controller ``state`` and the server's stores
  (:class:`ConsoleCollector`): loop timing and counters as the controller publishes them
  (totals since the controller started; a restarted controller resets them, which Prometheus
  treats as a counter reset), liveliness, rates, viewers, event sequence gaps;
- counted by the server itself: HTTP responses by route template and status code
  (:class:`RequestMetrics` middleware) and command outcomes (:meth:`ServerMetrics.command`).

Units are base SI units in the names (``_seconds``, ``_hertz``); counters end in ``_total``.
"""

from __future__ import annotations

import re
import time

from prometheus_client import (
    CollectorRegistry,
    Counter,
    ProcessCollector,
    disable_created_metrics,
    generate_latest,
)
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"
disable_created_metrics()  # no *_created series: they double the output and nobody graphs them

# (metric name, State attribute, help): totals the controller counts since it started
STATE_COUNTERS = (
    ("fovcam_loop_ticks", "tick", "Control loop ticks since the controller started"),
    ("fovcam_loop_overruns", "overruns", "Missed loop deadlines (overruns) since the controller started"),
    ("fovcam_qp_failures", "qp_failures", "Failed or non-finite QP solutions (zero velocity sent instead)"),
    ("fovcam_adaptation_paused", "adaptation_paused",
     "Ticks the adaptation was paused (stale, missing or invalid measurement)"),
    ("fovcam_controller_commands_rejected", "commands_rejected",
     "cmd/** queries the controller answered accepted: false (malformed ones included)"),
)


class ConsoleCollector:
    """Reads the app's store, frame hub, telemetry hub and viewer gauges at each scrape."""

    def __init__(self, app):
        self.app = app

    def collect(self):
        st = self.app.state
        store, now = st.store, time.monotonic()
        s = store.get("state")
        age = store.age("state", now)
        yield _gauge("fovcam_controller_online", "1 while the controller's liveliness token is up",
                     float(store.online))
        yield _gauge("fovcam_controller_state_age_seconds",
                     "Seconds since the last state sample (NaN before the first)",
                     float("nan") if age is None else age)
        yield _gauge("fovcam_loop_period_seconds", "Measured control loop tick period",
                     float("nan") if s is None else s.period_s)
        yield _gauge("fovcam_loop_lateness_p99_seconds",
                     "99th percentile tick start lateness over the controller's last second",
                     float("nan") if s is None else s.lateness_p99_s)
        for name, attr, doc in STATE_COUNTERS:
            if s is not None:
                c = CounterMetricFamily(name, doc)
                c.add_metric([], float(getattr(s, attr)))
                yield c
        rates = GaugeMetricFamily("fovcam_bus_rate_hertz", "Arrival rate of bus samples over the last 2 s",
                                  labels=["key"])
        for key, meter in store.rates.items():
            rates.add_metric([key], meter.rate(now))
        yield rates
        yield _gauge("fovcam_tracker_rate_hertz", "Tracker output (tip) rate over the last 2 s",
                     store.rates["tip"].rate(now))
        viewers = GaugeMetricFamily("fovcam_viewers", "Connected viewers by stream", labels=["stream"])
        viewers.add_metric(["telemetry_ws"], len(st.hub.clients))
        viewers.add_metric(["mjpeg"], st.metrics.mjpeg_clients)
        yield viewers
        yield _counter("fovcam_events_received", "Controller events received", store.event_count)
        yield _counter("fovcam_events_lost", "Events missing by sequence number (gaps in seq)",
                       store.event_seq_gaps)
        yield _counter("fovcam_bus_decode_errors", "Bus samples that failed schema validation",
                       store.decode_errors)
        yield _gauge("fovcam_lease_held", "1 while an operator holds the lease",
                     float(st.lease.current() is not None))


def _gauge(name: str, doc: str, value: float) -> GaugeMetricFamily:
    return GaugeMetricFamily(name, doc, value=value)


def _counter(name: str, doc: str, value: float) -> CounterMetricFamily:
    return CounterMetricFamily(name, doc, value=value)


class ServerMetrics:
    """The app's registry and the series the server counts itself."""

    def __init__(self, app):
        self.registry = CollectorRegistry(auto_describe=False)
        self.mjpeg_clients = 0
        self.http = Counter("fovcam_http_responses", "HTTP responses by method, route template and status",
                            ["method", "route", "code"], registry=self.registry)
        self.commands = Counter("fovcam_console_commands",
                                "Commands this server sent, by outcome (accepted, rejected, no_reply)",
                                ["command", "outcome"], registry=self.registry)
        ProcessCollector(registry=self.registry)
        self.registry.register(ConsoleCollector(app))

    def command(self, name: str, outcome: str) -> None:
        self.commands.labels(name, outcome).inc()

    def render(self) -> bytes:
        return generate_latest(self.registry)


def _template_regex(template: str) -> str:
    parts = re.split(r"(\{[^}]+\})", template)
    return "^" + "".join("[^/]+" if p.startswith("{") else re.escape(p) for p in parts) + "$"


class RouteTemplates:
    """Maps a request path to its OpenAPI path template (``/api/v1/trajectories/{tid}``), so the
    label set stays bounded; other paths become their first segment (``/static``, ``/viser``) or
    ``unmatched``. Built on first use from ``app.openapi()`` (independent of FastAPI internals)."""

    def __init__(self, app):
        self.app, self._patterns = app, None

    def __call__(self, path: str) -> str:
        if self._patterns is None:
            self._patterns = [(re.compile(_template_regex(p)), p) for p in self.app.openapi()["paths"]]
        for rx, template in self._patterns:
            if rx.match(path):
                return template
        first = "/" + path.lstrip("/").split("/", 1)[0]
        return first if first in ("/", "/static", "/viser") else "unmatched"


class RequestMetrics:
    """ASGI middleware: counts each HTTP response by method, route template (bounded set) and code."""

    def __init__(self, app, metrics: ServerMetrics, templates: RouteTemplates):
        self.app, self.metrics, self.templates = app, metrics, templates

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        status = [500]

        async def send_wrapper(message):
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            route = self.templates(scope["path"])
            self.metrics.http.labels(scope["method"], route, str(status[0])).inc()
