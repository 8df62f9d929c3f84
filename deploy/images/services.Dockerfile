# The Rust services (registry, corrector, orchestrator, the ikq-alive probe) and the official
# zenoh router (zenohd, built from crates.io at the services' zenoh version) on the debootstrap
# base. Built by deploy/images/build.sh from its staging directory; nothing is pulled.
ARG BASE
FROM ${BASE}
COPY bin/ /usr/local/bin/
COPY experiments/ /opt/ikq/experiments/
WORKDIR /opt/ikq
