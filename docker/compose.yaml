# docker compose -f docker/compose.yaml up --build
# Scale out: docker compose -f docker/compose.yaml up --build --scale worker=2
# (API replicas: `robopcs serve --workers N`, or more api services behind a proxy; any
# replica serves any model, the active model is re-read within 1 s of an activation).
x-robopcs-env: &robopcs-env
  ROBOPCS_DATABASE_URL: postgresql+psycopg://robopcs:robopcs@db:5432/robopcs
  ROBOPCS_ADMIN_KEY: ${ROBOPCS_ADMIN_KEY:?set an admin key}
  ROBOPCS_JOB_BROKER_URL: redis://broker:6379/0
services:
  db:
    image: postgres:15
    environment:
      POSTGRES_USER: robopcs
      POSTGRES_PASSWORD: robopcs
      POSTGRES_DB: robopcs
    volumes: [pgdata:/var/lib/postgresql/data]
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U robopcs"]
      interval: 2s
      retries: 30
  broker:
    # the job queue (Dramatiq on Redis); append-only file so queued jobs survive a restart
    image: redis:7
    command: ["redis-server", "--appendonly", "yes"]
    volumes: [redisdata:/data]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 2s
      retries: 30
  api:
    build: {context: .., dockerfile: docker/Dockerfile}
    depends_on:
      db: {condition: service_healthy}
      broker: {condition: service_healthy}
    environment: *robopcs-env
    # the audit spool (ROBOPCS_AUDIT_SPOOL_DIR, set in the image): answered requests wait
    # here through a database outage and survive a killed or replaced container
    volumes: [auditspool:/var/lib/robopcs/audit-spool]
    ports: ["8000:8000"]
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health')"]
      interval: 5s
  worker:
    # runs training, identification and analysis jobs; `api` applies the migrations
    build: {context: .., dockerfile: docker/Dockerfile}
    command: ["robopcs", "worker"]
    depends_on:
      api: {condition: service_healthy}
      broker: {condition: service_healthy}
    environment: *robopcs-env
    stop_grace_period: 2m  # SIGTERM lets a running job finish
volumes:
  pgdata:
  redisdata:
  auditspool:
