#!/usr/bin/env bash
# Make sure a headless Chromium is available for the UR5 browser tests (`make test` runs this).
# Found: $LATENTPI_CHROMIUM, or chromium / chromium-browser / google-chrome on PATH. Otherwise
# install Debian's `chromium` with apt-get, as root or through passwordless sudo; if neither is
# possible, stop at once with the exact command to run.
set -euo pipefail
if [ -n "${LATENTPI_CHROMIUM:-}" ]; then
  if [ -x "$LATENTPI_CHROMIUM" ]; then exit 0; fi
  echo "ensure_chromium: \$LATENTPI_CHROMIUM=$LATENTPI_CHROMIUM is not an executable file" >&2; exit 1
fi
for candidate in chromium chromium-browser google-chrome google-chrome-stable; do
  if command -v "$candidate" >/dev/null 2>&1; then exit 0; fi
done
install_cmd="apt-get update -qq && apt-get install -y -qq --no-install-recommends chromium"
if ! command -v apt-get >/dev/null 2>&1; then
  echo "ensure_chromium: no Chromium found and no apt-get here. Install Chromium (or Chrome) with your" >&2
  echo "  package manager, or set LATENTPI_CHROMIUM=/path/to/chromium, then run make test again." >&2
  exit 1
fi
if [ "$(id -u)" -eq 0 ]; then
  sudo=""
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
  sudo="sudo -n"
else
  echo "ensure_chromium: the UR5 browser tests need headless Chromium, and none was found." >&2
  echo "  Install it with:  sudo sh -c '$install_cmd'" >&2
  echo "  (or set LATENTPI_CHROMIUM=/path/to/chromium), then run make test again." >&2
  exit 1
fi
echo "ensure_chromium: no Chromium found; installing Debian's chromium (about a minute)"
start=$(date +%s)
log=$(mktemp "${TMPDIR:-/tmp}/ensure_chromium.XXXXXX.log")
if ! DEBIAN_FRONTEND=noninteractive $sudo sh -c "$install_cmd" >"$log" 2>&1; then
  tail -n 20 "$log" >&2
  echo "ensure_chromium: installing chromium failed (full log: $log). Run by hand:  sudo sh -c '$install_cmd'" >&2
  exit 1
fi
rm -f "$log"
echo "ensure_chromium: $(chromium --version 2>/dev/null || echo chromium) installed in $(( $(date +%s) - start )) s"
