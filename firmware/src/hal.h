/*
 * hal.h - the ATmega16 peripherals of a motor node, as the node logic sees them.
 *
 * Implemented by hal_avr.c on the chip; the host unit tests provide a fake.
 * Nothing here knows about the protocol.
 */
#ifndef ANAT_HAL_H
#define ANAT_HAL_H

#include <stdint.h>

/* Set up clocks, pins, UART, PWM, encoders, ADC and the 1 kHz tick; enables interrupts. */
void hal_init(void);

/* ---- UART (interrupt-driven rings) ---- */
/* Next received byte, or -1 when the receive ring is empty. */
int16_t hal_uart_getc(void);
/* Free space in the transmit ring. */
uint8_t hal_uart_tx_free(void);
/* Queue n bytes for transmission; returns 0 (and queues nothing) if they do not fit. */
uint8_t hal_uart_write(const uint8_t *p, uint8_t n);
/* Bytes lost on reception since start (framing error, hardware overrun, ring full). */
uint16_t hal_uart_rx_errors(void);

/* ---- H-bridges ---- */
/* Signed duty in [-HAL_DUTY_MAX, HAL_DUTY_MAX] (clamped); enables the bridge. */
#define HAL_DUTY_MAX 400
void hal_pwm_set(uint8_t ch, int16_t duty);
/* Duty 0 and bridge enable low on every channel (coast). Safe from any context. */
void hal_pwm_all_off(void);

/* ---- encoders (x2 decoding, counts of channel-A edges, signed) ---- */
int32_t hal_enc_read(uint8_t ch);
void hal_enc_write(uint8_t ch, int32_t value);

/* ---- current sensors ---- */
/* Motor current of channel ch in mA: mean of the last 4 conversions (~0.8 ms), minus the
 * zero offset calibrated at start-up with the bridges off. Sign follows the drive. */
int16_t hal_current_ma(uint8_t ch);
/* Over-current trip level in mA (0 = off): the ADC interrupt calls node_overcurrent_isr(ch)
 * once |current| has exceeded it on every conversion for >= 1 ms. */
void hal_set_current_limit(uint8_t ch, uint16_t limit_ma);
/* Called by the HAL from the ADC interrupt (defined by the node logic). */
void node_overcurrent_isr(uint8_t ch);
/* 1 while the H-bridge fault input (shared, active low) is asserted. */
uint8_t hal_driver_fault(void);

/* ---- time ---- */
/* Milliseconds since reset (wraps after 49 days). */
uint32_t hal_millis(void);
/* Microseconds since reset, 4 us resolution (wraps after 71.6 min). */
uint32_t hal_micros(void);

/* ---- configuration storage ---- */
/* Address straps PA4..PA7 (0..15). */
uint8_t hal_addr_straps(void);
uint8_t hal_eeprom_read(uint16_t addr);
void hal_eeprom_write(uint16_t addr, uint8_t v);

/* ---- misc ---- */
/* Reset cause flags as read from MCUCSR at start-up (bit0 PORF, 1 EXTRF, 2 BORF, 3 WDRF). */
uint8_t hal_reset_cause(void);
void hal_fault_led(uint8_t on);
/* Kick the hardware watchdog (main loop only). */
void hal_wdt_kick(void);
/* Sleep until the next interrupt (returns at once if one is pending). */
void hal_idle(void);

/* Called by the HAL from the 1 kHz tick interrupt (defined by the node logic). */
void node_tick_isr(void);

#endif
