#!/usr/bin/env bash
# Installs bpc's build dependencies (Debian/Ubuntu apt packages) when they are missing.
#   ./scripts/setup.sh            C++ build + tests + benchmarks
#   ./scripts/setup.sh --python   also the Python reference / training stack (torch, numpy, matplotlib) and
#                                 WordNet (wordnet-base: tools/bpc_ref/wordmap.py, the word map of a model)
# Idempotent: returns at once when everything is installed. Uses sudo only when not root.
set -euo pipefail

packages=(build-essential cmake libeigen3-dev libglm-dev nlohmann-json3-dev libgtest-dev libgmock-dev
          libbenchmark-dev zlib1g-dev)
for arg in "$@"; do
  case "$arg" in
    --python) packages+=(python3-torch python3-numpy libopenblas0-pthread python3-matplotlib wordnet-base) ;;
    -h|--help) sed -n '2,7p' "$0"; exit 0 ;;
    *) echo "setup.sh: unknown option $arg (use --python or --help)" >&2; exit 2 ;;
  esac
done

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup.sh: all ${#packages[@]} packages are installed"
  exit 0
fi

if [ "$(id -u)" -eq 0 ]; then sudo=(); else sudo=(sudo); fi
echo "setup.sh: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${sudo[@]}" apt-get update
"${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${missing[@]}"
