#!/usr/bin/env bash
# Create ./.venv with qdsega-torch (editable) and its extras (QDSEGA_EXTRAS, default "dev,ray,gym,peers":
# the test tools, Ray, Gymnasium with Stable-Baselines3, EvoTorch for recipes/peers.py), reusing a
# torch that is already installed instead of downloading another (a plain `pip install torch` on a
# CPU machine pulls a multi-GB CUDA build).
#   1. .venv already has torch          -> keep it
#   2. the base python3 has torch       -> the venv sees it (--system-site-packages)
#   3. otherwise                        -> pip install "$TORCH_SPEC" (default torch==2.13.0; pip takes
#                                          a wheel from its find-links when one lies on disk; set
#                                          PIP_INDEX_URL / TORCH_SPEC to pick a CPU build elsewhere)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
TORCH_SPEC=${TORCH_SPEC:-torch==2.13.0}

if [ ! -x .venv/bin/python ]; then
  if "$PY" -c "import torch" >/dev/null 2>&1; then
    echo "setup: reusing the torch of $PY ($("$PY" -c 'import torch; print(torch.__version__)'))"
    "$PY" -m venv --system-site-packages .venv
  else
    "$PY" -m venv .venv
  fi
fi
PIP=(.venv/bin/python -m pip -q --disable-pip-version-check)
if ! .venv/bin/python -c "import torch" >/dev/null 2>&1; then
  echo "setup: installing $TORCH_SPEC"
  "${PIP[@]}" install "$TORCH_SPEC" 2> >(grep -v "^WARNING: Location" >&2)
fi
echo "setup: torch $(.venv/bin/python -W ignore -c 'import torch; print(torch.__version__)')"
# torch is now satisfied, so this installs only the rest (torchrl, tensordict, pybullet, ...)
"${PIP[@]}" install -e ".[${QDSEGA_EXTRAS:-dev,ray,gym,peers}]" 2> >(grep -v "^WARNING: Location" >&2)
echo "setup: done (.venv)"
