"""The LMS platforms the lab trusts: ``MAGLEV_LTI_PLATFORMS``, a TOML file an admin writes once per LMS.

::

    # /data/lti-platforms.toml: one [[platform]] per registration of the lab in an LMS
    [[platform]]
    name = "Moodle da UFSC"
    issuer = "https://moodle.ufsc.br"                              # Moodle: its wwwroot
    client_id = "Xa9sd8f7..."                                      # Moodle shows it after the registration
    auth_login_url = "https://moodle.ufsc.br/mod/lti/auth.php"
    auth_token_url = "https://moodle.ufsc.br/mod/lti/token.php"
    key_set_url = "https://moodle.ufsc.br/mod/lti/certs.php"
    deployment_ids = ["1"]                                         # Moodle: the tool's id in "Tool configuration details"

The values Moodle asks of the lab (its URLs) are on ``/lti/config``. A file with a mistake is refused
at start with one line naming it and the field (:class:`PlatformsError`).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit


class PlatformsError(ValueError):
    """The platforms file cannot be used: one line naming the file and what is wrong (pt / en)."""


@dataclass(frozen=True)
class Platform:
    issuer: str
    client_id: str
    auth_login_url: str
    auth_token_url: str
    key_set_url: str
    deployment_ids: tuple[str, ...]
    name: str = ""
    auth_audience: str = ""
    extra: dict = field(default_factory=dict, compare=False)


_URLS = ("auth_login_url", "auth_token_url", "key_set_url")


def load_platforms(path: Path | None) -> list[Platform]:
    """The platforms of the file at ``path`` (none without one)."""
    if path is None:
        return []
    try:
        doc = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise PlatformsError(f"MAGLEV_LTI_PLATFORMS={path}: não pôde ser lido / cannot be read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise PlatformsError(f"MAGLEV_LTI_PLATFORMS={path}: TOML inválido / invalid TOML ({exc})") from None
    out = []
    for n, entry in enumerate(doc.get("platform", []), 1):
        where = f"MAGLEV_LTI_PLATFORMS={path}: [[platform]] {n}"
        if not isinstance(entry, dict):
            raise PlatformsError(f"{where}: não é uma tabela / not a table")
        missing = [k for k in ("issuer", "client_id", *_URLS, "deployment_ids") if not entry.get(k)]
        if missing:
            raise PlatformsError(f"{where}: falta / missing {', '.join(missing)}")
        for k in _URLS + ("issuer",):
            u = urlsplit(str(entry[k]))
            if u.scheme not in ("https", "http") or not u.netloc:
                raise PlatformsError(f"{where}: {k} = {entry[k]!r} não é um endereço http(s) / not an http(s) URL")
        deps = entry["deployment_ids"]
        if not isinstance(deps, list) or not all(isinstance(d, (str, int)) for d in deps):
            raise PlatformsError(f"{where}: deployment_ids deve ser uma lista / must be a list, e.g. [\"1\"]")
        out.append(Platform(issuer=str(entry["issuer"]),
                            client_id=str(entry["client_id"]), auth_login_url=str(entry["auth_login_url"]),
                            auth_token_url=str(entry["auth_token_url"]), key_set_url=str(entry["key_set_url"]),
                            deployment_ids=tuple(str(d) for d in deps), name=str(entry.get("name", "")),
                            auth_audience=str(entry.get("auth_audience", ""))))
    seen = set()
    for p in out:
        if (p.issuer, p.client_id) in seen:
            raise PlatformsError(f"MAGLEV_LTI_PLATFORMS={path}: {p.issuer} / {p.client_id} aparece duas vezes / twice")
        seen.add((p.issuer, p.client_id))
    return out
