# The API (one replica: the queue is a SQLite file on its volume) and workers scaled at will.
#   OVERTOP_SUBMIT_SECRET=… OVERTOP_WORKER_SECRET=… OVERTOP_ADMIN_SECRET=… \
#     docker compose -f docker/compose.yaml up --scale worker=4
# Backup while it runs: docker compose -f docker/compose.yaml exec api \
#     overtop admin backup --database /data/overtop.db /data/backup-$(date +%F).db
services:
  api:
    build: { context: .., dockerfile: docker/Dockerfile }
    image: overtop:latest
    command: ["serve", "--config", "/etc/overtop/overtop.toml", "--bind", "0.0.0.0:8080",
              "--database", "/data/overtop.db", "--slots", "0", "--log-format", "json"]
    environment:
      # Tokens are required to listen beyond loopback: name:role:secret, comma separated.
      OVERTOP_TOKENS: "lab:submit:${OVERTOP_SUBMIT_SECRET:?set OVERTOP_SUBMIT_SECRET},workers:work:${OVERTOP_WORKER_SECRET:?set OVERTOP_WORKER_SECRET},ops:admin:${OVERTOP_ADMIN_SECRET:?set OVERTOP_ADMIN_SECRET}"
    ports: ["8080:8080"]
    volumes: ["overtop-data:/data"]
    healthcheck:
      test: ["CMD", "overtop", "probe", "--timeout", "4", "http://127.0.0.1:8080/readyz"]
      interval: 15s
      timeout: 5s
      start_period: 20s
      retries: 3
    stop_grace_period: 30s   # SIGTERM: stop accepting, finish requests, checkpoint the WAL
    restart: unless-stopped
  worker:
    image: overtop:latest
    command: ["worker", "--server", "http://api:8080", "--slots", "1", "--threads-per-slot", "2",
              "--log-format", "json"]
    environment:
      OVERTOP_WORKER_TOKEN: "${OVERTOP_WORKER_SECRET}"
    depends_on:
      api: { condition: service_healthy }
    healthcheck: { disable: true }
    stop_grace_period: 30s   # SIGTERM: the worker hands its running job back
    restart: unless-stopped
volumes:
  overtop-data: {}
