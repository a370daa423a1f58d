# Maglev Lab: the live lab service, headless. One port (8000), one volume (/data: answers, spool).
#   docker build -t maglev-lab . && docker run -p 8000:8000 -v maglev-data:/data maglev-lab
# `make image` builds the same with podman where no docker daemon runs (deploy/image.sh, docs/deploy.md).
# Runs as any uid with a read-only root: only /tmp (tmpfs) and /data need to be writable.
FROM python:3.11-slim

# PYTHONDONTWRITEBYTECODE: nothing is written beside the sources at run time (a read-only root); the
# .pyc files the service imports are made at build instead (below).
# HOME=/tmp: an arbitrary uid has no home; whatever a library keeps under ~ goes to the tmpfs (matplotlib,
# imported by python-control, builds its font list there once per container: MPLCONFIGDIR).
# PYTHONSAFEPATH: the working folder (/data, writable) is not put on sys.path.
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONSAFEPATH=1 \
    PYTHONUNBUFFERED=1 \
    PYTHONPATH=/opt/maglev \
    HOME=/tmp \
    MPLCONFIGDIR=/tmp/matplotlib \
    NUMBA_CACHE_DIR=/opt/maglev/numba-cache \
    MAGLEV_PORT=8000 \
    MAGLEV_LABS=/opt/maglev/labs \
    MAGLEV_DATABASE_URL=sqlite:////data/maglev-progress.db \
    MAGLEV_ANSWER_SPOOL=/data/maglev-answer-spool.jsonl

# the default user; any other uid works too (--user 12345:0, OpenShift): /data is group 0 and writable by it
RUN useradd --uid 10001 --gid 0 --no-create-home --home-dir /tmp --shell /usr/sbin/nologin maglev \
 && mkdir -m 2775 /data && chown 10001:0 /data

# 1. dependencies, from the lock (hashes checked): rebuilt only when requirements.lock changes. In the
# same layer, so none of it stays: binutils to strip the libraries' shared objects (-105 MB: llvmlite
# 179 -> 160, uvloop, zstandard, cvxpy's core ~10 each), except those auditwheel patched (an RPATH, or in
# a *.libs folder: numpy's OpenBLAS stripped would not load, "ELF load command address/offset not
# page-aligned"), and what the service never loads: .pyc files (made below, for what it
# imports), test suites, C sources and headers, type stubs, cvxpy's NLP differentiation engine
# sparsediffpy (40 MB with its own OpenBLAS; the designs solve SDPs with clarabel) and zstandard's cffi
# backend (12 MB; the C one is used), viser's TypeScript sources (3 MB; the page is client/build), and,
# to stay under 600 MB: scipy.io (3 MB: file formats; nothing here imports it), numpy.distutils (the old
# build system) and SQLAlchemy's MySQL, Oracle and SQL Server dialects (2 MB; SQLite and PostgreSQL
# are kept), Pillow's AVIF codec (5 MB), matplotlib's fonts but DejaVu Sans, its web backend
# and sample data (6 MB; python-control imports matplotlib, the service draws nothing with it), trimesh
# (viser's mesh loader; the lab builds its meshes from arrays), tzdata (the base has /usr/share/zoneinfo),
# numba's deprecated CUDA target. tests/test_image.py runs the service, its kernels and a design on it.
# Also left out (issue 28: an inventory scanner reports what is there, so only what runs is there): the
# testing packages of numba, matplotlib and SQLAlchemy (imported only by their test runners; numpy's
# stays: scipy's array-API layer runs `from numpy import *`, which imports numpy.testing),
# trimesh's and tzdata's dist-info with their packages, cvxpy's `setup` build helpers (they import
# setuptools), and, last, the installer itself: pip, setuptools, wheel, pkg_resources and the base's
# wheels of them (the service never installs anything; `python -m pip` fails in the image) and the
# stand-in base's /usr/lib/python3.11/test. (The base's copies stay in its layer; gone from the files.)
COPY requirements.lock /opt/maglev/requirements.lock
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends binutils >/dev/null \
 && PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    pip install --no-compile --require-hashes -r /opt/maglev/requirements.lock \
 && cd /usr/local/lib/python3.11/site-packages \
 && find . -type f \( -name '*.so' -o -name '*.so.*' \) -not -path './*.libs/*' | while read -r f; do \
      readelf -d "$f" | grep -q -E 'R(UN)?PATH' || strip --strip-unneeded "$f"; done \
 && find . -depth -type d \( -name tests -o -name __pycache__ \) -prune -exec rm -rf {} + \
 && find . -type f \( -name '*.pyi' -o -name '*.pyx' -o -name '*.pxd' -o -name '*.c' -o -name '*.cpp' \
         -o -name '*.h' -o -name '*.hpp' \) -delete \
 && rm -rf sparsediffpy sparsediffpy.libs sparsediffpy-*.dist-info zstandard/_cffi*.so viser/client/src \
         PIL/_avif.*.so pillow.libs/libavif-* trimesh tzdata numba/cuda scipy/io numpy/distutils \
         sqlalchemy/dialects/mysql sqlalchemy/dialects/oracle sqlalchemy/dialects/mssql \
         matplotlib/backends/web_backend matplotlib/mpl-data/sample_data matplotlib/mpl-data/images \
         matplotlib/mpl-data/fonts/afm matplotlib/mpl-data/fonts/pdfcorefonts \
         numba/testing matplotlib/testing sqlalchemy/testing \
         sqlalchemy/dialects/sqlite/provision.py sqlalchemy/dialects/postgresql/provision.py \
         trimesh-*.dist-info tzdata-*.dist-info /usr/local/bin/trimesh setup \
 && find matplotlib/mpl-data/fonts/ttf -type f ! -name 'DejaVuSans.ttf' ! -name 'DejaVuSans-*.ttf' ! -name 'LICENSE*' -delete \
 && apt-get purge -y -qq --auto-remove binutils >/dev/null && apt-get clean \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin /var/log/apt /var/log/dpkg.log \
 && rm -rf pip pip-*.dist-info setuptools setuptools-*.dist-info wheel wheel-*.dist-info pkg_resources \
         _distutils_hack distutils-precedence.pth /usr/local/bin/pip /usr/local/bin/pip3* /usr/local/bin/wheel \
         /usr/share/python-wheels /usr/lib/python3.11/test /usr/local/lib/python3.11/test

# 2. the simulation core and its compiled kernels: numba compiles them now (NUMBA_CACHE_DIR, readable by
# all; a uid that cannot write it runs from links in /tmp: maglev/_kernel_cache.py). The warm-up and the
# imports of the service's libraries write the .pyc files of what the service imports, and only those
# (PYTHONDONTWRITEBYTECODE off for these two commands): ~50 MB instead of 138 MB for every module, and
# the start twice as fast as without (docs/deploy.md, section 7).
WORKDIR /opt/maglev
COPY maglev ./maglev
COPY app/__init__.py app/warm.py ./app/
# (/tmp emptied: an engine copies the image's /tmp into the tmpfs it mounts there, owned by root.)
# (-X no_debug_ranges: .pyc without the column tables of tracebacks' ^^^ markers, 6 % smaller)
RUN PYTHONDONTWRITEBYTECODE= python -X no_debug_ranges -m app.warm \
 && PYTHONDONTWRITEBYTECODE= python -X no_debug_ranges -c "import fastapi, fastapi_offline, starlette.staticfiles, uvicorn.main, \
    uvicorn.protocols.http.httptools_impl, uvicorn.protocols.websockets.websockets_impl, uvicorn.loops.uvloop, \
    uvicorn.lifespan.on, viser, websockets.asyncio.server, sqlalchemy, psycopg, pydantic_settings, msgspec, \
    zstandard, markdown_it, latex2mathml, multiprocessing.popen_spawn_posix" \
 && chmod -R a+rX,go-w /opt/maglev/numba-cache && rm -rf /tmp/* /tmp/.[!.]*

# 3. the service and the worksheets: an edit here rebuilds only these layers (seconds)
COPY app ./app
RUN python -m compileall -q app \
 && printf '#!/bin/sh\nexec python -m app.cli "$@"\n' > /usr/local/bin/maglev-lab \
 && chmod 755 /usr/local/bin/maglev-lab && rm -rf /tmp/* /tmp/.[!.]*
COPY labs ./labs

USER 10001:0
WORKDIR /data
VOLUME /data
EXPOSE 8000
# /healthz is 503 "starting" until the start is done (14-31 s on a loaded 2-core host; app/startup.py): the
# start period lets it finish before a failure counts
HEALTHCHECK --interval=30s --timeout=5s --start-period=120s --retries=3 \
    CMD ["python", "-m", "app.healthcheck"]

CMD ["maglev-lab", "serve", "--host", "0.0.0.0"]
