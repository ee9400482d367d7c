/*
 * hal_avr.c - ATmega16 peripheral drivers of a motor node (see board.h for pins).
 *
 * Interrupt sources and what they cost (cycles are for avr-gcc -Os, measured in simavr):
 *   USART_RXC   one per received byte (at most one per 10 us at 1 Mbaud)
 *   USART_UDRE  one per transmitted byte
 *   USART_TXC   end of a transmission: releases the RS-485 driver
 *   INT0/INT1   one per edge of encoder channel A (x2 decoding, see below)
 *   ADC         one per conversion, ~9.6 kHz, alternating the two current channels;
 *               keeps a 4-sample mean per channel and runs the over-current trip
 *   TIMER2_COMP 1 kHz tick: time base and the command watchdog (node_tick_isr)
 *
 * Encoders: the ATmega16 has no pin-change interrupts, only INT0/INT1 (any edge) and
 * INT2 (one edge). Channel A of each encoder is on INT0/INT1 with "any logical change";
 * the ISR reads A (PIND) and B (PINB) and counts +1 when they differ, -1 when they are equal.
 * That is exact x2 decoding whatever the speed as long as consecutive A edges are further
 * apart than the ISR latency (~4 us worst case here, behind a UART ISR), costs nothing
 * when the motor is still, and dithering of A on a stopped shaft counts +1/-1 correctly.
 * A timer poll would need >= 2x the maximum quadrature state rate (~50 k states/s for the
 * motor of the README) -> a 100 kHz interrupt, ~25 % of the CPU at all times, and it
 * would add 160-cycle-period jitter to every UART byte.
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
#define RX_RING 128u /* power of two */
#define TX_RING 128u

static volatile uint8_t rx_buf[RX_RING];
static volatile uint8_t rx_head, rx_tail; /* head written by ISR */
static volatile uint8_t tx_buf[TX_RING];
static volatile uint8_t tx_head, tx_tail; /* tail advanced by ISR */
static volatile uint16_t rx_errors;

ISR(USART_RXC_vect)
{
    uint8_t status = UCSRA;
    uint8_t c = UDR;
    if (status & ((1 << FE) | (1 << DOR))) {
        rx_errors++;
        /* a byte with a framing error is still passed on: the frame's CRC rejects it */
    }
    uint8_t next = (uint8_t)((rx_head + 1u) & (RX_RING - 1u));
    if (next == rx_tail) {
        rx_errors++; /* ring full: drop; the frame it belonged to fails its CRC */
        return;
    }
    rx_buf[rx_head] = c;
    rx_head = next;
}

ISR(USART_UDRE_vect)
{
    uint8_t t = tx_tail;
    if (t == tx_head) {
        UCSRB &= (uint8_t)~(1 << UDRIE);
        return;
    }
    UDR = tx_buf[t];
    tx_tail = (uint8_t)((t + 1u) & (TX_RING - 1u));
}

ISR(USART_TXC_vect)
{
    /* Shift register empty and nothing in UDR: release the bus unless more is queued. */
    if (tx_tail == tx_head)
        PORTB &= (uint8_t)~(1 << DE_BIT);
}

int16_t hal_uart_getc(void)
{
    uint8_t t = rx_tail;
    if (t == rx_head)
        return -1;
    uint8_t c = rx_buf[t];
    rx_tail = (uint8_t)((t + 1u) & (RX_RING - 1u));
    return c;
}

uint8_t hal_uart_tx_free(void)
{
    return (uint8_t)((tx_tail - tx_head - 1u) & (TX_RING - 1u));
}

uint8_t hal_uart_write(const uint8_t *p, uint8_t n)
{
    if (n > hal_uart_tx_free())
        return 0;
    uint8_t h = tx_head;
    for (uint8_t i = 0; i < n; i++) {
        tx_buf[h] = p[i];
        h = (uint8_t)((h + 1u) & (TX_RING - 1u));
    }
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        tx_head = h;
        PORTB |= (1 << DE_BIT);     /* take the bus */
        UCSRB |= (1 << UDRIE);
    }
    return 1;
}

uint16_t hal_uart_rx_errors(void)
{
    uint16_t v;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { v = rx_errors; }
    return v;
}

static void uart_init(void)
{
    /* UCSRC keeps its reset value 0x86 (async, 8N1): not written, because on the
     * ATmega16 it shares its address with UBRRH (URSEL selects). */
    UCSRA = (1 << U2X);
    UBRRH = 0;
    UBRRL = UART_UBRR; /* 16 MHz / (8 * (1 + 1)) = 1 000 000 baud, 0 % error */
    UCSRB = (1 << RXEN) | (1 << TXEN) | (1 << RXCIE) | (1 << TXCIE);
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
    /* mode 10: WGM13 = 1, WGM11 = 1; non-inverting on both outputs; clk/1 */
    TCCR1A = (1 << COM1A1) | (1 << COM1B1) | (1 << WGM11);
    TCCR1B = (1 << WGM13) | (1 << CS10);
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
static volatile int32_t enc_count[2];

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
    DDRD &= (uint8_t)~((1 << ENC0_A_BIT) | (1 << ENC1_A_BIT));
    PORTD |= (1 << ENC0_A_BIT) | (1 << ENC1_A_BIT);
    DDRD &= (uint8_t)~(1 << DRV_FAULT_BIT);
    PORTD |= (1 << DRV_FAULT_BIT); /* pull-up: no driver flag connected = no fault */
    DDRB &= (uint8_t)~((1 << ENC0_B_BIT) | (1 << ENC1_B_BIT));
    PORTB |= (1 << ENC0_B_BIT) | (1 << ENC1_B_BIT);
    MCUCR = (uint8_t)((MCUCR & 0xF0) | (1 << ISC10) | (1 << ISC00)); /* any change */
    GIFR = (1 << INTF0) | (1 << INTF1);
    GICR |= (1 << INT0) | (1 << INT1);
}

int32_t hal_enc_read(uint8_t ch)
{
    int32_t v;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { v = enc_count[ch & 1]; }
    return v;
}

void hal_enc_write(uint8_t ch, int32_t value)
{
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { enc_count[ch & 1] = value; }
}

/* ------------------------------------------------------------------ ADC */
/* Each channel keeps its last 4 conversions (sum of 4: 0..4092) and a zero offset in the
 * same units. Over-current: |4 x sample - zero4| > 4 x limit on CUR_TRIP_SAMPLES
 * consecutive conversions of a channel (>= 1 ms) calls node_overcurrent_isr. */
static volatile uint16_t adc_hist[2][4];
static volatile uint16_t adc_sum4[2];
static uint8_t adc_pos[2];
static volatile uint16_t adc_samples[2];
static int16_t adc_zero4[2] = {4 * CUR_ZERO_NOMINAL, 4 * CUR_ZERO_NOMINAL};
static volatile uint16_t adc_limit4[2]; /* 0 = off */
static uint8_t adc_over[2];

ISR(ADC_vect)
{
    uint16_t v = ADC;
    uint8_t ch = ADMUX & 1;
    ADMUX = (uint8_t)((1 << REFS0) | (ch ^ 1)); /* AVCC reference, other channel next */
    ADCSRA |= (1 << ADSC);

    uint8_t p = adc_pos[ch];
    adc_sum4[ch] = (uint16_t)(adc_sum4[ch] - adc_hist[ch][p] + v);
    adc_hist[ch][p] = v;
    adc_pos[ch] = (uint8_t)((p + 1) & 3);
    adc_samples[ch]++;

    uint16_t lim = adc_limit4[ch];
    if (lim) {
        int16_t d = (int16_t)(4 * v) - adc_zero4[ch];
        if (d < 0)
            d = (int16_t)-d;
        if ((uint16_t)d > lim) {
            if (++adc_over[ch] >= CUR_TRIP_SAMPLES) {
                adc_over[ch] = 0;
                node_overcurrent_isr(ch);
            }
        } else {
            adc_over[ch] = 0;
        }
    }
}

static void adc_init(void)
{
    DDRA &= (uint8_t)~((1 << ADC_CH_CUR0) | (1 << ADC_CH_CUR1));
    ADMUX = (1 << REFS0) | ADC_CH_CUR0;
    /* clk/128 = 125 kHz ADC clock, 13 clocks per conversion: ~9.6 kHz, 4.8 kHz per channel */
    ADCSRA = (1 << ADEN) | (1 << ADIE) | (1 << ADPS2) | (1 << ADPS1) | (1 << ADPS0);
    ADCSRA |= (1 << ADSC);
}

/* With the bridges off, average 32 conversions per channel (~7 ms) as the zero offset. */
static void adc_calibrate(void)
{
    for (uint8_t ch = 0; ch < 2; ch++) {
        uint32_t acc = 0;
        for (uint8_t k = 0; k < 8; k++) {
            uint16_t start;
            ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { start = adc_samples[ch]; }
            for (;;) { /* wait for 4 fresh conversions */
                uint16_t now;
                ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { now = adc_samples[ch]; }
                if ((uint16_t)(now - start) >= 4)
                    break;
            }
            ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { acc += adc_sum4[ch]; }
        }
        int16_t z = (int16_t)(acc / 8);
        if (z < 4 * (CUR_ZERO_NOMINAL - CUR_ZERO_TOLERANCE) ||
            z > 4 * (CUR_ZERO_NOMINAL + CUR_ZERO_TOLERANCE))
            z = 4 * CUR_ZERO_NOMINAL;
        adc_zero4[ch] = z;
    }
}

int16_t hal_current_ma(uint8_t ch)
{
    uint16_t s;
    ch &= 1;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { s = adc_sum4[ch]; }
    int32_t d = (int32_t)(int16_t)(s - (uint16_t)adc_zero4[ch]);
    return (int16_t)((d * CUR_MA_Q12) >> 12);
}

void hal_set_current_limit(uint8_t ch, uint16_t limit_ma)
{
    uint32_t c4 = ((uint32_t)limit_ma * CUR_COUNTS_PER_MA_Q16 * 4u) >> 16;
    if (limit_ma && c4 == 0)
        c4 = 1;
    if (c4 > 0x7FFF)
        c4 = 0x7FFF;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        adc_limit4[ch & 1] = (uint16_t)c4;
        adc_over[ch & 1] = 0;
    }
}

uint8_t hal_driver_fault(void) { return (PIND & (1 << DRV_FAULT_BIT)) == 0; }

/* ------------------------------------------------------------------ tick */
static volatile uint32_t millis;
static volatile uint32_t micros_base; /* micros at the last compare match */

ISR(TIMER2_COMP_vect)
{
    millis++;
    micros_base += 1000;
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
    }
    /* a compare match that happened with interrupts off has not been counted yet */
    if (pending && t < TICK_OCR2 / 2)
        base += 1000;
    return base + 4u * t;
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

void hal_idle(void)
{
    cli();
    if (rx_tail == rx_head) {
        sleep_enable();
        sei();      /* the instruction after SEI runs before any pending interrupt: */
        sleep_cpu(); /* no wake-up is lost between the test and the sleep */
        sleep_disable();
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

    pwm_init();
    enc_init();
    adc_init();
    uart_init();
    tick_init();
    set_sleep_mode(SLEEP_MODE_IDLE);
    sei();
    adc_calibrate();
}
