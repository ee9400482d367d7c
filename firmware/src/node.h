/*
 * node.h - the protocol side of a motor node (docs/protocol.md sections 3-5): the byte-wise
 * receiver, the Disabled / Enabled / Fault state machine, the command watchdog, replies.
 *
 * Plain C on top of hal.h: the same file runs on the chip and in the host unit test
 * (test/test_node.c) with a fake HAL.
 */
#ifndef ANAT_NODE_H
#define ANAT_NODE_H

#include <stdint.h>

#define NODE_FW_VERSION 0x0200 /* major << 8 | minor: 2.0 speaks protocol version 2 */

/* EEPROM layout of the node identity (written by a configuration tool or the simulator):
 *   0: address (1..254)        1: ~address
 *   2: populated channels (1..2) 3: ~channels
 * A byte pair that does not check falls back to: address = 1 + straps (PA4..PA7),
 * channels = 2. */
#define NODE_EE_ADDR 0
#define NODE_EE_CHANNELS 2

enum { NODE_DISABLED = 0, NODE_ENABLED = 1, NODE_FAULT = 2 };

/* Reads the identity, starts Disabled with the default configuration. */
void node_init(void);
/* (hal.h) node_rx_isr(b): one received byte, from the UART receive interrupt. */
/* Non-zero while a received frame waits for node_poll. */
extern volatile uint8_t node_pending;
/* Main loop: act on the frame the receive interrupt completed, if any, and reply. */
void node_poll(void);

/* Introspection for tests. */
uint8_t node_address(void);
uint8_t node_state(void);
uint16_t node_status(void);

#endif
