/*
 * node.c - see node.h. Implements docs/protocol.md, version 1.
 *
 * Receive path: each byte is COBS-decoded and fed into the CRC as it arrives (~40 cycles
 * per byte, while the next byte takes 160 cycles to arrive), so at the delimiter only a
 * compare with the CRC residue and the field checks remain. The reply is built at once:
 * a leading 0x00, then COBS(raw) and its delimiter, queued on the UART in one go.
 *
 * Shared with interrupts: state, fault causes and the watchdog counter are changed by
 * node_tick_isr / node_overcurrent_isr (to Fault only) and by the main loop with
 * interrupts off, so a trip can never be lost or undone by a command in flight.
 */
#include "node.h"

#include "hal.h"
#include "protocol.h"

#include <string.h>

#if defined(__AVR__)
#include <util/atomic.h>
#define CRITICAL ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
#else
#define CRITICAL /* host tests: no interrupts */
#endif

/* ---------------------------------------------------------------- node state */
static uint8_t my_addr;
static uint8_t n_channels;
static proto_config_t cfg;

static volatile uint8_t state;        /* NODE_DISABLED / NODE_ENABLED / NODE_FAULT */
static volatile uint8_t fault_causes; /* PROTO_ST_FAULT_* (all in the low byte) */
static volatile uint16_t wd_left;     /* ms until the watchdog trips, 0 = not running */
static volatile uint16_t wdt_trips;
static uint8_t duty_limited, current_mode, rx_error, encoder_warn;

static proto_stats_t stats; /* wdt comes from wdt_trips */

static const proto_config_t default_cfg = {
    PROTO_DEFAULT_WATCHDOG_MS,
    {{PROTO_DUTY_FULL, 0, 0}, {PROTO_DUTY_FULL, 0, 0}},
};

/* Everything off: duty 0, bridges disabled. Called with interrupts off or from an ISR. */
static void outputs_off(void) { hal_pwm_all_off(); }

/* Enter Fault with a cause (from an ISR or with interrupts off). */
static void trip(uint8_t cause)
{
    outputs_off();
    state = NODE_FAULT;
    fault_causes |= cause;
    wd_left = 0;
}

void node_tick_isr(void)
{
    if (state != NODE_ENABLED)
        return;
    if (wd_left && --wd_left == 0) {
        trip(PROTO_ST_FAULT_WATCHDOG);
        wdt_trips++;
        return;
    }
    if (hal_driver_fault())
        trip(PROTO_ST_FAULT_DRIVER);
}

void node_overcurrent_isr(uint8_t ch)
{
    (void)ch;
    if (state == NODE_ENABLED)
        trip(PROTO_ST_FAULT_OVERCURRENT);
}

/* Restart the watchdog: it trips after watchdog_ms full milliseconds (the tick that would
 * land exactly on the timeout may come up to 1 ms late: expiry at (T, T + 1] ms). */
static void feed_watchdog(void) { wd_left = (uint16_t)(cfg.watchdog_ms + 1u); }

uint16_t node_status(void)
{
    uint16_t s;
    uint8_t st, fc;
    CRITICAL
    {
        st = state;
        fc = fault_causes;
    }
    if (st == NODE_ENABLED)
        s = PROTO_ST_ENABLED;
    else if (st == NODE_FAULT)
        s = (uint16_t)(PROTO_ST_FAULT | fc);
    else
        s = 0;
    if (duty_limited)
        s |= PROTO_ST_DUTY_LIMITED;
    if (encoder_warn)
        s |= PROTO_ST_ENCODER_WARN;
    if (current_mode)
        s |= PROTO_ST_CURRENT_MODE;
    if (rx_error)
        s |= PROTO_ST_RX_ERROR;
    return s;
}

uint8_t node_address(void) { return my_addr; }
uint8_t node_state(void) { return state; }

static void apply_config(void)
{
    for (uint8_t ch = 0; ch < PROTO_CHANNELS; ch++)
        hal_set_current_limit(ch, ch < n_channels ? cfg.ch[ch].current_limit_ma : 0);
}

void node_init(void)
{
    uint8_t a = hal_eeprom_read(NODE_EE_ADDR), na = hal_eeprom_read(NODE_EE_ADDR + 1);
    if ((uint8_t)(a ^ na) == 0xFF && a != 0 && a != PROTO_BROADCAST)
        my_addr = a;
    else
        my_addr = (uint8_t)(1 + hal_addr_straps());
    uint8_t c = hal_eeprom_read(NODE_EE_CHANNELS), nc = hal_eeprom_read(NODE_EE_CHANNELS + 1);
    n_channels = ((uint8_t)(c ^ nc) == 0xFF && c >= 1 && c <= PROTO_CHANNELS) ? c : PROTO_CHANNELS;

    CRITICAL
    {
        outputs_off();
        state = NODE_DISABLED;
        fault_causes = 0;
        wd_left = 0;
    }
    cfg = default_cfg;
    apply_config();
    memset(&stats, 0, sizeof stats);
    wdt_trips = 0;
    duty_limited = current_mode = rx_error = encoder_warn = 0;
}

/* ---------------------------------------------------------------- replies */
static proto_msg_t reply;

static void send(void)
{
    uint8_t wire[1 + PROTO_MAX_WIRE];
    wire[0] = PROTO_DELIMITER; /* flushes any partial garbage at the host */
    uint8_t n = proto_encode(&reply, wire + 1);
    if (n)
        hal_uart_write(wire, (uint8_t)(n + 1)); /* dropped whole if the ring is full */
}

static void begin_reply(uint8_t type, uint8_t seq)
{
    reply.addr = my_addr;
    reply.type = type;
    reply.seq = seq;
}

static void send_ack(uint8_t request, uint8_t seq)
{
    begin_reply(PROTO_ACK, seq);
    reply.u.ack_request = request;
    send();
}

static void send_nack(uint8_t request, uint8_t seq, uint8_t code, uint8_t arg)
{
    begin_reply(PROTO_NACK, seq);
    reply.u.nack.request = request;
    reply.u.nack.code = code;
    reply.u.nack.arg = arg;
    send();
}

/* The State, sampled now (at the request's delimiter, before a new set-point applies). */
static void sample_state(uint8_t seq)
{
    begin_reply(PROTO_STATE, seq);
    proto_state_t *s = &reply.u.state;
    s->timestamp_us = hal_micros();
    for (uint8_t ch = 0; ch < PROTO_CHANNELS; ch++) {
        if (ch < n_channels) {
            s->ch[ch].encoder = hal_enc_read(ch);
            s->ch[ch].current_ma = hal_current_ma(ch);
        } else {
            s->ch[ch].encoder = 0;
            s->ch[ch].current_ma = 0;
        }
    }
}

/* Status goes in last: it must show the outcome of the request (a flag cleared by the
 * reply is cleared after it is reported). */
static void send_state(void)
{
    reply.u.state.status = node_status();
    rx_error = 0;
    encoder_warn = 0;
    send();
}

/* ---------------------------------------------------------------- commands */
/* |duty| * 400 / 32767 rounded, without a division: (|d| * 400 + 16384) >> 15 is within
 * 0.5 % of a count of it and gives 0 -> 0 and 32767 -> 400 exactly. */
static int16_t duty_to_pwm(int16_t d)
{
    uint8_t neg = d < 0;
    uint16_t mag = (uint16_t)(neg ? -d : d);
    uint16_t pwm = (uint16_t)(((uint32_t)mag * HAL_DUTY_MAX + 16384u) >> 15);
    return neg ? (int16_t)-pwm : (int16_t)pwm;
}

static void do_set_duty(const proto_msg_t *m)
{
    uint8_t limited = 0;
    int16_t pwm[PROTO_CHANNELS];
    for (uint8_t ch = 0; ch < PROTO_CHANNELS; ch++) {
        int16_t d = m->u.duty[ch];
        int16_t lim = (int16_t)cfg.ch[ch].duty_limit;
        if (d > lim) {
            d = lim;
            limited = 1;
        } else if (d < -lim) {
            d = (int16_t)-lim;
            limited = 1;
        }
        pwm[ch] = duty_to_pwm(d);
    }
    CRITICAL
    {
        if (state == NODE_ENABLED) { /* an ISR may have tripped since the checks */
            for (uint8_t ch = 0; ch < n_channels; ch++)
                hal_pwm_set(ch, pwm[ch]);
            feed_watchdog();
        }
    }
    duty_limited = limited;
    current_mode = 0;
}

static void handle(const proto_msg_t *m, uint8_t unicast)
{
    uint8_t t = m->type, seq = m->seq;
    uint8_t st = state;
    switch (t) {
    case PROTO_PING:
        begin_reply(PROTO_PONG, seq);
        reply.u.pong.protocol_version = PROTO_VERSION;
        reply.u.pong.channels = n_channels;
        reply.u.pong.firmware_version = NODE_FW_VERSION;
        send();
        return;

    case PROTO_ENABLE: {
        uint8_t ok = 0;
        CRITICAL
        {
            if (state == NODE_DISABLED) {
                if (hal_driver_fault()) {
                    trip(PROTO_ST_FAULT_DRIVER);
                } else {
                    outputs_off(); /* duty 0; the bridges get enabled by the first SetDuty */
                    state = NODE_ENABLED;
                    feed_watchdog();
                    ok = 1;
                }
            } else if (state == NODE_ENABLED) {
                feed_watchdog();
                ok = 1;
            }
        }
        if (ok)
            duty_limited = current_mode = 0;
        if (unicast) {
            if (ok)
                send_ack(t, seq);
            else
                send_nack(t, seq, PROTO_NACK_FAULT_LATCHED, (uint8_t)node_status());
        }
        return;
    }

    case PROTO_DISABLE:
        CRITICAL
        {
            outputs_off();
            state = NODE_DISABLED;
            fault_causes = 0;
            wd_left = 0;
        }
        duty_limited = current_mode = 0;
        if (unicast)
            send_ack(t, seq);
        return;

    case PROTO_ESTOP:
        CRITICAL { trip(PROTO_ST_FAULT_ESTOP); }
        if (unicast)
            send_ack(t, seq);
        return;

    case PROTO_SET_DUTY:
        if (st == NODE_DISABLED) {
            send_nack(t, seq, PROTO_NACK_NOT_ENABLED, 0);
            return;
        }
        if (st == NODE_FAULT) {
            send_nack(t, seq, PROTO_NACK_FAULT_LATCHED, (uint8_t)node_status());
            return;
        }
        sample_state(seq);
        do_set_duty(m);
        send_state();
        return;

    case PROTO_SET_CURRENT:
        /* no current loop in this firmware (docs/protocol.md: Nack Unsupported, arg 0x06) */
        send_nack(t, seq, PROTO_NACK_UNSUPPORTED, t);
        return;

    case PROTO_GET_STATE:
        sample_state(seq);
        send_state();
        return;

    case PROTO_CONFIGURE:
        if (st != NODE_DISABLED) {
            send_nack(t, seq, PROTO_NACK_WRONG_STATE, 0);
            return;
        }
        cfg = m->u.config;
        apply_config();
        send_ack(t, seq);
        return;

    case PROTO_GET_STATS:
        begin_reply(PROTO_STATS, seq);
        reply.u.stats = stats;
        CRITICAL { reply.u.stats.watchdog_trips = wdt_trips; }
        send();
        return;

    default: /* reply types: counted as rejected by the caller */
        return;
    }
}

/* ---------------------------------------------------------------- receiver */
static uint8_t raw[PROTO_MAX_RAW];
static uint8_t raw_len, enc_len, code_left, last_code, overflow;
static uint32_t crc_reg = 0xFFFFFFFFUL;

static void rx_reset(void)
{
    raw_len = enc_len = code_left = overflow = 0;
    crc_reg = 0xFFFFFFFFUL;
}

static void rx_emit(uint8_t x)
{
    raw[raw_len++] = x; /* enc_len <= PROTO_MAX_ENCODED bounds raw_len by PROTO_MAX_RAW */
    crc_reg = proto_crc32c_update(crc_reg, x);
}

static void count_error(uint16_t *counter)
{
    (*counter)++;
    rx_error = 1;
}

static void rx_frame(void)
{
    if (overflow || code_left != 0 || raw_len < PROTO_MIN_RAW) {
        count_error(&stats.framing_errors); /* Overflow, Cobs, TooShort */
        return;
    }
    if (crc_reg != PROTO_CRC_RESIDUE) {
        count_error(&stats.crc_errors);
        return;
    }
    uint8_t addr = raw[0];
    uint8_t unicast = addr == my_addr;
    if (!unicast && addr != PROTO_BROADCAST && addr != 0)
        return; /* a good frame for another node: not ours, not an error */

    static proto_msg_t m;
    proto_info_t info;
    proto_err_t e = proto_parse_raw(raw, raw_len, &m, &info);
    if (e != PROTO_OK) {
        count_error(&stats.rejected);
        if (!unicast)
            return; /* never answer a broadcast (or address 0) */
        if (e == PROTO_ERR_UNKNOWN_TYPE) {
            /* An undefined code with a good CRC: a command code (0x01..0x7F) from a newer
             * host gets Nack Unsupported (section 4), a reply code is dropped. */
            if (!(info.type & 0x80))
                send_nack(info.type, info.seq, PROTO_NACK_UNSUPPORTED, info.type);
        } else if (!(info.type & 0x80)) {
            if (e == PROTO_ERR_BAD_LENGTH)
                send_nack(info.type, info.seq, PROTO_NACK_BAD_LENGTH, info.expected_len);
            else if (e == PROTO_ERR_BAD_VALUE)
                send_nack(info.type, info.seq, PROTO_NACK_BAD_VALUE, info.bad_offset);
        }
        return;
    }
    if (m.type & 0x80) { /* a reply type sent to a node */
        count_error(&stats.rejected);
        return;
    }
    if (m.type == PROTO_SET_DUTY && n_channels < 2 && m.u.duty[1] != 0) {
        /* section 4: a one-channel node requires duty1 = 0 */
        count_error(&stats.rejected);
        send_nack(m.type, m.seq, PROTO_NACK_BAD_VALUE, 2);
        return;
    }
    stats.rx_frames++;
    handle(&m, unicast);
}

void node_rx_byte(uint8_t b)
{
    if (b == PROTO_DELIMITER) {
        if (enc_len)
            rx_frame();
        rx_reset();
        return;
    }
    if (enc_len >= PROTO_MAX_ENCODED) {
        overflow = 1;
        return;
    }
    enc_len++;
    if (code_left == 0) { /* a code byte */
        if (enc_len > 1 && last_code != 0xFF)
            rx_emit(0); /* the zero that ended the previous block */
        last_code = b;
        code_left = (uint8_t)(b - 1);
    } else {
        rx_emit(b);
        code_left--;
    }
}

void node_poll(void) { hal_fault_led(state == NODE_FAULT); }
