# Maglev Lab: the live lab service, headless. One port (8000); `docker run -p 8000:8000 maglev-lab`.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/home/maglev/.numba_cache \
    MAGLEV_PORT=8000 \
    MAGLEV_LABS=/opt/maglev/labs

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin maglev

WORKDIR /opt/maglev
COPY pyproject.toml README.md ./
COPY maglev ./maglev
COPY app ./app
COPY labs ./labs
# the postgres extra (psycopg): the same image runs on SQLite alone or as a replica on PostgreSQL (deploy/)
RUN pip install .[postgres]

# the service runs as a non-root user; its compiled-kernel cache is warmed now, as that user
USER maglev
WORKDIR /home/maglev
RUN python -m app.warm
# a folder for a volume (owned by maglev): the SQLite database, or a replica's answer spool (deploy/)
RUN mkdir -p data

EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD python -c "import os, sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:%s/healthz' % os.environ.get('MAGLEV_PORT', '8000'), timeout=4).status == 200 else 1)"

CMD ["maglev-lab", "serve", "--host", "0.0.0.0"]
