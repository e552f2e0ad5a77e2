# opspace-lab: the browser lab in a small image. Build and run:
#   docker build -t opspace-lab .
#   docker run --rm -p 8080:8080 -v opspace-recordings:/data/recordings opspace-lab
# then open http://localhost:8080. Recordings (.rrd) go to the volume mounted at /data/recordings.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 MPLBACKEND=Agg NUMBA_CACHE_DIR=/opt/numba-cache

# No build tools: every dependency installs from a binary wheel.
WORKDIR /opt/opspace-lab
COPY pyproject.toml README.md ./
COPY opspace_lab ./opspace_lab
COPY robots ./robots
# The compiled step built into the image (numba's cache in NUMBA_CACHE_DIR, about 2 minutes, writable by the lab's
# user): the container's first start is at full speed, not on the reference step while it compiles.
RUN pip install --no-cache-dir -e . \
    && opspace-lab compile \
    && useradd --create-home --uid 1000 lab \
    && chown -R lab:lab /opt/numba-cache \
    && mkdir -p /data/recordings && chown lab:lab /data/recordings

USER lab
VOLUME ["/data/recordings"]
EXPOSE 8080
# Inside a container the lab must listen on every interface; publish the port only where you mean to.
ENTRYPOINT ["opspace-lab", "serve", "--host", "0.0.0.0", "--port", "8080", "--recordings", "/data/recordings"]
