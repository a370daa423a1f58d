# Maglev Lab for a class too big for one machine: nginx in front, two replicas of the image our
# Dockerfile builds, one PostgreSQL for every student's answers (docs/deploy.md).
#
#   cd deploy && cp env.example .env   # then set the two secrets in .env
#   docker compose up -d --build        # http://<this host>:8000/
#
# nginx sends a live lab session (its page, its websocket, /api/sessions/<id>) to the replica its id
# hashes to, and everything else to any replica. tests/test_app_replicas.py runs this same layout on
# loopback (same nginx template, same replica environment) without Docker.
name: maglev-lab

x-replica: &replica
  build:
    context: ..
    dockerfile: Dockerfile
  image: maglev-lab:latest
  restart: unless-stopped
  environment:
    MAGLEV_DATABASE_URL: postgresql://maglev:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in deploy/.env}@postgres:5432/maglev
    MAGLEV_INSTRUCTOR_TOKEN: ${MAGLEV_INSTRUCTOR_TOKEN:?set MAGLEV_INSTRUCTOR_TOKEN in deploy/.env}
    MAGLEV_SECRET: ${MAGLEV_SECRET:-}  # empty: the key kept in PostgreSQL (a new token changes no student)
    # uvicorn trusts X-Forwarded-For/-Proto from nginx only: its fixed address on the network below. Without it
    # every student was nginx (five wrong tokens locked the instructor out) and cookies were never Secure.
    MAGLEV_FORWARDED_ALLOW_IPS: ${MAGLEV_FORWARDED_ALLOW_IPS:-172.30.99.10}
    MAGLEV_LABS: /opt/maglev/labs  # the image's worksheets; every replica must see the same files
    MAGLEV_PORT: "8000"
    MAGLEV_LAB_WORKERS: ${MAGLEV_LAB_WORKERS:--1}  # -1: one per CPU of the replica's cpus limit below
    MAGLEV_MAX_SESSIONS: ${MAGLEV_MAX_SESSIONS:-60}  # per replica
    # answers checked while PostgreSQL is away wait here (fsynced) until it is back: one file per
    # replica, on that replica's own volume (never shared: each replica drains its own)
    MAGLEV_ANSWER_SPOOL: /data/maglev-answer-spool.jsonl
  # a teacher's own worksheets instead of the image's: uncomment `../labs:/opt/maglev/labs:ro` in each
  # replica's volumes below (read-only, the same folder on every replica)
  expose: ["8000"]  # reached by nginx only, never published
  networks: [maglev]
  # each replica's share of the host: two replicas on one host no longer each take every core (-1 workers
  # follow this quota, app/cpus.py); set them in .env to half the host's cores and memory each
  cpus: ${MAGLEV_REPLICA_CPUS:-1}
  mem_limit: ${MAGLEV_REPLICA_MEMORY:-2g}
  # as tests/test_image.py runs the image: nothing writable but /tmp and the replica's volume on /data
  read_only: true
  tmpfs: [/tmp]
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]
  healthcheck:
    test: ["CMD", "python", "-m", "app.healthcheck"]  # the image's own: /healthz over http (or https with MAGLEV_TLS_CERT)
    interval: 15s
    timeout: 5s
    start_period: 60s
    retries: 3

services:
  postgres:
    image: docker.io/library/postgres:16  # full names: podman does not resolve short ones
    networks: [maglev]
    security_opt: ["no-new-privileges:true"]
    restart: unless-stopped
    environment:
      POSTGRES_USER: maglev
      POSTGRES_DB: maglev
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in deploy/.env}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "maglev", "-d", "maglev"]
      interval: 5s
      timeout: 5s
      retries: 10

  maglev-1:
    <<: *replica
    volumes:
      - maglev-1-data:/data
      # - ../labs:/opt/maglev/labs:ro
    depends_on:
      postgres:
        condition: service_healthy

  maglev-2:
    <<: *replica
    volumes:
      - maglev-2-data:/data
      # - ../labs:/opt/maglev/labs:ro
    depends_on:  # both replicas start together: on a first start they make the tables under a lock
      postgres:
        condition: service_healthy

  nginx:
    image: docker.io/library/nginx:1.28-alpine
    restart: unless-stopped
    security_opt: ["no-new-privileges:true"]
    networks:
      maglev:
        ipv4_address: 172.30.99.10  # the one address the replicas trust for X-Forwarded-* (above)
    # started, not healthy: one sick replica must not keep the public port down; nginx skips a replica
    # that fails (max_fails, proxy_next_upstream) and serves from the others
    depends_on:
      maglev-1:
        condition: service_started
      maglev-2:
        condition: service_started
    ports:
      - "${MAGLEV_PUBLIC_PORT:-8000}:80"
      - "${MAGLEV_PUBLIC_TLS_PORT:-8443}:443"  # answered once MAGLEV_NGINX_TLS is set (docs/deploy.md)
    volumes:
      # the image's entrypoint fills in the template (only ${MAGLEV_*}) and writes /etc/nginx/nginx.conf
      - ./nginx.conf:/etc/nginx/templates/nginx.conf.template:ro
      - ./tls:/etc/nginx/tls:ro  # the school's certificate and key (fullchain.pem, privkey.pem), for HTTPS
    environment:
      NGINX_ENVSUBST_OUTPUT_DIR: /etc/nginx
      NGINX_ENVSUBST_FILTER: "^MAGLEV_"
      MAGLEV_NGINX_USER: nginx
      MAGLEV_NGINX_LISTEN: "80"
      MAGLEV_NGINX_LOGS: /var/log/nginx  # the image links these files to docker's log
      MAGLEV_UPSTREAM_SERVERS: "server maglev-1:8000 max_fails=1 fail_timeout=10s; server maglev-2:8000 max_fails=1 fail_timeout=10s;"
      # HTTPS: in .env, MAGLEV_NGINX_TLS="listen 443 ssl; ssl_certificate /etc/nginx/tls/fullchain.pem; ssl_certificate_key /etc/nginx/tls/privkey.pem;"
      MAGLEV_NGINX_TLS: "${MAGLEV_NGINX_TLS:-# no TLS (plain http)}"
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1/healthz"]
      interval: 15s
      timeout: 5s
      retries: 3

networks:
  maglev:
    ipam:
      config:
        - subnet: 172.30.99.0/24

volumes:
  pgdata:
  maglev-1-data:
  maglev-2-data:
