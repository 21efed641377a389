#!/usr/bin/env bash
# Debian packages that the tests and the demo need. As root, installs whichever are missing;
# otherwise prints the apt-get line to run and carries on (tests that need them will then fail
# with the missing library's name).
set -euo pipefail
packages=(
  libegl1 libegl-mesa0 libgl1-mesa-dri libgles2   # MuJoCo headless rendering (MUJOCO_GL=egl, Mesa)
  chromium                                        # the web operator's browser tests (Playwright drives /usr/bin/chromium)
  systemd                                         # systemd-analyze verify/security in the unit tests
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -eq 0 ]; then
  echo "system-deps: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "system-deps: missing Debian packages: ${missing[*]}" >&2
  echo "system-deps: run: sudo apt-get install -y ${missing[*]}" >&2
fi
