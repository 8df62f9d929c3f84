# iKinQP-RL on Docker: the official zenoh router (zenohd) with per-service access control, the
# obstacle registry, the corrector, scalable evaluation workers, the rerun bridge (recording
# every run into the results directory) and the orchestrator, which serves one experiment and
# exits. Every service is a client of the router (no multicast); each authenticates with its
# own identity (deploy/zenoh/make_secrets.py) and is healthy when its liveliness token is up.
# Each container mounts only its own identity's directory of the secrets (and the health
# probe's, where a health check runs): never another service's password or key, nor the CA's
# key (make_secrets.py never keeps it).
#
#   bash deploy/images/build.sh                                  # images, nothing pulled
#   python3 deploy/zenoh/make_secrets.py --path /etc/ikq/zenoh/secrets
#   IKQ_RUN=table1-a docker-compose -f deploy/compose.yaml up -d --scale worker=3
#   docker wait "$(docker-compose -f deploy/compose.yaml ps -q orchestrator)"   # runs/compose/table1-a
#   docker-compose -f deploy/compose.yaml down -v
#
# Settings (environment): IKQ_TAG (image tag, default latest), IKQ_RUN (run name and results
# sub-directory), IKQ_EXPERIMENT (a file in IKQ_EXPERIMENTS, default table1.toml),
# IKQ_EPISODES (per cell, default 10), IKQ_EXPERIMENTS (default ../experiments),
# IKQ_RESULTS (default ../runs/compose), IKQ_SECRETS (default ./zenoh/secrets: the directory
# make_secrets.py wrote, with --path /etc/ikq/zenoh/secrets), IKQ_WORKER_IDENTITY (the
# workers' identity, one of make_secrets.py --workers, default worker),
# IKQ_ROUTER_PORT (published router port for workers on other machines, default 7447),
# IKQ_ROUTER (the router every service connects to, default tcp/router:7447; on a second host:
# IKQ_ROUTER=tcp/<first host>:7447 docker-compose ... up -d --no-deps --scale worker=8 worker).
# The file follows the Compose Specification (no `version:` key): `docker-compose` 1.29 and
# `docker compose` (v2) both read it; either spelling works in the commands above.

# /etc/ikq/zenoh/secrets/<identity> in a container is <IKQ_SECRETS>/<identity> on the host.
x-probe: &probe "${IKQ_SECRETS:-./zenoh/secrets}/probe:/etc/ikq/zenoh/secrets/probe:ro"
x-healthy: &healthy
  interval: 3s
  timeout: 6s
  retries: 40

services:
  router:
    image: ikq-services:${IKQ_TAG:-latest}
    command: [zenohd, --config, /etc/ikq/zenoh/secrets/router/router.json5]
    volumes: ["${IKQ_SECRETS:-./zenoh/secrets}/router:/etc/ikq/zenoh/secrets/router:ro"]
    ports: ["${IKQ_ROUTER_PORT:-7447}:7447"]
    restart: unless-stopped
    healthcheck:
      <<: *healthy
      test: [CMD, bash, -c, "exec 3<>/dev/tcp/127.0.0.1/7447"]

  registry:
    image: ikq-services:${IKQ_TAG:-latest}
    command: [ikq-registry, --state-file, /state/registry.state,
              --scene-key, /etc/ikq/zenoh/secrets/registry/scene.key, --mode, client,
              --connect, "${IKQ_ROUTER:-tcp/router:7447}",
              --zenoh-config, /etc/ikq/zenoh/secrets/registry/client.json5]
    volumes: ["${IKQ_SECRETS:-./zenoh/secrets}/registry:/etc/ikq/zenoh/secrets/registry:ro",
              *probe, "registry-state:/state"]
    restart: unless-stopped
    depends_on: {router: {condition: service_healthy}}
    healthcheck:
      <<: *healthy
      test: [CMD-SHELL, "ikq-alive registry --id-prefix \"$$(cat /etc/hostname)-\" --mode client --connect ${IKQ_ROUTER:-tcp/router:7447} --zenoh-config /etc/ikq/zenoh/secrets/probe/client.json5"]

  corrector:
    image: ikq-services:${IKQ_TAG:-latest}
    command: [ikq-corrector, serve, --scene-key, /etc/ikq/zenoh/secrets/corrector/scene.key,
              --mode, client, --connect, "${IKQ_ROUTER:-tcp/router:7447}",
              --zenoh-config, /etc/ikq/zenoh/secrets/corrector/client.json5]
    volumes: ["${IKQ_SECRETS:-./zenoh/secrets}/corrector:/etc/ikq/zenoh/secrets/corrector:ro",
              *probe]
    restart: unless-stopped
    depends_on: {router: {condition: service_healthy}}
    healthcheck:
      <<: *healthy
      test: [CMD-SHELL, "ikq-alive corrector --id-prefix \"$$(cat /etc/hostname)-\" --mode client --connect ${IKQ_ROUTER:-tcp/router:7447} --zenoh-config /etc/ikq/zenoh/secrets/probe/client.json5"]

  worker:
    image: ikq-worker:${IKQ_TAG:-latest}
    # Each replica's id and world are "<identity>.<container>-<pid>": the router lets the
    # identity only use names that start with "<identity>." (worlds, traces, its token).
    command: [ikq-worker, --keep-running, --idle-exit-s, "0",
              --identity, "${IKQ_WORKER_IDENTITY:-worker}",
              --policy, "${IKQ_POLICY:-}", --allow-policy, "${IKQ_ALLOW_POLICY:-}",
              --mode, client, --connect, "${IKQ_ROUTER:-tcp/router:7447}",
              --zenoh-config, "/etc/ikq/zenoh/secrets/${IKQ_WORKER_IDENTITY:-worker}/client.json5"]
    volumes: ["${IKQ_SECRETS:-./zenoh/secrets}/${IKQ_WORKER_IDENTITY:-worker}:/etc/ikq/zenoh/secrets/${IKQ_WORKER_IDENTITY:-worker}:ro",
              *probe]
    restart: unless-stopped
    depends_on:
      registry: {condition: service_healthy}
      corrector: {condition: service_healthy}
    healthcheck:
      <<: *healthy
      test: [CMD-SHELL, "ikq-alive worker --id-prefix \"${IKQ_WORKER_IDENTITY:-worker}.$$(cat /etc/hostname)-\" --mode client --connect ${IKQ_ROUTER:-tcp/router:7447} --zenoh-config /etc/ikq/zenoh/secrets/probe/client.json5"]

  rerun:
    image: ikq-rerun:${IKQ_TAG:-latest}
    command: [ikq-rerun, --run, "${IKQ_RUN:-compose}", --save, "/results/${IKQ_RUN:-compose}/run.rrd",
              --mode, client, --connect, "${IKQ_ROUTER:-tcp/router:7447}",
              --zenoh-config, /etc/ikq/zenoh/secrets/rerun/client.json5]
    volumes: ["${IKQ_SECRETS:-./zenoh/secrets}/rerun:/etc/ikq/zenoh/secrets/rerun:ro", *probe,
              "${IKQ_RESULTS:-../runs/compose}:/results"]
    restart: unless-stopped
    depends_on: {router: {condition: service_healthy}}
    healthcheck:
      <<: *healthy
      test: [CMD-SHELL, "ikq-alive rerun --id-prefix \"$$(cat /etc/hostname)-\" --mode client --connect ${IKQ_ROUTER:-tcp/router:7447} --zenoh-config /etc/ikq/zenoh/secrets/probe/client.json5"]

  orchestrator:
    image: ikq-services:${IKQ_TAG:-latest}
    command: [ikq-orchestrator, serve,
              --experiment, "/opt/ikq/experiments/${IKQ_EXPERIMENT:-table1.toml}",
              --episodes, "${IKQ_EPISODES:-10}", --run, "${IKQ_RUN:-compose}",
              --out, "/results/${IKQ_RUN:-compose}", --no-progress,
              --mode, client, --connect, "${IKQ_ROUTER:-tcp/router:7447}",
              --zenoh-config, /etc/ikq/zenoh/secrets/orchestrator/client.json5]
    # no health check, so no probe identity
    volumes: ["${IKQ_SECRETS:-./zenoh/secrets}/orchestrator:/etc/ikq/zenoh/secrets/orchestrator:ro",
              "${IKQ_RESULTS:-../runs/compose}:/results",
              "${IKQ_EXPERIMENTS:-../experiments}:/opt/ikq/experiments:ro"]
    restart: "no"
    depends_on:
      registry: {condition: service_healthy}
      corrector: {condition: service_healthy}
      rerun: {condition: service_healthy}

volumes:
  registry-state:
