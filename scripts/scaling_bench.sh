#!/usr/bin/env bash
# Episodes per hour on this machine: the process pool (2 workers) and Ray (1 and 2 actors)
# on the same protocol and seeds (default eval/smoke.yaml, 8 episodes). Prints the
# Markdown table of docs/scaling.md. Run it on an idle machine: the load is printed.
#   scripts/scaling_bench.sh [--protocol eval/smoke.yaml] [--only "ray, 2 actors"]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
python="${NESY_PYTHON:-$root/.venv/bin/python}"
export MS_SKIP_ASSET_DOWNLOAD_PROMPT=1
if [ -z "${MS_ASSET_DIR:-}" ] && [ -d "$root/../shared/maniskill_assets" ]; then
  export MS_ASSET_DIR="$(cd "$root/../shared/maniskill_assets" && pwd)"
fi
exec "$python" -m nesy_maniskill.jobs.cli bench scaling "$@"
