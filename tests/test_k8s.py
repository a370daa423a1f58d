"""deploy/k8s/, checked without a cluster.

Every manifest is validated against the Kubernetes API's own schemas (kubernetes_validate, strict: an unknown
field fails) and checked against what the rest of the project says: the image's hardening (docs/deploy.md),
the sizing rule of app/capacity.py, the replica environment of deploy/compose.yaml, the session id that
deploy/nginx.conf hashes on and that the app's routes really carry.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
K8S = ROOT / "deploy" / "k8s"
COMPOSE = ROOT / "deploy" / "compose.yaml"
NGINX = ROOT / "deploy" / "nginx.conf"
ENV_EXAMPLE = ROOT / "deploy" / "env.example"
DOCS = ROOT / "docs" / "kubernetes.md"
# sample addresses of one live session: its page (and websocket), its state, its data
SID = "AbCdEf123456"
SESSION_PATHS = [f"/lab/pabst-pid/{SID}", f"/api/sessions/{SID}", f"/api/sessions/{SID}/export"]
OTHER_PATHS = ["/", "/lab/pabst-pid", "/labs/pabst-pid", "/api/sessions", f"/lab/pabst-pid/{SID}/x",
               f"/api/sessions/{SID}/other", "/healthz", "/instructor"]


def manifests() -> list[tuple[Path, dict]]:
    out = []
    for f in sorted(K8S.rglob("*.yaml")):
        for doc in yaml.safe_load_all(f.read_text(encoding="utf-8")):
            if doc is not None:
                out.append((f, doc))
    return out


def one(kind: str, name: str | None = None, path: Path | None = None) -> dict:
    found = [d for f, d in manifests() if d.get("kind") == kind and (name is None or d["metadata"]["name"] == name)
             and (path is None or f == path)]
    assert len(found) == 1, f"{len(found)} {kind} {name or ''} in deploy/k8s"
    return found[0]


def deployment() -> dict:
    return one("Deployment", "maglev-lab")


def container() -> dict:
    (c,) = deployment()["spec"]["template"]["spec"]["containers"]
    return c


def config() -> dict[str, str]:
    return one("ConfigMap", "maglev-lab-config")["data"]


def quantity_bytes(q: str) -> int:
    m = re.fullmatch(r"(\d+(?:\.\d+)?)(Ki|Mi|Gi|Ti|k|M|G|T)?", str(q))
    assert m, q
    mult = {None: 1, "Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "Ti": 2**40, "k": 10**3, "M": 10**6, "G": 10**9,
            "T": 10**12}[m.group(2)]
    return int(float(m.group(1)) * mult)


def quantity_cpus(q) -> float:
    q = str(q)
    return int(q[:-1]) / 1000 if q.endswith("m") else float(q)


def nginx_maps(text: str) -> dict[str, list[tuple[str, str]]]:
    """``map $a $b { key value; ... }`` blocks of an nginx configuration -> {"$a $b": [(key, value), ...]}."""
    maps = {}
    for src, dst, body in re.findall(r"^\s*map\s+(\$\w+)\s+(\$\w+)\s*\{(.*?)^\s*\}", text, re.M | re.S):
        entries = []
        for line in body.splitlines():
            line = line.strip()
            if not line.startswith('"'):  # a comment after a bare key (a quoted regex may hold a #)
                line = line.split("#", 1)[0].strip()
            if not line:
                continue
            m = re.fullmatch(r'("(?:[^"\\]|\\.)*"|\S+)\s+("(?:[^"\\]|\\.)*"|\S+);', line)
            assert m, f"unreadable map line: {line!r}"
            entries.append((m.group(1).strip('"'), m.group(2).strip('"')))
        maps[f"{src} {dst}"] = entries
    return maps


def sid_of(entries: list[tuple[str, str]], uri: str) -> str:
    """What nginx's ``map $uri $maglev_sid`` gives for ``uri``: the first regex that matches (``~``, case
    sensitive; these regexes mean the same in PCRE and Python's re), else the default."""
    default = ""
    for key, value in entries:
        if key == "default":
            default = value
        elif key.startswith("~"):
            m = re.search(key[1:], uri)
            if m:
                return re.sub(r"\$(\d)", lambda g: m.group(int(g.group(1))) or "", value)
    return default


def snippet() -> str:
    return one("ConfigMap", "ingress-nginx-controller")["data"]["http-snippet"]


# ---- the schemas ------------------------------------------------------------------------------------
def test_every_manifest_is_valid_for_the_kubernetes_api():
    kv = pytest.importorskip("kubernetes_validate")
    version = kv.latest_version()  # the newest schemas the installed package ships (1.37.0 with 1.37)
    docs = manifests()
    assert len(docs) >= 12
    for f, doc in docs:
        if doc.get("kind") == "Kustomization":
            continue  # kustomize's own file, not an API object: checked below
        try:
            kv.validate(doc, version, strict=True)  # strict: a misspelt or unknown field fails
        except kv.ValidationError as exc:
            pytest.fail(f"{f.relative_to(ROOT)}: {doc.get('kind')} {doc['metadata'].get('name')}: {exc}")
        assert doc["metadata"].get("namespace") in ("maglev-lab", "ingress-nginx") or doc["kind"] == "Namespace"


def test_the_kustomization_lists_the_manifests_but_not_the_templates():
    k = yaml.safe_load((K8S / "kustomization.yaml").read_text(encoding="utf-8"))
    assert k["namespace"] == "maglev-lab"
    own = {f.name for f in K8S.glob("*.yaml")} - {"kustomization.yaml", "secret.yaml"}
    templates = {f for f in own if f.endswith(".template.yaml")}
    assert set(k["resources"]) == own - templates, "a manifest of deploy/k8s/ not applied, or a template applied"
    assert {i["name"] for i in k["images"]} == {container()["image"]}
    pg = yaml.safe_load((K8S / "postgres" / "kustomization.yaml").read_text(encoding="utf-8"))
    assert pg["namespace"] == "maglev-lab" and pg["resources"] == ["statefulset.yaml"]
    ignored = (K8S / ".gitignore").read_text(encoding="utf-8").split()
    assert "secret.yaml" in ignored and "postgres/secret.yaml" in ignored



@pytest.mark.parametrize("folder", ["", "postgres"])
def test_what_kubectl_kustomize_renders_is_valid(folder):
    """What `kubectl apply -k` would send, rendered by kubectl's own kustomize (local: no cluster asked)."""
    import shutil
    import subprocess

    kv = pytest.importorskip("kubernetes_validate")
    tool = shutil.which("kubectl")
    if tool is None:
        pytest.skip("no kubectl here: the manifests are validated one by one above")
    out = subprocess.run([tool, "kustomize", str(K8S / folder)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    docs = [d for d in yaml.safe_load_all(out.stdout) if d]
    kinds = sorted(d["kind"] for d in docs)
    assert kinds == (["ConfigMap", "Deployment", "HorizontalPodAutoscaler", "Ingress", "Ingress", "Namespace",
                      "NetworkPolicy", "PodDisruptionBudget", "Service"] if not folder else ["Service", "StatefulSet"])
    for d in docs:
        kv.validate(d, kv.latest_version(), strict=True)
        assert d["metadata"]["labels"]["app.kubernetes.io/part-of"] == "maglev-lab"
        assert d["kind"] == "Namespace" or d["metadata"]["namespace"] == "maglev-lab"
        if d["kind"] == "Deployment":
            (c,) = d["spec"]["template"]["spec"]["containers"]
            k = yaml.safe_load((K8S / "kustomization.yaml").read_text(encoding="utf-8"))["images"][0]
            assert c["image"] == f"{k['newName']}:{k['newTag']}"


# ---- the Deployment -----------------------------------------------------------------------------------
def test_the_replicas_run_as_the_docs_harden_the_image():
    pod = deployment()["spec"]["template"]["spec"]
    psc, csc = pod["securityContext"], container()["securityContext"]
    assert psc["runAsNonRoot"] is True and psc["runAsUser"] == 10001 and psc["runAsGroup"] == 0
    assert psc["fsGroup"] == 0 and psc["seccompProfile"] == {"type": "RuntimeDefault"}
    assert csc["readOnlyRootFilesystem"] is True and csc["allowPrivilegeEscalation"] is False
    assert csc["capabilities"] == {"drop": ["ALL"]} and csc.get("privileged") is not True
    assert csc.get("runAsUser", 10001) == 10001 and csc.get("runAsNonRoot", True) is True
    assert "USER 10001:0" in (ROOT / "Dockerfile").read_text(encoding="utf-8")  # the image's own user
    assert pod["automountServiceAccountToken"] is False
    assert pod["enableServiceLinks"] is False  # no MAGLEV_*_PORT=tcp://... from a Service's name
    mounts = {m["mountPath"]: m["name"] for m in container()["volumeMounts"]}
    vols = {v["name"]: v for v in pod["volumes"]}
    tmp = vols[mounts["/tmp"]]["emptyDir"]
    assert tmp["medium"] == "Memory" and quantity_bytes(tmp["sizeLimit"]) > 0
    assert "emptyDir" in vols[mounts["/data"]]  # the spool's folder, each replica's own
    assert set(mounts) == {"/tmp", "/data"}  # nothing else is written
    ns = one("Namespace", "maglev-lab")["metadata"]["labels"]
    assert ns["pod-security.kubernetes.io/enforce"] == "restricted"


def test_the_probes_ask_healthz_on_8000_and_the_start_has_time():
    c = container()
    for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
        get = c[probe]["httpGet"]
        assert get["path"] == "/healthz" and get["port"] == 8000 and get.get("scheme", "HTTP") == "HTTP", probe
    assert {"containerPort": 8000, "name": "http", "protocol": "TCP"} in c["ports"]
    start = c["startupProbe"]
    # 14-31 s measured on a loaded 2-core host (app/main.py's start phases), 70-80 s without the .pyc
    assert start["periodSeconds"] * start["failureThreshold"] >= 120
    assert "initialDelaySeconds" not in c["livenessProbe"]  # the startup probe covers the start
    assert "/healthz" in (ROOT / "app" / "routes" / "health.py").read_text(encoding="utf-8")


def test_the_resources_follow_the_capacity_rule_for_the_workers_set():
    from app import capacity
    from app.settings import Settings

    cfg = config()
    workers, sessions = int(cfg["MAGLEV_LAB_WORKERS"]), int(cfg["MAGLEV_MAX_SESSIONS"])
    assert workers >= 1, "MAGLEV_LAB_WORKERS must be explicit (not -1: the node's cores without a cpu limit)"
    assert Settings(lab_workers=workers).worker_count() == workers
    res = container()["resources"]
    assert res["requests"] == res["limits"]  # Guaranteed QoS
    cpus = math.ceil(quantity_cpus(res["limits"]["cpu"]))  # how app/cpus.py counts a cgroup quota
    assert cpus == workers, "one CPU per lab worker"
    assert int(cfg["MAGLEV_COMPUTE_SLOTS"]) == cpus
    limit = quantity_bytes(res["limits"]["memory"])
    need_mb = capacity.BASE_MB + capacity.WORKER_MB * workers + capacity.SESSION_MB * sessions
    cap = capacity.plan(cpus, workers, sessions, limit)
    assert not cap.lowered and (cap.lab_workers, cap.max_sessions) == (workers, sessions), cap.line()
    assert limit / 2**20 >= need_mb / capacity.HEADROOM
    assert limit / 2**20 <= 1.15 * need_mb / capacity.HEADROOM, "far more memory than the rule asks for"
    # the memory-backed /tmp counts against the same limit
    tmp = next(v for v in deployment()["spec"]["template"]["spec"]["volumes"] if v["name"] == "tmp")
    assert need_mb + quantity_bytes(tmp["emptyDir"]["sizeLimit"]) / 2**20 <= limit / 2**20


def deployment_env() -> dict[str, str]:
    """Every variable a replica gets -> where from (``configmap``, ``secret:KEY``, ``value``)."""
    c = container()
    env = {}
    for src in c.get("envFrom", []):
        ref = src["configMapRef"]["name"]
        assert ref == "maglev-lab-config"
        env.update({k: "configmap" for k in config()})
    for e in c.get("env", []):
        if "valueFrom" in e:
            ref = e["valueFrom"]["secretKeyRef"]
            assert ref["name"] == "maglev-lab-secrets"
            env[e["name"]] = "secret:" + ref["key"]
        else:
            env[e["name"]] = "value"
    return env


def test_every_setting_compose_hands_a_replica_is_set():
    from app.settings import Settings

    compose = yaml.safe_load(COMPOSE.read_text(encoding="utf-8"))
    replica = compose["services"]["maglev-1"]
    env = deployment_env()
    fields = {f"MAGLEV_{k.upper()}" for k in Settings.model_fields}
    assert set(env) <= fields, set(env) - fields  # only settings the service knows
    assert set(replica["environment"]) <= set(env), set(replica["environment"]) - set(env)
    secret = one("Secret", "maglev-lab-secrets")["stringData"]
    for name in ("MAGLEV_INSTRUCTOR_TOKEN", "MAGLEV_SECRET", "MAGLEV_DATABASE_URL"):
        assert env[name] == "secret:" + name and name in secret, f"{name} belongs in the Secret"
    # every setting of env.example that compose passes on to a replica: the variable itself, the variable
    # it goes into (POSTGRES_PASSWORD -> MAGLEV_DATABASE_URL), or the replica's cpus / memory (resources)
    checked = set()
    for name in re.findall(r"^#?\s*([A-Z][A-Z0-9_]+)=", ENV_EXAMPLE.read_text(encoding="utf-8"), re.M):
        used_in = [k for k, v in replica["environment"].items() if "${" + name in str(v)]
        for k in used_in:
            assert k in env, f"{name} (env.example) reaches compose's replicas as {k}, not the Deployment's"
            checked.add(name)
        if "${" + name in str(replica.get("cpus")) + str(replica.get("mem_limit")):
            assert container()["resources"]["limits"].keys() >= {"cpu", "memory"}
            checked.add(name)
    assert checked >= {"POSTGRES_PASSWORD", "MAGLEV_INSTRUCTOR_TOKEN", "MAGLEV_SECRET", "MAGLEV_FORWARDED_ALLOW_IPS",
                       "MAGLEV_LAB_WORKERS", "MAGLEV_MAX_SESSIONS", "MAGLEV_REPLICA_CPUS", "MAGLEV_REPLICA_MEMORY"}
    cfg = config()
    assert cfg["MAGLEV_PORT"] == "8000" and cfg["MAGLEV_LAB_WORKERS"] != "-1"
    assert cfg["MAGLEV_ANSWER_SPOOL"].startswith("/data/")
    assert cfg["MAGLEV_FORWARDED_ALLOW_IPS"] not in ("*", "", "127.0.0.1")  # the ingress controller's pods
    assert "/" in cfg["MAGLEV_FORWARDED_ALLOW_IPS"]  # a network (the pod CIDR), which uvicorn accepts


def test_the_secret_templates_cannot_run_as_they_are():
    from app.server import MIN_TOKEN

    s = one("Secret", "maglev-lab-secrets")["stringData"]
    assert len(s["MAGLEV_INSTRUCTOR_TOKEN"]) < MIN_TOKEN  # the service refuses to start with it
    assert s["MAGLEV_SECRET"] == ""  # the key kept in PostgreSQL until one is chosen, never a guessable word
    assert re.match(r"postgresql://[^@]+@[^/:]+\.invalid[:/]", s["MAGLEV_DATABASE_URL"])  # never resolves
    assert one("Secret", "maglev-postgres")["stringData"]["POSTGRES_PASSWORD"].startswith("CHANGE-ME")
    text = (K8S / "secret.template.yaml").read_text(encoding="utf-8")
    assert 'python -c "import secrets; print(secrets.token_urlsafe(32))"' in text


# ---- stickiness -------------------------------------------------------------------------------------
def test_the_ingress_hashes_on_the_session_id_as_nginx_conf_does():
    ours, theirs = nginx_maps(NGINX.read_text(encoding="utf-8")), nginx_maps(snippet())
    assert ours["$uri $maglev_sid"], "deploy/nginx.conf has no map $uri $maglev_sid"
    assert theirs["$uri $maglev_sid"] == ours["$uri $maglev_sid"], "the ingress's regexes are not nginx.conf's"
    assert theirs["$maglev_sid $maglev_route"] == ours["$maglev_sid $maglev_route"]
    assert dict(ours["$maglev_sid $maglev_route"]) == {"": "$request_id", "default": "$maglev_sid"}
    assert "hash $maglev_route consistent;" in NGINX.read_text(encoding="utf-8")
    ingresses = [d for _, d in manifests() if d["kind"] == "Ingress"]
    assert len(ingresses) == 2
    for ing in ingresses:
        assert ing["metadata"]["annotations"]["nginx.ingress.kubernetes.io/upstream-hash-by"] == "$maglev_route"
        assert ing["spec"]["ingressClassName"] == "nginx"
        for rule in ing["spec"]["rules"]:
            for p in rule["http"]["paths"]:
                assert p["backend"]["service"]["name"] == one("Service", "maglev-lab")["metadata"]["name"]
    entries = theirs["$uri $maglev_sid"]
    for path in SESSION_PATHS:
        assert sid_of(entries, path) == SID, path
    for path in OTHER_PATHS:
        assert sid_of(entries, path) == "", path  # random spread: $request_id


def test_the_app_serves_a_session_where_the_hash_looks_for_its_id():
    """If the app moves a session's address or changes its ids, the hash must follow: this fails first."""
    from app.live.manager import SID_RE
    from app.routes import api, live, pages
    from app.security import new_session_id

    paths = {(type(r).__name__, r.path) for router in (pages.router, live.router, api.router) for r in router.routes}
    assert ("APIRoute", "/lab/{preset}/{sid}") in paths  # the page
    assert ("APIWebSocketRoute", "/lab/{preset}/{sid}") in paths  # its websocket, on the same path
    assert ("APIRoute", "/api/sessions/{sid}") in paths and ("APIRoute", "/api/sessions/{sid}/export") in paths
    entries = nginx_maps(snippet())["$uri $maglev_sid"]
    sid = new_session_id("a-browser")
    assert SID_RE.match(sid)
    for template in ("/lab/{preset}/{sid}", "/api/sessions/{sid}", "/api/sessions/{sid}/export"):
        assert sid_of(entries, template.format(preset="pabst-pid", sid=sid)) == sid, template
    # the ids the service accepts are exactly the ones the maps take out of a path
    cls = SID_RE.pattern.strip("^$")
    assert all(cls in key for key, _ in entries if key.startswith("~")), (cls, entries)


def test_the_websocket_keeps_nginx_confs_timeouts():
    text = NGINX.read_text(encoding="utf-8")
    lab = re.search(r"location /lab/ \{(.*?)\}", text, re.S).group(1)
    read = re.search(r"proxy_read_timeout (\d+)s;", lab).group(1)
    send = re.search(r"proxy_send_timeout (\d+)s;", lab).group(1)
    (live,) = [d for _, d in manifests() if d["kind"] == "Ingress"
               and any(p["path"].startswith("/lab") for r in d["spec"]["rules"] for p in r["http"]["paths"])]
    a = live["metadata"]["annotations"]
    assert a["nginx.ingress.kubernetes.io/proxy-read-timeout"] == read
    assert a["nginx.ingress.kubernetes.io/proxy-send-timeout"] == send
    assert a["nginx.ingress.kubernetes.io/proxy-buffering"] == "off" and "proxy_buffering off;" in lab
    assert [p["path"] for r in live["spec"]["rules"] for p in r["http"]["paths"]] == ["/lab"]
    for _, d in manifests():
        if d["kind"] == "Ingress":
            assert "http_502" in d["metadata"]["annotations"]["nginx.ingress.kubernetes.io/proxy-next-upstream"]


# ---- scaling ----------------------------------------------------------------------------------------
def test_the_autoscaler_counts_live_sessions():
    hpa = one("HorizontalPodAutoscaler", "maglev-lab")
    spec = hpa["spec"]
    assert spec["scaleTargetRef"] == {"apiVersion": "apps/v1", "kind": "Deployment", "name": "maglev-lab"}
    assert spec["minReplicas"] == 2 and spec["maxReplicas"] >= spec["minReplicas"]
    assert "replicas" not in deployment()["spec"]  # the HPA's to set
    (metric,) = spec["metrics"]
    assert metric["type"] == "Pods"
    name = metric["pods"]["metric"]["name"]
    # the gauge /metrics exports (tests/test_metrics.py scrapes it from a live service)
    from app.metrics import LIVE_SESSIONS

    assert name == LIVE_SESSIONS
    target = float(metric["pods"]["target"]["averageValue"])
    assert 0 < target < int(config()["MAGLEV_MAX_SESSIONS"])  # scale up before a replica is full
    # Prometheus finds it on the port and path the pods announce, and the adapter rule of the docs serves it
    ann = deployment()["spec"]["template"]["metadata"]["annotations"]
    assert ann["prometheus.io/port"] == "8000" and ann["prometheus.io/path"] == "/metrics"
    rule = re.search(r"seriesQuery: '(\w+)\{", DOCS.read_text(encoding="utf-8"))
    assert rule and rule.group(1) == name
    pdb = one("PodDisruptionBudget", "maglev-lab")["spec"]
    assert pdb["maxUnavailable"] == 1 and pdb["selector"] == deployment()["spec"]["selector"]


def test_the_optional_postgres_is_compose_s():
    sts = one("StatefulSet", "postgres")
    (c,) = sts["spec"]["template"]["spec"]["containers"]
    assert c["image"] == yaml.safe_load(COMPOSE.read_text(encoding="utf-8"))["services"]["postgres"]["image"]
    env = {e["name"]: e for e in c["env"]}
    assert env["POSTGRES_USER"]["value"] == "maglev" and env["POSTGRES_DB"]["value"] == "maglev"
    assert env["POSTGRES_PASSWORD"]["valueFrom"]["secretKeyRef"]["name"] == "maglev-postgres"
    assert sts["spec"]["volumeClaimTemplates"][0]["metadata"]["name"] == "pgdata"
    assert "pg_isready" in c["readinessProbe"]["exec"]["command"]
    svc = one("Service", "postgres")
    assert svc["spec"]["ports"][0]["port"] == 5432 and sts["spec"]["serviceName"] == "postgres"


# ---- the docs ---------------------------------------------------------------------------------------
def test_the_docs_say_how_in_both_languages():
    text = DOCS.read_text(encoding="utf-8")
    # docs/deploy.md's convention: one file, Portuguese first, English below
    assert text.count("\n## Português\n") == 1 and text.count("\n## English\n") == 1
    pt, en = text.split("\n## English\n")
    for needle in ("kubectl apply -k deploy/k8s/\n", "prometheus-adapter", "pg_dump", "tests/test_k8s.py",
                   "http-snippet", "MAGLEV_FORWARDED_ALLOW_IPS", "seriesQuery: 'maglev_live_sessions{",
                   "--dry-run=server", "token_urlsafe(32)", "/healthz"):
        needle = needle.replace("\n", "`")
        assert needle in pt and needle in en, f"{needle!r} not in both languages"
