# spikefly image: build and test in one stage, serve from a slim one.
#
#   docker build -f docker/Dockerfile -t spikefly .
#   docker run -p 8080:8080 -v spikefly-data:/data spikefly
#
# Build arguments:
#   BASE         base image of both stages (Debian 12; default bookworm-slim)
#   JOBS         parallel compile and test jobs (default: every core)
#   CMAKE_FLAGS  extra CMake flags, e.g. -DSPIKEFLY_ARCH=x86-64-v2 for older CPUs
#                (the default build needs AVX2: -march=x86-64-v3)
ARG BASE=debian:bookworm-slim

FROM ${BASE} AS build
ENV DEBIAN_FRONTEND=noninteractive
WORKDIR /src
# The same script as CI and the README; build + test packages, no browser.
COPY scripts/install-deps.sh scripts/install-deps.sh
RUN SPIKEFLY_DEPS=build scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
ARG JOBS=
ARG CMAKE_FLAGS=
RUN cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release ${CMAKE_FLAGS} \
 && cmake --build build -j "${JOBS:-$(nproc)}"
# Every C++ test. Tests labelled "browser" (a headless-Chromium test of the
# dashboard) need chromium, which this stage does not install: excluded.
RUN ctest --test-dir build --output-on-failure -j "${JOBS:-$(nproc)}" -LE browser \
 && strip --strip-unneeded build/server/spikefly

FROM ${BASE}
ENV DEBIAN_FRONTEND=noninteractive
COPY scripts/install-deps.sh /tmp/install-deps.sh
# Like debian:bookworm-slim (a no-op there, needed on a debootstrap base):
# dpkg leaves out docs (but the copyrights), man pages and translations.
RUN printf '%s\n' 'path-exclude /usr/share/doc/*' 'path-include /usr/share/doc/*/copyright' \
      'path-exclude /usr/share/man/*' 'path-exclude /usr/share/info/*' 'path-exclude /usr/share/locale/*' \
      'path-exclude /usr/share/lintian/*' >/etc/dpkg/dpkg.cfg.d/spikefly-slim
# Debian's libopencv-core406 depends on libglx0 (the GL dispatch library),
# which pulls in Mesa's DRI drivers and LLVM (~160 MB); spikefly never opens
# a GL context (libGLX only loads a vendor library when one is made), so the
# drivers are removed. The runtime list has Open MPI (mpirun) and libpng.
RUN SPIKEFLY_DEPS=runtime /tmp/install-deps.sh \
 && dpkg --purge --force-depends libgl1-mesa-dri libllvm15 libz3-4 \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin /var/log/apt /var/log/dpkg.log /tmp/install-deps.sh \
 && groupadd --system --gid 10001 spikefly \
 && useradd --system --uid 10001 --gid spikefly --home-dir /data --no-create-home \
            --shell /usr/sbin/nologin spikefly \
 && mkdir -p /data && chown spikefly:spikefly /data
COPY --from=build /src/build/server/spikefly /usr/local/bin/spikefly
COPY --from=build /src/web /usr/share/spikefly/web
# The runtime package list must cover every shared library of the binary.
RUN if ldd /usr/local/bin/spikefly | grep 'not found'; then \
      echo 'runtime libraries missing: extend runtime_pkgs in scripts/install-deps.sh' >&2; exit 1; fi \
 && spikefly --help >/dev/null \
 && mpirun --version >/dev/null
USER 10001:10001
WORKDIR /data
EXPOSE 8080
VOLUME /data
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
  CMD ["curl", "-fsS", "-o", "/dev/null", "http://127.0.0.1:8080/api/v1/healthz"]
# Arguments after the image name replace CMD, e.g.
#   docker run -p 9000:9000 spikefly --host 0.0.0.0 --port 9000 --workers 4
# (the HEALTHCHECK asks port 8080).
ENTRYPOINT ["spikefly", "serve", "--data", "/data", "--web", "/usr/share/spikefly/web"]
CMD ["--host", "0.0.0.0", "--port", "8080"]
