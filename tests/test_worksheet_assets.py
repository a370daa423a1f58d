"""Files beside a worksheet: the instructor puts ``cascata.png`` beside the worksheet and writes
``![Cascata](cascata.png)``; the student's page loads it; worksheet sources and files outside the labs
folder are never served; the landing page lists worksheets only; ``labs check`` refuses a missing image."""

from __future__ import annotations

import io
import os
import re

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from maglev.labs import labs_check, labs_new

PNG = (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00\x00\x01\x00\x00\x00\x01\x08\x06\x00\x00\x00\x1f\x15\xc4\x89"
       b"\x00\x00\x00\rIDATx\x9cc\xf8\xff\xff?\x00\x05\xfe\x02\xfe\xa7\x35\x81\x84\x00\x00\x00\x00IEND\xaeB`\x82")
SVG = b'<svg xmlns="http://www.w3.org/2000/svg" width="2" height="2"><script>alert(1)</script></svg>'


def _with_image(path, ref="cascata.png"):
    text = path.read_text(encoding="utf-8")
    path.write_text(text.replace("Texto do passo: o que observar e por quê.",
                                 f"Texto do passo.\n\n![Cascata]({ref})", 1), encoding="utf-8")


@pytest.fixture(scope="module")
def labs(tmp_path_factory):
    root = tmp_path_factory.mktemp("site")
    d = root / "labs"
    assert labs_new("roteiro", d, out=io.StringIO()) == 0
    _with_image(d / "roteiro.md")
    (d / "cascata.png").write_bytes(PNG)
    (d / "figura.svg").write_bytes(SVG)
    (d / "notas.toml").write_text("x = 1\n", encoding="utf-8")
    (d / ".oculto.png").write_bytes(PNG)
    (root / "segredo.png").write_bytes(PNG)  # beside the labs folder, not in it
    (root / "segredo.md").write_text("secret", encoding="utf-8")
    os.symlink(root / "segredo.png", d / "fora.png")  # a link out of the folder
    os.symlink(d / "roteiro.md", d / "fonte.png")  # a link named like an image to a worksheet's source
    return d


@pytest.fixture(scope="module")
def client(labs, tmp_path_factory):
    app = create_app(Settings(database_url=f"sqlite:///{tmp_path_factory.mktemp('db') / 'p.db'}",
                              instructor_token="t0ken-of-the-instructor", labs=labs), live_lab=False)
    yield TestClient(app)
    app.state.progress.close()


def test_the_image_of_the_worksheet_loads_where_the_page_points(client):
    page = client.get("/worksheet/roteiro")
    assert page.status_code == 200
    m = re.search(r'<img src="([^"]+)" alt="Cascata"', page.text)
    assert m and m.group(1) == "cascata.png"
    url = "/worksheet/" + m.group(1)  # how the browser resolves it from /worksheet/roteiro
    r = client.get(url)
    assert r.status_code == 200 and r.headers["content-type"] == "image/png" and r.content == PNG
    assert r.headers["x-content-type-options"] == "nosniff" and "content-security-policy" in r.headers


def test_svg_is_an_image_with_a_policy_that_runs_no_script(client):
    r = client.get("/worksheet/figura.svg")
    assert r.status_code == 200 and r.headers["content-type"].startswith("image/svg+xml")
    csp = r.headers["content-security-policy"]
    assert "default-src 'none'" in csp and "sandbox" in csp and "script-src" not in csp


@pytest.mark.parametrize("url", ["/worksheet/roteiro.md", "/worksheet/notas.toml", "/labs/notas.toml",
                                 "/worksheet/.oculto.png", "/worksheet/fora.png", "/worksheet/fonte.png",
                                 "/worksheet/nada.png", "/labs/fonte.png", "/labs/fora.png"])
def test_sources_hidden_files_and_links_out_are_not_assets(client, url):
    r = client.get(url)
    assert r.status_code in (403, 404), url
    assert b"secret" not in r.content and b"+++" not in r.content


@pytest.mark.parametrize("url", ["/worksheet/../segredo.png", "/worksheet/%2e%2e/segredo.png",
                                 "/worksheet/..%2fsegredo.png", "/worksheet/%2e%2e%2fsegredo.md",
                                 "/worksheet/x/%2e%2e/%2e%2e/segredo.png", "/labs/..%2fsegredo.png"])
def test_path_traversal_refused(client, url):
    r = client.get(url)
    assert r.status_code in (400, 403, 404), url
    assert r.content != PNG and b"secret" not in r.content


def test_asset_file_refuses_traversal_directly(labs):
    from maglev.labs.assets import asset_file

    assert asset_file(labs, "cascata.png") is not None
    for rel in ("../segredo.png", "/etc/passwd", "x/../../segredo.png", "roteiro.md", "fora.png", "fonte.png",
                ".oculto.png", "cascata.png\0.md", "..\\segredo.png"):
        assert asset_file(labs, rel) is None, rel


def test_landing_page_and_api_list_only_worksheets(client):
    page = client.get("/").text
    assert "/worksheet/roteiro" in page
    for name in ("cascata.png", "figura.svg", "notas.toml"):
        assert name not in page
    api = client.get("/api/worksheets").json()
    assert [w["id"] for w in api["worksheets"]] == ["roteiro"] and not api["errors"]


def test_labs_check_refuses_a_missing_image(tmp_path):
    assert labs_new("roteiro", tmp_path, out=io.StringIO()) == 0
    _with_image(tmp_path / "roteiro.md", "cascada.png")
    out = io.StringIO()
    assert labs_check(tmp_path, out=out) == 1
    lines = [ln for ln in out.getvalue().splitlines() if ln.startswith(str(tmp_path))]
    assert len(lines) == 1 and "cascada.png" in lines[0] and "não está na pasta" in lines[0], lines
    (tmp_path / "cascada.png").write_bytes(PNG)
    out = io.StringIO()
    assert labs_check(tmp_path, out=out) == 0, out.getvalue()


def test_labs_check_refuses_an_image_type_never_served(tmp_path):
    assert labs_new("roteiro", tmp_path, out=io.StringIO()) == 0
    _with_image(tmp_path / "roteiro.md", "figura.bmp")
    (tmp_path / "figura.bmp").write_bytes(b"BM")
    out = io.StringIO()
    assert labs_check(tmp_path, out=out) == 1 and "figura.bmp" in out.getvalue()
