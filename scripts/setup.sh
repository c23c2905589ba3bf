#!/usr/bin/env bash
# Check the system packages, then create the virtual environment .venv (or $1) and install the
# project into it, once (again when pyproject.toml is newer).
# torch is pinned to the CPU wheel (torch==2.13.0) so that no multi-GB CUDA build is pulled.
set -euo pipefail
venv="${1:-.venv}"
stamp="$venv/.installed"

# System libraries: Open3D needs libusb-1.0 (and libgomp) at import time. Debian's chromium is for the
# report's browser test (tests/test_report_browser.py: it fails in CI without it, skips elsewhere).
# ldconfig is read once, into a variable: `ldconfig -p | grep -q` can fail under pipefail (grep quits at the
# first match, ldconfig gets SIGPIPE) and would call a present library missing, and apt-get each time.
libraries="$(ldconfig -p 2>/dev/null || true)"
missing=()
for lib in libusb-1.0.so.0:libusb-1.0-0 libgomp.so.1:libgomp1; do
  grep -qF "${lib%%:*}" <<<"$libraries" || missing+=("${lib##*:}")
done
optional=()
[ -x /usr/bin/chromium ] || optional+=(chromium)
if [ ${#missing[@]} -gt 0 ] || [ ${#optional[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing system packages: ${missing[*]} ${optional[*]}"
    # A fresh machine's unattended upgrades (or a second setup) may hold dpkg's lock: wait for it.
    wait_lock=(-o DPkg::Lock::Timeout=600)
    apt-get "${wait_lock[@]}" update -qq \
      && DEBIAN_FRONTEND=noninteractive apt-get "${wait_lock[@]}" install -y -qq "${missing[@]}" "${optional[@]}" >/dev/null
  elif [ ${#missing[@]} -gt 0 ]; then
    echo "setup: missing system packages, install them first: sudo apt-get install ${missing[*]} ${optional[*]}" >&2
    exit 1
  else
    echo "setup: no /usr/bin/chromium: the report's browser test skips (fails with CI=true); sudo apt-get install chromium" >&2
  fi
fi

if [ -f "$stamp" ] && [ "$stamp" -nt pyproject.toml ]; then exit 0; fi
python3 -m venv "$venv"
"$venv/bin/python" -m pip install -q --upgrade pip 2>&1 | grep -v "^WARNING: Location" || true
# One resolve: the CPU wheel torch==2.13.0 pinned beside the project (its torch>= requirement is met by it).
"$venv/bin/pip" install -q torch==2.13.0 -e ".[dev,deploy]" 2>&1 | grep -v "^WARNING: Location" || true
version="$("$venv/bin/python" -c "import open3d, cv2, dvc, hydra, torch; print(torch.__version__)")" \
  || { echo "setup: the install is broken" >&2; exit 1; }
touch "$stamp"
echo "setup: $venv ready (torch $version)"
