"""The tool's own RSA keys: made at the first start, kept in the database, published on ``/lti/jwks``.

The active key signs what the lab sends a platform (the client assertion of a grade's access token,
a deep-linking answer). :meth:`ToolKeys.rotate` makes a new active key; the old one stays published
:data:`app.lti.store.RETIRED_KEPT` seconds, so a platform that cached it (Moodle caches a tool's JWKS)
still verifies (``maglev-lab lti rotate-key``, then a restart: each process keeps the keys it loaded).
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass

from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import rsa
from jwcrypto.jwk import JWK

from app.lti.store import RETIRED_KEPT, LtiStore


@dataclass(frozen=True)
class Key:
    kid: str
    private_pem: str
    public_pem: str
    retired_at: float | None


def _public_pem(private_pem: str) -> str:
    key = serialization.load_pem_private_key(private_pem.encode(), password=None)
    return key.public_key().public_bytes(serialization.Encoding.PEM,
                                         serialization.PublicFormat.SubjectPublicKeyInfo).decode()


def new_private_pem() -> str:
    key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption()).decode()


class ToolKeys:
    def __init__(self, store: LtiStore):
        self.store = store
        self._lock = threading.Lock()
        self._keys: list[Key] | None = None

    def _load(self) -> list[Key]:
        with self._lock:
            if self._keys is None:
                rows = self.store.keys()
                if not any(r["retired_at"] is None for r in rows):
                    self._add(retire_others=False)
                    rows = self.store.keys()
                self._keys = [Key(r["kid"], r["private_pem"], _public_pem(r["private_pem"]), r["retired_at"])
                              for r in rows]
            return self._keys

    def _add(self, retire_others: bool) -> None:
        pem = new_private_pem()
        kid = JWK.from_pem(_public_pem(pem).encode()).thumbprint()  # RFC 7638: what pylti1p3's get_kid() gives
        self.store.add_key(kid, pem, retire_others=retire_others)

    def active(self) -> Key:
        return next(k for k in reversed(self._load()) if k.retired_at is None)

    def rotate(self) -> Key:
        """A new active key; the previous one is retired (still published for a while)."""
        with self._lock:
            self._add(retire_others=True)
            self._keys = None
        return self.active()

    def jwks(self) -> dict:
        """The public keys a platform may verify: the active one and those retired recently."""
        now = time.time()
        out = []
        for k in self._load():
            if k.retired_at is not None and now - k.retired_at > RETIRED_KEPT:
                continue
            jwk = json.loads(JWK.from_pem(k.public_pem.encode()).export_public())
            out.append(jwk | {"kid": k.kid, "alg": "RS256", "use": "sig"})
        return {"keys": out}
