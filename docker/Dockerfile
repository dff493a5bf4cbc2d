# The `overtop` image: one binary, run as an unprivileged user, with a health check on /readyz.
#   docker build -f docker/Dockerfile -t overtop .
# compose.yaml (API + scaled workers), k8s/ and slurm-workers.sbatch run this image.

# Build stage: the release binary (the workspace's rust-version is 1.89).
FROM rust:1.89-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p overtop-api --bin overtop

# Runtime stage: Debian slim, no compiler, no curl (`overtop probe` is the health check).
FROM debian:bookworm-slim
RUN groupadd --system --gid 10001 overtop \
    && useradd --system --uid 10001 --gid overtop --home-dir /data --shell /usr/sbin/nologin overtop \
    && mkdir -p /data && chown overtop:overtop /data
COPY --from=build /src/target/release/overtop /usr/local/bin/overtop
COPY config/default.toml /etc/overtop/overtop.toml
USER 10001:10001
WORKDIR /data
VOLUME ["/data"]
ENV OVERTOP_DATABASE=/data/overtop.db
EXPOSE 8080
# Only meaningful for the API container (workers serve nothing; compose and k8s override it).
HEALTHCHECK --interval=15s --timeout=5s --start-period=20s --retries=3 \
    CMD ["overtop", "probe", "--timeout", "4", "http://127.0.0.1:8080/readyz"]
ENTRYPOINT ["/usr/local/bin/overtop"]
CMD ["serve", "--config", "/etc/overtop/overtop.toml", "--bind", "0.0.0.0:8080", "--slots", "0"]
