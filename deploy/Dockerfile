# The conventional multi-stage build, for machines that can pull images from a
# registry (the CI machines here cannot: they use build-images.sh and the
# FROM-scratch Dockerfiles). Build from the repository root:
#   docker build -f deploy/Dockerfile -t btf:latest .
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --bin btf

FROM debian:bookworm-slim
COPY --from=build /src/target/release/btf /usr/local/bin/btf
ENV BTF_LOG=info
ENTRYPOINT ["/usr/local/bin/btf"]
CMD ["--help"]
