#!/usr/bin/env bash
# A study over several hosts: start a Ray cluster inside a Slurm allocation, then run the sweep on it.
#
#   sbatch experiments/cluster/slurm_sweep.sh [CONFIG] [extra `jaxss sweep` options]
#
# One Ray node per Slurm node; the first is the head. Every node offers one `jaxss_timer` (the resource a timed
# task holds), so each node times one task at a time and no two timed tasks share its cores; the references and
# other quality-only work run on the rest. The sweep's driver runs on the head node and alone writes the results
# (out/studies/NAME/results.jsonl, resumable: submit the same job again to finish an interrupted study). Every
# node must run the same jaxss code (rows from a node whose sources differ are refused and listed in failed.json).
# Inside a task, JAX uses the node's cores (or its GPUs: add --gres and pass `--devices N` to `jaxss render` for
# one frame over a node's GPUs).
#SBATCH --job-name=jaxss-sweep
#SBATCH --nodes=4
#SBATCH --ntasks-per-node=1
#SBATCH --cpus-per-task=16
#SBATCH --time=12:00:00
#SBATCH --output=jaxss-sweep-%j.out
set -euo pipefail

CONFIG=${1:-experiments/configs/paper.toml}
shift || true
JAXSS=${JAXSS:-.venv/bin/jaxss}   # `make setup` (or pip install -e '.[cluster]') on a shared file system
RAY=${RAY:-.venv/bin/ray}
PORT=${RAY_PORT:-6379}
RESOURCES='{"jaxss_timer": 1}'

nodes=($(scontrol show hostnames "$SLURM_JOB_NODELIST"))
head=${nodes[0]}
head_ip=$(srun --nodes=1 --ntasks=1 -w "$head" hostname --ip-address | awk '{print $1}')
address="$head_ip:$PORT"

srun --nodes=1 --ntasks=1 -w "$head" \
  "$RAY" start --head --node-ip-address="$head_ip" --port="$PORT" \
  --num-cpus="$SLURM_CPUS_PER_TASK" --resources="$RESOURCES" --block &
sleep 20
for node in "${nodes[@]:1}"; do
  srun --nodes=1 --ntasks=1 -w "$node" \
    "$RAY" start --address="$address" --num-cpus="$SLURM_CPUS_PER_TASK" --resources="$RESOURCES" --block &
done
sleep 20

# The driver joins the running cluster (`--ray auto` reads RAY_ADDRESS).
RAY_ADDRESS="$address" "$JAXSS" sweep "$CONFIG" --ray auto "$@"
"$JAXSS" report "out/studies/$(basename "$CONFIG" .toml)"
