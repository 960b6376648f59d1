# Build with the Rust image, run on slim Debian with ffmpeg, as a non-root user.
FROM rust:1-bookworm AS build
RUN apt-get update \
 && apt-get install -y --no-install-recommends libavformat-dev libavcodec-dev libavutil-dev \
    libswscale-dev pkg-config clang libclang-dev \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin vsynth

FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends ffmpeg ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /data vsynth \
 && mkdir -p /data && chown vsynth /data
COPY --from=build /src/target/release/vsynth /usr/local/bin/vsynth
USER vsynth
VOLUME ["/data"]
ENV VSYNTH_DATA_DIR=/data
EXPOSE 8080
ENTRYPOINT ["vsynth"]
CMD ["serve", "--bind", "0.0.0.0:8080"]
