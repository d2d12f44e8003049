#!/usr/bin/env bash
# Idempotent set-up of the OpenSees peer (openseespy from PyPI) in its own venv, .venvs/opensees.
# openseespy's binary links against the system BLAS and LAPACK: on Debian/Ubuntu install
# libblas3 and liblapack3 first (apt-get install -y libblas3 liblapack3); this script does so when
# it runs as root and they are missing.
# Usage: bash benchmarks/peers/setup_opensees.sh      (delete .venvs/opensees to rebuild it)
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
V="$HERE/.venvs/opensees"
PY="${PYTHON:-python3}"

if command -v dpkg >/dev/null && ! dpkg -s libblas3 liblapack3 >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && apt-get install -y -qq libblas3 liblapack3
  else
    echo "[opensees] install libblas3 and liblapack3 (apt-get) first" >&2
    exit 1
  fi
fi
if [ -x "$V/bin/python" ] && "$V/bin/python" -c "import openseespy.opensees" 2>/dev/null; then
  echo "[opensees] venv ready: openseespy $("$V/bin/pip" show openseespy | sed -n 's/^Version: //p')"
  exit 0
fi
echo "[opensees] creating venv"
mkdir -p "$HERE/.venvs"
"$PY" -m venv "$V"
"$V/bin/pip" install -q --upgrade pip
"$V/bin/pip" install -q openseespy numpy
"$V/bin/python" -c "import openseespy.opensees as ops; print('[opensees] openseespy ok')"
