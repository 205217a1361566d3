# The pendubot image: the `pendubot` binary and the launch configs, nothing else.
#
# The build context is the repository root, not this folder:
#
#     docker build -f docker/Dockerfile -t pendubot .
#
# Its ignore file is docker/Dockerfile.dockerignore: with BuildKit (the default builder of
# current Docker), `docker build -f docker/Dockerfile` reads <Dockerfile>.dockerignore beside the
# Dockerfile in place of a .dockerignore at the context root. See docs/docker.md.

# Base images (build arguments, so a site without access to an image registry can supply its
# own, e.g. a Debian root file system made with debootstrap and imported; docs/docker.md):
#   BUILDER_IMAGE  Rust toolchain image of the build stage (default rust:1.95.0-bookworm).
#   RUNTIME_IMAGE  Debian bookworm image the binary runs on (default debian:bookworm-slim).
#   BINARY         `build` (default): compile in the builder stage; `prebuilt`: take
#                  docker/prebuilt/pendubot from the build context instead (a binary built on a
#                  bookworm-compatible host with `cargo build --release --locked -p pendubot`),
#                  for sites with neither a registry nor a Rust image. With BINARY=prebuilt the
#                  builder stage is skipped (BuildKit, buildah >= 1.24) and needs no image.
ARG BUILDER_IMAGE=rust:1.95.0-bookworm
ARG RUNTIME_IMAGE=debian:bookworm-slim
ARG BINARY=build

# ---- builder ------------------------------------------------------------------------------
# Rust >= 1.89: the workspace declares rust-version 1.88, but Cargo.lock pins uuid 1.29.3
# (via ros2-client), which requires rustc 1.89, so `--locked` fails on 1.88.
FROM ${BUILDER_IMAGE} AS builder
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
COPY bag/Cargo.toml bag/
RUN mkdir -p core/src cli/src msgs/src nodes/src bag/src \
 && touch core/src/lib.rs msgs/src/lib.rs nodes/src/lib.rs bag/src/lib.rs \
 && echo 'fn main() {}' > cli/src/main.rs \
 && cargo build --release --locked -p pendubot \
 && cargo clean --release --locked -p pendubot -p pendubot-core -p pendubot-msgs -p pendubot-nodes -p pendubot-bag \
 && rm -r core/src cli/src msgs/src nodes/src bag/src

# The workspace. Release profile and --locked, as in CI (tools/test runs
# `cargo test --release --workspace --locked`, which builds this binary too).
COPY core/ core/
COPY cli/ cli/
COPY msgs/ msgs/
COPY nodes/ nodes/
COPY bag/ bag/
RUN cargo build --release --locked -p pendubot \
 && install -D target/release/pendubot /out/pendubot

# The binary the runtime stage takes: compiled above, or given in the context.
FROM builder AS binary-build
FROM ${RUNTIME_IMAGE} AS binary-prebuilt
COPY docker/prebuilt/pendubot /out/pendubot
FROM binary-${BINARY} AS binary

# ---- runtime ------------------------------------------------------------------------------
# Same Debian release as the builder: the binary needs only glibc, libm and libgcc_s.
FROM ${RUNTIME_IMAGE}

LABEL org.opencontainers.image.title="pendubot" \
      org.opencontainers.image.description="Pendubot throw-and-catch control stack: ROS 2 nodes over DDS (pure Rust)" \
      org.opencontainers.image.licenses="Apache-2.0"

# Non-root user; runs/ is the one writable place (`pendubot sim` writes runs/<scenario>/).
RUN groupadd --system --gid 10001 pendubot \
 && useradd --system --uid 10001 --gid pendubot --home-dir /opt/pendubot --no-create-home \
      --shell /usr/sbin/nologin pendubot \
 && install -d -o pendubot -g pendubot /opt/pendubot/runs

COPY --from=binary /out/pendubot /usr/local/bin/pendubot
COPY launch-configs/ /opt/pendubot/launch-configs/

WORKDIR /opt/pendubot
USER 10001:10001
ENTRYPOINT ["pendubot"]
CMD ["launch", "launch-configs/default.yaml"]
