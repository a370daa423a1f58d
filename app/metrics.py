"""``GET /metrics``: the service's figures in Prometheus's text format.

Read at each scrape from what the service keeps anyway (the live lab's stats, the answers' spool, the
compute queue, the start), through prometheus-client's own exposition code; nothing is counted twice.
One registry per app (a test's several apps never share one). What to alert on: docs/deploy.md, section
"Monitoring".

=================================================  ======  ============================================
metric                                             type    meaning
=================================================  ======  ============================================
``maglev_ready``                                   gauge   1 once the start is done (0: starting/failed)
``maglev_live_sessions``                           gauge   live lab sessions (the HPA's metric: deploy/k8s)
``maglev_max_sessions``                            gauge   the capacity (app/capacity.py)
``maglev_frames_total``                            counter session frames drawn; ``rate()`` is frames/s
``maglev_frame_rate_target``                       gauge   frames/s each watched session is drawn at
``maglev_frame_loop_seconds{quantile}``            gauge   wall time of a frame-loop pass, 0.5 and 0.95
``maglev_answers_queued``                          gauge   answers in the spool, not in the database
``maglev_answers_queued_oldest_seconds``           gauge   age of the oldest of them
``maglev_storage_down``                            gauge   1 while the database refuses writes
``maglev_lab_workers``                             gauge   lab worker processes configured
``maglev_lab_workers_down``                        gauge   of them, dead and being replaced now
``maglev_lab_worker_restarts_total``               counter lab workers replaced since start
``maglev_compute_jobs``                            gauge   REST computations admitted (running + queued)
``maglev_compute_jobs_limit``                      gauge   the most admitted at once
``maglev_compute_processes_lost_total``            counter compute processes that died or ran too long
``maglev_design_processes_lost_total``             counter the live lab's design processes that died
``maglev_process_resident_memory_bytes{process}``  gauge   RSS of the service and of each lab worker
``maglev_memory_limit_bytes``                      gauge   the cgroup's memory limit (absent: none)
=================================================  ======  ============================================
"""

from __future__ import annotations

from prometheus_client import CONTENT_TYPE_LATEST, CollectorRegistry, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily

from app.heap import rss_bytes

def frame_loop_quantiles(frame_times) -> tuple[float, float] | None:
    """p50 and p95 [s] of the frame loop's passes that stepped a session (None: no such pass yet)."""
    ft = sorted(t for t in frame_times if t > 0)
    return (ft[len(ft) // 2], ft[min(len(ft) - 1, int(0.95 * len(ft)))]) if ft else None


#: the gauge a Kubernetes HorizontalPodAutoscaler scales on (deploy/k8s/hpa.yaml; tests/test_k8s.py)
LIVE_SESSIONS = "maglev_live_sessions"


class ServiceCollector:
    """The figures of one app, read from ``app.state`` when Prometheus scrapes."""

    def __init__(self, app) -> None:
        self.app = app

    def collect(self):
        state = self.app.state
        settings, startup = state.settings, getattr(state, "startup", None)
        ready = startup is None or not startup.pending
        labs = state.labs if ready else None  # a lab being started is not asked (its workers are spawning)
        st = labs.stats() if labs is not None else {}

        def gauge(name, doc, value, labels=None):
            g = GaugeMetricFamily(name, doc, labels=list(labels or {}))
            if labels:
                g.add_metric(list(labels.values()), value)
            else:
                g.add_metric([], value)
            return g

        def counter(name, doc, value):
            c = CounterMetricFamily(name, doc)
            c.add_metric([], value)
            return c

        yield gauge("maglev_ready", "1 once the service's start is done", 1.0 if ready else 0.0)
        yield gauge(LIVE_SESSIONS, "Live lab sessions", st.get("live_sessions", 0))
        yield gauge("maglev_max_sessions", "Live sessions the service admits (its capacity)", settings.max_sessions)
        yield counter("maglev_frames", "Session frames drawn since start (rate: frames per second)",
                      st.get("frames", 0))
        yield gauge("maglev_frame_rate_target", "Frames per second a watched session is drawn at",
                    settings.frame_rate)
        q = GaugeMetricFamily("maglev_frame_loop_seconds", "Wall time of one pass of the frame loop (all sessions)",
                              labels=["quantile"])
        if quantiles := frame_loop_quantiles(st.get("frame_times", [])):
            q.add_metric(["0.5"], quantiles[0])
            q.add_metric(["0.95"], quantiles[1])
        yield q
        store = state.progress
        n, age = store.waiting()
        yield gauge("maglev_answers_queued", "Answers kept in the spool, not yet in the database", n)
        yield gauge("maglev_answers_queued_oldest_seconds", "Age of the oldest answer in the spool", age)
        yield gauge("maglev_storage_down", "1 while the database refuses writes", 1.0 if store.down else 0.0)
        cap = getattr(state, "capacity", None)
        workers = cap.lab_workers if cap is not None else settings.worker_count()
        yield gauge("maglev_lab_workers", "Lab worker processes configured", workers)
        yield gauge("maglev_lab_workers_down", "Lab workers dead and being replaced", st.get("workers_down", 0))
        yield counter("maglev_lab_worker_restarts", "Lab workers replaced since start", st.get("worker_restarts", 0))
        compute = state.compute
        yield gauge("maglev_compute_jobs", "REST computations admitted (running and queued)", compute.admitted)
        yield gauge("maglev_compute_jobs_limit", "REST computations admitted at most", compute.limit)
        yield counter("maglev_compute_processes_lost", "Compute processes that died or ran past their limit",
                      compute.lost_total)
        yield counter("maglev_design_processes_lost", "Design processes of the live lab that died",
                      st.get("design_losses", 0))
        mem = GaugeMetricFamily("maglev_process_resident_memory_bytes", "Resident memory of each service process",
                                labels=["process"])
        mem.add_metric(["service"], rss_bytes())
        for i, b in sorted(st.get("rss_by_worker", {}).items()):  # (none when the lab runs in this process)
            mem.add_metric([f"lab worker {i}"], b)
        yield mem
        if cap is not None and cap.memory_limit_mb:
            yield gauge("maglev_memory_limit_bytes", "The cgroup's memory limit", cap.memory_limit_mb * 2**20)


def registry_for(app) -> CollectorRegistry:
    """A registry of its own for ``app`` (prometheus-client's default one would mix a test's apps)."""
    reg = CollectorRegistry(auto_describe=False)
    reg.register(ServiceCollector(app))
    return reg


def exposition(registry: CollectorRegistry) -> tuple[bytes, str]:
    """The scrape's body and its content type."""
    return generate_latest(registry), CONTENT_TYPE_LATEST
