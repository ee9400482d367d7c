/*
 * node.c - see node.h. Implements docs/protocol.md, version 2 (with the group exchange:
 * a broadcast SyncDuty answered by each node of the group in its own time slot, section 7).
 *
 * Timing (section 7: the reply starts <= 40 us after the request's delimiter, its bytes
 * back to back). Building, CRC-ing and COBS-encoding a 27-byte State takes the ATmega16
 * ~2500 cycles (160 us) in plain C, so that work is spread out:
 *  - receive: the UART interrupt COBS-decodes each byte and feeds it into the CRC as it
 *    arrives (node_rx_isr), so at the delimiter the verdict is known at once. For a good
 *    unicast command (every one gets a reply) it opens the reply's transmission right
 *    there: the leading 0x00 goes out ~15 us after the request's end.
 *  - transmit: the main loop writes the reply behind that 0x00 and COBS-encodes it
 *    incrementally (proto_cobs_stream); the UART interrupt sends straight from that
 *    buffer as far as it is final. A State is published in two steps (head, channels),
 *    its CRC follows while it goes out, the new duty is applied after that.
 * Measured in the simulator: see firmware/README.md.
 *
 * Shared with interrupts: state, fault causes and the watchdog counter are changed by
 * node_tick_isr / node_overcurrent_isr (to Fault only) and by the main loop with
 * interrupts off, so a trip can never be lost or undone by a command in flight. The
 * receive queue (rx_head / rx_tail) is written by one side each.
 */
#include "node.h"

#include "hal.h"
#include "protocol.h"

#include <string.h>

#if defined(__GNUC__)
#define ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define ALWAYS_INLINE inline
#endif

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

static proto_stats_t stats; /* watchdog_trips comes from wdt_trips */

static const proto_config_t default_cfg = {
    PROTO_DEFAULT_WATCHDOG_MS,
    {{PROTO_DUTY_FULL, 0, 0}, {PROTO_DUTY_FULL, 0, 0}},
};

/* Enter Fault with a cause (from an ISR or with interrupts off): PWM off at once. */
static void trip(uint8_t cause)
{
    hal_pwm_all_off();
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

/* Restart the watchdog. The tick (HAL_TICK_HZ = 2 kHz) counts it down, so it expires
 * between watchdog_ms and watchdog_ms + 0.5 ms after this (never early). */
static void feed_watchdog(void)
{
    wd_left = (uint16_t)(cfg.watchdog_ms * (HAL_TICK_HZ / 1000u) + 1u);
}

static uint16_t status_of(uint8_t st, uint8_t fc)
{
    uint16_t s = 0;
    if (st == NODE_ENABLED)
        s = PROTO_ST_ENABLED;
    else if (st == NODE_FAULT)
        s = (uint16_t)(PROTO_ST_FAULT | fc);
    if (duty_limited)
        s |= PROTO_ST_DUTY_LIMITED;
    /* an index check failed, or a channel's counter is not there (hal_enc_faults) */
    if (encoder_warn || (hal_enc_faults() & ((1u << n_channels) - 1u)))
        s |= PROTO_ST_ENCODER_WARN;
    if (current_mode)
        s |= PROTO_ST_CURRENT_MODE;
    if (rx_error)
        s |= PROTO_ST_RX_ERROR;
    return s;
}

uint16_t node_status(void)
{
    uint8_t st, fc;
    CRITICAL
    {
        st = state;
        fc = fault_causes;
    }
    return status_of(st, fc);
}

uint8_t node_address(void) { return my_addr; }
uint8_t node_state(void) { return state; }

static void apply_config(void)
{
    for (uint8_t ch = 0; ch < PROTO_CHANNELS; ch++)
        hal_set_current_limit(ch, ch < n_channels ? cfg.ch[ch].current_limit_ma : 0);
}

/* ---------------------------------------------------------------- transmit */
/* The reply is written into tx_raw; tx_publish COBS-encodes what has been written into
 * tx_wire, from which the UART interrupt sends as far as it is final. */
#define TX_FILL_MAX 0 /* no 0x00 idle fill after the leading one: the line just idles, driven */
static uint8_t tx_raw[PROTO_MAX_RAW];
static uint8_t tx_len;
static uint8_t tx_wire[PROTO_MAX_WIRE]; /* COBS(tx_raw) 0x00, sent straight from here */
static uint8_t tx_wire_len;
static proto_cobs_stream_t tx_cobs;
static uint8_t tx_open; /* a reply has been started for the frame being handled */
/* 0 while handling a SyncDuty whose slot was not armed at its delimiter (the main loop
 * was still busy): it is acted on, but not answered, since a late reply could overlap
 * the next node's slot. */
static uint8_t reply_ok = 1;

/* Take over a transmission just opened (by the receive interrupt or tx_begin). */
static void tx_adopt(void)
{
    tx_len = 0;
    tx_wire_len = 0;
    proto_cobs_stream_init(&tx_cobs); /* the HAL sends the leading 0x00 */
    tx_open = 1;
}

/* Start a reply now: its leading 0x00 goes out while the reply is being written. */
static void tx_begin(void)
{
    /* One reply at a time. A request that arrives while the previous reply is still going
     * out (the host broke the section 7 schedule) waits for it: at most ~350 us. The
     * bound (~2 ms) only guards against a hang that cannot happen. */
    for (uint16_t spin = 0; hal_tx_busy() && spin < 4000; spin++) {
    }
    tx_adopt();
    hal_tx_open(tx_wire, TX_FILL_MAX);
}

/* raw[0..n) is written: encode and queue what can be encoded. */
static void tx_publish(uint8_t n)
{
    uint8_t ready = proto_cobs_stream(&tx_cobs, tx_raw, n, tx_len, tx_wire);
    if (ready != tx_wire_len) {
        tx_wire_len = ready;
        hal_tx_avail(ready);
    }
    if (n == tx_len) {
        hal_tx_close();
        tx_open = 0;
    }
}

/* Append the CRC of raw[0..tx_len-4) and publish the rest. */
static void tx_finish(void)
{
    uint8_t n = (uint8_t)(tx_len - PROTO_CRC_LEN);
    uint32_t crc = proto_crc32c(tx_raw, n);
    tx_raw[n] = (uint8_t)crc;
    tx_raw[n + 1] = (uint8_t)(crc >> 8);
    tx_raw[n + 2] = (uint8_t)(crc >> 16);
    tx_raw[n + 3] = (uint8_t)(crc >> 24);
    tx_publish(tx_len);
}

static proto_msg_t reply;

static void begin_reply(uint8_t type, uint8_t seq)
{
    reply.addr = my_addr;
    reply.type = type;
    reply.seq = seq;
}

/* Send `reply` (in the reply already started for this request, or in a new one). */
static void send_reply(void)
{
    if (!tx_open && !reply_ok)
        return;
    if (!tx_open)
        tx_begin();
    tx_len = (uint8_t)(proto_write_body(&reply, tx_raw) + PROTO_CRC_LEN);
    tx_finish();
}

static void send_ack(uint8_t request, uint8_t seq)
{
    begin_reply(PROTO_ACK, seq);
    reply.u.ack_request = request;
    send_reply();
}

static void send_nack(uint8_t request, uint8_t seq, uint8_t code, uint8_t arg)
{
    begin_reply(PROTO_NACK, seq);
    reply.u.nack.request = request;
    reply.u.nack.code = code;
    reply.u.nack.arg = arg;
    send_reply();
}

/* A State reply, sampled now (at the request's delimiter, before a new set-point
 * applies), published as it is written: header, timestamp and status first (the frame
 * starts), then the channels; the CRC follows (tx_finish) while they go out. The status is the node's as the request leaves it (the caller has updated
 * the flags); RX_ERROR and ENCODER_WARN are cleared once reported. The CRC is left to
 * tx_finish. */
static void send_state_head(uint8_t seq)
{
    uint32_t t = hal_enc_latch(); /* every channel's count at t */
    uint16_t status;
    CRITICAL
    {
        status = status_of(state, fault_causes);
        rx_error = 0;
        encoder_warn = 0;
    }
    if (!tx_open && !reply_ok)
        return;
    if (!tx_open)
        tx_begin();
    uint8_t *payload = tx_raw + PROTO_HEADER_LEN;
    tx_raw[0] = my_addr;
    tx_raw[1] = PROTO_STATE;
    tx_raw[2] = seq;
    proto_put_state_head(payload, t, status);
    tx_len = PROTO_HEADER_LEN + 6 + 6 * PROTO_CHANNELS + PROTO_CRC_LEN;
    /* Let the frame start now if the head ends with a zero (the status high byte, 0 unless
     * CURRENT_MODE / RX_ERROR): then the blocks before it are final and keep the line
     * busy ~90 us, time enough for the channels. Otherwise publishing now could let the
     * line idle inside the frame: wait for the channels. */
    /* A reply armed for its slot (or too late for it) is encoded whole, once complete. */
    uint8_t stream = hal_tx_state < 3;
    if ((status >> 8) == 0 && stream)
        tx_publish(PROTO_HEADER_LEN + PROTO_STATE_HEAD_LEN); /* the frame starts */
    for (uint8_t ch = 0; ch < PROTO_CHANNELS; ch++) {
        int32_t e = 0;
        int16_t c = 0;
        if (ch < n_channels) {
            e = hal_enc_read(ch);
            c = hal_current_ma(ch);
        }
        proto_put_state_channel(payload, ch, e, c);
    }
    if (stream)
        tx_publish((uint8_t)(tx_len - PROTO_CRC_LEN));
}

/* ---------------------------------------------------------------- commands */
/* Derived from a SetDuty before its delimiter arrives (see the top of the file). */
static struct {
    int16_t pwm[PROTO_CHANNELS];
} prep;

/* Each channel's sub-count remainder of its last duty, in 1/65536 of a Timer1 count, carried
 * into the next (error feedback, a first-order sigma-delta over control cycles): the PWM's mean
 * over cycles is the commanded duty to 1/65536 of a count, where rounding each duty to the
 * nearest of the 1000 counts left a constant error of up to half a count (0.42 N on the lift,
 * which its law, without integral action, let the lift sink by ~0.2 mm over a lap). */
static uint16_t pwm_residual[PROTO_CHANNELS];

/* duty * HAL_DUTY_MAX / 32768 plus the carried remainder, floored, without a division: a
 * 16 x 16 -> 32 multiply; |result| <= HAL_DUTY_MAX. */
static int16_t duty_to_pwm(uint8_t ch, int16_t d)
{
    int32_t v = (int32_t)d * (int32_t)(2 * HAL_DUTY_MAX) + pwm_residual[ch];
    pwm_residual[ch] = (uint16_t)v;
    return (int16_t)(v >> 16);
}

/* Does a duty command exceed the configured limits (DUTY_LIMITED)? Cheap: it is needed
 * for the State's status before the State goes out. */
static uint8_t duty_exceeds(const int16_t *duty)
{
    for (uint8_t ch = 0; ch < PROTO_CHANNELS; ch++) {
        int16_t lim = (int16_t)cfg.ch[ch].duty_limit;
        if (duty[ch] > lim || duty[ch] < -lim)
            return 1;
    }
    return 0;
}

/* Clamp to the limits and scale to Timer1 counts (after the State has gone out). */
static void prepare(const int16_t *duty)
{
    for (uint8_t ch = 0; ch < PROTO_CHANNELS; ch++) {
        int16_t d = duty[ch];
        int16_t lim = (int16_t)cfg.ch[ch].duty_limit;
        if (d > lim)
            d = lim;
        else if (d < -lim)
            d = (int16_t)-lim;
        prep.pwm[ch] = duty_to_pwm(ch, d);
    }
}

/* SetDuty in Enabled: the State first (sampled before the new duty applies, with the
 * flags the request leaves) and its CRC, then the PWM (~60 us after the delimiter). */
static void set_duty_enabled(uint8_t seq, const int16_t *duty)
{
    CRITICAL
    {
        if (state == NODE_ENABLED)
            feed_watchdog(); /* the command is accepted now; its duty follows the State */
    }
    duty_limited = duty_exceeds(duty);
    current_mode = 0;
    if (tx_open || reply_ok) {
        send_state_head(seq);
        tx_finish(); /* the CRC first: the reply must not wait for it */
    }
    prepare(duty);
    CRITICAL
    {
        if (state == NODE_ENABLED) { /* unless a trip came in the microseconds since */
            for (uint8_t ch = 0; ch < n_channels; ch++)
                hal_pwm_set(ch, prep.pwm[ch]);
        }
    }
}

static void handle(const proto_msg_t *m, uint8_t unicast)
{
    uint8_t t = m->type, seq = m->seq;
    uint8_t st, fc;
    CRITICAL
    {
        st = state;
        fc = fault_causes;
    }
    switch (t) {
    case PROTO_PING:
        begin_reply(PROTO_PONG, seq);
        reply.u.pong.protocol_version = PROTO_VERSION;
        reply.u.pong.channels = n_channels;
        reply.u.pong.firmware_version = NODE_FW_VERSION;
        send_reply();
        return;

    case PROTO_ENABLE: {
        uint8_t ok = 0;
        CRITICAL
        {
            if (state == NODE_DISABLED) {
                if (hal_driver_fault()) {
                    trip(PROTO_ST_FAULT_DRIVER);
                } else {
                    hal_pwm_all_off(); /* duty 0; bridges switch on with the first SetDuty */
                    state = NODE_ENABLED;
                    feed_watchdog();
                    ok = 1;
                }
            } else if (state == NODE_ENABLED) {
                feed_watchdog();
                ok = 1;
            }
        }
        if (ok && st == NODE_DISABLED)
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
            hal_pwm_all_off();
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

    case PROTO_SYNC_DUTY:
        if (my_addr > m->u.sync.nodes)
            return; /* not in the group: no action, no reply */
        if (st == NODE_DISABLED) {
            send_nack(t, seq, PROTO_NACK_NOT_ENABLED, 0);
            return;
        }
        if (st == NODE_FAULT) {
            send_nack(t, seq, PROTO_NACK_FAULT_LATCHED, (uint8_t)status_of(st, fc));
            return;
        }
        set_duty_enabled(seq, m->u.sync.duty[my_addr - 1]);
        return;

    case PROTO_SET_DUTY:
        if (st == NODE_DISABLED) {
            send_nack(t, seq, PROTO_NACK_NOT_ENABLED, 0);
            return;
        }
        if (st == NODE_FAULT) {
            send_nack(t, seq, PROTO_NACK_FAULT_LATCHED, (uint8_t)status_of(st, fc));
            return;
        }
        set_duty_enabled(seq, m->u.duty);
        return;

    case PROTO_SET_CURRENT:
        /* no current loop in this firmware (docs/protocol.md: Nack Unsupported, arg 0x06) */
        send_nack(t, seq, PROTO_NACK_UNSUPPORTED, t);
        return;

    case PROTO_GET_STATE:
        send_state_head(seq);
        tx_finish();
        return;

    case PROTO_CONFIGURE:
        if (st != NODE_DISABLED) {
            send_nack(t, seq, PROTO_NACK_WRONG_STATE, 0);
            return;
        }
        cfg = m->u.config;
        send_ack(t, seq); /* applies at once: the Ack need not wait for the arithmetic */
        apply_config();
        return;

    case PROTO_GET_STATS:
        begin_reply(PROTO_STATS, seq);
        reply.u.stats = stats;
        CRITICAL { reply.u.stats.watchdog_trips = wdt_trips; }
        send_reply();
        return;

    default: /* reply types never get here */
        return;
    }
}

/* ---------------------------------------------------------------- receiver */
/* rx_byte does all of the per-byte work as the bytes come: COBS decode straight into one
 * of the raw buffers and the CRC, so that at the delimiter the verdict is known at once
 * (node_rx_frame takes a frame straight from the UART as it arrives when the main loop
 * sleeps; rx_drain takes what the receive interrupt queued otherwise).
 * A frame for another node is skipped from its address on. A good unicast command (every
 * one gets a reply) has its reply's transmission opened right there by the HAL; the
 * buffer goes to the main loop (node_poll), and the next frame fills the next one. */
#define RX_QUEUE 4 /* frames; a power of two. Absorbs a burst of requests */
typedef struct {
    uint8_t b[PROTO_MAX_RAW];
    uint8_t len;
    uint8_t started; /* the interrupt opened the reply's transmission */
} rx_buf_t;
static rx_buf_t rx_bufs[RX_QUEUE];
static volatile uint8_t rx_head; /* the decoder fills rx_bufs[rx_head] */
static volatile uint8_t rx_tail; /* the main loop works on rx_bufs[rx_tail] until it moves on */
static volatile uint8_t rx_framing, rx_crcbad, rx_lost; /* counted here, added up by main */
volatile uint8_t node_pending;
volatile uint8_t node_rx_slot;

/* The decoder between two bytes. Every raw byte is at most the encoded length less one
 * (the first code byte yields none), so enc_len <= PROTO_MAX_ENCODED bounds raw. */
typedef struct {
    uint32_t crc;    /* CRC register over the raw bytes so far (the residue at the end) */
    uint8_t enc_len; /* encoded bytes of this candidate */
    uint8_t raw_len; /* raw bytes written to rx_bufs[rx_head] */
    uint8_t left;    /* data bytes left in the COBS block; 0: the next byte is a code */
    uint8_t zero;    /* the block just ended implies a 0x00 (unless the frame ends) */
    uint8_t skip;    /* 1: overflow (stop storing), 2: another node's frame */
    uint8_t *out;    /* rx_bufs[rx_head].b */
} rx_dec_t;
_Static_assert(PROTO_MAX_RAW >= PROTO_MAX_ENCODED - 1, "raw buffer covers every candidate");
static rx_dec_t rx_dec = {0xFFFFFFFFUL, 0, 0, 0, 0, 0, rx_bufs[0].b};

/* Slot start of group position p in 4 us ticks after the delimiter: (60 + 32 p) byte
 * times of 5 us (docs/protocol.md section 7), less the ~3 us from the match to the first
 * byte on the line (the receive and compare interrupts' latency, measured on the
 * simulated chips), rounded to the tick: the reply starts within ~1 us of its slot. */
#define SLOT_LATENCY_US 3u
#define SLOT_TICKS(p) ((uint8_t)((300u + 160u * (p) - SLOT_LATENCY_US + 2u) / 4u))

static ALWAYS_INLINE void rx_emit(rx_dec_t *d, uint8_t x)
{
    uint8_t i = d->raw_len;
    d->out[i] = x;
    d->raw_len = (uint8_t)(i + 1);
    d->crc = proto_crc32c_update(d->crc, x);
    /* The address is the first raw byte: another node's frame costs no more than its
     * bytes' interrupts from here on (a corrupted one is not counted either: it names
     * another node). Address 0 is ours to count as BadAddress. */
    if (i == 0 && x != my_addr && x != PROTO_BROADCAST && x != 0)
        d->skip = 2;
}

static ALWAYS_INLINE const uint8_t *rx_byte(rx_dec_t *d, uint8_t b, uint8_t *fill)
{
    if (b != PROTO_DELIMITER) {
        if (d->skip)
            return 0;
        if (d->enc_len >= PROTO_MAX_ENCODED) {
            d->skip = 1; /* Overflow: wait for the delimiter */
            return 0;
        }
        d->enc_len++;
        if (d->left) {
            d->left--;
            rx_emit(d, b);
        } else { /* a code byte: the previous block's implied zero, if any, is data */
            if (d->zero)
                rx_emit(d, 0);
            d->left = (uint8_t)(b - 1);
            d->zero = b != 0xFF;
        }
        return 0;
    }
    const uint8_t *reply = 0;
    uint8_t n = d->enc_len, skip = d->skip, left = d->left, len = d->raw_len;
    uint32_t crc = d->crc;
    d->crc = 0xFFFFFFFFUL;
    d->enc_len = d->raw_len = d->left = d->zero = d->skip = 0;
    if (n == 0)
        return 0; /* idle fill */
    if (skip == 2)
        return 0;
    uint8_t head = rx_head, next = (uint8_t)((head + 1) & (RX_QUEUE - 1));
    rx_buf_t *r = &rx_bufs[head];
    if (skip || left || len < PROTO_MIN_RAW) {
        rx_framing++; /* Overflow, Cobs (a code byte runs past the end), TooShort */
    } else if (crc != PROTO_CRC_RESIDUE) {
        rx_crcbad++;
    } else if (next == rx_tail) {
        rx_lost++; /* the queue is full (a host far off the section 7 schedule) */
    } else {
        r->len = len;
        r->started = 0;
        /* A command for this node, and the main loop has nothing else to do: open the
         * reply now. Otherwise it waits its turn (the main loop opens it). A SyncDuty of
         * a group this node is in: arm the reply for its slot (the HAL's timer). */
        uint8_t plen = (uint8_t)(r->len - PROTO_MIN_RAW);
        uint8_t slot = r->b[0] == PROTO_BROADCAST && r->b[1] == PROTO_SYNC_DUTY &&
                       plen % PROTO_GROUP_ENTRY == 0 &&
                       plen <= PROTO_MAX_GROUP * PROTO_GROUP_ENTRY &&
                       my_addr <= plen / PROTO_GROUP_ENTRY;
        uint8_t cmd = r->b[0] == my_addr && !(r->b[1] & 0x80) && r->b[1] != PROTO_SYNC_DUTY;
        if ((slot || cmd) && hal_tx_state == 0 && head == rx_tail) {
            r->started = 1;
            *fill = TX_FILL_MAX;
            node_rx_slot = slot ? SLOT_TICKS(my_addr - 1) : 0;
            reply = tx_wire;
        }
        rx_head = next;
        d->out = rx_bufs[next].b;
        node_pending = 1;
    }
    return reply;
}

static void count_rejected(void)
{
    CRITICAL
    {
        stats.rejected++;
        rx_error = 1;
    }
}

static int16_t get_i16(const uint8_t *p) { return (int16_t)(p[0] | ((uint16_t)p[1] << 8)); }

/* The hot path, without the generic parser: SetDuty in Enabled and GetState, unicast.
 * Returns 0 if the frame is not one of them (or fails a check): the generic path does it. */
static uint8_t fast_path(const uint8_t *raw, uint8_t len)
{
    if (raw[0] == PROTO_BROADCAST && raw[1] == PROTO_SYNC_DUTY && state == NODE_ENABLED &&
        len >= PROTO_MIN_RAW + PROTO_GROUP_ENTRY * my_addr &&
        proto_payload_len_ok(PROTO_SYNC_DUTY, (uint8_t)(len - PROTO_MIN_RAW))) {
        const uint8_t *e = raw + PROTO_HEADER_LEN + PROTO_GROUP_ENTRY * (my_addr - 1);
        int16_t duty[PROTO_CHANNELS];
        duty[0] = get_i16(e);
        duty[1] = get_i16(e + 2);
        /* any -32768 in the frame refuses it whole (the generic path) */
        for (uint8_t i = PROTO_HEADER_LEN; i + 1 < len - PROTO_CRC_LEN; i += 2)
            if (raw[i] == 0x00 && raw[i + 1] == 0x80)
                return 0;
        if (n_channels < 2 && duty[1] != 0)
            return 0;
        CRITICAL { stats.rx_frames++; }
        set_duty_enabled(raw[2], duty);
        return 1;
    }
    if (raw[0] != my_addr)
        return 0;
    if (raw[1] == PROTO_GET_STATE && len == PROTO_MIN_RAW) {
        CRITICAL { stats.rx_frames++; }
        send_state_head(raw[2]);
        tx_finish();
        return 1;
    }
    if (raw[1] != PROTO_SET_DUTY || len != PROTO_MIN_RAW + 4 || state != NODE_ENABLED)
        return 0;
    int16_t duty[PROTO_CHANNELS];
    duty[0] = get_i16(raw + PROTO_HEADER_LEN);
    duty[1] = get_i16(raw + PROTO_HEADER_LEN + 2);
    if (duty[0] == INT16_MIN || duty[1] == INT16_MIN || (n_channels < 2 && duty[1] != 0))
        return 0;
    CRITICAL { stats.rx_frames++; }
    set_duty_enabled(raw[2], duty);
    return 1;
}

/* Everything else, through the codec's checks (section 3, checks 5..8). */
static void generic_path(const uint8_t *raw, uint8_t len)
{
    proto_msg_t m;
    proto_info_t info;
    uint8_t unicast = raw[0] == my_addr;
    proto_err_t e = proto_parse_raw(raw, len, &m, &info);
    if (e != PROTO_OK) {
        count_rejected();
        uint8_t t = info.type;
        if (!unicast || (t & 0x80) || e == PROTO_ERR_BAD_ADDRESS)
            return; /* never answer a broadcast (a bad SyncDuty included), address 0, a
                     * reply code or a SyncDuty sent unicast (check 6: no reply) */
        if (e == PROTO_ERR_UNKNOWN_TYPE)
            /* an undefined command code with a good CRC (section 4, Nack Unsupported) */
            send_nack(t, info.seq, PROTO_NACK_UNSUPPORTED, t);
        else if (e == PROTO_ERR_BAD_LENGTH)
            send_nack(t, info.seq, PROTO_NACK_BAD_LENGTH, info.expected_len);
        else /* PROTO_ERR_BAD_VALUE */
            send_nack(t, info.seq, PROTO_NACK_BAD_VALUE, info.bad_offset);
        return;
    }
    if (m.type & 0x80) { /* a reply type sent to a node */
        count_rejected();
        return;
    }
    if (m.type == PROTO_SYNC_DUTY && my_addr <= m.u.sync.nodes && n_channels < 2 &&
        m.u.sync.duty[my_addr - 1][1] != 0) {
        count_rejected();
        send_nack(m.type, m.seq, PROTO_NACK_BAD_VALUE, 2); /* offset within the entry */
        return;
    }
    if (m.type == PROTO_SET_DUTY && n_channels < 2 && m.u.duty[1] != 0) {
        /* section 4: a one-channel node requires duty1 = 0 */
        count_rejected();
        send_nack(m.type, m.seq, PROTO_NACK_BAD_VALUE, 2);
        return;
    }
    CRITICAL { stats.rx_frames++; }
    handle(&m, unicast);
}

const uint8_t *node_rx_isr(uint8_t b, uint8_t *fill) { return rx_byte(&rx_dec, b, fill); }

/* A decoded byte's verdict: a reply to open now or to arm for its slot. */
static ALWAYS_INLINE void rx_take(rx_dec_t *d, uint8_t b)
{
    uint8_t fill = 0;
    const uint8_t *reply = rx_byte(d, b, &fill);
    if (reply) {
        if (node_rx_slot)
            hal_tx_arm(reply, fill, node_rx_slot);
        else
            hal_tx_open(reply, fill);
    }
}

/* Take what the receive interrupt queued, opening (or arming) replies as frames end. */
static void rx_drain(void)
{
    rx_dec_t d = rx_dec; /* in registers while the bytes come */
    uint8_t b, budget = 96; /* then back to the main loop (its watchdog kick) */
    while (budget && hal_rx_get(&b)) {
        budget--;
        rx_take(&d, b);
    }
    rx_dec = d;
    if (budget == 0)
        node_pending = 1; /* the budget ran out: come back without sleeping */
}

/* A frame's first byte came while the main loop slept (hal.h): the receive interrupt
 * calls this, with every interrupt masked, to take what the ring holds and the rest of
 * the frame straight from the UART, so that its verdict (and a reply's arming) is ready
 * at its delimiter. */
void node_rx_frame(void)
{
    rx_dec_t d = rx_dec;
    uint8_t b;
    while (hal_rx_get(&b))
        rx_take(&d, b);
    /* to its delimiter, another node's frame too: leaving mid-frame costs more than the
     * UART's two bytes of room while the interrupt takes over */
    while (d.enc_len && hal_rx_poll(&b)) {
        rx_take(&d, b);
        if (b == PROTO_DELIMITER)
            break;
    }
    rx_dec = d;
    node_pending = 1;
}

void node_poll(void)
{
    uint8_t framing, crcbad, lost;
    CRITICAL { node_pending = 0; }
    rx_drain();
    CRITICAL
    {
        framing = rx_framing;
        crcbad = rx_crcbad;
        lost = rx_lost;
        rx_framing = rx_crcbad = rx_lost = 0;
    }
    if (framing | crcbad | lost) {
        stats.framing_errors = (uint16_t)(stats.framing_errors + framing);
        stats.crc_errors = (uint16_t)(stats.crc_errors + crcbad);
        stats.rejected = (uint16_t)(stats.rejected + lost);
        rx_error = 1;
    }
    while (rx_tail != rx_head) {
        const rx_buf_t *r = &rx_bufs[rx_tail];
        tx_open = 0;
        reply_ok = 1;
        if (r->started)
            tx_adopt(); /* the interrupt opened (or armed) the reply: write it */
        else if (r->b[0] == my_addr && !(r->b[1] & 0x80) && r->b[1] != PROTO_SYNC_DUTY)
            tx_begin(); /* its turn came later: open it now */
        else if (r->b[1] == PROTO_SYNC_DUTY)
            reply_ok = 0; /* its slot was not armed: act, but do not answer */
        if (!fast_path(r->b, r->len))
            generic_path(r->b, r->len);
        if (tx_open) /* every path replied; never leave the line hanging */
            send_nack(r->b[1], r->b[2], PROTO_NACK_UNSUPPORTED, r->b[1]);
        rx_tail = (uint8_t)((rx_tail + 1) & (RX_QUEUE - 1));
        rx_drain(); /* what came in meanwhile (a frame's verdict is wanted at its end) */
    }
    hal_fault_led(state == NODE_FAULT);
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
        hal_pwm_all_off();
        state = NODE_DISABLED;
        fault_causes = 0;
        wd_left = 0;
    }
    cfg = default_cfg;
    apply_config();
    memset(&stats, 0, sizeof stats);
    wdt_trips = 0;
    duty_limited = current_mode = rx_error = encoder_warn = 0;
    tx_open = 0;
    CRITICAL
    {
        rx_bufs[0].len = 0;
        rx_head = rx_tail = 0;
        rx_framing = rx_crcbad = rx_lost = 0;
        rx_dec = (rx_dec_t){0xFFFFFFFFUL, 0, 0, 0, 0, 0, rx_bufs[0].b};
        node_pending = 0;
    }
}
