# syntax=docker/dockerfile:1
# The image scale/k8s/verify-job.yaml runs: the release `tfstl` on PATH and the shipped weights/
# and tasks/ in its working directory (/opt/tfstl). From the repository root:
#
#   docker build -f scale/k8s/Dockerfile -t tfstl:latest .
#
# The repository's .cargo/config.toml builds for the build host's CPU; an image runs on other
# machines, so it is built for TARGET_CPU instead (x86-64-v3: AVX2, any x86-64 server since
# about 2015; x86-64 for any). No result depends on the choice: the kernels keep every sum's
# order and never fuse a multiply and an add; only the speed does.
FROM rust:1.95-bookworm AS build
ARG TARGET_CPU=x86-64-v3
WORKDIR /src
COPY . .
RUN CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUSTFLAGS="-C target-cpu=${TARGET_CPU}" \
    cargo build --release --locked -p tfstl-tools

FROM debian:bookworm-slim
COPY --from=build /src/target/release/tfstl /usr/local/bin/tfstl
COPY --from=build /src/weights /opt/tfstl/weights
COPY --from=build /src/tasks /opt/tfstl/tasks
WORKDIR /opt/tfstl
CMD ["tfstl", "--help"]
