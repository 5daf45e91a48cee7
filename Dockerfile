# Conventional image of the console on the simulated testbed.
#   docker build -t mgemu .
#   docker run --rm -p 8080:8080 -e MGEMU_TOKEN="$(python3 -c 'import secrets; print(secrets.token_urlsafe(24))')" mgemu
# Any other command runs as given: docker run --rm mgemu mgemu run velocity_profile --json
FROM python:3.11-slim
RUN apt-get update && apt-get install -y --no-install-recommends libgl1 libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/mgemu
COPY pyproject.toml README.md ./
COPY app ./app
COPY assets ./assets
RUN pip install --no-cache-dir .
# Compile the control cycle's numba kernels into their on-disk cache now, not at first start.
RUN python -c "from app.control import kernels; kernels.load(); from app.sim import sensor_model; sensor_model.load_kernel()"
EXPOSE 8080
# The console binds every interface, so it needs an operator token of 16+ characters
# from the environment; without one the container stops at once and says how to pass it.
CMD ["sh", "-c", "if [ -z \"$(printf %s \"${MGEMU_TOKEN:-}\" | tr -d '[:space:]')\" ]; then echo 'mgemu: no operator token. Pass one of 16+ characters: docker run -p 8080:8080 -e MGEMU_TOKEN=... mgemu' >&2; exit 2; fi; exec mgemu serve --host 0.0.0.0 --port 8080"]
