/*
 * hal.h - the ATmega16 peripherals of a motor node, as the node logic sees them.
 *
 * Implemented by hal_avr.c on the chip; the host unit tests provide a fake.
 * Nothing here knows about the protocol.
 */
#ifndef ANAT_HAL_H
#define ANAT_HAL_H

#include <stdint.h>

/* Set up clocks, pins, UART, PWM, encoders, ADC and the tick; enables interrupts. */
void hal_init(void);

/* ---- UART ---- */
/* Reception: the receive interrupt only queues each byte (and marks the time of each
 * delimiter); the main loop takes them with hal_rx_get and hands them to node_rx_isr
 * (defined by the node logic, named for where it ran in version 1), which COBS-decodes
 * frames as they arrive. When it returns a buffer, the caller opens a transmission from
 * it at once (hal_tx_open), or, with node_rx_slot set, arms it for its slot
 * (hal_tx_arm). */
const uint8_t *node_rx_isr(uint8_t b, uint8_t *fill);
/* Set by node_rx_isr with a returned buffer: 0 = open the reply at once; else arm it to
 * open this many 4 us ticks after the delimiter (a SyncDuty's slot, protocol section 7). */
extern volatile uint8_t node_rx_slot;
/* The next received byte into *b: 1, or 0 if none is waiting. On the chip an inline
 * read of the interrupt's ring (it runs for every byte, 2 Mbaud: keep it short). */
#if defined(__AVR__)
#define HAL_RX_RING 64 /* bytes, a power of two: 320 us of line at 2 Mbaud */
extern uint8_t hal_rx_ring[HAL_RX_RING];
extern volatile uint8_t hal_rx_head;
extern uint8_t hal_rx_tail, hal_rx_delims_taken;
static inline __attribute__((always_inline)) uint8_t hal_rx_get(uint8_t *b)
{
    uint8_t t = hal_rx_tail;
    if (t == hal_rx_head)
        return 0;
    uint8_t c = hal_rx_ring[t];
    hal_rx_tail = (uint8_t)((t + 1) & (HAL_RX_RING - 1));
    if (c == 0)
        hal_rx_delims_taken++;
    *b = c;
    return 1;
}
/* Polled reception (node_rx_frame, in the receive interrupt): at 2 Mbaud the receive
 * interrupt and the decoder together need more than the 80 cycles a byte lasts, the
 * decoder alone fewer. So at a candidate's first byte, if the main loop is asleep and no
 * reply is going out, the interrupt calls node_rx_frame, which takes the ring's bytes and
 * then the rest of the frame straight from the UART with hal_rx_poll, as the interrupt
 * would (a delimiter restarts Timer0 for the reply slot), waiting up to ~3 byte times for
 * each byte. With nothing else running no byte is late (the UART holds two); every other
 * interrupt waits at most one frame, 33 bytes (~170 us). */
void node_rx_frame(void) __attribute__((used, noinline));
#include <avr/io.h>
extern volatile uint16_t hal_rx_errors;
extern volatile uint8_t hal_rx_delims;
extern uint8_t hal_rx_inframe;
static inline __attribute__((always_inline)) uint8_t hal_rx_poll(uint8_t *b)
{
    uint8_t spin = 48; /* ~5 cycles each: 240 cycles, 3 byte times */
    while (!(UCSRA & (1 << RXC)))
        if (!--spin)
            return 0;
    uint8_t st = UCSRA, c = UDR;
    if (st & ((1 << FE) | (1 << DOR)))
        hal_rx_errors++;
    if (c == 0) {
        TCNT0 = 0; /* the slot's time reference, as the interrupt sets it */
        TIFR = (1 << TOV0);
        SFIOR |= (1 << PSR10);
        hal_rx_delims++;
        hal_rx_delims_taken++;
        hal_rx_inframe = 0;
    }
    *b = c;
    return 1;
}
#else
uint8_t hal_rx_get(uint8_t *b);
uint8_t hal_rx_poll(uint8_t *b);
#endif
/* As hal_tx_open, but the transmission starts `ticks` x 4 us after the last delimiter
 * received, if that delimiter is the one just taken and the time has not passed yet;
 * otherwise the reply is written and closed as usual but never sent. */
void hal_tx_arm(const uint8_t *buf, uint8_t fill, uint8_t ticks);
/* Transmission of one reply, straight from the caller's buffer (no copy). hal_tx_open
 * takes the bus (RS-485 driver on) and starts at once with a 0x00; then it sends buf[i]
 * for every i below the count given by hal_tx_avail (which only grows), and until the
 * first of them is available it keeps the line busy with up to `fill` more 0x00 (idle
 * fill between frames). hal_tx_close: nothing follows the bytes made available; the
 * driver is released after the last stop bit. buf must stay untouched until then. */
void hal_tx_open(const uint8_t *buf, uint8_t fill);
void hal_tx_avail(uint8_t n);
void hal_tx_close(void);
/* 1 from hal_tx_open until the last byte has been handed to the UART. */
uint8_t hal_tx_busy(void);
/* The same as a variable (0 = idle), for node_rx_isr, which must not call functions. */
extern volatile uint8_t hal_tx_state;
/* Bytes received with a framing error or a hardware overrun since start. */
uint16_t hal_uart_rx_errors(void);

/* ---- H-bridges ---- */
/* Signed duty in [-HAL_DUTY_MAX, HAL_DUTY_MAX] (clamped); enables the bridge. */
#define HAL_DUTY_MAX 1000
void hal_pwm_set(uint8_t ch, int16_t duty);
/* Duty 0 and bridge enable low on every channel (coast). Safe from any context. */
void hal_pwm_all_off(void);

/* ---- encoders (quadrature counts, signed, wrapping mod 2^32) ---- */
/* Samples every encoder at one instant (board.h: both LS7366R counters latch their count
 * into their output register on one LOAD OTR) and returns hal_micros() of that instant. */
uint32_t hal_enc_latch(void);
/* Channel ch's count as of the last hal_enc_latch. */
int32_t hal_enc_read(uint8_t ch);
/* Channels (bit ch) whose counter did not read its configuration back at start-up (absent,
 * unpowered, a broken SPI line): their counts mean nothing, the node flags its States. */
uint8_t hal_enc_faults(void);

/* ---- current sensors ---- */
/* Motor current of channel ch in mA: exponential mean of the conversions (time constant
 * 4 conversions = 0.83 ms), minus the
 * zero offset calibrated at start-up with the bridges off. Sign follows the drive. */
int16_t hal_current_ma(uint8_t ch);
/* Over-current trip level in mA (0 = off): once |current| has exceeded it on every
 * conversion for >= 1 ms, node_overcurrent_isr(ch) is called from the next tick. */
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
/* Sleep until *pending is non-zero (tested with interrupts off, so a wake-up cannot be
 * lost between the test and the sleep) or 8 ms have passed; at once if it is already. */
void hal_idle_unless(const volatile uint8_t *pending);

/* Called by the HAL from the tick interrupt, HAL_TICK_HZ times a second (defined by the
 * node logic). */
#define HAL_TICK_HZ 2000u
void node_tick_isr(void);

#endif
