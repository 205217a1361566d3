# The pendubot image: the `pendubot` binary and the launch configs, nothing else.
#
# The build context is the repository root, not this folder:
#
#     docker build -f docker/Dockerfile -t pendubot .
#
# Its ignore file is docker/Dockerfile.dockerignore: with BuildKit (the default builder of
# current Docker), `docker build -f docker/Dockerfile` reads <Dockerfile>.dockerignore beside the
# Dockerfile in place of a .dockerignore at the context root. See docs/docker.md.

# ---- builder ------------------------------------------------------------------------------
# Rust >= 1.89: the workspace declares rust-version 1.88, but Cargo.lock pins uuid 1.29.3
# (via ros2-client), which requires rustc 1.89, so `--locked` fails on 1.88.
FROM rust:1.95.0-bookworm AS builder
WORKDIR /build

# Dependency layer: the manifests and Cargo.lock with empty stand-ins for the sources, so the
# crates of Cargo.lock are downloaded and compiled once, and reused until a manifest or the lock
# file changes. `cargo clean -p` then drops the stand-ins' artifacts: the real sources keep
# their (older) mtimes through COPY, so without it cargo could take the stubs as up to date.
COPY Cargo.toml Cargo.lock ./
COPY core/Cargo.toml core/
COPY cli/Cargo.toml cli/
COPY msgs/Cargo.toml msgs/
COPY nodes/Cargo.toml nodes/
RUN mkdir -p core/src cli/src msgs/src nodes/src \
 && touch core/src/lib.rs msgs/src/lib.rs nodes/src/lib.rs \
 && echo 'fn main() {}' > cli/src/main.rs \
 && cargo build --release --locked -p pendubot \
 && cargo clean --release --locked -p pendubot -p pendubot-core -p pendubot-msgs -p pendubot-nodes \
 && rm -r core/src cli/src msgs/src nodes/src

# The workspace. Release profile and --locked, as in CI (tools/test runs
# `cargo test --release --workspace --locked`, which builds this binary too).
COPY core/ core/
COPY cli/ cli/
COPY msgs/ msgs/
COPY nodes/ nodes/
RUN cargo build --release --locked -p pendubot

# ---- runtime ------------------------------------------------------------------------------
# Same Debian release as the builder: the binary needs only glibc, libm and libgcc_s.
FROM debian:bookworm-slim

LABEL org.opencontainers.image.title="pendubot" \
      org.opencontainers.image.description="Pendubot throw-and-catch control stack: ROS 2 nodes over DDS (pure Rust)" \
      org.opencontainers.image.licenses="Apache-2.0"

# Non-root user; runs/ is the one writable place (`pendubot sim` writes runs/<scenario>/).
RUN groupadd --system --gid 10001 pendubot \
 && useradd --system --uid 10001 --gid pendubot --home-dir /opt/pendubot --no-create-home \
      --shell /usr/sbin/nologin pendubot \
 && install -d -o pendubot -g pendubot /opt/pendubot/runs

COPY --from=builder /build/target/release/pendubot /usr/local/bin/pendubot
COPY launch-configs/ /opt/pendubot/launch-configs/

WORKDIR /opt/pendubot
USER 10001:10001
ENTRYPOINT ["pendubot"]
CMD ["launch", "launch-configs/default.yaml"]
