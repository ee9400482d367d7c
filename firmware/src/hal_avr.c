/*
 * hal_avr.c - ATmega16 peripheral drivers of a motor node (see board.h for pins).
 *
 * Interrupt sources and what they cost (cycles are for avr-gcc -Os, measured in simavr):
 *   USART_RXC   one per received byte (one per 5 us at 2 Mbaud): ~55 cycles, the byte
 *               into a ring; the main loop decodes (node.c, rx_drain)
 *   USART_UDRE  one per transmitted byte
 *   USART_TXC   end of a transmission: releases the RS-485 driver
 *   (encoders)  none: two LS7366R counters on the SPI count in hardware (below);
 *               with make ENCODER=int, INT0/INT1 once per edge of channel A (x2)
 *   ADC         one per conversion, ~9.6 kHz, alternating the two current channels;
 *               keeps a ~0.8 ms mean per channel and runs the over-current trip
 *   TIMER2_COMP 2 kHz tick: time base and the command watchdog (node_tick_isr)
 *
 * Encoders: two LS7366R counters (SPI) latched together at each State's sampling
 * instant and read back over the SPI (11 bytes, ~40 us of the main loop, no interrupt). The former
 * INT0/INT1 decoder (make ENCODER=int) missed edges above ~0.1 m/s on the lift: an
 * interrupt-driven decoder needs every A edge served before B changes, 1 us at 0.5 m/s.
 */
#include "board.h"
#include "hal.h"

#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <util/atomic.h>

/* ------------------------------------------------------------------ UART */
volatile uint16_t hal_rx_errors; /* framing errors and overruns (the CRC rejects the frame) */
#define rx_errors hal_rx_errors
volatile uint16_t hal_slot_misses; /* armed replies not complete at their slot */
extern volatile uint8_t node_pending;
static const uint8_t *volatile tx_ptr;
static volatile uint8_t tx_avail, tx_sent;
static volatile uint8_t tx_lead;  /* the 0x00 that starts a reply is still to go */
static volatile uint8_t tx_fill;  /* idle-fill zeros allowed before the first byte */
volatile uint8_t hal_tx_state; /* 0 idle, 1 open, 2 closed: drain, then release;
                                  3 armed (opens at its slot), 4 armed and closed,
                                  5 a reply too late for its slot: discarded */
#define tx_state hal_tx_state

/* Receive: the interrupt only stores the byte in a ring and, at a delimiter (0x00),
 * restarts Timer0 (clk/64, 4 us a tick, its prescaler reset) as the time reference of a
 * SyncDuty's reply slot. It wakes the main loop at a candidate's first byte (the main
 * loop then decodes the frame as it comes: node.c, rx_drain), at a delimiter and when the
 * ring is half full. ~55 cycles with the entry and the RETI, of the 80 a byte lasts at
 * 2 Mbaud. Hand-written: avr-gcc would save ~15 registers. */
#define RX_RING HAL_RX_RING
uint8_t hal_rx_ring[RX_RING];
volatile uint8_t hal_rx_head;     /* written by the interrupt */
uint8_t hal_rx_tail;              /* main loop (hal_rx_get) */
volatile uint8_t hal_rx_delims;   /* delimiters received (mod 256), by the interrupt */
uint8_t hal_rx_delims_taken;      /* delimiters handed to the node */
uint8_t hal_rx_inframe;           /* a byte other than 0x00 since the last delimiter */
static volatile uint8_t hal_sleeping; /* the main loop is asleep (hal_idle_unless) */
#define rx_inframe hal_rx_inframe

ISR(USART_RXC_vect, ISR_NAKED)
{
    __asm__ __volatile__(
        "push r24\n\t"
        "in r24, __SREG__\n\t"
        "push r24\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "in r24, %[ucsra]\n\t" /* framing error / overrun: counted (the CRC rejects the frame) */
        "andi r24, %[errmask]\n\t"
        "breq 1f\n\t"
        "lds r30, %[err]\n\t"
        "lds r31, %[err]+1\n\t"
        "adiw r30, 1\n\t"
        "sts %[err], r30\n\t"
        "sts %[err]+1, r31\n\t"
        "1: in r24, %[udr]\n\t"
        "tst r24\n\t" /* idle fill (a 0x00 after a delimiter) is not stored: a */
        "brne 7f\n\t" /* delimiter already taken, and Timer0 restarted */
        "lds r30, %[inframe]\n\t"
        "tst r30\n\t"
        "brne 7f\n\t"
        "out %[tcnt0], r24\n\t"
        "ldi r30, %[tov0]\n\t"
        "out %[tifr], r30\n\t"
        "in r30, %[sfior]\n\t"
        "ori r30, %[psr10]\n\t"
        "out %[sfior], r30\n\t"
        "lds r30, %[delims]\n\t"
        "inc r30\n\t"
        "sts %[delims], r30\n\t"
        "lds r30, %[taken]\n\t"
        "inc r30\n\t"
        "sts %[taken], r30\n\t"
        "rjmp 2f\n\t"
        "7: lds r30, %[head]\n\t"
        "ldi r31, 0\n\t"
        "subi r30, lo8(-(%[ring]))\n\t"
        "sbci r31, hi8(-(%[ring]))\n\t"
        "st Z, r24\n\t"
        "lds r30, %[head]\n\t"
        "inc r30\n\t"
        "andi r30, %[mask]\n\t"
        "lds r31, %[tail]\n\t" /* the ring full (the main loop far behind): the byte is lost */
        "cp r30, r31\n\t"
        "breq 2f\n\t"
        "sts %[head], r30\n\t"
        "sub r30, r31\n\t" /* half full: wake the main loop (a long frame, a flood) */
        "andi r30, %[mask]\n\t"
        "cpi r30, %[half]\n\t"
        "brlo 3f\n\t"
        "ldi r30, 1\n\t"
        "sts %[pending], r30\n\t"
        "3: tst r24\n\t"
        "breq 4f\n\t"
        "lds r30, %[inframe]\n\t" /* a candidate's first byte: wake the main loop */
        "tst r30\n\t"
        "brne 2f\n\t"
        "ldi r30, 1\n\t"
        "sts %[inframe], r30\n\t"
        "sts %[pending], r30\n\t"
        "lds r30, %[sleeping]\n\t" /* it was asleep and no reply is going out: the rest */
        "tst r30\n\t"              /* of the frame is taken here (node_rx_frame) */
        "breq 2f\n\t"
        "lds r30, %[txstate]\n\t"
        "tst r30\n\t"
        "brne 2f\n\t"
        "rjmp 6f\n\t"
        "4: sts %[inframe], r24\n\t" /* a delimiter: wake the main loop */
        "ldi r30, 1\n\t"
        "sts %[pending], r30\n\t"
        "out %[tcnt0], r24\n\t" /* a delimiter: Timer0 from 0, its prescaler reset */
        "ldi r30, %[tov0]\n\t"
        "out %[tifr], r30\n\t"
        "in r30, %[sfior]\n\t"
        "ori r30, %[psr10]\n\t"
        "out %[sfior], r30\n\t"
        "lds r30, %[delims]\n\t"
        "inc r30\n\t"
        "sts %[delims], r30\n\t"
        "2: pop r31\n\t"
        "pop r30\n\t"
        "pop r24\n\t"
        "out __SREG__, r24\n\t"
        "pop r24\n\t"
        "reti\n\t"
        "6:\n\t"
        "push r0\n\t" /* what a C function may clobber (r24, r30, r31: saved above) */
        "push r1\n\t"
        "push r18\n\t"
        "push r19\n\t"
        "push r20\n\t"
        "push r21\n\t"
        "push r22\n\t"
        "push r23\n\t"
        "push r25\n\t"
        "push r26\n\t"
        "push r27\n\t"
        "clr r1\n\t"
        "call node_rx_frame\n\t"
        "pop r27\n\t"
        "pop r26\n\t"
        "pop r25\n\t"
        "pop r23\n\t"
        "pop r22\n\t"
        "pop r21\n\t"
        "pop r20\n\t"
        "pop r19\n\t"
        "pop r18\n\t"
        "pop r1\n\t"
        "pop r0\n\t"
        "rjmp 2b\n\t"
        :
        : [ucsra] "I"(_SFR_IO_ADDR(UCSRA)), [udr] "I"(_SFR_IO_ADDR(UDR)),
          [errmask] "M"((1 << FE) | (1 << DOR)), [err] "i"(&rx_errors),
          [head] "i"(&hal_rx_head), [tail] "i"(&hal_rx_tail), [ring] "i"(hal_rx_ring), [mask] "M"(RX_RING - 1), [half] "M"(RX_RING / 2),
          [pending] "i"(&node_pending), [tcnt0] "I"(_SFR_IO_ADDR(TCNT0)),
          [sfior] "I"(_SFR_IO_ADDR(SFIOR)), [psr10] "M"(1 << PSR10), [delims] "i"(&hal_rx_delims),
          [tov0] "M"(1 << TOV0), [tifr] "I"(_SFR_IO_ADDR(TIFR)), [inframe] "i"(&rx_inframe),
          [sleeping] "i"(&hal_sleeping), [txstate] "i"(&hal_tx_state),
          [taken] "i"(&hal_rx_delims_taken));
}

void hal_tx_arm(const uint8_t *buf, uint8_t fill, uint8_t ticks)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        tx_ptr = buf;
        tx_avail = tx_sent = 0;
        tx_lead = 1;
        tx_fill = fill;
        /* Only if the delimiter just taken is the last one received (Timer0 counts from
         * it) and its slot has not begun: a late reply could overlap the next node's. */
        if (hal_rx_delims_taken == hal_rx_delims && TCNT0 < (uint8_t)(ticks - 1) &&
            !(TIFR & (1 << TOV0))) {
            tx_state = 3;
            OCR0 = (uint8_t)(ticks - 1); /* the match comes at the end of that tick */
            TIFR = (1 << OCF0);
            TIMSK |= (1 << OCIE0);
        } else {
            tx_state = 5; /* written, never sent */
        }
    }
}

/* One UDRE service: the next byte into UDR, or, with nothing to send now, UDRIE off (and
 * at the end of a reply, the bus released once the last stop bit is out). */
static inline __attribute__((always_inline)) void udre_service(void)
{
    uint8_t i = tx_sent;
    uint8_t b;
    if (tx_lead) {
        tx_lead = 0;
        b = 0;
    } else if (i != tx_avail) {
        b = tx_ptr[i];
        tx_sent = (uint8_t)(i + 1);
    } else if (i == 0 && tx_fill && tx_state == 1) {
        tx_fill--;
        b = 0;
    } else {
        UCSRB &= (uint8_t)~(1 << UDRIE); /* nothing to send now: hal_tx_avail resumes */
        if (tx_state == 2) {
            /* All is in the UART. TXC was cleared with every byte written, so it is set
             * only once the last stop bit is out: release the bus then (at once if that
             * has happened already, as in simavr, which has no UDR double buffer). */
            tx_state = 0;
            if (UCSRA & (1 << TXC))
                PORTB &= (uint8_t)~(1 << DE_BIT);
            else
                UCSRB |= (1 << TXCIE);
        }
        return;
    }
    UCSRA = (1 << U2X) | (1 << TXC); /* clear TXC (write one) */
    UDR = b;
}

ISR(USART_UDRE_vect) { udre_service(); }

static inline __attribute__((always_inline)) void tx_kick(void);

/* The armed reply's slot has come: take the bus and start (the leading 0x00 first). */
ISR(TIMER0_COMP_vect)
{
    TIMSK &= (uint8_t)~(1 << OCIE0);
    if (tx_state == 4) { /* complete: it goes out back to back within its slot */
        tx_state = 2;
        PORTB |= (1 << DE_BIT);
        tx_kick();
    } else if (tx_state == 3) {
        /* Not complete at its slot: never sent (a frame stretched by the node's own work
         * could overrun into the next node's slot). The host bridges the missing state. */
        tx_state = 5;
        hal_slot_misses++;
    }
}

/* With interrupts off: (re)start pulling bytes. The UDRE interrupt is level-triggered on
 * the chip; simavr only raises it on some transitions, so when UDR is empty already the
 * byte is put in right here, which on the chip is just what the interrupt would do. */
static inline __attribute__((always_inline)) void tx_kick(void)
{
    UCSRB |= (1 << UDRIE);
    if (UCSRA & (1 << UDRE))
        udre_service();
}

ISR(USART_TXC_vect)
{
    UCSRB &= (uint8_t)~(1 << TXCIE);
    if (tx_state == 0)
        PORTB &= (uint8_t)~(1 << DE_BIT); /* after the last stop bit */
}

void hal_tx_open(const uint8_t *buf, uint8_t fill)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        tx_ptr = buf;
        tx_avail = tx_sent = 0;
        tx_lead = 1;
        tx_fill = fill;
        tx_state = 1;
        PORTB |= (1 << DE_BIT); /* take the bus */
        tx_kick();              /* the 0x00 goes out at once */
    }
}

void hal_tx_avail(uint8_t n)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        tx_avail = n;
        if (tx_state < 3) /* an armed reply waits for its slot */
            tx_kick();
    }
}

void hal_tx_close(void)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (tx_state == 3) {
            tx_state = 4;
        } else if (tx_state == 5) {
            tx_state = 0;
        } else {
            tx_state = 2;
            tx_kick(); /* the end is seen once all is sent */
        }
    }
}

uint8_t hal_tx_busy(void) { return tx_state != 0; }

uint16_t hal_uart_rx_errors(void)
{
    uint16_t v;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { v = rx_errors; }
    return v;
}

static void slot_timer_init(void)
{
    /* Timer0 free-running at clk/64 (4 us a tick); the receive interrupt restarts it at
     * every delimiter, the compare match opens an armed reply. TOV0 marks a restart
     * older than 1.02 ms. */
    TCCR0 = (1 << CS01) | (1 << CS00);
}

static void uart_init(void)
{
    /* UCSRC keeps its reset value 0x86 (async, 8N1): not written, because on the
     * ATmega16 it shares its address with UBRRH (URSEL selects). */
    UCSRA = (1 << U2X);
    UBRRH = 0;
    UBRRL = UART_UBRR; /* 16 MHz / (8 * (0 + 1)) = 2 000 000 baud, 0 % error */
    UCSRB = (1 << RXEN) | (1 << TXEN) | (1 << RXCIE); /* TXCIE: at the end of a reply */
}

/* ------------------------------------------------------------------ PWM */
static void pwm_init(void)
{
    PORTC &= (uint8_t)~((1 << DIR0_BIT) | (1 << DIR1_BIT) | (1 << EN0_BIT) | (1 << EN1_BIT));
    DDRC |= (1 << DIR0_BIT) | (1 << DIR1_BIT) | (1 << EN0_BIT) | (1 << EN1_BIT);
    PORTD &= (uint8_t)~((1 << PD4) | (1 << PD5));
    DDRD |= (1 << PD4) | (1 << PD5);
    OCR1A = 0;
    OCR1B = 0;
    ICR1 = PWM_TOP;
    /* mode 14 (fast PWM, TOP = ICR1): WGM13..11 = 1; non-inverting on both outputs; clk/1 */
    TCCR1A = (1 << COM1A1) | (1 << COM1B1) | (1 << WGM11);
    TCCR1B = (1 << WGM13) | (1 << WGM12) | (1 << CS10);
}

void hal_pwm_set(uint8_t ch, int16_t duty)
{
    uint8_t neg = duty < 0;
    uint16_t mag = neg ? (uint16_t)(-(int32_t)duty) : (uint16_t)duty;
    if (mag > PWM_TOP)
        mag = PWM_TOP;
    uint8_t dir = ch ? (1 << DIR1_BIT) : (1 << DIR0_BIT);
    uint8_t en = ch ? (1 << EN1_BIT) : (1 << EN0_BIT);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        if (ch)
            OCR1B = mag;
        else
            OCR1A = mag;
        if (neg)
            PORTC |= dir;
        else
            PORTC &= (uint8_t)~dir;
        PORTC |= en;
    }
}

void hal_pwm_all_off(void)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        OCR1A = 0;
        OCR1B = 0;
        PORTC &= (uint8_t)~((1 << EN0_BIT) | (1 << EN1_BIT));
    }
}

/* ------------------------------------------------------------------ encoders */
#if defined(ENC_INT_DECODER)
/* The former decoder (make ENCODER=int): channel A on INT0/INT1, x2 decoding in the
 * interrupt. Exact only while the interrupt is served before channel B changes: up to
 * ~0.1 m/s on the lift (firmware/README.md), not to its 0.5 m/s limit. Kept to show
 * what the LS7366R counters fix (make check runs the encoder test against it). */
static volatile int32_t enc_count[2];
static int32_t enc_latched[2];

ISR(INT0_vect)
{
    if (((PIND >> ENC0_A_BIT) ^ (PINB >> ENC0_B_BIT)) & 1)
        enc_count[0]++;
    else
        enc_count[0]--;
}

ISR(INT1_vect)
{
    if (((PIND >> ENC1_A_BIT) ^ (PINB >> ENC1_B_BIT)) & 1)
        enc_count[1]++;
    else
        enc_count[1]--;
}

static void enc_init(void)
{
    /* Inputs without the internal pull-ups: the encoders drive their outputs push-pull
     * (open-collector types get 4.7 k pull-ups on the board). The internal ones would
     * also make simavr override the driven level on every PORT write. */
    DDRD &= (uint8_t)~((1 << ENC0_A_BIT) | (1 << ENC1_A_BIT));
    PORTD &= (uint8_t)~((1 << ENC0_A_BIT) | (1 << ENC1_A_BIT));
    DDRB &= (uint8_t)~((1 << ENC0_B_BIT) | (1 << ENC1_B_BIT));
    PORTB &= (uint8_t)~((1 << ENC0_B_BIT) | (1 << ENC1_B_BIT));
    MCUCR = (uint8_t)((MCUCR & 0xF0) | (1 << ISC10) | (1 << ISC00)); /* any change */
    GIFR = (1 << INTF0) | (1 << INTF1);
    GICR |= (1 << INT0) | (1 << INT1);
}

uint32_t hal_enc_latch(void)
{
    uint32_t t;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        t = hal_micros();
        enc_latched[0] = enc_count[0];
        enc_latched[1] = enc_count[1];
    }
    return t;
}

int32_t hal_enc_read(uint8_t ch) { return enc_latched[ch & 1]; }

uint8_t hal_enc_faults(void) { return 0; }

#else
/* Two LS7366R quadrature counters on the SPI (board.h), one per encoder: they count
 * every quadrature state (x4) in hardware, so the count is exact at any speed the
 * encoder produces (the lift's 0.5 m/s is 0.5 M states/s; the counter takes tens of
 * MHz), and the CPU is not involved in counting at all.
 *
 * Instructions (LS7366R data sheet, IR: op in bits 7:6, register in bits 5:3). */
#define LS_WR_MDR0 0x88
#define LS_WR_MDR1 0x90
#define LS_CLR_CNTR 0x20
#define LS_LOAD_OTR 0xE8
#define LS_RD_OTR 0x68
#define LS_RD_MDR0 0x48
#define LS_RD_MDR1 0x50
/* MDR0: x4 quadrature, free-running, index off, filter clock / 1. MDR1: 4-byte counter,
 * counting enabled, no flags: counts wrap mod 2^32 as the protocol's i32 does. */
#define LS_MDR0 0x03
#define LS_MDR1 0x00

#define CS0_LOW() (PORTB &= (uint8_t)~(1 << ENC_CS0_BIT))
#define CS0_HIGH() (PORTB |= (1 << ENC_CS0_BIT))
#define CS1_LOW() (PORTC &= (uint8_t)~(1 << ENC_CS1_BIT))
#define CS1_HIGH() (PORTC |= (1 << ENC_CS1_BIT))

static inline __attribute__((always_inline)) uint8_t spi_xfer(uint8_t b)
{
    SPDR = b;
    while (!(SPSR & (1 << SPIF))) {
    }
    return SPDR;
}

static void enc_select(uint8_t ch, uint8_t on)
{
    if (ch) {
        if (on)
            CS1_LOW();
        else
            CS1_HIGH();
    } else {
        if (on)
            CS0_LOW();
        else
            CS0_HIGH();
    }
}

static void enc_cmd2(uint8_t ch, uint8_t ir, uint8_t data)
{
    enc_select(ch, 1);
    spi_xfer(ir);
    spi_xfer(data);
    enc_select(ch, 0);
}

static uint8_t enc_faults;

uint8_t hal_enc_faults(void) { return enc_faults; }

static uint8_t enc_rd1(uint8_t ch, uint8_t ir)
{
    enc_select(ch, 1);
    spi_xfer(ir);
    uint8_t v = spi_xfer(0);
    enc_select(ch, 0);
    return v;
}

static void enc_init(void)
{
    /* CS high (deselected) before they become outputs; 10 k pull-ups keep them high
     * while the AVR is in reset. SS (PB4) is CS0: as an output it keeps the SPI master. */
    PORTB |= (1 << ENC_CS0_BIT);
    DDRB |= (1 << ENC_CS0_BIT) | (1 << PB5) | (1 << PB7); /* CS0, MOSI, SCK */
    DDRB &= (uint8_t)~(1 << PB6);                         /* MISO */
    PORTC |= (1 << ENC_CS1_BIT);
    DDRC |= (1 << ENC_CS1_BIT);
    /* master, mode 0 (the LS7366R takes MOSI on the rising SCK edge, shifts MISO on the
     * falling one), MSB first, SCK = F_CPU / 4 = 4 MHz (board.h: ENC_SPI_2X) */
    SPCR = (1 << SPE) | (1 << MSTR);
    SPSR = ENC_SPI_2X ? (1 << SPI2X) : 0;
    for (uint8_t ch = 0; ch < 2; ch++) {
        enc_cmd2(ch, LS_WR_MDR0, LS_MDR0);
        enc_cmd2(ch, LS_WR_MDR1, LS_MDR1);
        enc_select(ch, 1);
        spi_xfer(LS_CLR_CNTR); /* count 0 wherever the joint is (homing by placement) */
        enc_select(ch, 0);
        /* read back: a missing counter leaves MISO floating (0xFF) or stuck */
        if (enc_rd1(ch, LS_RD_MDR0) != LS_MDR0 || enc_rd1(ch, LS_RD_MDR1) != LS_MDR1)
            enc_faults |= (uint8_t)(1 << ch);
    }
}

/* Both counters selected for one LOAD OTR: each copies its count into its output
 * register at the end of that byte, the same SCK edge for both (their MISO outputs go
 * through series resistors, board.h: the byte they return together is ignored). The
 * clock is read in the same critical section, within a microsecond of the latch. */
uint32_t hal_enc_latch(void)
{
    uint32_t t;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        CS0_LOW();
        CS1_LOW();
        SPDR = LS_LOAD_OTR;
        t = hal_micros();
        while (!(SPSR & (1 << SPIF))) {
        }
        (void)SPDR;
        CS0_HIGH();
        CS1_HIGH();
    }
    return t;
}

static inline __attribute__((always_inline)) void spi_wait(void)
{
    while (!(SPSR & (1 << SPIF))) {
    }
}

/* RD OTR: the instruction, then the 4 bytes of the output register, MSB first. Each
 * next byte starts as soon as the last is read, and the bytes go straight into place
 * (the AVR is little-endian): ~200 cycles for the 5 bytes' 160 of SCK. */
int32_t hal_enc_read(uint8_t ch)
{
    union {
        uint32_t v;
        uint8_t b[4];
    } u;
    ch &= 1;
    enc_select(ch, 1);
    SPDR = LS_RD_OTR;
    spi_wait();
    (void)SPDR;
    SPDR = 0;
    spi_wait();
    u.b[3] = SPDR;
    SPDR = 0;
    spi_wait();
    u.b[2] = SPDR;
    SPDR = 0;
    spi_wait();
    u.b[1] = SPDR;
    SPDR = 0;
    spi_wait();
    u.b[0] = SPDR;
    enc_select(ch, 0);
    return (int32_t)u.v;
}
#endif

/* ------------------------------------------------------------------ ADC */
/* Each channel keeps an exponential mean of its conversions, acc = 4 x mean (weight 1/4
 * per new conversion: time constant 4 conversions = 0.83 ms), and a zero offset in the
 * same units. Over-current: |acc - zero4| > 4 x limit on CUR_TRIP_SAMPLES consecutive
 * conversions of a channel (>= 1 ms) is passed to node_overcurrent_isr by the next 2 kHz
 * tick (so the trip comes 1.04..1.54 ms after the current crossed the limit). Written
 * per channel, without arrays or calls: this interrupt comes every 104 us and must stay
 * short (~60 cycles). */
typedef struct {
    uint16_t acc;   /* 4 x mean */
    uint16_t zero4; /* 4 x zero offset */
    uint16_t limit4;
    uint8_t over;
    uint8_t samples;
} adc_chan_t;
static volatile adc_chan_t adc_ch0 = {4 * CUR_ZERO_NOMINAL, 4 * CUR_ZERO_NOMINAL, 0, 0, 0};
static volatile adc_chan_t adc_ch1 = {4 * CUR_ZERO_NOMINAL, 4 * CUR_ZERO_NOMINAL, 0, 0, 0};

static volatile uint8_t adc_tripped; /* channels that stayed over their limit >= 1 ms */

static inline __attribute__((always_inline)) void adc_update(volatile adc_chan_t *c, uint16_t v,
                                                             uint8_t ch)
{
    uint16_t acc = (uint16_t)(c->acc - (c->acc >> 2) + v);
    c->acc = acc;
    c->samples++;
    uint16_t lim = c->limit4;
    if (lim) {
        uint16_t z = c->zero4;
        uint16_t d = acc > z ? (uint16_t)(acc - z) : (uint16_t)(z - acc);
        if (d > lim) {
            if (++c->over >= CUR_TRIP_SAMPLES) {
                c->over = 0;
                adc_tripped |= (uint8_t)(1 << ch); /* the tick reports it */
            }
        } else {
            c->over = 0;
        }
    }
}

/* Non-blocking (interrupts back on at entry): the receive and transmit interrupts, whose
 * latency sets the reply timing, may cut in. It cannot nest with itself (next conversion
 * in 104 us). */
ISR(ADC_vect, ISR_NOBLOCK)
{
    uint16_t v = ADC;
    uint8_t mux = ADMUX;
    ADMUX = (uint8_t)(mux ^ 1); /* other channel next (AVCC reference kept) */
    ADCSRA |= (1 << ADSC);
    if (mux & 1)
        adc_update(&adc_ch1, v, 1);
    else
        adc_update(&adc_ch0, v, 0);
}

static void adc_init(void)
{
    DDRA &= (uint8_t)~((1 << ADC_CH_CUR0) | (1 << ADC_CH_CUR1));
    ADMUX = (1 << REFS0) | ADC_CH_CUR0;
    /* clk/128 = 125 kHz ADC clock, 13 clocks per conversion: ~9.6 kHz, 4.8 kHz per channel */
    ADCSRA = (1 << ADEN) | (1 << ADIE) | (1 << ADPS2) | (1 << ADPS1) | (1 << ADPS0);
    ADCSRA |= (1 << ADSC);
}

static volatile adc_chan_t *adc_chan(uint8_t ch) { return (ch & 1) ? &adc_ch1 : &adc_ch0; }

/* With the bridges off, let the means settle (8 conversions per channel) and average
 * them over 32 more (~8 ms in all) as the zero offsets. */
static void adc_calibrate(void)
{
    uint32_t sum0 = 0, sum1 = 0;
    uint8_t start = adc_ch1.samples;
    while ((uint8_t)(adc_ch1.samples - start) < 8) {
    }
    for (uint8_t k = 0; k < 32; k++) {
        start = adc_ch1.samples;
        while (adc_ch1.samples == start) { /* one conversion of each channel */
        }
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
        {
            sum0 += adc_ch0.acc;
            sum1 += adc_ch1.acc;
        }
    }
    uint16_t z[2] = {(uint16_t)(sum0 / 32), (uint16_t)(sum1 / 32)};
    for (uint8_t ch = 0; ch < 2; ch++) {
        if (z[ch] < 4 * (CUR_ZERO_NOMINAL - CUR_ZERO_TOLERANCE) ||
            z[ch] > 4 * (CUR_ZERO_NOMINAL + CUR_ZERO_TOLERANCE))
            z[ch] = 4 * CUR_ZERO_NOMINAL; /* no sensor, or not at rest: trust the datasheet */
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { adc_chan(ch)->zero4 = z[ch]; }
    }
}

int16_t hal_current_ma(uint8_t ch)
{
    volatile adc_chan_t *c = adc_chan(ch);
    uint16_t acc, z;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        acc = c->acc;
        z = c->zero4;
    }
    int16_t d = (int16_t)(acc - z);
    /* d x 6.598 mA (d in quarter counts): 6 d + (153 d) / 256, one 16 x 16 multiply */
    return (int16_t)(6 * d + (int16_t)(((int32_t)d * CUR_MA_FRAC_Q8) >> 8));
}

void hal_set_current_limit(uint8_t ch, uint16_t limit_ma)
{
    uint32_t c4 = ((uint32_t)limit_ma * CUR_COUNTS_PER_MA_Q16 * 4u) >> 16;
    if (limit_ma && c4 == 0)
        c4 = 1;
    if (c4 > 0x7FFF)
        c4 = 0x7FFF;
    volatile adc_chan_t *c = adc_chan(ch);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        c->limit4 = (uint16_t)c4;
        c->over = 0;
    }
}

uint8_t hal_driver_fault(void) { return (PIND & (1 << DRV_FAULT_BIT)) == 0; }

/* ------------------------------------------------------------------ tick */
static volatile uint32_t millis;
static volatile uint32_t micros_base; /* micros at the last compare match */

/* Non-blocking like the ADC interrupt: the watchdog and the trips need millisecond, not
 * microsecond, precision. */
ISR(TIMER2_COMP_vect, ISR_NOBLOCK)
{
    static uint8_t half;
    if ((half ^= 1) == 0)
        millis++;
    micros_base += 1000000u / HAL_TICK_HZ;
    uint8_t t = adc_tripped;
    if (t) { /* over-current, found by the ADC interrupt (kept free of calls) */
        adc_tripped = 0;
        node_overcurrent_isr((t & 1) ? 0 : 1);
    }
    node_tick_isr();
}

static void tick_init(void)
{
    OCR2 = TICK_OCR2;
    TCNT2 = 0;
    TCCR2 = (1 << WGM21) | (1 << CS22); /* CTC, clk/64: 4 us per count */
    TIFR = (1 << OCF2);
    TIMSK |= (1 << OCIE2);
}

uint32_t hal_millis(void)
{
    uint32_t v;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { v = millis; }
    return v;
}

uint32_t hal_micros(void)
{
    uint32_t base;
    uint8_t t, pending;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        base = micros_base;
        t = TCNT2;
        pending = TIFR & (1 << OCF2);
        if (!pending && t < 2) {
            /* just past the match: its flag, once more (simavr may set it a few cycles
             * after the counter has cleared) */
            __asm__ __volatile__("nop\n\tnop\n\tnop\n\tnop" ::: "memory");
            pending = TIFR & (1 << OCF2);
        }
    }
    /* a compare match that happened with interrupts off has not been counted yet */
    if (pending && t < TICK_OCR2 / 2)
        base += 1000000u / HAL_TICK_HZ;
    return base + 4u * t;
}

/* ------------------------------------------------------------------ stack paint */
/* Before anything runs (.init1: no stack yet), fill the RAM above .bss with 0xC5, so that
 * the stack's high-water mark can be read off later (the simulator reports it). */
void hal_paint_stack(void) __attribute__((naked, used, section(".init1")));
void hal_paint_stack(void)
{
    __asm__ __volatile__("ldi r30, lo8(__bss_end)\n\t"
                         "ldi r31, hi8(__bss_end)\n\t"
                         "ldi r24, 0xC5\n\t"
                         "1: st Z+, r24\n\t"
                         "cpi r30, lo8(%0)\n\t"
                         "brne 1b\n\t"
                         "cpi r31, hi8(%0)\n\t"
                         "brne 1b\n\t"
                         :
                         : "i"(RAMEND + 1)
                         : "r24", "r30", "r31", "memory");
}

/* ------------------------------------------------------------------ misc */
static uint8_t reset_cause;

uint8_t hal_reset_cause(void) { return reset_cause; }

uint8_t hal_addr_straps(void)
{
    return (uint8_t)(((uint8_t)~PINA & ADDR_MASK) >> ADDR_SHIFT);
}

uint8_t hal_eeprom_read(uint16_t addr) { return eeprom_read_byte((const uint8_t *)(uintptr_t)addr); }

void hal_eeprom_write(uint16_t addr, uint8_t v)
{
    eeprom_update_byte((uint8_t *)(uintptr_t)addr, v);
}

void hal_fault_led(uint8_t on)
{
    if (on)
        PORTB |= (1 << LED_FAULT_BIT);
    else
        PORTB &= (uint8_t)~(1 << LED_FAULT_BIT);
}

void hal_wdt_kick(void) { wdt_reset(); }

/* Every interrupt wakes the core, and most (a byte received or sent, an ADC conversion:
 * ~60 000 a second at 1 kHz) leave the main loop nothing to do: back to sleep at once,
 * not through a round of the main loop (~200 cycles each, ~10 % of the CPU at 1 kHz).
 * At the latest after 8 ms (the tick's millis), for the hardware watchdog's kick (60 ms). */
void hal_idle_unless(const volatile uint8_t *pending)
{
    uint8_t t0 = (uint8_t)millis;
    cli();
    while (!*pending && (uint8_t)((uint8_t)millis - t0) < 8u) {
        hal_sleeping = 1; /* the receive interrupt may take a whole frame (node_rx_frame) */
        sleep_enable();
        sei();       /* the instruction after SEI runs before any pending interrupt: */
        sleep_cpu(); /* no wake-up is lost between the test and the sleep */
        sleep_disable();
        cli();
        hal_sleeping = 0;
    }
    sei();
}

void hal_init(void)
{
    reset_cause = MCUCSR & 0x0F;
    MCUCSR = 0;
    wdt_enable(WDTO_60MS);
    /* JTAG off so that PC2..PC5 are plain I/O (two writes within four cycles) */
    uint8_t m = MCUCSR | (1 << JTD);
    MCUCSR = m;
    MCUCSR = m;

    DDRB |= (1 << DE_BIT) | (1 << LED_FAULT_BIT);
    PORTB &= (uint8_t)~((1 << DE_BIT) | (1 << LED_FAULT_BIT));
    DDRA &= (uint8_t)~ADDR_MASK;
    PORTA |= ADDR_MASK; /* pull-ups on the address straps */
    DDRD &= (uint8_t)~(1 << DRV_FAULT_BIT);
    PORTD |= (1 << DRV_FAULT_BIT); /* pull-up: no driver flag connected = no fault */

    pwm_init();
    enc_init();
    adc_init();
    slot_timer_init();
    uart_init();
    tick_init();
    set_sleep_mode(SLEEP_MODE_IDLE);
    sei();
    adc_calibrate();
}
