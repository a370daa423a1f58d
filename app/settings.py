"""Service settings: environment variables ``MAGLEV_*`` first, command-line options over them."""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

MIN_TOKEN = 16  # characters of the instructor token, at least (1000 guesses took 5.2 s before the back-off)


class Settings(BaseSettings):
    """Everything the service can be told; each field is also ``MAGLEV_<NAME>`` in the environment."""

    model_config = SettingsConfigDict(env_prefix="MAGLEV_", extra="ignore")

    host: str = Field("127.0.0.1", description="interface to listen on (the Docker image uses 0.0.0.0)")
    port: int = Field(8000, ge=0, le=65535, description="the one public port (0: any free port)")
    labs: Path | None = Field(None, description="folder of lab worksheets listed on the landing page")
    max_sessions: int = Field(60, ge=1, le=1000, description="most live lab sessions at once")
    frame_rate: float = Field(36.0, ge=1, le=120, description="frames per second pushed to each browser")
    plot_rate: float = Field(15.0, ge=1, le=120, description="updates per second of the live plots (<= frame_rate)")
    readout_rate: float = Field(5.0, ge=0.5, le=60, description="updates per second of the status readout")
    plot_points: int = Field(250, ge=20, le=5000, description="points per live plot")
    spectrum_seconds: float = Field(2.0, gt=0, le=120, description="simulated seconds in the live spectrum")
    spectrum_period: float = Field(2.0, gt=0, le=60, description="seconds between updates of the live spectrum")
    history_seconds: float = Field(10.0, gt=0, le=120, description="simulated seconds kept for export and spectra")
    measure_head_seconds: float = Field(5.0, ge=0, le=60, description="simulated seconds after a reset kept for the"
                                        " measurements (a worksheet's window near the start) [s]")
    record_rate: float = Field(5000.0, gt=0, le=100000, description="sample rate of a live session's record [Hz]")
    session_ttl: float = Field(3600.0, gt=0, description="seconds a session without browser is kept for a reload")
    idle_pause: float = Field(1800.0, ge=0, description="seconds a session with its tab open runs without any "
                              "input from its student before it is paused (any input or Run resumes; 0: never)")
    gil_switch_interval: float = Field(0.0005, ge=0, le=0.1,
                                       description="sys.setswitchinterval for the service (0: leave Python's 5 ms)")
    design_process: bool = Field(True, description="compute design reports in a separate process")
    design_niceness: int = Field(10, ge=0, le=19, description="nice value added to the design process: designs"
                                 " take the CPU the live frames leave over")
    lab_workers: int = Field(-1, ge=-1, le=64, description="worker processes holding the live sessions: "
                             "0 = in the public process; -1 = one per CPU this process may use (affinity mask, cgroup "
                             "CPU quota) when there are 2 or more")
    session_cpu_budget: float = Field(0.1, gt=0, le=8, description="CPU one live session may use (cores): a"
                                      " setting that needs more runs slower than real time, never the others")
    measure_cpu_budget: float = Field(0.15, gt=0, le=8, description="CPU the Medições panels of one process may"
                                      " use together (cores): with many sessions each refreshes less often")
    step_workers: int = Field(1, ge=1, le=32, description="threads that step the simulations of one process (more"
                              " than one measured slower: the GIL hand-offs cost more than the kernel overlap gains)")
    api_max_duration: float = Field(60.0, gt=0, le=3600, description="longest POST /api/simulate run [s]")
    api_max_steps: float = Field(2e8, gt=0, le=5e9, description="most integration steps of one POST /api/simulate"
                                 " (its CPU budget: ~7 s at 35 ns a step)")
    api_max_rows: int = Field(200_000, gt=0, le=10_000_000, description="most recorded rows one POST /api/simulate"
                              " returns (duration x output.sample_rate)")
    ws_max_messages: float = Field(200.0, gt=0, le=1e5, description="messages per second a browser may send on its"
                                   " websocket; beyond it the relay slows the sender down (nothing is dropped)")
    default_preset: str = Field("pabst-pid", description="preset of the lab that '/' opens first")
    viser_port: int = Field(0, ge=0, le=65535, description="internal loopback port of viser (0: any free port)")
    log_level: str = Field("info", description="uvicorn log level")
    database_url: str = Field("sqlite:///./maglev-progress.db",
                              description="where students' answers are stored: sqlite:///FILE or postgresql://...")
    answer_spool: Path | None = Field(None, description="file (JSON lines, fsynced) keeping checked answers while "
                                      "the database is unavailable, moved into it when it is back and at start "
                                      "(unset: beside the SQLite file, x.db -> x.spool.jsonl; for PostgreSQL "
                                      "./maglev-answer-spool.jsonl)")
    instructor_token: SecretStr | None = Field(None, description="token of the instructor page and "
                                               "/api/instructor/ (unset: those routes are disabled; "
                                               "one shorter than 16 characters is refused)")
    secret: SecretStr | None = Field(None, description="master key of the signed ids and logins (app/security.py);"
                                     " every replica must have the same (unset or empty: a random key kept with the"
                                     " answers, beside the SQLite file or in PostgreSQL; never the instructor token)")
    sessions_per_browser: int = Field(6, ge=1, le=1000, description="most live sessions of one browser (its"
                                      " cookie) at once; its own sessions without a tab go first")
    sessions_per_address: int = Field(0, ge=0, le=1000, description="most live sessions of one client address"
                                      " at once (0: no cap; a class behind one NAT address shares it)")
    unused_session_ttl: float = Field(20.0, gt=0, le=3600, description="seconds a session that never had any"
                                      " input is kept without a browser [s] (a reload comes back sooner)")
    start_hold: float = Field(60.0, ge=0, le=600, description="seconds a request made while the service starts"
                              " waits for it before a 503 'starting' [s] (/healthz answers at once)")
    max_body: int = Field(64 * 1024, ge=1024, le=64 * 1024 * 1024, description="largest HTTP request body"
                          " [bytes]; larger: 413")
    ws_max_message: int = Field(1024 * 1024, ge=4096, le=64 * 1024 * 1024, description="largest websocket"
                                " message a browser may send [bytes]; larger: the connection is closed (1009)")
    compute_slots: int = Field(0, ge=0, le=64, description="REST simulations and designs computed at once"
                               " (0: one per CPU core), in processes at lower priority")
    compute_queue: int = Field(4, ge=0, le=1000, description="REST computations waiting for a slot; beyond"
                               " it: 429 with Retry-After")
    compute_niceness: int = Field(10, ge=0, le=19, description="nice value added to the REST compute processes")
    compute_timeout: float = Field(60.0, gt=0, le=3600, description="longest one REST computation or controller"
                                   " answer may run [s]; past it its process is killed and the request answered 503")
    compute_memory_mb: int = Field(2048, ge=0, le=1_000_000, description="address space one compute process may"
                                   " use [MB] (0: no limit); a job past it fails with 503 and the process is replaced")
    compute_per_owner: int = Field(2, ge=1, le=1000, description="most computation places (running or waiting) one"
                                   " browser, else one address, holds at once; beyond it: 429")
    design_max_wait: float = Field(1.0, gt=0, le=60, description="longest a live design waits for its"
                                   " student's changes to settle [s] (the debounce's cap)")
    forwarded_allow_ips: str = Field("127.0.0.1", description="proxies whose X-Forwarded-For/-Proto are"
                                     " believed (comma-separated addresses, or *): https through them gives"
                                     " Secure cookies")
    login_free_failures: int = Field(5, ge=1, le=1000, description="wrong instructor logins per address"
                                     " before the back-off (1 s, doubling up to 300 s; 429)")
    header_timeout: float = Field(5.0, ge=0.5, le=300, description="seconds a client has to send a request's"
                                  " line and headers, from its connection (or its first byte on a kept-alive"
                                  " one); past it the connection is closed (app/http_deadlines.py)")
    read_timeout: float = Field(10.0, ge=0.5, le=600, description="longest pause in a request body being"
                                " read [s]; past it the connection is closed")
    tls_cert: Path | None = Field(None, description="certificate file (PEM, the chain after it) to serve https"
                                  " on the port itself, with tls_key: HTTPS on one machine with no proxy in front"
                                  " (docs/deploy.md); none: plain http")
    tls_key: Path | None = Field(None, description="the certificate's private key file (PEM), with tls_cert")
    # -- LTI 1.3 (app/lti/, docs/lms.md) -----------------------------------------------------------------
    lti_platforms: Path | None = Field(None, description="TOML file of the LMS platforms (Moodle) that may"
                                       " launch the lab: issuer, client_id, URLs, deployment_ids (app/lti/config.py);"
                                       " none: LTI off")
    public_url: str | None = Field(None, description="the lab's address as browsers and the LMS reach it (e.g."
                                   " https://lab.escola.br): the LTI URLs on /lti/config; none: as each request"
                                   " came")
    # -- who a student is (app/identity.py, docs/authoring.md "Turma e identidade") --------------
    class_mode: str = Field("open", description="open: anyone answers under a name they type, and gets a"
                            " personal code to come back on any computer; roster: only the students of the"
                            " class list the instructor uploads, each with a personal code; lti: only the"
                            " students the LMS launched (docs/lms.md), named by the LMS, no personal codes")
    shared_idle_minutes: float = Field(0.0, ge=0, le=24 * 60, description="on shared computers (see"
                                       " shared_addresses), a student page with no activity for this many minutes"
                                       " logs its student out, and the server forgets an identity idle that long"
                                       " (0: off)")
    shared_addresses: str = Field("", description="addresses or networks (comma-separated, e.g."
                                  " 10.1.2.0/24, 192.168.0.7) of the shared lab computers the idle log-out applies"
                                  " to; empty: every computer, when shared_idle_minutes is set")
    code_free_failures: int = Field(20, ge=1, le=10000, description="wrong personal codes per address before the"
                                    " back-off (1 s, doubling up to 300 s; 429); a class behind one NAT address"
                                    " shares it")


    @field_validator("instructor_token")
    @classmethod
    def _token_long_enough(cls, v: SecretStr | None) -> SecretStr | None:
        """A short token is guessed: refused wherever settings are made (the service, a test's app, a replica)."""
        n = len(v.get_secret_value()) if v is not None else 0
        if 0 < n < MIN_TOKEN:
            raise ValueError(f"MAGLEV_INSTRUCTOR_TOKEN tem {n} caracteres; use ao menos {MIN_TOKEN} / the instructor"
                             f" token has {n} characters; use at least {MIN_TOKEN} (e.g. python -c 'import secrets;"
                             " print(secrets.token_urlsafe(24))')")
        return v

    def worker_count(self) -> int:
        if self.lab_workers >= 0:
            return self.lab_workers
        from app.cpus import available_cpus  # affinity and cgroup quota, not the host's count (app/cpus.py)

        cores = available_cpus()
        return cores if cores >= 2 else 0


@lru_cache
def get_settings() -> Settings:
    return Settings()
