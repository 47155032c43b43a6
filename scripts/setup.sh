#!/usr/bin/env bash
# Set up flyinghand_sym on a fresh Debian machine (as root): the AVR toolchain, simavr, the Arduino
# AVR core, avrdude (flashing), a host C compiler, and the Python package with its test and notebook extras.
set -euo pipefail
cd "$(dirname "$0")/.."
export DEBIAN_FRONTEND=noninteractive
need=()
for pkg in gcc make gcc-avr avr-libc binutils-avr simavr libsimavr-dev arduino-core-avr avrdude; do
  dpkg-query -W -f '${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  echo "[setup] apt-get install ${need[*]}"
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi
echo "[setup] pip install -e .[test]"
python -m pip install -q --disable-pip-version-check -e ".[test]"
echo "[setup] done: $(avr-gcc -dumpversion | sed 's/^/avr-gcc /'), $(python -c 'import casadi, control, sympy; print("casadi", casadi.__version__, "control", control.__version__, "sympy", sympy.__version__)')"
