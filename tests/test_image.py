"""The container image, built and run the way operators run containers.

``make image`` (deploy/image.sh: docker if a daemon answers, else podman; the stand-in base made once
where no registry is reachable), then the image run ``--read-only --user 12345:0 --tmpfs /tmp`` with a
named volume on /data: /healthz, a live websocket frame, a simulation, an answer that outlives the
container, the HEALTHCHECK command, and a clean stop within 5 s. ``pytest -m image`` runs it alone.
With the image: nothing in it that does not run (no pip, no build mount targets, no unused
test code, no dist-info without its package); a /data it cannot write refuses the start in one line whose
fix works; two uids and a new instructor token on one volume keep storing and keep the student;
``--memory=1g --cpus=1`` refuses a session past its capacity instead of being killed.

The build is cached between runs (the engine's layer cache, the stand-in base): with the lock and
maglev/ unchanged it takes seconds. Where the machine cannot run containers at all (no engine, or the
engine cannot start) it skips with a one-line reason.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import subprocess
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import free_port, issued_lab

pytestmark = pytest.mark.image

ROOT = Path(__file__).resolve().parent.parent
IMAGE = "maglev-lab:latest"
MAX_BYTES = 620e6  # 596 MB before LTI 1.3 (cryptography, requests, PyJWT, jwcrypto, pylti1p3next: +15 MB)


def _engine() -> tuple[str, dict]:
    r = subprocess.run([str(ROOT / "deploy" / "image.sh"), "env"], capture_output=True, text=True, timeout=60)
    vals = dict(line.split("=", 1) for line in r.stdout.splitlines() if "=" in line)
    env = dict(os.environ)
    if "CONTAINERS_CONF" in vals:
        env["CONTAINERS_CONF"] = vals["CONTAINERS_CONF"]
    return vals.get("ENGINE", "none"), env


@pytest.fixture(scope="module")
def engine():
    name, env = _engine()
    if name == "none":
        pytest.skip("no container engine (docker daemon or podman) on this machine")
    info = subprocess.run([name, "info"], capture_output=True, text=True, env=env, timeout=120)
    if info.returncode != 0:
        pytest.skip(f"{name} cannot run containers here: {(info.stderr.strip().splitlines() or ['?'])[-1]}")

    def run(*args, check=True, timeout=120):
        r = subprocess.run([name, *args], capture_output=True, text=True, env=env, timeout=timeout)
        if check and r.returncode != 0:
            raise AssertionError(f"{name} {' '.join(args)}: {r.returncode}\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}")
        return r

    run.name = name
    run.env = env
    return run


@pytest.fixture(scope="module")
def image(engine):
    t0 = time.monotonic()
    r = subprocess.run(["make", "-s", "image"], cwd=ROOT, capture_output=True, text=True, env=engine.env,
                       timeout=3600)
    assert r.returncode == 0, f"make image\n{r.stdout[-4000:]}\n{r.stderr[-4000:]}"
    print(f"make image: {time.monotonic() - t0:.0f} s; {r.stderr.strip().splitlines()[-1]}")
    return IMAGE


def _inspect(engine, what: str, fmt: str):
    return json.loads(engine("inspect", "--format", "{{json " + fmt + "}}", what).stdout)


def test_image_size_and_shape(engine, image):
    size = int(engine("image", "inspect", "--format", "{{.Size}}", image).stdout)
    assert size <= MAX_BYTES, f"{size / 1e6:.0f} MB"
    cfg = _inspect(engine, image, ".Config")
    # kept by --format docker (podman's OCI default drops it); podman shows it beside Config, docker in it
    health = cfg.get("Healthcheck") or json.loads(engine("image", "inspect", image).stdout)[0].get("Healthcheck")
    assert health and "app.healthcheck" in " ".join(health["Test"])  # asks /healthz (app/healthcheck.py)
    assert "/data" in (cfg.get("Volumes") or {})
    assert cfg["User"] not in ("", "0", "root", "0:0")
    env = dict(e.split("=", 1) for e in cfg["Env"])
    assert env["MAGLEV_DATABASE_URL"].startswith("sqlite:////data/") and env["MAGLEV_ANSWER_SPOOL"].startswith("/data/")
    assert env["NUMBA_CACHE_DIR"]
    # no build leftovers: sources once, no egg-info or build folder, no pip cache
    r = engine("run", "--rm", "--network", "none", image, "sh", "-c",
               "ls /opt/maglev; find / -xdev \\( -name '*.egg-info' -o -path '*/maglev/build' -o -path /root/.cache \\)"
               " 2>/dev/null; ls /opt/maglev/numba-cache | wc -l")
    lines = r.stdout.split()
    assert set(lines[: lines.index("requirements.lock") + 1]) >= {"app", "labs", "maglev", "numba-cache"}
    assert not any("egg-info" in x or x.endswith("/build") for x in lines), r.stdout
    assert int(lines[-1]) >= 1  # kernels baked in


# what the image must not hold: the installer and the base's wheels of it, the build's mount
# targets (they tell the build host's mirror layout), Python's own test suite and the libraries' test helpers
# the service never imports (numpy.testing stays: scipy's array-API layer imports it with `from numpy import *`)
SITE = "/usr/local/lib/python3.11/site-packages"
UNWANTED = [
    f"{SITE}/pip", f"{SITE}/pip-*.dist-info", f"{SITE}/setuptools", f"{SITE}/setuptools-*.dist-info",
    f"{SITE}/pkg_resources", f"{SITE}/_distutils_hack", f"{SITE}/distutils-precedence.pth", f"{SITE}/wheel",
    f"{SITE}/wheel-*.dist-info", f"{SITE}/setup", "/usr/local/bin/pip*", "/usr/local/bin/wheel",
    "/usr/lib/python3/dist-packages/pip", "/usr/lib/python3/dist-packages/setuptools",
    "/usr/lib/python3/dist-packages/pkg_resources", "/usr/share/python-wheels",
    "/etc/pip.conf", "/etc/xdg/pip", "/opt/pypi", "/opt/pypi-more", "/opt/wheels", "/mnt/*",
    "/usr/lib/python3.11/test", "/usr/local/lib/python3.11/test",
    f"{SITE}/numba/testing", f"{SITE}/matplotlib/testing", f"{SITE}/sqlalchemy/testing",
    f"{SITE}/trimesh*", f"{SITE}/tzdata*", "/usr/local/bin/trimesh",
]

_LEFTOVERS = r"""
import glob, importlib.metadata as md, json, os, sys
site, unwanted = sys.argv[1], json.loads(sys.argv[2])
found = sorted({p for g in unwanted for p in glob.glob(g)})
# a dist-info whose files are not there (inventory scanners report the package anyway)
orphans = []
for d in md.distributions(path=[site]):
    files = [f for f in (d.files or []) if not str(f).startswith(("..", "/")) and ".dist-info" not in str(f)
             and "__pycache__" not in str(f)]
    if files and not any(os.path.exists(os.path.join(site, str(f))) for f in files):
        orphans.append(f"{d.metadata['Name']} {d.version}")
# the top level of the folders a build's mounts would leave something in
listing = {d: sorted(os.listdir(d)) for d in ("/", "/opt", "/mnt", "/etc") if os.path.isdir(d)}
print(json.dumps({"found": found, "orphans": sorted(orphans), "listing": listing}))
"""


def test_no_installer_build_leftovers_or_unused_test_code(engine, image):
    """The image's top-level contents hold none of the unwanted paths, every dist-info's
    package is there, pip is gone and the HEALTHCHECK's command (python -m app.healthcheck) still imports."""
    r = engine("run", "--rm", "--network", "none", "--entrypoint", "python", image, "-c", _LEFTOVERS, SITE,
               json.dumps(UNWANTED))
    got = json.loads(r.stdout.strip().splitlines()[-1])
    print("top level:", {d: " ".join(v) for d, v in got["listing"].items() if d != "/etc"})
    assert not got["found"], "in the image and not needed:\n  " + "\n  ".join(got["found"])
    assert not got["orphans"], f"dist-info without its package: {got['orphans']}"
    assert got["listing"]["/opt"] == ["maglev"], got["listing"]["/opt"]
    assert got["listing"]["/mnt"] == [], got["listing"]["/mnt"]
    pip = engine("run", "--rm", "--network", "none", "--entrypoint", "python", image, "-m", "pip", "--version",
                 check=False)
    assert pip.returncode != 0 and "No module named pip" in pip.stderr, (pip.returncode, pip.stdout, pip.stderr)
    # the HEALTHCHECK's module and what the service's start imports (without setuptools, pip, their .pth hook)
    r = engine("run", "--rm", "--network", "none", "--entrypoint", "python", image, "-c",
               "import app.healthcheck, app.main, numpy.testing, scipy.signal, control, cvxpy; print('ok')")
    assert r.stdout.strip().endswith("ok"), r.stderr[-2000:]


def _run(engine, name, volume, port, user: str | None = "12345:0", env: dict | None = None, more=()):
    """The service in a container (``user`` None: the image's own, 10001:0), until its /healthz answers."""
    engine("rm", "-f", name, check=False)
    env = {"MAGLEV_LAB_WORKERS": "2", **(env or {})}  # two worker processes: each loads the baked kernels
    engine("run", "-d", "--name", name, "--read-only", *(["--user", user] if user else []), "--tmpfs", "/tmp",
           "-v", f"{volume}:/data", "-p", f"127.0.0.1:{port}:8000",
           *[a for k, v in env.items() if v is not None for a in ("-e", f"{k}={v}")], *more, IMAGE)
    t0 = time.monotonic()
    deadline = t0 + 180
    while time.monotonic() < deadline:
        try:
            r = httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=3)
            if r.status_code == 200:
                return r.json(), time.monotonic() - t0
        except httpx.HTTPError:
            pass
        state = _inspect(engine, name, ".State")
        assert state["Status"] in ("running", "created", "configured", "initialized"), engine("logs", name).stderr[-3000:]
        time.sleep(0.3)
    raise AssertionError("no /healthz in 180 s\n" + engine("logs", name, check=False).stderr[-3000:])


async def _one_frame(url: str, headers: dict) -> int:
    from tests.live_probe import ProbeClient

    probe = ProbeClient(url, headers=headers)
    task = asyncio.ensure_future(probe.run(30))
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not probe.sphere_updates and not task.done():
        await asyncio.sleep(0.05)
    probe.stop()
    await task
    return len(probe.sphere_updates)


def test_runs_read_only_as_any_uid_and_keeps_answers(engine, image):

    suffix = f"{os.getpid()}"
    name, volume, port = f"maglev-test-{suffix}", f"maglev-test-data-{suffix}", free_port()
    engine("volume", "create", volume)
    try:
        health, started = _run(engine, name, volume, port)
        print(f"/healthz after {started:.1f} s")
        assert health["status"] == "ok"
        base = f"http://127.0.0.1:{port}"
        # a live websocket frame that moves the sphere: the worker processes run the baked kernels
        sid, cookie = issued_lab(base)  # the id a browser is given (the service signs its ids)
        assert asyncio.run(_one_frame(f"ws://127.0.0.1:{port}/lab/pabst-pid/{sid}", cookie)) >= 1
        t0 = time.monotonic()
        r = httpx.post(f"{base}/api/simulate", json={"preset": "pabst-pid", "duration": 0.05}, timeout=120)
        first_simulate = time.monotonic() - t0
        assert r.status_code == 200 and r.json()["status"] == "tracking", r.text[:500]
        print(f"first /api/simulate {first_simulate * 1000:.0f} ms")
        # baked kernels, not a cold compile (~20-60 s here). Not a time limit (the first run also starts a
        # niced compute process while the service computes the worksheets' values: 8.7 s here, 12 s in a CI
        # run): numba writes a kernel it compiled as a file in the /tmp mirror of the read-only cache
        # (maglev/_kernel_cache.py), where the baked ones are only links.
        # (the students' control laws are compiled at run time by design, into their own folder of the
        # mirror, maglev/lawbuild.py: a worksheet's solution law at start is one; not kernels)
        find = "find /tmp -path '*maglev-lab-numba*' ! -path '*/laws/*' ! -path '*/laws_*' -type"
        linked = engine("exec", name, "sh", "-c", f"{find} l").stdout.split()
        compiled = engine("exec", name, "sh", "-c", f"{find} f").stdout.split()
        assert linked and not compiled, f"compiled in the container, not baked: {compiled}"
        # an answer, stored on the volume. The first one waits for the worksheets' expected values, which
        # the service computes at start (seconds; 80 s on the shared 2-core machine under load 15)
        c = httpx.Client(base_url=base, timeout=600)
        assert c.post("/api/student", json={"name": "Ana Souza"}).status_code == 200
        r = c.post("/api/worksheets/pabst-5-malha-interna/answers",
                   json={"step": "planta", "question": "gvi", "answer": "1"})
        assert r.status_code == 200 and r.json()["stored"] == "saved", r.text[:500]
        # the HEALTHCHECK command, as the engine runs it
        if engine.name == "podman":
            engine("healthcheck", "run", name)
        else:
            assert _inspect(engine, name, ".State.Health.Status") in ("healthy", "starting")
        # a clean stop within 5 s: SIGTERM, and the engine kills it if it is still running 5 s later
        # (exit code 137). The wall time adds the engine's own work (signal, runc delete, unmount): 1 s
        # before and 1.3 s after the service's 1.7 s on the shared machine under load 10-16.
        t0 = time.monotonic()
        engine("stop", "-t", "5", name)
        stopped = time.monotonic() - t0
        assert _inspect(engine, name, ".State.ExitCode") == 0, "not stopped by SIGTERM within 5 s"
        assert stopped < 15, f"stop took {stopped:.1f} s"
        logs = engine("logs", name).stdout + engine("logs", name).stderr
        assert "Traceback" not in logs, logs[-3000:]
        print(f"stop in {stopped:.1f} s")
        # a new container on the same volume: the answer is there
        engine("rm", name)
        _run(engine, name, volume, port)
        mine = c.get("/api/worksheets/pabst-5-malha-interna/answers").json()
        assert [(a["step"], a["question"], a["answer"]) for a in mine["answers"]] == [("planta", "gvi", "1")]
        assert mine["student"]["name"] == "Ana Souza"
        files = engine("run", "--rm", "--network", "none", "-v", f"{volume}:/data", image, "ls", "/data").stdout.split()
        assert "maglev-progress.db" in files
    finally:
        engine("rm", "-f", "-t", "0", name, check=False)
        engine("volume", "rm", "-f", volume, check=False)


def _health(port: int) -> dict:
    return httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=10).json()


def _host_folder(mode: int, gid: int = 0) -> Path:
    """A bind-mount folder of the host, root's (as an admin's ``mkdir`` makes it)."""
    import tempfile

    d = Path(tempfile.mkdtemp(prefix="maglev-image-data-"))
    os.chown(d, 0, gid)
    d.chmod(mode)
    return d


@pytest.mark.skipif(os.geteuid() != 0, reason="the folder is made root's, 0755, by the test: needs root")
def test_a_data_folder_it_cannot_write_refuses_the_start_in_one_line_and_its_fix_works(engine, image):
    """With the image: a bind-mounted /data that is root's, 0755, and the hardened run
    (``--user 12345:0``). The service does not start half-working: it exits 1 with one line naming the
    folder, the uid/gid and the fix (app/progress.py: path_problem; docs/deploy.md). The fix it names, run on
    the host folder, lets the same container command start (/healthz ok) and make group-writable files."""
    import shutil

    d = _host_folder(0o755)
    name, port = f"maglev-test-ro-{os.getpid()}", free_port()
    try:
        r = engine("run", "--rm", "--network", "none", "--read-only", "--user", "12345:0", "--tmpfs", "/tmp",
                   "-v", f"{d}:/data", image, check=False, timeout=180)
        out = (r.stdout + r.stderr).strip().splitlines()
        print("refused:", out[-1] if out else "")
        assert r.returncode == 1, (r.returncode, out[-10:])
        assert not any("Traceback" in x for x in out), "\n".join(out[-30:])
        named = [x for x in out if "/data" in x and "chgrp" in x]
        assert len(named) == 1, out[-10:]  # one line
        line = named[0]
        assert "uid 12345, gid 0" in line and "MAGLEV_DATABASE_URL" in line, line
        fix = re.search(r"on the host: (chgrp .*?)(;|$)", line)
        assert fix, line
        # the fix as the line gives it, on the host's folder
        subprocess.run(["sh", "-c", fix.group(1).replace("/data", str(d))], check=True)
        health, started = _run(engine, name, str(d), port, env={"MAGLEV_LAB_WORKERS": "1"})
        print(f"after the fix: /healthz {health['status']} in {started:.1f} s")
        assert health["status"] == "ok", health
        files = {f.name: f.stat() for f in d.iterdir()}
        assert "maglev-progress.db" in files, sorted(files)
        for f, st in files.items():
            if f.endswith(".key"):  # the signing key: read by the group, written by nobody after
                assert st.st_mode & 0o040, (f, oct(st.st_mode))
            else:
                assert st.st_mode & 0o060 == 0o060, (f, oct(st.st_mode))
    finally:
        engine("rm", "-f", "-t", "0", name, check=False)
        shutil.rmtree(d, ignore_errors=True)


def test_two_uids_and_a_new_instructor_token_on_one_volume(engine, image):
    """With the image: the hardened run (``--user 12345:0``, instructor token A)
    stores a student's answer; then the plain run (the image's uid 10001, group 0) with token B on the same
    named volume: the student's own answers view still shows it (the same cookie, the same student: the
    signing key is the one kept beside the database, not the token), and the student's next answer is stored,
    not queued; /healthz ok in both. The service's files on the volume are group-writable (the key
    group-readable)."""
    token_a, token_b = "token-A-" + "a" * 24, "token-B-" + "b" * 24
    suffix = f"{os.getpid()}-uids"
    name, volume, port = f"maglev-test-{suffix}", f"maglev-test-data-{suffix}", free_port()
    base = f"http://127.0.0.1:{port}"
    engine("volume", "create", volume)
    try:
        health, _ = _run(engine, name, volume, port, user="12345:0", env={"MAGLEV_INSTRUCTOR_TOKEN": token_a})
        assert health["status"] == "ok", health
        c = httpx.Client(base_url=base, timeout=600)
        assert c.post("/api/student", json={"name": "Bia Lima"}).status_code == 200
        r = c.post("/api/worksheets/pabst-5-malha-interna/answers",
                   json={"step": "planta", "question": "gvi", "answer": "1"})
        assert r.status_code == 200 and r.json()["stored"] == "saved", r.text[:500]
        assert _health(port)["status"] == "ok"
        engine("stop", "-t", "5", name)
        engine("rm", name)

        health, _ = _run(engine, name, volume, port, user=None, env={"MAGLEV_INSTRUCTOR_TOKEN": token_b})
        assert health["status"] == "ok", health
        assert engine("exec", name, "id", "-u").stdout.strip() == "10001"
        r = c.get("/api/worksheets/pabst-5-malha-interna/answers")
        mine = r.json()
        assert mine["student"] == {"name": "Bia Lima"}, mine  # None: the new token made the student new
        assert [(a["step"], a["question"], a["answer"]) for a in mine["answers"]] == [("planta", "gvi", "1")]
        assert "maglev_student" not in r.cookies, r.headers  # no new student id given
        r = c.post("/api/worksheets/pabst-5-malha-interna/answers",
                   json={"step": "planta", "question": "polo", "answer": "-1"})
        assert r.status_code == 200 and r.json()["stored"] == "saved", r.text[:500]  # not "queued"
        assert _health(port)["status"] == "ok", _health(port)
        ls = engine("exec", name, "sh", "-c", "stat -c '%a %u %g %n' /data /data/*").stdout.split("\n")
        print("\n".join(ls))
        for row in filter(None, ls):
            mode, uid, gid, path = row.split(" ", 3)
            assert gid == "0", row
            if path.endswith(".key"):
                assert int(mode, 8) & 0o040, row
            else:
                assert int(mode, 8) & 0o060 == 0o060, row
        assert any(x.endswith("maglev-progress.key") for x in ls), ls
    finally:
        engine("rm", "-f", "-t", "0", name, check=False)
        engine("volume", "rm", "-f", volume, check=False)


def _cgroup_memory_limit(engine, name) -> str:
    """What the container's own cgroup says its memory limit is (v2 memory.max, v1 memory.limit_in_bytes)."""
    r = engine("exec", name, "sh", "-c", "cat /sys/fs/cgroup/memory.max 2>/dev/null"
               " || cat /sys/fs/cgroup/memory/memory.limit_in_bytes 2>/dev/null", check=False)
    return r.stdout.strip()


@pytest.mark.parametrize("workers", [None, "2"], ids=["default", "2-workers-asked"])
def test_a_1g_container_refuses_a_session_past_its_capacity_instead_of_being_killed(engine, image, workers):
    """With the image: ``--memory=1g --cpus=1``, as it comes (one CPU: the sessions run in the
    service's process) and with the 2 lab workers the admin had asked for (MAGLEV_LAB_WORKERS=2: lowered to
    what 1 GB holds). The service reads the limit, plans its workers and sessions (app/capacity.py) and
    /healthz says them; students who draw open sessions one after another up to that capacity, and the next
    one reads the capacity message ("O laboratório está cheio (N sessões)"). The container still runs, was not
    killed for memory, and /healthz answers. Where the engine cannot apply a memory limit here it skips with
    the engine's own reason."""
    from tests.live_probe import ProbeClient

    name, volume, port = f"maglev-test-mem-{os.getpid()}", f"maglev-test-data-mem-{os.getpid()}", free_port()
    engine("volume", "create", volume)
    try:
        engine("rm", "-f", name, check=False)
        r = engine("run", "-d", "--name", name, "--read-only", "--user", "12345:0", "--tmpfs", "/tmp",
                   "--memory=1g", "--cpus=1", "-v", f"{volume}:/data", "-p", f"127.0.0.1:{port}:8000",
                   *(["-e", f"MAGLEV_LAB_WORKERS={workers}"] if workers else []), image, check=False)
        if r.returncode != 0:
            why = (r.stderr.strip().splitlines() or ["?"])[-1]
            if re.search(r"memory|cgroup|cpu", why, re.I):
                pytest.skip(f"{engine.name} cannot limit memory or CPUs here: {why}")
            raise AssertionError(f"{engine.name} run: {r.returncode}: {r.stderr[-2000:]}")
        warn = [x for x in r.stderr.splitlines() if re.search(r"memory", x, re.I)]
        limit = _cgroup_memory_limit(engine, name)
        if not limit.isdigit() or int(limit) > 2**31:
            pytest.skip(f"{engine.name} took --memory=1g but the container's cgroup has no limit ({limit or '?'})"
                        + (f": {warn[-1]}" if warn else ""))
        deadline = time.monotonic() + 180
        while True:
            try:
                health = _health(port)
                if health["status"] != "starting":  # 503 "starting" with its phase until the start is done
                    break
                assert time.monotonic() < deadline, health
                time.sleep(0.5)
            except httpx.HTTPError:
                assert time.monotonic() < deadline, engine("logs", name, check=False).stderr[-3000:]
                assert _inspect(engine, name, ".State.Running"), engine("logs", name, check=False).stderr[-3000:]
                time.sleep(0.5)
        cap = health["max_sessions"]
        print(f"capacity: {health['cpus']} CPU, {health['memory_limit_mb']} MB -> {health['lab_workers']} worker(s),"
              f" {cap} sessions")
        assert health["memory_limit_mb"] == 1024 and health["cpus"] == 1 and health["lab_workers"] <= 1, health
        assert 1 <= cap <= 40, health  # bounded: a 1 GB container holds ~22 (app/capacity.py)
        base = f"http://127.0.0.1:{port}"

        async def main():
            probes = []
            try:
                for k in range(cap):  # one after another, each drawing (it acknowledges its frames)
                    sid, h = issued_lab(base)
                    p = ProbeClient(f"ws://127.0.0.1:{port}/lab/pabst-pid/{sid}", headers=h, ack=True)
                    probes.append((p, asyncio.create_task(p.run(600))))
                    end = time.monotonic() + 60
                    while "sampling.f0" not in p.controls and time.monotonic() < end and not probes[-1][1].done():
                        await asyncio.sleep(0.1)
                    assert "sampling.f0" in p.controls, (f"session {k + 1} of {cap} got no lab:"
                                                         f" {' '.join(p.markdown.values())[:300]}")
                await asyncio.sleep(1.0)
                sid, h = issued_lab(base)
                late = ProbeClient(f"ws://127.0.0.1:{port}/lab/pabst-pid/{sid}", headers=h, ack=True)
                probes.append((late, asyncio.create_task(late.run(60))))
                end = time.monotonic() + 60
                while not late.markdown and "sampling.f0" not in late.controls and time.monotonic() < end:
                    await asyncio.sleep(0.1)
                await asyncio.sleep(0.5)
                return " ".join(late.markdown.values()), "sampling.f0" in late.controls
            finally:
                for p, _t in probes:
                    p.stop()
                await asyncio.gather(*[t for _p, t in probes], return_exceptions=True)

        t0 = time.monotonic()
        text, seated = asyncio.run(main())
        print(f"{cap} sessions, then the refusal, in {time.monotonic() - t0:.0f} s: {text[:80]!r}")
        peak = engine("exec", name, "sh", "-c", "cat /sys/fs/cgroup/memory.peak 2>/dev/null"
                      " || cat /sys/fs/cgroup/memory/memory.max_usage_in_bytes", check=False).stdout.strip()
        if peak.isdigit():
            print(f"peak memory of the container: {int(peak) / 2**20:.0f} MB of 1024")
        assert not seated, f"a session past the capacity of {cap}"
        assert f"O laboratório está cheio ({cap} sessões)" in text, text
        state = _inspect(engine, name, ".State")
        assert state["Running"] and not state.get("OOMKilled"), state
        assert _health(port)["status"] in ("ok", "degraded")  # it answers
        logs = engine("logs", name).stdout + engine("logs", name).stderr
        assert "Traceback" not in logs and "MemoryError" not in logs, logs[-3000:]
    finally:
        engine("rm", "-f", "-t", "0", name, check=False)
        engine("volume", "rm", "-f", volume, check=False)


def test_compose_file_names_what_exists():
    """deploy/compose.yaml cannot be run here (no compose tool): it parses, names the image `make image`
    builds, mounts declared volumes on the image's data folder and keeps the spool there."""
    import yaml

    compose = yaml.safe_load((ROOT / "deploy" / "compose.yaml").read_text())
    dockerfile = (ROOT / "Dockerfile").read_text()
    volume_dir = re.search(r"^VOLUME (\S+)", dockerfile, re.M).group(1)
    replicas = {n: s for n, s in compose["services"].items() if n.startswith("maglev-")}
    assert replicas
    for s in replicas.values():
        assert s["image"] == IMAGE
        mounts = [v for v in s["volumes"] if not v.startswith(("./", "../"))]
        assert any(v.split(":")[1] == volume_dir for v in mounts)
        assert all(v.split(":")[0] in compose["volumes"] for v in mounts)
        assert s["environment"]["MAGLEV_ANSWER_SPOOL"].startswith(volume_dir + "/")
    for s in compose["services"].values():
        for v in s.get("volumes", []):
            src = v.split(":")[0]
            assert src.startswith(("./", "../")) or src in compose["volumes"], v
            if src.startswith(("./", "../")):
                assert (ROOT / "deploy" / src).exists() or v.lstrip().startswith("#"), v
