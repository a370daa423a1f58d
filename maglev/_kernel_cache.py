"""Where numba keeps the compiled kernels: a folder per version of this package's sources.

numba's on-disk cache checks only the source file of the function it compiled. A kernel inlines
helpers from other modules (the plant's derivatives, the reference, the travel stops), so after an
edit of one of those a kernel loaded from the cache is the old code, silently (seen while this
package was developed: a test passed against a stale kernel). Keying the folder by a hash of every
source file of the package makes an edit compile afresh; an unchanged tree reuses its kernels.

An explicit ``NUMBA_CACHE_DIR`` (the Docker image warms one at build) is kept when it can be written.
When it cannot (the image run as another uid, or with ``--read-only``), numba would refuse it: its
locator checks a folder by writing a temporary file into it, finds no other writable place (the
package's ``__pycache__`` and the home are read-only too) and every ``@njit(cache=True)`` fails at
import with ``RuntimeError: cannot cache function ...: no locator available`` (numba 0.68; seen in the
image with ``--user 12345:0``). So the package points numba at a writable mirror of that folder in the
temporary directory (``/tmp``, a tmpfs in the container): one symbolic link per cached file, made in
~10 ms for the image's ~60 files, so the baked kernels load as they are (first simulate in
milliseconds, not the ~20 s of a cold compile) and a kernel that must be compiled again is written
beside them in ``/tmp`` (numba replaces an index file by a rename, which swaps the link, never the
baked file).
"""

from __future__ import annotations

import hashlib
import os
import stat
import sys
import tempfile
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


def _writable(folder: str) -> bool:
    """numba's own test: a temporary file can be made in the folder (``os.access`` misses a read-only mount)."""
    try:
        os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def writable_mirror(baked: str, tmp: str | None = None) -> str | None:
    """A writable folder under ``tmp`` whose files are links to those of the read-only ``baked`` cache."""
    key = hashlib.sha256(f"{os.path.abspath(baked)}:{sources_digest(Path(__file__).resolve().parent)}".encode())
    mirror = os.path.join(tmp or tempfile.gettempdir(), f"maglev-lab-numba-{os.getuid()}-{key.hexdigest()[:12]}")
    try:  # ours alone: numba unpickles what it finds there, so a folder another user made is never used
        os.makedirs(mirror, mode=0o700, exist_ok=True)
        st = os.lstat(mirror)
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o022:
            return None
    except OSError:
        return None
    if not _writable(mirror):
        return None
    for dirpath, _dirs, files in os.walk(baked):
        rel = os.path.relpath(dirpath, baked)
        target_dir = os.path.normpath(os.path.join(mirror, rel))
        try:
            os.makedirs(target_dir, exist_ok=True)
            for name in files:
                link = os.path.join(target_dir, name)
                if not os.path.lexists(link):  # another process made it, or numba rewrote it: keep that
                    os.symlink(os.path.join(dirpath, name), link)
        except OSError:
            continue  # a race with another worker process making the same links: theirs serve as well
    return mirror


def _point_numba_at(folder: str) -> None:
    os.environ["NUMBA_CACHE_DIR"] = folder
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba was imported first: it read the environment already
        config.CACHE_DIR = folder


def use_versioned_cache() -> str | None:
    """Point numba at ``<cache root>/numba-<digest>`` unless ``NUMBA_CACHE_DIR`` is set; returns the folder.

    A ``NUMBA_CACHE_DIR`` that cannot be written is replaced by a writable mirror of it in the temporary
    directory or /dev/shm (module docstring); with neither writable it is left as it is (and numba fails).
    """
    explicit = os.environ.get("NUMBA_CACHE_DIR")
    if explicit:
        if _writable(explicit):
            return None
        # the temporary directory (Python's choice: TMPDIR, /tmp, /var/tmp, then the working folder,
        # which is the image's /data volume), else /dev/shm (a tmpfs docker and podman give even a
        # --read-only container)
        mirror = writable_mirror(explicit) or (writable_mirror(explicit, "/dev/shm") if os.path.isdir("/dev/shm") else None)
        if mirror is None:
            return None
        _point_numba_at(mirror)
        return mirror
    folder = str(cache_root() / f"numba-{sources_digest(Path(__file__).resolve().parent)}")
    try:  # a home that cannot be written (a locked-down account): numba's own places, as before
        os.makedirs(folder, exist_ok=True)
        if not os.access(folder, os.W_OK):
            return None
    except OSError:
        return None
    _point_numba_at(folder)
    return folder
