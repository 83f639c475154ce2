# fovcam controller + server image (CPU). Build: docker build -t fovcam:0.1.0 .
# Used by deploy/compose.yaml for both the controller and the server service.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    FOVCAM_RUNS_DIR=/var/lib/fovcam/runs \
    NUMBA_CACHE_DIR=/var/cache/fovcam/numba

# libgomp1: torch CPU; libgl/glib not needed (opencv-python-headless)
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgomp1 \
 && rm -rf /var/lib/apt/lists/*

# CPU-only torch first, pinned, from the PyTorch CPU index (no CUDA wheels, never torchvision)
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0

WORKDIR /opt/fovcam
# the whole source tree minus .dockerignore (controller/, server/ with the page in server/static/, pyproject.toml)
COPY . ./
RUN pip install . && python -c "import controller.cli, zenoh, torch; print(torch.__version__)"

RUN useradd --system --uid 10001 --home-dir /var/lib/fovcam --shell /usr/sbin/nologin fovcam \
 && mkdir -p /var/lib/fovcam/runs /var/cache/fovcam/numba /etc/fovcam \
 && chown -R fovcam:fovcam /var/lib/fovcam /var/cache/fovcam
COPY deploy/zenoh/ /etc/fovcam/
USER fovcam

EXPOSE 8000
# Healthy = this container's controller (or, for the server container, the controller it serves)
# holds its liveliness token on the bus. The server service overrides this with /api/v1/health.
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
  CMD ["fovcam", "health", "--zenoh-config", "/etc/fovcam/robot-pc.json5", "--timeout", "3"]

ENTRYPOINT ["fovcam"]
CMD ["controller", "--sim", "--zenoh-config", "/etc/fovcam/robot-pc.json5"]
