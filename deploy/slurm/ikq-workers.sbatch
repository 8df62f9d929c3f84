#!/usr/bin/env bash
# Evaluation workers on a Slurm cluster without containers: every task of the job array is one
# ikq-worker, a Zenoh client of the router that the registry, the corrector and the orchestrator
# also joined (docs/deployment.md, "One router, many hosts"). A worker leases no job before the
# registry and the corrector are alive, and exits when the run it serves has finished (or after
# IKQ_IDLE_EXIT_S with no orchestrator), so the array ends with the experiment.
#
#   IKQ_ROUTER=tcp/login1:7447 IKQ_REPO=/shared/ikinqp-rl sbatch --array=0-31 deploy/slurm/ikq-workers.sbatch
#
# Settings (environment, passed through by sbatch):
#   IKQ_ROUTER        the router's endpoint, e.g. tcp/login1:7447 (required)
#   IKQ_REPO          a checkout on a shared file system where `bash scripts/setup.sh` ran
#                     (default: the directory sbatch was called from)
#   IKQ_IDENTITY      the worker identity (deploy/zenoh/make_secrets.py --workers; default worker)
#   IKQ_ZENOH_CONFIG  that identity's client.json5 when the router has access control
#   IKQ_RUN           serve only this run (default: whichever run leases a job)
#   IKQ_ZENOH_MODE    client (default) or peer
#   IKQ_IDLE_EXIT_S   exit after this long without an orchestrator (default 300)
#SBATCH --job-name=ikq-workers
#SBATCH --array=0-7
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time=04:00:00
#SBATCH --output=ikq-worker-%A_%a.log
set -euo pipefail
: "${IKQ_ROUTER:?set IKQ_ROUTER to the endpoint of the router, e.g. tcp/login1:7447}"
repo="${IKQ_REPO:-${SLURM_SUBMIT_DIR:-$PWD}}"
args=(
  --mode "${IKQ_ZENOH_MODE:-client}" --connect "$IKQ_ROUTER"
  --identity "${IKQ_IDENTITY:-worker}" --idle-exit-s "${IKQ_IDLE_EXIT_S:-300}"
)
if [[ -n "${IKQ_ZENOH_CONFIG:-}" ]]; then args+=(--zenoh-config "$IKQ_ZENOH_CONFIG"); fi
if [[ -n "${IKQ_RUN:-}" ]]; then args+=(--run "$IKQ_RUN"); fi
# one core per task: the simulator's, no thread pools beside it
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
echo "ikq-workers: array task ${SLURM_ARRAY_TASK_ID:-?} of job ${SLURM_ARRAY_JOB_ID:-?} on $(hostname)"
exec "$repo/.venv/bin/ikq-worker" "${args[@]}"
