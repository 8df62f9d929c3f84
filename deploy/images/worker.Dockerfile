# The evaluation worker: robosuite, mujoco, eclipse-zenoh and the shipped numpy policy (no
# torch), the corrector's Python module `ikinqp` (the shield, in-process), the python-sim
# package as in the repository (with its generated ikq.v1 messages).
ARG BASE
FROM ${BASE}
# The build machine's extra certificate authorities (a TLS-inspecting proxy in front of PyPI,
# say), so pip trusts what the host trusts; empty when it has none.
COPY ca/ /usr/local/share/ca-certificates/
RUN update-ca-certificates > /dev/null
ENV PIP_CERT=/etc/ssl/certs/ca-certificates.crt SSL_CERT_FILE=/etc/ssl/certs/ca-certificates.crt
# What robosuite's imports load (EGL/GL for mujoco's renderer, glib for opencv); it never renders.
RUN apt-get update -q > /dev/null \
 && apt-get install -y -q --no-install-recommends libegl1 libgl1 libglib2.0-0 > /dev/null \
 && rm -rf /var/lib/apt/lists/*
RUN python3 -m venv /opt/venv && /opt/venv/bin/pip install --quiet --no-cache-dir uv
# Dependencies first: this layer is reused until they change.
COPY requirements.txt /opt/ikq/requirements.txt
COPY wheels/ /opt/ikq/wheels/
RUN VIRTUAL_ENV=/opt/venv /opt/venv/bin/uv pip install --quiet --no-cache \
      --find-links /opt/ikq/wheels -r /opt/ikq/requirements.txt
COPY module/ /opt/ikq/module/
RUN VIRTUAL_ENV=/opt/venv /opt/venv/bin/uv pip install --quiet --no-cache --no-deps /opt/ikq/module/*.whl
COPY ikq/ /opt/ikq/
RUN VIRTUAL_ENV=/opt/venv /opt/venv/bin/uv pip install --quiet --no-cache --no-deps -e /opt/ikq/python-sim
COPY bin/ikq-alive /usr/local/bin/ikq-alive
ENV PATH=/opt/venv/bin:$PATH MUJOCO_GL=egl PYTHONUNBUFFERED=1
WORKDIR /opt/ikq
