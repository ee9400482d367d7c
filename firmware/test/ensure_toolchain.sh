#!/bin/sh
# Make sure the AVR toolchain and simavr are there for `make check`.
#   present                      -> exit 0
#   missing, root on Debian/apt  -> apt-get install gcc-avr avr-libc simavr libsimavr-dev (+ libelf-dev, pkg-config)
#   missing otherwise            -> say which tests cannot run and why; exit 1 when CI=true, else 2
#                                   (the Makefile then runs only the host tests)
need=""
command -v avr-gcc >/dev/null 2>&1 || need="$need gcc-avr"
[ -f /usr/lib/avr/include/avr/io.h ] || [ -f /usr/avr/include/avr/io.h ] || need="$need avr-libc"
command -v avr-size >/dev/null 2>&1 || need="$need binutils-avr"
[ -f /usr/include/simavr/sim_avr.h ] || need="$need libsimavr-dev simavr"
pkg-config --exists libelf 2>/dev/null || [ -f /usr/include/libelf.h ] || need="$need libelf-dev"
command -v pkg-config >/dev/null 2>&1 || need="$need pkg-config"
[ -z "$need" ] && exit 0

if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "firmware: installing$need (apt-get)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null 2>&1 || true
    if apt-get install -y -qq gcc-avr avr-libc binutils-avr simavr libsimavr-dev libelf-dev pkg-config >/dev/null 2>&1; then
        exit 0
    fi
    echo "firmware: apt-get install failed"
fi
echo "firmware: missing:$need"
echo "firmware: cannot run: the firmware build (avr-gcc, avr-libc), the simulator (simavr,"
echo "          libsimavr-dev, libelf) and so the tests in the simulated chip (vectors over"
echo "          the UART, watchdog, closed loop). Only the host codec and node tests run."
if [ "${CI:-}" = "true" ]; then
    exit 1
fi
exit 2
