# A local btf cluster: object storage (S3-compatible s3s-fs), a coordinator and
# workers (scale with --scale worker=N). Images: ./build-images.sh (FROM scratch,
# no registry). The shared token is the file ./cluster-token (a compose secret).
#
#   ./build-images.sh
#   head -c 32 /dev/urandom | base64 | tr -d '/+=' > cluster-token
#   export BTF_S3_SECRET_KEY=$(head -c 24 /dev/urandom | base64 | tr -d '/+=')
#   BTF_DATA=/path/to/archives docker-compose up -d --scale worker=2
#
# There is no default S3 secret (compose refuses to start without one), and
# the published ports listen on the host's loopback only. s3s-fs takes its
# keys only as flags, so its secret is visible to `ps` inside the s3
# container; keep that container to this host.
#
# Stores: s3://btf/... (the s3 service; the default, also for job state) or
# /store/... (a volume shared by coordinator and workers: the local-filesystem
# store; set BTF_STATE=/store/state to keep job state there too).

x-s3-env: &s3-env
  AWS_ENDPOINT_URL: http://s3:8014
  AWS_ACCESS_KEY_ID: ${BTF_S3_ACCESS_KEY:-btfaccess}
  AWS_SECRET_ACCESS_KEY: ${BTF_S3_SECRET_KEY:?set BTF_S3_SECRET_KEY to a generated secret}
  AWS_REGION: us-east-1
  AWS_ALLOW_HTTP: "true"
  BTF_TOKEN_FILE: /run/secrets/cluster_token

services:
  s3:
    image: btf-s3:local
    command: ["--host", "0.0.0.0", "--port", "8014",
              "--access-key", "${BTF_S3_ACCESS_KEY:-btfaccess}",
              "--secret-key", "${BTF_S3_SECRET_KEY:?set BTF_S3_SECRET_KEY to a generated secret}", "/data"]
    volumes:
      - s3-data:/data
    ports:
      - "127.0.0.1:${BTF_S3_PORT:-8014}:8014"
    healthcheck:
      test: ["CMD", "/usr/local/bin/btf", "health", "--tcp", "127.0.0.1:8014"]
      interval: 2s
      timeout: 5s
      retries: 15
    restart: unless-stopped

  coordinator:
    image: btf:local
    command: ["coordinator"]
    environment:
      <<: *s3-env
      BTF_LISTEN: 0.0.0.0:50051
      # The compose network is private; the host sees the port on loopback only.
      BTF_ALLOW_PLAINTEXT_NETWORK: "true"
      BTF_STATE: ${BTF_STATE:-s3://btf/state}
    secrets:
      - cluster_token
    volumes:
      - ${BTF_DATA:-./data}:/data:ro
      - store:/store
    ports:
      - "127.0.0.1:${BTF_COORDINATOR_PORT:-50051}:50051"
    depends_on:
      s3:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "/usr/local/bin/btf", "health", "--coordinator", "127.0.0.1:50051"]
      interval: 2s
      timeout: 5s
      retries: 15
    restart: unless-stopped

  worker:
    image: btf:local
    command: ["worker"]
    environment:
      <<: *s3-env
      BTF_COORDINATOR: coordinator:50051
      BTF_WORKER_THREADS: ${BTF_WORKER_THREADS:-1}
      # A worker writes only to the cluster's own stores.
      BTF_ALLOW_STORES: s3://btf,/store
    secrets:
      - cluster_token
    volumes:
      - store:/store
    depends_on:
      coordinator:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "/usr/local/bin/btf", "health", "--coordinator", "coordinator:50051"]
      interval: 5s
      timeout: 5s
      retries: 5
    # SIGTERM: a worker finishes its tile and deregisters.
    stop_grace_period: 60s
    restart: on-failure

secrets:
  cluster_token:
    file: ./cluster-token

volumes:
  s3-data:
  store:
