#!/usr/bin/env bash
# Idempotent set-up: system library for Open3D, a virtual environment, CPU PyTorch 2.13.0
# (installed before the package so that no CUDA build is pulled), then aom_torch with its
# development extras. Re-running it only re-installs what changed.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${AOM_VENV:-.venv}
PY=${PYTHON:-python3}

SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
APT_UPDATED=0
apt_install() {
  if [ "$APT_UPDATED" = 0 ]; then $SUDO apt-get update -qq; APT_UPDATED=1; fi
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "$@" >/dev/null
}

if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  echo "[setup] installing libusb-1.0-0 (needed by Open3D) with apt"
  apt_install libusb-1.0-0 libgomp1
fi

# Test entry point only (make test sets AOM_SETUP_TEST=1): headless Chromium, which the test of
# `aom report` uses to take a screenshot of the page. apt runs in the background while pip works.
CHROMIUM_PID=""
CHROMIUM_LOG="${TMPDIR:-/tmp}/aom-setup-chromium.log"
if [ "${AOM_SETUP_TEST:-0}" = "1" ] && ! command -v chromium >/dev/null 2>&1; then
  echo "[setup] installing chromium (headless screenshot of aom report in the tests) with apt, in the background"
  ( apt_install chromium ) > "$CHROMIUM_LOG" 2>&1 &
  CHROMIUM_PID=$!
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating virtual environment $VENV"
  "$PY" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)

if ! "$VENV/bin/python" -c 'import torch, sys; sys.exit(0 if torch.__version__.startswith("2.13.0") else 1)' 2>/dev/null; then
  echo "[setup] installing torch==2.13.0 (CPU)"
  "${PIP[@]}" install torch==2.13.0
fi

stamp="$VENV/.aom-installed"
want="$(cat pyproject.toml | sha256sum | cut -c1-16)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ] || ! "$VENV/bin/python" -c 'import aom_torch' 2>/dev/null; then
  echo "[setup] installing aom_torch and its extras"
  if ! "${PIP[@]}" install -e ".[dev,train,onnx,ros,viz,fast]" > "$VENV/pip-install.log" 2>&1; then
    grep -v '^WARNING: Location' "$VENV/pip-install.log" | tail -30
    echo "[setup] pip install failed (full log: $VENV/pip-install.log)"; exit 1
  fi
  "$VENV/bin/python" -c 'import aom_torch, open3d, torch, kornia' 
  echo "$want" > "$stamp"
fi
if [ -n "$CHROMIUM_PID" ]; then
  if ! wait "$CHROMIUM_PID"; then
    tail -20 "$CHROMIUM_LOG"; echo "[setup] apt-get install chromium failed (log: $CHROMIUM_LOG)"; exit 1
  fi
fi
# compile the numba kernels once (cached on disk; about 10 s the first time, 2 s after)
"$VENV/bin/python" -m aom_torch.core.jit
echo "[setup] ready: $VENV (torch $("$VENV/bin/python" -c 'import torch; print(torch.__version__)'))"
