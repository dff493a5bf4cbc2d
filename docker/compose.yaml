# The API (one replica: the queue is a SQLite file on its volume) and scaled workers.
#   OVERTOP_SUBMIT_SECRET=… OVERTOP_WORKER_SECRET=… docker compose -f docker/compose.yaml up --scale worker=4
services:
  api:
    build: { context: .., dockerfile: docker/Dockerfile }
    command: ["serve", "--bind", "0.0.0.0:8080", "--database", "/data/overtop.db", "--slots", "0"]
    environment:
      # Tokens are required to listen beyond loopback: name:role:secret, comma separated.
      OVERTOP_TOKENS: "lab:submit:${OVERTOP_SUBMIT_SECRET:?set OVERTOP_SUBMIT_SECRET},workers:work:${OVERTOP_WORKER_SECRET:?set OVERTOP_WORKER_SECRET}"
    ports: ["8080:8080"]
    volumes: ["overtop-data:/data"]
  worker:
    build: { context: .., dockerfile: docker/Dockerfile }
    command: ["worker", "--server", "http://api:8080", "--slots", "1", "--threads-per-slot", "2"]
    environment:
      OVERTOP_WORKER_TOKEN: "${OVERTOP_WORKER_SECRET}"
    depends_on: [api]
    stop_grace_period: 30s   # SIGTERM: the worker hands its running job back
volumes:
  overtop-data: {}
