# The rerun bridge (rerun-sdk needs numpy >= 2, so it is not the worker's environment): it
# records runs into the results volume and can serve the web viewer.
ARG BASE
FROM ${BASE}
# The build machine's extra certificate authorities (a TLS-inspecting proxy in front of PyPI,
# say), so pip trusts what the host trusts; empty when it has none.
COPY ca/ /usr/local/share/ca-certificates/
RUN update-ca-certificates > /dev/null
ENV PIP_CERT=/etc/ssl/certs/ca-certificates.crt SSL_CERT_FILE=/etc/ssl/certs/ca-certificates.crt
RUN python3 -m venv /opt/venv && /opt/venv/bin/pip install --quiet --no-cache-dir uv
COPY viz-requirements.txt /opt/ikq/viz-requirements.txt
RUN VIRTUAL_ENV=/opt/venv /opt/venv/bin/uv pip install --quiet --no-cache -r /opt/ikq/viz-requirements.txt
COPY ikq/ /opt/ikq/
RUN VIRTUAL_ENV=/opt/venv /opt/venv/bin/uv pip install --quiet --no-cache --no-deps -e /opt/ikq/python-sim
COPY bin/ikq-alive /usr/local/bin/ikq-alive
ENV PATH=/opt/venv/bin:$PATH PYTHONUNBUFFERED=1
WORKDIR /opt/ikq
