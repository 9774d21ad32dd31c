# Main-board firmware (Arduino Mega 2560) and its simavr harness.
#   make                 ELF + HEX in build/ (the message table is generated from hardware/protocol.py)
#   make flash PORT=/dev/ttyACM0   flash with avrdude (the Mega's stk500v2 bootloader, 115200)
#   make sim             the simulation harness build/delta-sim
#   make size            flash and RAM use
# Debian packages: gcc-avr avr-libc binutils-avr (firmware), simavr libsimavr-dev
# libsimavrparts1 (harness), avrdude (flashing).

BUILD    ?= build
MCU      ?= atmega2560
F_CPU    ?= 16000000
PORT     ?= /dev/ttyACM0
PYTHON   ?= python3
CONFIG   ?=
PROTOCOL := ../protocol.py

CC       := avr-gcc
OBJCOPY  := avr-objcopy
SIZE     := avr-size
CFLAGS   := -mmcu=$(MCU) -DF_CPU=$(F_CPU)UL -O2 -std=gnu99 -Wall -Wextra -Wno-unused-parameter \
            -ffunction-sections -fdata-sections -fshort-enums -I$(BUILD) -Isrc \
            -I/usr/include/simavr/avr $(CONFIG)
LDFLAGS  := -mmcu=$(MCU) -Wl,--gc-sections -Wl,-Map,$(BUILD)/firmware.map
# keep the simavr MCU section (AVR_MCU) in the ELF
LDFLAGS  += -Wl,--undefined=_mmcu,--section-start=.mmcu=0x910000

SRCS     := main.c frame.c session.c dispatch.c stepper.c fault.c board_atmega2560.c
OBJS     := $(SRCS:%.c=$(BUILD)/%.o)
HDRS     := $(wildcard src/*.h) src/crc_table.inc $(BUILD)/msgtable.h

SIM_CFLAGS := -O2 -Wall -Wextra -Wno-unused-parameter -I/usr/include/simavr
SIM_LIBS   := -lsimavr -lsimavrparts -lpthread -lutil

.PHONY: all flash sim size clean
all: $(BUILD)/firmware.elf $(BUILD)/firmware.hex

$(BUILD):
	mkdir -p $(BUILD)

$(BUILD)/msgtable.h: $(PROTOCOL) gen_msgtable.py | $(BUILD)
	$(PYTHON) gen_msgtable.py $(PROTOCOL) $@

$(BUILD)/%.o: src/%.c $(HDRS) | $(BUILD)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/firmware.elf: $(OBJS)
	$(CC) $(LDFLAGS) $(OBJS) -lm -o $@

$(BUILD)/firmware.hex: $(BUILD)/firmware.elf
	$(OBJCOPY) -O ihex -R .eeprom -R .mmcu $< $@

size: $(BUILD)/firmware.elf
	$(SIZE) --format=avr --mcu=$(MCU) $<

flash: $(BUILD)/firmware.hex
	avrdude -p m2560 -c stk500v2 -P $(PORT) -b 115200 -D -U flash:w:$<:i

sim: $(BUILD)/delta-sim

$(BUILD)/delta-sim: sim/harness.c | $(BUILD)
	cc $(SIM_CFLAGS) $< -o $@ $(SIM_LIBS)

clean:
	rm -rf $(BUILD)
