"""Two service replicas behind nginx (deploy/nginx.conf) with one PostgreSQL, all on loopback.

The layout of deploy/compose.yaml, started by hand: a throw-away PostgreSQL cluster
(:mod:`tests.pgcluster`), two ``python -m app.server`` processes on free ports with the same environment as the
compose services, and nginx from the same template. Students talk to nginx only; the replicas are
asked directly only to tell who holds what. nginx's access log (``upstream=`` of each request) says
which replica served a request.

Skipped when nginx or PostgreSQL cannot be found (``make test`` installs Debian's).
"""

from __future__ import annotations

import asyncio
import contextlib
import grp
import os
import pwd
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest
import websockets

from tests.live_probe import ProbeClient, camera_message, decode_frame
from app.live.viser_compat import SUBPROTOCOL
from tests.conftest import free_port, until

# the fast tier (`make check`) leaves this module out: ~38 s of servers, processes or long runs
pytestmark = [pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection"), pytest.mark.slow,
              pytest.mark.services]  # nginx and a PostgreSQL cluster of their own

ROOT = Path(__file__).resolve().parent.parent
TEMPLATE = ROOT / "deploy" / "nginx.conf"
WS = "pabst-5-malha-interna"
STEP = "discretizacoes"
TOKEN = "replicas-instructor-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
PLACEHOLDER = re.compile(r"\$\{(MAGLEV_[A-Z0-9_]+)\}")


def nginx_binary() -> str | None:
    return shutil.which("nginx") or next((p for p in ("/usr/sbin/nginx", "/usr/local/sbin/nginx")
                                          if os.access(p, os.X_OK)), None)


def render(template: str, values: dict[str, str]) -> str:
    """Fill in ``${MAGLEV_...}`` as the nginx image's envsubst does with NGINX_ENVSUBST_FILTER=^MAGLEV_."""
    missing = sorted(set(PLACEHOLDER.findall(template)) - set(values))
    assert not missing, f"no value for {missing}"
    return PLACEHOLDER.sub(lambda m: values[m.group(1)], template)


def replica_env(pg_url: str, port: int, data: Path) -> dict[str, str]:
    """The environment of one replica: deploy/compose.yaml's (``data``: its own volume), made light for
    a shared 2-core machine."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAGLEV_")}
    env.update(MAGLEV_DATABASE_URL=pg_url, MAGLEV_LABS=str(ROOT / "labs"), MAGLEV_INSTRUCTOR_TOKEN=TOKEN,
               MAGLEV_ANSWER_SPOOL=str(data / "answer-spool.jsonl"),  # one per replica, never shared
               MAGLEV_HOST="127.0.0.1", MAGLEV_PORT=str(port), MAGLEV_LAB_WORKERS="0",
               MAGLEV_DESIGN_PROCESS="false", MAGLEV_FRAME_RATE="15", MAGLEV_MAX_SESSIONS="30",
               MAGLEV_LOG_LEVEL="warning", PYTHONUNBUFFERED="1")
    return env


def _tail(path: Path, n: int = 3000) -> str:
    try:
        return path.read_text(errors="replace")[-n:]
    except OSError:
        return ""


def _wait(pred, what: str, timeout: float = 90.0, every: float = 0.2, logs: list[Path] = ()):
    """conftest.until, with the tails of ``logs`` in the failure."""
    try:
        return until(pred, what, timeout, every)
    except AssertionError as exc:
        raise AssertionError(f"{exc}\n" + "\n".join(f"--- {p}\n{_tail(p)}" for p in logs)) from None


def _healthy(url: str) -> bool:
    try:
        return httpx.get(url + "/healthz", timeout=2).status_code == 200
    except httpx.HTTPError:
        return False


@dataclass
class Cluster:
    dir: Path
    nginx_port: int
    ports: list[int]
    procs: list[subprocess.Popen] = field(default_factory=list)

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.nginx_port}"

    def ws(self, path: str) -> str:
        return f"ws://127.0.0.1:{self.nginx_port}{path}"

    def replica(self, port: int) -> str:
        return f"http://127.0.0.1:{port}"

    @property
    def access_log(self) -> Path:
        return self.dir / "logs" / "access.log"

    @property
    def logs(self) -> list[Path]:
        return [self.dir / "logs" / "error.log", self.access_log] + sorted(self.dir.glob("replica-*.log"))

    def upstream_port(self, pattern: str, timeout: float = 30.0) -> int:
        """The replica port of the (last) request whose access-log line matches ``pattern``."""
        rx = re.compile(pattern)

        def find():
            lines = [ln for ln in _tail(self.access_log, 10**7).splitlines() if rx.search(ln)]
            if not lines:
                return None
            up = re.search(r"upstream=(\S+)", lines[-1]).group(1)
            return int(up.split(",")[-1].strip().rsplit(":", 1)[1])
        return _wait(find, f"access log line {pattern!r}", timeout=timeout, logs=[self.access_log])

    def holders(self, sid: str) -> list[int]:
        """The replicas that hold a live session ``sid``, each asked directly."""
        return [p for p in self.ports
                if httpx.get(f"{self.replica(p)}/api/sessions/{sid}", headers=_cookie_of(sid),
                             timeout=10).status_code == 200]


def _stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 20.0) -> None:
    if proc.poll() is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, sig)
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


@pytest.fixture(scope="module")
def nginx():
    path = nginx_binary()
    if path is None:
        pytest.skip("no nginx binary (make test installs Debian's nginx)")
    return path


@pytest.fixture(scope="module")
def pg_url():
    from tests.pgcluster import pg_cluster  # skips when there is no PostgreSQL

    with pg_cluster() as pg:
        yield pg.url


@pytest.fixture(scope="module")
def cluster(nginx, pg_url):  # nginx first: no database started for a test that would skip
    d = Path(tempfile.mkdtemp(prefix="maglev-replicas-"))
    d.chmod(0o755)  # nginx's workers (an unprivileged user when we are root) enter it for their temp files
    (d / "logs").mkdir()
    ports, nginx_port = [free_port(), free_port()], free_port()
    c = Cluster(d, nginx_port, ports)

    def start_replica(i: int, port: int) -> subprocess.Popen:
        out = open(d / f"replica-{i}.log", "wb")
        data = d / f"replica-{i}-data"
        data.mkdir()
        p = subprocess.Popen([sys.executable, "-m", "app.server"], cwd=data, env=replica_env(pg_url, port, data),
                             stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        out.close()
        c.procs.append(p)
        return p

    try:
        # both at once on the empty database, as compose starts them: they make the tables together
        # (under an advisory lock, app/progress.py)
        replicas = [start_replica(i, port) for i, port in enumerate(ports, start=1)]
        if os.geteuid() == 0:
            nobody = pwd.getpwnam("nobody")
            user = f"nobody {grp.getgrgid(nobody.pw_gid).gr_name}"
        else:
            me = pwd.getpwuid(os.geteuid())
            user = f"{me.pw_name} {grp.getgrgid(me.pw_gid).gr_name}"  # ignored by nginx when not root
        conf = render(TEMPLATE.read_text(), {
            "MAGLEV_NGINX_USER": user, "MAGLEV_NGINX_LISTEN": f"127.0.0.1:{nginx_port}",
            "MAGLEV_NGINX_LOGS": str(d / "logs"), "MAGLEV_NGINX_TLS": "# no TLS",
            "MAGLEV_UPSTREAM_SERVERS": " ".join(f"server 127.0.0.1:{p} max_fails=1 fail_timeout=10s;" for p in ports)})
        (d / "nginx.conf").write_text(conf)
        out = open(d / "logs" / "nginx.out", "wb")
        cmd = [nginx, "-p", str(d), "-c", str(d / "nginx.conf"), "-e", str(d / "logs" / "error.log"),
               "-g", f"daemon off; pid {d / 'nginx.pid'};"]
        ngx = subprocess.Popen(cmd, cwd=d, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        out.close()
        c.procs.append(ngx)
        for i, (port, proc) in enumerate(zip(ports, replicas), start=1):
            _wait(lambda: proc.poll() is not None or _healthy(c.replica(port)), f"replica on {port}", timeout=120,
                  logs=c.logs)
            assert proc.poll() is None, f"replica {i} exited ({proc.returncode}):\n{_tail(d / f'replica-{i}.log')}"
        _wait(lambda: _healthy(c.base), "nginx", logs=c.logs + [d / "logs" / "nginx.out"])
        yield c
    finally:
        for p in reversed(c.procs):
            _stop(p, signal.SIGQUIT if p.args[0] == nginx else signal.SIGINT)
        shutil.rmtree(d, ignore_errors=True)


# ---- a viser client through nginx (the probe of tests.live_probe, with the browser's cookies) ----------
# sid -> the browser id (cookie maglev_student) that opened it: a live session is that browser's only
# (docs/security.md), so the probes and the state requests of a session carry it
_BROWSER: dict[str, str] = {}


def _cookie_of(sid: str) -> dict:
    v = _BROWSER.get(sid)
    return {"Cookie": f"maglev_student={v}"} if v else {}


@dataclass
class Browser(ProbeClient):
    cookie: str | None = None
    stop: asyncio.Event = field(default_factory=asyncio.Event)

    async def run(self, seconds: float) -> None:
        sid = self.url.split("?")[0].rstrip("/").rsplit("/", 1)[-1]
        jar = "; ".join(x for x in (self.cookie, _cookie_of(sid).get("Cookie")) if x)
        headers = {"Cookie": jar} if jar else {}
        async with websockets.connect(self.url, subprotocols=[SUBPROTOCOL], max_size=None, compression=None,
                                      open_timeout=30, ping_interval=None, additional_headers=headers) as ws:
            self._ws = ws
            await ws.send(camera_message())
            self.connected.set()
            end = time.monotonic() + seconds
            while not self.stop.is_set() and time.monotonic() < end:
                try:
                    raw = await asyncio.wait_for(ws.recv(), timeout=0.2)
                except asyncio.TimeoutError:
                    continue
                except websockets.ConnectionClosed as exc:
                    self.close_code = exc.rcvd.code if exc.rcvd else None
                    break
                self._handle(raw)
            self._ws = None

    def _handle(self, raw) -> None:
        super()._handle(raw)
        if isinstance(raw, bytes):  # the probe keeps values; a browser also sees a control disabled
            for m in decode_frame(raw):
                upd = m.get("updates") or {}
                if m.get("type") == "GuiUpdateMessage" and "disabled" in upd:
                    for c in self.controls.values():
                        if c.get("uuid") == m.get("uuid"):
                            c.setdefault("props", {})["disabled"] = upd["disabled"]


async def _until(pred, what: str, timeout: float = 60.0):
    """Poll ``pred`` (in a thread: it may ask a replica) until it holds; generous deadlines, no timing asserts."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if await asyncio.to_thread(pred):
            return
        await asyncio.sleep(0.1)
    raise AssertionError(f"{what}: not within {timeout:g} s")


def _state(c: Cluster, sid: str, base: str | None = None) -> dict:
    r = httpx.get(f"{base or c.base}/api/sessions/{sid}", headers=_cookie_of(sid), timeout=10)
    assert r.status_code == 200, (sid, r.status_code, r.text)
    return r.json()


def _new_sessions_per_replica(c: Cluster, client: httpx.Client, per: int, open_url: str) -> dict[int, list]:
    """New lab sessions through nginx until each replica is where ``per`` of them hash to.

    ``open_url`` redirects to a new /lab/<preset>/<sid> (served by any replica); the lab page of that
    address (through nginx) is logged with the replica its id hashes to. Returns port -> [(sid, redirect
    response, replica that redirected)].
    """
    got: dict[int, list] = {p: [] for p in c.ports}
    for _ in range(80):  # each try lands on either replica with even odds: 80 tries miss with odds ~2^-70
        if all(len(v) >= per for v in got.values()):
            break
        r = client.get(open_url, follow_redirects=False)
        assert r.status_code == 303, r.text
        raw = r.headers["location"]  # .../<sid>?lang=..#new (the fragment stays in the browser)
        loc = raw.split("#")[0]
        path = loc.split("?")[0]
        sid = path.rsplit("/", 1)[1]
        _BROWSER[sid] = client.cookies.get("maglev_student")
        redirected_by = c.upstream_port(rf"location={re.escape(raw)} ")
        page = client.get(loc)
        assert page.status_code == 200 and b"<html" in page.content[:2000].lower()
        holder = c.upstream_port(rf'"GET {re.escape(loc)} HTTP/1.1" 200 .* sid={sid} ')
        if len(got[holder]) < per:
            got[holder].append((sid, r, redirected_by))
    assert all(len(v) >= per for v in got.values()), {p: len(v) for p, v in got.items()}
    return got


# ---- the tests ------------------------------------------------------------------------------------
def test_the_template_and_the_compose_file_agree():
    """deploy/compose.yaml cannot run here (no Docker engine): what it hands nginx and the replicas is
    checked against what this test runs."""
    import yaml

    from app.settings import Settings

    compose = yaml.safe_load((ROOT / "deploy" / "compose.yaml").read_text())
    services = compose["services"]
    ngx = services["nginx"]
    env = ngx["environment"]
    assert env["NGINX_ENVSUBST_FILTER"] == "^MAGLEV_" and env["NGINX_ENVSUBST_OUTPUT_DIR"] == "/etc/nginx"
    assert set(PLACEHOLDER.findall(TEMPLATE.read_text())) <= set(env)  # every placeholder has a value
    assert "./nginx.conf:/etc/nginx/templates/nginx.conf.template:ro" in ngx["volumes"]
    replicas = {name: s for name, s in services.items() if name.startswith("maglev-")}
    assert len(replicas) == 2
    servers = re.findall(r"server ([\w.-]+):(\d+)[^;]*;", env["MAGLEV_UPSTREAM_SERVERS"])
    assert sorted(h for h, _ in servers) == sorted(replicas)
    assert set(ngx["depends_on"]) == set(replicas)
    # one sick replica does not keep the public port down (nginx skips it), and nginx
    # starts once the replicas have started, not once both are healthy
    assert all(v["condition"] == "service_started" for v in ngx["depends_on"].values())
    assert all("max_fails=" in line for line in env["MAGLEV_UPSTREAM_SERVERS"].split(";") if line.strip())
    assert "http_502" in TEMPLATE.read_text() and "${MAGLEV_NGINX_TLS}" in TEMPLATE.read_text()
    assert all(s["image"].startswith("docker.io/") for n, s in services.items() if n in ("postgres", "nginx"))
    assert all("no-new-privileges:true" in s["security_opt"] for s in services.values())
    fields = {f"MAGLEV_{k.upper()}" for k in Settings.model_fields}
    ours = replica_env("postgresql://u@h/db", 8000, Path("/data"))
    for s in replicas.values():
        e = s["environment"]
        assert set(e) <= fields  # only settings the service knows
        assert e["MAGLEV_DATABASE_URL"].startswith("postgresql://") and "@postgres:5432/" in e["MAGLEV_DATABASE_URL"]
        assert {"MAGLEV_DATABASE_URL", "MAGLEV_LABS", "MAGLEV_INSTRUCTOR_TOKEN", "MAGLEV_PORT",
                "MAGLEV_ANSWER_SPOOL"} <= set(e) & set(ours)
        assert all(port == e["MAGLEV_PORT"] for _, port in servers)
        assert s["cap_drop"] == ["ALL"] and s["read_only"] is True and s["cpus"] and s["mem_limit"]
        # the replicas trust X-Forwarded-* from nginx's fixed address, and get MAGLEV_SECRET
        allow = re.fullmatch(r"\$\{MAGLEV_FORWARDED_ALLOW_IPS:-([^}]*)\}", e["MAGLEV_FORWARDED_ALLOW_IPS"]).group(1)
        assert allow == ngx["networks"]["maglev"]["ipv4_address"]
        assert e["MAGLEV_SECRET"].startswith("${MAGLEV_SECRET")
    # every setting env.example tells the admin to set reaches the service that reads it
    text = (ROOT / "deploy" / "compose.yaml").read_text()
    for name in re.findall(r"^#?\s*(MAGLEV_[A-Z0-9_]+|POSTGRES_PASSWORD)=", (ROOT / "deploy" / "env.example").read_text(), re.M):
        assert "${" + name in text, f"{name} of env.example is never passed on by compose.yaml"
        assert s["build"] == {"context": "..", "dockerfile": "Dockerfile"} and "command" not in s  # the image's CMD
        assert "app.healthcheck" in " ".join(s["healthcheck"]["test"]) and s["depends_on"]["postgres"]["condition"] == "service_healthy"
    # each replica's answer spool on a volume of its own
    spool_dir = str(Path(next(iter(replicas.values()))["environment"]["MAGLEV_ANSWER_SPOOL"]).parent)
    vols = [next(v.split(":")[0] for v in s["volumes"] if v.endswith(":" + spool_dir)) for s in replicas.values()]
    assert len(set(vols)) == len(replicas) and set(vols) <= set(compose["volumes"])
    assert "pg_isready" in " ".join(services["postgres"]["healthcheck"]["test"])
    assert "pgdata:/var/lib/postgresql/data" in services["postgres"]["volumes"] and "pgdata" in compose["volumes"]
    # the image has the PostgreSQL driver: it installs requirements.lock, made with the postgres extra
    assert "requirements.lock" in (ROOT / "Dockerfile").read_text()
    assert re.search(r"^psycopg-binary==", (ROOT / "requirements.lock").read_text(), re.M)


def test_answers_are_seen_from_either_replica(cluster):
    c = cluster
    student = httpx.Client(base_url=c.base, timeout=30)
    assert student.get(f"/worksheet/{WS}").status_code == 200  # the student id cookie
    assert student.post("/api/student", json={"name": "Ana Replica"}).status_code == 200
    served: set[int] = set()
    n = 0
    # answers (without the name: it is in the database) until both replicas have taken some
    while n < 4 or (len(served) < 2 and n < 60):
        n += 1
        # ?n= only marks the request in nginx's log (the route ignores it)
        r = student.post(f"/api/worksheets/{WS}/answers?n={n}", json={"step": "planta", "question": "gvi",
                                                                       "answer": f"{n},5"})
        assert r.status_code == 200, r.text
        assert r.json()["attempt"] == n  # attempts counted in the shared database, whichever replica checks
        served.add(c.upstream_port(rf'"POST /api/worksheets/{WS}/answers\?n={n} HTTP/1.1" 200 '))
    assert served == set(c.ports)

    def seen_from(base: str) -> bool:
        prog = httpx.get(f"{base}/api/instructor/progress", headers=AUTH, timeout=10)
        assert prog.status_code == 200, prog.text
        csv = httpx.get(f"{base}/api/instructor/grades.csv", headers=AUTH, timeout=10).text
        return "Ana Replica" in prog.text and f",Ana Replica,planta,gvi,{n}," in csv

    for base in [c.replica(p) for p in c.ports] + [c.base]:  # each replica directly, and through nginx
        _wait(lambda: seen_from(base), f"all {n} answers seen by the instructor at {base}", timeout=30)
    for _ in range(6):  # the student's own answers, from whichever replica nginx picks
        mine = student.get(f"/api/worksheets/{WS}/answers").json()
        assert mine["student"]["name"] == "Ana Replica"
        assert [a["attempt"] for a in mine["answers"]] == list(range(1, n + 1))
    assert httpx.get(f"{c.base}/api/instructor/progress", timeout=10).status_code in (401, 403)


def test_live_sessions_stick_to_the_replica_that_holds_them(cluster):
    c = cluster
    client = httpx.Client(base_url=c.base, timeout=30)
    chosen = _new_sessions_per_replica(c, client, 2, "/lab/pabst-pid?lang=pt")
    sids = {sid: port for port, items in chosen.items() for sid, _, _ in items}
    f0 = {sid: 2500.0 + 250.0 * i for i, sid in enumerate(sids)}

    async def session_round(first: bool):
        probes = {sid: Browser(c.ws(f"/lab/pabst-pid/{sid}")) for sid in sids}
        tasks = [asyncio.create_task(p.run(90.0)) for p in probes.values()]
        try:
            for sid, p in probes.items():
                await _until(lambda: "sampling.f0" in p.controls and len(p.sphere_updates) > 3,
                             f"the lab of {sid} through nginx")
            if first:
                for sid, p in probes.items():
                    await p.set_control("sampling.f0", f0[sid])
            for sid in sids:
                await _until(lambda: _state(c, sid)["overrides"].get("sampling.f0") == f0[sid],
                             f"the slider of {sid} reaches its session")
            held = {sid: await asyncio.to_thread(c.holders, sid) for sid in sids}
            states = {sid: await asyncio.to_thread(_state, c, sid) for sid in sids}
        finally:
            for p in probes.values():
                p.stop.set()
            await asyncio.gather(*tasks)
        return probes, held, states

    probes, held, states = asyncio.run(session_round(first=True))
    for sid, port in sids.items():
        assert held[sid] == [port], (sid, held[sid], port)  # exactly one replica holds it: the one it hashes to
        assert states[sid]["viewers"] == 1 and states[sid]["preset"] == "pabst-pid"
        # the websocket (101) went there too (logged when it closed)
        assert c.upstream_port(rf'"GET /lab/pabst-pid/{sid} HTTP/1.1" 101 ') == port
    assert set(sids.values()) == set(c.ports)  # both replicas hold sessions
    for sid in sids:  # the session's state route through nginx: always its replica, never a 404
        for _ in range(4):
            assert _state(c, sid)["session"] == sid
        assert httpx.get(f"{c.base}/api/sessions/{sid}/export", params={"format": "csv", "seconds": 0.2},
                         headers=_cookie_of(sid), timeout=10).text.count("t [s];x [m];x_ref [m]") == 1

    # a reconnect (a reload) of the same address: the same session on the same replica, settings kept
    again, held2, states2 = asyncio.run(session_round(first=False))
    for sid, port in sids.items():
        assert held2[sid] == [port]
        assert again[sid].controls["sampling.f0"]["value"] == f0[sid]
        assert states2[sid]["time"] > states[sid]["time"]  # the same simulation, not a new one
        assert states2[sid]["version"] == states[sid]["version"]


def test_a_worksheet_step_keeps_its_settings_and_locks_on_any_replica(cluster):
    c = cluster
    client = httpx.Client(base_url=c.base, timeout=180)  # the first read of a worksheet waits for its answers (computed at start: 45 s to minutes under load)
    sheet = client.get(f"/api/worksheets/{WS}").json()
    step = next(s for s in sheet["steps"] if s["id"] == STEP)
    expected = {**sheet["set"], **step["set"]}
    assert expected and "limits.v_max" not in step["open"] and "sampling.f0" in step["open"]

    # sessions whose step lab was opened (the redirect) on one replica and whose id hashes to the other
    crossing: dict[int, tuple] = {}
    for _ in range(8):
        chosen = _new_sessions_per_replica(c, client, 3, f"/worksheet/{WS}/lab?step={STEP}&lang=pt")
        for port, items in chosen.items():
            for sid, r, redirected_by in items:
                if redirected_by != port and port not in crossing:
                    crossing[port] = (sid, r, redirected_by)
        if len(crossing) == 2:
            break
    assert set(crossing) == set(c.ports), crossing

    async def open_labs():
        probes = {}
        for port, (sid, r, _) in crossing.items():
            cookie = r.cookies.get("maglev_step")
            assert cookie == f"{WS}.{STEP}"
            probes[sid] = Browser(c.ws(f"/lab/{sheet['preset']}/{sid}"), cookie=f"maglev_step={cookie}; maglev_lang=pt")
        tasks = [asyncio.create_task(p.run(90.0)) for p in probes.values()]
        try:
            for sid, p in probes.items():
                await _until(lambda: "sampling.f0" in p.controls and "limits.v_max" in p.controls,
                             f"the step's lab {sid}")
                first = await asyncio.to_thread(_state, c, sid)
                await p.set_control("limits.v_max", 20.0)  # locked by the step
                await _until(lambda: _state(c, sid)["problems"] == ["Limite de tensão v_max: travado nesta etapa do roteiro"],
                             "the locked control is refused")
                await p.set_control("sampling.f0", 3000.0)  # open in the step
                await _until(lambda: _state(c, sid)["overrides"].get("sampling.f0") == 3000.0, "an open control acts")
                p.first = first
                p.after = await asyncio.to_thread(_state, c, sid)
                p.held = await asyncio.to_thread(c.holders, sid)
        finally:
            for p in probes.values():
                p.stop.set()
            await asyncio.gather(*tasks)
        return probes

    probes = asyncio.run(open_labs())
    for port, (sid, _, redirected_by) in crossing.items():
        p = probes[sid]
        assert p.held == [port] and redirected_by != port  # registered on one replica, made on the other
        assert p.first["preset"] == sheet["preset"] and p.first["overrides"] == expected
        assert p.after["overrides"] == {**expected, "sampling.f0": 3000.0}
        assert "limits.v_max" not in p.after["overrides"]
        assert p.controls["limits.v_max"]["props"].get("disabled") is True  # shown locked, too


def test_the_template_serves_https_with_the_schools_certificate(tmp_path):
    """The replica layout's nginx takes the school's certificate (MAGLEV_NGINX_TLS as
    deploy/env.example writes it) and nginx accepts the configuration; without it the line is a comment."""
    from tests.test_tls import _self_signed

    nginx = nginx_binary()
    if nginx is None:
        pytest.skip("no nginx on this machine")
    import yaml

    env = yaml.safe_load((ROOT / "deploy" / "compose.yaml").read_text())["services"]["nginx"]["environment"]
    example = re.search(r'^# MAGLEV_NGINX_TLS="([^"]+)"', (ROOT / "deploy" / "env.example").read_text(), re.M).group(1)
    cert, key = _self_signed(tmp_path)
    tls = example.replace("/etc/nginx/tls/fullchain.pem", str(cert)).replace("/etc/nginx/tls/privkey.pem", str(key))
    tls = tls.replace("listen 443 ssl", f"listen 127.0.0.1:{free_port()} ssl")
    (tmp_path / "logs").mkdir()
    off = re.fullmatch(r'\$\{MAGLEV_NGINX_TLS:-([^}]*)\}', env["MAGLEV_NGINX_TLS"]).group(1)
    for line in (tls, off):
        conf = render(TEMPLATE.read_text(), {
            "MAGLEV_NGINX_USER": "nobody nogroup", "MAGLEV_NGINX_LISTEN": f"127.0.0.1:{free_port()}",
            "MAGLEV_NGINX_LOGS": str(tmp_path / "logs"), "MAGLEV_NGINX_TLS": line,
            "MAGLEV_UPSTREAM_SERVERS": "server 127.0.0.1:9 max_fails=1 fail_timeout=10s;"})
        (tmp_path / "nginx.conf").write_text(conf)
        out = subprocess.run([nginx, "-t", "-p", str(tmp_path), "-c", str(tmp_path / "nginx.conf"), "-e",
                              str(tmp_path / "logs" / "error.log"), "-g", f"pid {tmp_path / 'nginx.pid'};"],
                             capture_output=True, text=True, timeout=30)
        assert out.returncode == 0, out.stderr
        served = re.search(r"^\s+listen \S+ ssl; ssl_certificate ", conf, re.M) is not None  # not the comments
        assert served == (line is tls)
