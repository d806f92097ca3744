# dagdiff node image (multi-stage). Build from the repository root:
#   docker build -f docker/Dockerfile -t dagdiff .
# Not built in this project's CI (no Docker there); see docker/README.md.

# ---- build: the release binary, and ONNX Runtime's shared library from its PyPI wheel --------
FROM rust:1.86-bookworm AS build
WORKDIR /src
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3-pip libapriltag-dev pkg-config \
 && rm -rf /var/lib/apt/lists/*
# ort loads ONNX Runtime at run time (load-dynamic); the wheel ships the library.
RUN pip3 install --break-system-packages --no-deps --target /opt/ort onnxruntime==1.20.1 \
 && mkdir -p /opt/ort-lib \
 && cp /opt/ort/onnxruntime/capi/libonnxruntime.so* /opt/ort-lib/ \
 && ln -sf "$(ls /opt/ort-lib/libonnxruntime.so.* | head -n1)" /opt/ort-lib/libonnxruntime.so
COPY . .
RUN cargo build --release --locked --bin dagdiff \
 && mkdir -p models

# ---- runtime: binary, ONNX Runtime, config, URDFs, models ----------------------------------
FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates libgomp1 libapriltag3 \
 && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/dagdiff /usr/local/bin/dagdiff
COPY --from=build /opt/ort-lib/ /usr/local/lib/onnxruntime/
COPY --from=build /src/config /opt/dagdiff/config
COPY --from=build /src/urdf /opt/dagdiff/urdf
COPY --from=build /src/models /opt/dagdiff/models
ENV ORT_DYLIB_PATH=/usr/local/lib/onnxruntime/libonnxruntime.so \
    RUST_LOG=info,rustdds=warn
WORKDIR /opt/dagdiff
ENTRYPOINT ["dagdiff"]
CMD ["node", "--config", "/opt/dagdiff/config/dagdiff.yaml"]
