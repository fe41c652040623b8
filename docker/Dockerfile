FROM python:3.11-slim
WORKDIR /srv/robopcs
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 ROBOPCS_DATA_DIR=/var/lib/robopcs \
    ROBOPCS_AUDIT_SPOOL_DIR=/var/lib/robopcs/audit-spool NUMBA_CACHE_DIR=/var/cache/robopcs-numba
COPY pyproject.toml README.md ./
COPY app ./app
COPY migrations ./migrations
RUN pip install --no-cache-dir -e . && useradd --system robopcs \
    && mkdir -p /var/lib/robopcs/audit-spool /var/cache/robopcs-numba \
    && chown robopcs /var/lib/robopcs /var/lib/robopcs/audit-spool /var/cache/robopcs-numba
# the audit spool: every answer is in a file here before it leaves, until the database has
# it; a volume, so a restarted (or replaced) container replays what the database lacks
VOLUME ["/var/lib/robopcs/audit-spool"]
USER robopcs
# compile the hot path's numba kernels into the image (a start then loads them from the cache)
RUN robopcs precompile
EXPOSE 8000
# `serve` applies the migrations before it listens
CMD ["robopcs", "serve", "--host", "0.0.0.0", "--port", "8000"]
