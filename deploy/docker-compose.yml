# vsynth at scale: API processes behind a load balancer, worker processes,
# PostgreSQL for jobs and metadata, S3-compatible storage for blobs.
# Here MinIO stands in for S3 and nginx for the load balancer; in production
# point VSYNTH_DATABASE_URL / VSYNTH_STORAGE / AWS_* at managed services.
#   docker compose -f deploy/docker-compose.yml up --scale api=2 --scale worker=4
x-vsynth: &vsynth
  build: ..
  image: vsynth:latest
  environment: &env
    VSYNTH_DATABASE_URL: postgres://vsynth:vsynth@postgres:5432/vsynth
    VSYNTH_STORAGE: s3://vsynth/blobs
    AWS_ENDPOINT: http://minio:9000
    AWS_ALLOW_HTTP: "true"
    AWS_REGION: us-east-1
    AWS_ACCESS_KEY_ID: vsynth
    AWS_SECRET_ACCESS_KEY: vsynth-secret
    # Webhook secrets are per tenant, in the database (`vsynth keys webhook-secret`).
    # Metrics on their own port, reachable inside this network only (nginx
    # forwards the API port alone).
    VSYNTH_METRICS_ADDR: 0.0.0.0:9090
    VSYNTH_LOG_FORMAT: json
    VSYNTH_TENANT_MAX_RUNNING: "4"
    VSYNTH_LOG: info
  depends_on: [postgres, minio-setup]
  restart: unless-stopped

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: vsynth
      POSTGRES_PASSWORD: vsynth
      POSTGRES_DB: vsynth
    volumes: [pgdata:/var/lib/postgresql/data]

  minio:
    image: minio/minio
    command: server /data
    environment:
      MINIO_ROOT_USER: vsynth
      MINIO_ROOT_PASSWORD: vsynth-secret
    volumes: [blobs:/data]

  minio-setup:
    image: minio/mc
    depends_on: [minio]
    entrypoint: >
      sh -c "until mc alias set m http://minio:9000 vsynth vsynth-secret; do sleep 1; done;
             mc mb --ignore-existing m/vsynth"

  # Stateless API processes: no jobs run here.
  api:
    <<: *vsynth
    command: ["serve", "--bind", "0.0.0.0:8080", "--no-worker"]

  # Workers: claim jobs from PostgreSQL, fetch inputs from S3, publish outputs.
  worker:
    <<: *vsynth
    command: ["worker", "--workers", "2"]
    environment:
      <<: *env
      VSYNTH_MEMORY_BUDGET_MB: "6000"

  lb:
    image: nginx:stable
    depends_on: [api]
    ports: ["8080:8080"]
    volumes: [./nginx.conf:/etc/nginx/conf.d/default.conf:ro]

volumes:
  pgdata:
  blobs:
