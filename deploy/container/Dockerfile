# The Praxis image: the `praxis` binary only, run as a non-root user.
#
# Build from the repository root:
#   docker build -f deploy/container/Dockerfile -t praxis:latest .
# One binary is every process of Praxis (`praxis serve` is the coordinator and spawns the
# learner and the actors as `praxis learner|actor`; `praxis host` runs an actor host).

FROM rust:1.95-bookworm AS build
WORKDIR /src
# The manifests first, so a change of the sources alone reuses the dependency layer.
COPY . .
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin praxis \
 && install -D -m 0755 target/release/praxis /out/praxis

FROM debian:bookworm-slim
# uid/gid 10001: not root, and not a uid of the base image.
RUN groupadd --gid 10001 praxis \
 && useradd --uid 10001 --gid 10001 --no-create-home --home-dir /var/lib/praxis --shell /usr/sbin/nologin praxis \
 && install -d -o 10001 -g 10001 -m 0750 /var/lib/praxis
COPY --from=build /out/praxis /usr/local/bin/praxis
USER 10001:10001
WORKDIR /var/lib/praxis
EXPOSE 50051
ENTRYPOINT ["/usr/local/bin/praxis", "--log-format", "json"]
CMD ["serve", "--bind", "0.0.0.0:50051", "--runs-root", "/var/lib/praxis/runs"]
