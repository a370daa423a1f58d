# Maglev Lab: the live lab service, headless. One port (8000), one volume (/data: answers, spool).
#   docker build -t maglev-lab . && docker run -p 8000:8000 -v maglev-data:/data maglev-lab
# `make image` builds the same with podman where no docker daemon runs (deploy/image.sh, docs/deploy.md).
# Runs as any uid with a read-only root: only /tmp (tmpfs) and /data need to be writable.
FROM python:3.11-slim

# PYTHONDONTWRITEBYTECODE: nothing is written beside the sources at run time (a read-only root); the
# .pyc files the service imports are made at build instead (below).
# HOME=/tmp: an arbitrary uid has no home; whatever a library keeps under ~ goes to the tmpfs.
# PYTHONSAFEPATH: the working folder (/data, writable) is not put on sys.path.
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONSAFEPATH=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONPATH=/opt/maglev \
    HOME=/tmp \
    NUMBA_CACHE_DIR=/opt/maglev/numba-cache \
    MAGLEV_PORT=8000 \
    MAGLEV_LABS=/opt/maglev/labs \
    MAGLEV_DATABASE_URL=sqlite:////data/maglev-progress.db \
    MAGLEV_ANSWER_SPOOL=/data/maglev-answer-spool.jsonl

# the default user; any other uid works too (--user 12345:0, OpenShift): /data is group 0 and writable by it
RUN useradd --uid 10001 --gid 0 --no-create-home --home-dir /tmp --shell /usr/sbin/nologin maglev \
 && mkdir -m 2775 /data && chown 10001:0 /data

# 1. dependencies, from the lock (hashes checked): rebuilt only when requirements.lock changes.
# No .pyc here (--no-compile) and no test suites of the libraries (numba's, scipy's, ...: never imported).
COPY requirements.lock /opt/maglev/requirements.lock
RUN pip install --no-compile --require-hashes -r /opt/maglev/requirements.lock \
 && find /usr/local/lib/python3.11/site-packages -depth -type d -name tests -prune -exec rm -rf {} + \
 && find /usr/local/lib/python3.11/site-packages -depth -type d -name __pycache__ -exec rm -rf {} +

# 2. the simulation core and its compiled kernels: numba compiles them now (NUMBA_CACHE_DIR, readable by
# all; a uid that cannot write it runs from links in /tmp: maglev/_kernel_cache.py). The run imports what
# the service imports, so that is what gets .pyc files (written now, PYTHONDONTWRITEBYTECODE off).
WORKDIR /opt/maglev
COPY maglev ./maglev
COPY app/__init__.py app/warm.py ./app/
RUN PYTHONDONTWRITEBYTECODE= python -m app.warm \
 && chmod -R a+rX,go-w /opt/maglev/numba-cache

# 3. the service and the worksheets: an edit here rebuilds only these layers (seconds)
COPY app ./app
RUN python -m compileall -q app \
 && PYTHONDONTWRITEBYTECODE= python -c "import app.server, app.main, app.live.workers, app.routes.worksheets" \
 && printf '#!/bin/sh\nexec python -m maglev.cli "$@"\n' > /usr/local/bin/maglev-lab \
 && chmod 755 /usr/local/bin/maglev-lab
COPY labs ./labs

USER 10001:0
WORKDIR /data
VOLUME /data
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD python -c "import os, sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:%s/healthz' % os.environ.get('MAGLEV_PORT', '8000'), timeout=4).status == 200 else 1)"

CMD ["maglev-lab", "serve", "--host", "0.0.0.0"]
