# ANAT motor-node firmware (ATmega16 @ 16 MHz), its host-side tests and the simavr harness.
#
#   make          firmware: build/anat_node.elf (+ .hex), prints flash / RAM use
#   make test     host gcc: protocol codec against ../crates/anat-protocol/tests/data/vectors.txt,
#                 node logic, the simulator's LS7366R model
#   make sim      the simulation harness build/anat_sim (links the ANAT plant of the Rust
#                 crates, crates/anat-plant-ffi, which it builds with cargo --release)
#   make check    everything above + the tests in the simulated chip (installs the
#                 toolchain with apt-get when missing and we are root on Debian), then
#                 `make hostloop`: `anat run` through the simulated firmware (cargo test)

MCU      := atmega16
F_CPU    := 16000000UL
BUILD    := build
AVRCC    ?= avr-gcc
AVRSIZE  ?= avr-size
AVROBJCOPY ?= avr-objcopy
CC       ?= gcc
VECTORS  ?= ../crates/anat-protocol/tests/data/vectors.txt

FW_SRC   := src/main.c src/node.c src/protocol.c src/hal_avr.c
FW_HDR   := $(wildcard src/*.h)
# ENCODER=ls7366r (default): two LS7366R counters on the SPI; ENCODER=int: the former
# INT0/INT1 x2 decoder, kept to show what it misses (make encoder-int-decoder).
ENCODER  ?= ls7366r
ifeq ($(ENCODER),int)
ENC_FLAGS := -DENC_INT_DECODER
else ifneq ($(ENCODER),ls7366r)
$(error ENCODER=$(ENCODER): use ls7366r or int)
endif
AVRFLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu99 -Wall -Wextra -Werror \
            -ffunction-sections -fdata-sections -fshort-enums -flto $(ENC_FLAGS)
AVRLDFLAGS := -Wl,--gc-sections

HOSTFLAGS := -std=c99 -O2 -g -Wall -Wextra -Werror -Isrc
SIM_CFLAGS := -std=gnu99 -O2 -g -Wall -Wextra -Isrc -Isim $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr)
SIM_LIBS  := $(shell pkg-config --libs --static simavr 2>/dev/null || echo -lsimavr -lelf -lz) -lutil -lm

# The ANAT plant for `anat_sim --plant anat`: a Rust static library. cargo knows whether it is
# up to date, so it is asked every time (the library's time stamp changes only when rebuilt).
# The same target directory as the rest of the workspace (CARGO_TARGET_DIR, else ../target).
CARGO    ?= cargo
CARGO_TARGET_DIR ?= ../target
PLANT_TARGET := $(abspath $(CARGO_TARGET_DIR))
PLANT_LIB := $(PLANT_TARGET)/release/libanat_plant_ffi.a
# what the Rust standard library needs (cargo rustc -- --print native-static-libs)
PLANT_SYSLIBS := -lgcc_s -lutil -lrt -lpthread -lm -ldl

# flash 16 KiB, SRAM 1 KiB: keep a margin (the stack lives above .data + .bss)
FLASH_LIMIT := 14336
RAM_LIMIT   := 768

.PHONY: all firmware test sim check clean size toolchain hostloop hostloop-1khz encoder-int-decoder FORCE
all: firmware

firmware: $(BUILD)/anat_node.elf $(BUILD)/anat_node.hex size

$(BUILD):
	mkdir -p $(BUILD)

$(BUILD)/anat_node.elf: $(FW_SRC) $(FW_HDR) Makefile | $(BUILD)
	$(AVRCC) $(AVRFLAGS) $(AVRLDFLAGS) -o $@ $(FW_SRC)

$(BUILD)/anat_node.hex: $(BUILD)/anat_node.elf
	$(AVROBJCOPY) -O ihex -R .eeprom $< $@

size: $(BUILD)/anat_node.elf
	@$(AVRSIZE) -A $< | awk -v fl=$(FLASH_LIMIT) -v rl=$(RAM_LIMIT) ' \
	  $$1==".text"{t=$$2} $$1==".data"{d=$$2} $$1==".bss"{b=$$2} $$1==".noinit"{n=$$2} \
	  END{ f=t+d; r=d+b+n; \
	       printf "anat_node.elf: flash %d B of 16384 (%.1f%%), RAM %d B of 1024 (%.1f%%) static (.data %d + .bss %d)\n", \
	              f, 100*f/16384, r, 100*r/1024, d, b+n; \
	       if (f > fl || r > rl) { printf "over budget: flash limit %d, RAM limit %d\n", fl, rl; exit 1 } }'

# ---------------------------------------------------------------- host tests
$(BUILD)/test_protocol: test/test_protocol.c src/protocol.c src/protocol.h | $(BUILD)
	$(CC) $(HOSTFLAGS) -o $@ test/test_protocol.c src/protocol.c

$(BUILD)/test_node: test/test_node.c src/node.c src/node.h src/protocol.c src/protocol.h src/hal.h | $(BUILD)
	$(CC) $(HOSTFLAGS) -o $@ test/test_node.c src/node.c src/protocol.c

$(BUILD)/test_ls7366r: test/test_ls7366r.c sim/ls7366r.c sim/ls7366r.h | $(BUILD)
	$(CC) $(HOSTFLAGS) -Isim -o $@ test/test_ls7366r.c sim/ls7366r.c

test: $(BUILD)/test_protocol $(BUILD)/test_node $(BUILD)/test_ls7366r
	$(BUILD)/test_protocol $(VECTORS)
	$(BUILD)/test_node
	$(BUILD)/test_ls7366r

# ---------------------------------------------------------------- simulation
$(PLANT_LIB): FORCE
	CARGO_TARGET_DIR=$(PLANT_TARGET) $(CARGO) build --release -q -p anat-plant-ffi --manifest-path ../Cargo.toml

$(BUILD)/anat_sim: sim/anat_sim.c sim/motor.c sim/motor.h sim/ls7366r.c sim/ls7366r.h sim/anat_plant.h src/protocol.c src/protocol.h $(PLANT_LIB) | $(BUILD)
	$(CC) $(SIM_CFLAGS) -o $@ sim/anat_sim.c sim/motor.c sim/ls7366r.c src/protocol.c $(PLANT_LIB) $(SIM_LIBS) $(PLANT_SYSLIBS)

$(BUILD)/sim_tests: test/sim_tests.c test/simlink.c test/simlink.h src/protocol.c src/protocol.h | $(BUILD)
	$(CC) $(HOSTFLAGS) -D_GNU_SOURCE -Itest -o $@ test/sim_tests.c test/simlink.c src/protocol.c -lm

sim: $(BUILD)/anat_sim

toolchain:
	@sh test/ensure_toolchain.sh

# Everything: the toolchain check (and install), the firmware, the host tests, the
# simulator and the tests in the simulated chip. Without the AVR tools outside CI only
# the host tests run (test/ensure_toolchain.sh says which are skipped and why).
SIM_SPEED ?= 0.5
check:
	@sh test/ensure_toolchain.sh; rc=$$?; \
	if [ $$rc -eq 1 ]; then exit 1; fi; \
	$(MAKE) --no-print-directory test || exit 1; \
	if [ $$rc -eq 2 ]; then echo "firmware: simulated-chip tests skipped (no AVR toolchain)"; exit 0; fi; \
	$(MAKE) --no-print-directory firmware sim $(BUILD)/sim_tests || exit 1; \
	$(BUILD)/sim_tests --sim $(BUILD)/anat_sim --elf $(BUILD)/anat_node.elf \
	    --vectors $(VECTORS) --speed $(SIM_SPEED) || exit 1; \
	$(MAKE) --no-print-directory encoder-int-decoder || exit 1; \
	$(MAKE) --no-print-directory hostloop

# The encoder test (sim_tests --only encoder: every joint up to its velocity limit) against
# the former INT0/INT1 decoder (make ENCODER=int, in $(BUILD)/int): it must fail, on the
# lift at least, or the test could not tell a decoder that misses edges (~5 s).
encoder-int-decoder: $(BUILD)/anat_sim $(BUILD)/sim_tests
	@$(MAKE) --no-print-directory BUILD=$(BUILD)/int ENCODER=int $(BUILD)/int/anat_node.elf size
	@out=$$($(BUILD)/sim_tests --sim $(BUILD)/anat_sim --elf $(BUILD)/int/anat_node.elf \
	    --only encoder); rc=$$?; echo "$$out" | grep -v '^  sim:'; \
	if [ $$rc -eq 0 ]; then \
	    echo "encoder-int-decoder: the encoder test passed with the INT0/INT1 decoder"; exit 1; fi; \
	if ! echo "$$out" | grep -q 'FAIL.*joint 1:'; then \
	    echo "encoder-int-decoder: the encoder test did not fail on the lift"; exit 1; fi; \
	echo "encoder-int-decoder: the INT0/INT1 decoder fails the encoder test on the lift, as it must"

# `anat run --port` against the firmware on the simulated bus (--plant anat), in lockstep
# (anat_sim --lockstep, anat run --lockstep: the host on the simulator's clock; docs/protocol.md
# section 7): version 1's exchange at 400 Hz against the same run on the Rust emulator, and
# version 2's group exchange at 1 kHz, two laps per law, against the issue's bar
# (tests/firmware_loop.rs, ~2 min; builds the anat binary in release if needed).
hostloop: $(BUILD)/anat_sim $(BUILD)/anat_node.elf
	CARGO_TARGET_DIR=$(PLANT_TARGET) $(CARGO) test --release -q --manifest-path ../Cargo.toml \
	    --test firmware_loop -- --ignored --test-threads=1 --show-output

# The 1 kHz check alone (part of hostloop, so of check).
hostloop-1khz: $(BUILD)/anat_sim $(BUILD)/anat_node.elf
	CARGO_TARGET_DIR=$(PLANT_TARGET) $(CARGO) test --release -q --manifest-path ../Cargo.toml \
	    --test firmware_loop -- --ignored --exact firmware_holds_1khz_like_the_simulation \
	    --test-threads=1 --show-output

clean:
	rm -rf $(BUILD)
