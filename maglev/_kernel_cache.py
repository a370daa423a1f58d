"""Where numba keeps the compiled kernels: a folder per version of this package's sources.

numba's on-disk cache checks only the source file of the function it compiled. A kernel inlines
helpers from other modules (the plant's derivatives, the reference, the travel stops), so after an
edit of one of those a kernel loaded from the cache is the old code, silently (seen while this
package was developed: a test passed against a stale kernel). Keying the folder by a hash of every
source file of the package makes an edit compile afresh; an unchanged tree reuses its kernels.

An explicit ``NUMBA_CACHE_DIR`` (the Docker image warms one at build) is left as it is.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path


def sources_digest(package_dir: Path) -> str:
    """Short hash of the package's Python sources (paths and contents)."""
    h = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        h.update(path.relative_to(package_dir).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "maglev-lab"


def use_versioned_cache() -> str | None:
    """Point numba at ``<cache root>/numba-<digest>`` unless ``NUMBA_CACHE_DIR`` is set; returns the folder."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    folder = str(cache_root() / f"numba-{sources_digest(Path(__file__).resolve().parent)}")
    try:  # a home that cannot be written (a locked-down account): numba's own places, as before
        os.makedirs(folder, exist_ok=True)
        if not os.access(folder, os.W_OK):
            return None
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = folder
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba was imported first: it read the environment already
        config.CACHE_DIR = folder
    return folder
