# Builds the `overtop` binary in a release image. Usage: docker build -f docker/Dockerfile .
FROM rust:1.88-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release -p overtop-api --bin overtop

FROM debian:bookworm-slim
COPY --from=build /src/target/release/overtop /usr/local/bin/overtop
ENTRYPOINT ["/usr/local/bin/overtop"]
CMD ["--help"]
# compose.yaml (API + scaled workers), slurm-workers.sbatch and k8s-workers.yaml run this image.
