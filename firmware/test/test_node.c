/*
 * test_node - the node logic (src/node.c) on the host, with a fake HAL: frames go in
 * byte by byte through node_rx_isr, node_poll runs, the reply bytes come out of the fake
 * UART. Covers the state machine of docs/protocol.md section 5 command by command, the
 * watchdog (node_tick_isr as the 2 kHz tick), over-current and driver-fault trips, the
 * counters, one-channel nodes, and that every good unicast command gets exactly one reply.
 */
#include "hal.h"
#include "node.h"
#include "protocol.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int passed, failed;
#define CHECK(cond, ...)                                                                      \
    do {                                                                                      \
        if (cond) {                                                                           \
            passed++;                                                                         \
        } else {                                                                              \
            failed++;                                                                         \
            printf("FAIL %s:%d: ", __FILE__, __LINE__);                                       \
            printf(__VA_ARGS__);                                                              \
            printf("\n");                                                                     \
        }                                                                                     \
    } while (0)

/* ---------------------------------------------------------------- fake HAL */
static uint8_t ee[8];
static int16_t pwm[2];
static uint8_t bridge_on[2];
static int32_t enc[2];
static int16_t cur[2];
static uint16_t cur_limit[2];
static uint8_t drv_fault;
static uint32_t now_us;

volatile uint8_t hal_tx_state;
static const uint8_t *tx_buf;
static uint8_t tx_avail, tx_sent, tx_lead;
static uint8_t wire[4096];
static int wire_len;

static void tx_drain(void)
{
    if (hal_tx_state == 0)
        return;
    if (tx_lead) {
        wire[wire_len++] = 0;
        tx_lead = 0;
    }
    while (tx_sent < tx_avail)
        wire[wire_len++] = tx_buf[tx_sent++];
    if (hal_tx_state == 2)
        hal_tx_state = 0;
}

void hal_init(void) {}
uint16_t hal_uart_rx_errors(void) { return 0; }
void hal_tx_open(const uint8_t *buf, uint8_t fill)
{
    (void)fill;
    tx_buf = buf;
    tx_avail = tx_sent = 0;
    tx_lead = 1;
    hal_tx_state = 1;
}
void hal_tx_avail(uint8_t n) { tx_avail = n; }
/* the node's bytes come through feed() here, not through the HAL's ring */
uint8_t hal_rx_get(uint8_t *b)
{
    (void)b;
    return 0;
}
uint8_t hal_rx_poll(uint8_t *b)
{
    (void)b;
    return 0;
}
void hal_tx_arm(const uint8_t *buf, uint8_t fill, uint8_t ticks)
{
    (void)ticks;
    hal_tx_open(buf, fill);
}
void hal_tx_close(void) { hal_tx_state = 2; }
uint8_t hal_tx_busy(void)
{
    tx_drain(); /* the fake UART is infinitely fast */
    return hal_tx_state != 0;
}
void hal_pwm_set(uint8_t ch, int16_t duty)
{
    pwm[ch] = duty;
    bridge_on[ch] = 1;
}
void hal_pwm_all_off(void)
{
    pwm[0] = pwm[1] = 0;
    bridge_on[0] = bridge_on[1] = 0;
}
/* the counters' output registers: what the last latch took from enc[] */
static int32_t enc_latched[2];
static unsigned enc_latches;
uint32_t hal_enc_latch(void)
{
    enc_latched[0] = enc[0];
    enc_latched[1] = enc[1];
    enc_latches++;
    return now_us;
}
int32_t hal_enc_read(uint8_t ch) { return enc_latched[ch]; }
static uint8_t enc_faults;
uint8_t hal_enc_faults(void) { return enc_faults; }
int16_t hal_current_ma(uint8_t ch) { return cur[ch]; }
void hal_set_current_limit(uint8_t ch, uint16_t ma) { cur_limit[ch] = ma; }
uint8_t hal_driver_fault(void) { return drv_fault; }
uint32_t hal_millis(void) { return now_us / 1000; }
uint32_t hal_micros(void) { return now_us; }
uint8_t hal_addr_straps(void) { return 4; }
uint8_t hal_eeprom_read(uint16_t a) { return a < sizeof ee ? ee[a] : 0xFF; }
void hal_eeprom_write(uint16_t a, uint8_t v)
{
    if (a < sizeof ee)
        ee[a] = v;
}
uint8_t hal_reset_cause(void) { return 0; }
void hal_fault_led(uint8_t on) { (void)on; }
void hal_wdt_kick(void) {}
void hal_idle_unless(const volatile uint8_t *p) { (void)p; }

/* ---------------------------------------------------------------- driving the node */
/* Feed wire bytes through the receive "interrupt", honouring its request to start a
 * transmission, then run the main loop once. */
static void feed(const uint8_t *p, int n)
{
    for (int i = 0; i < n; i++) {
        uint8_t fill = 0;
        const uint8_t *buf = node_rx_isr(p[i], &fill);
        if (buf)
            hal_tx_open(buf, fill);
        if (p[i] == 0)
            node_poll();
    }
    node_poll();
    tx_drain();
}

/* Decode everything the node sent since the last call. Returns the number of frames. */
static int replies(proto_msg_t *out, int cap)
{
    proto_rx_t rx;
    proto_rx_init(&rx);
    int n = 0;
    for (int i = 0; i < wire_len; i++) {
        proto_msg_t m;
        proto_info_t info;
        proto_err_t e;
        if (proto_rx_push(&rx, wire[i], &m, &info, &e)) {
            CHECK(e == PROTO_OK, "node sent a frame that does not decode (%s)", proto_err_name(e));
            if (e == PROTO_OK && n < cap)
                out[n++] = m;
        }
    }
    CHECK(rx.len == 0, "node output ends inside a frame");
    wire_len = 0;
    return n;
}

static proto_msg_t req(uint8_t addr, uint8_t type, uint8_t seq)
{
    proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.addr = addr;
    m.type = type;
    m.seq = seq;
    return m;
}

/* Send m, return the number of replies (0 or 1 expected) in *r. */
static int xfer(const proto_msg_t *m, proto_msg_t *r)
{
    uint8_t w[PROTO_MAX_WIRE + 1];
    w[0] = 0;
    uint8_t n = proto_encode(m, w + 1);
    CHECK(n > 0, "cannot encode request type 0x%02X", m->type);
    feed(w, n + 1);
    proto_msg_t got[4];
    int k = replies(got, 4);
    if (k >= 1)
        *r = got[0];
    return k;
}

static void tick(int ms)
{
    for (int i = 0; i < ms; i++) {
        now_us += 1000;
        for (unsigned k = 0; k < HAL_TICK_HZ / 1000; k++)
            node_tick_isr();
    }
}

#define A 9 /* node address in EEPROM */

static int ack(const proto_msg_t *r, int k, uint8_t seq, uint8_t request)
{
    return k == 1 && r->type == PROTO_ACK && r->addr == A && r->seq == seq &&
           r->u.ack_request == request;
}
static int nack(const proto_msg_t *r, int k, uint8_t seq, uint8_t request, uint8_t code,
                uint8_t arg)
{
    return k == 1 && r->type == PROTO_NACK && r->addr == A && r->seq == seq &&
           r->u.nack.request == request && r->u.nack.code == code && r->u.nack.arg == arg;
}
static int state_is(const proto_msg_t *r, int k, uint8_t seq, uint16_t status)
{
    return k == 1 && r->type == PROTO_STATE && r->addr == A && r->seq == seq &&
           r->u.state.status == status;
}

static void boot(uint8_t channels)
{
    memset(ee, 0xFF, sizeof ee);
    ee[0] = A;
    ee[1] = (uint8_t)~A;
    ee[2] = channels;
    ee[3] = (uint8_t)~channels;
    enc[0] = enc[1] = 0;
    cur[0] = cur[1] = 0;
    drv_fault = 0;
    hal_tx_state = 0;
    wire_len = 0;
    node_init();
}

static void test_identity(void)
{
    boot(2);
    CHECK(node_address() == A, "address from EEPROM: %d", node_address());
    memset(ee, 0xFF, sizeof ee); /* erased EEPROM: 1 + straps (4) */
    node_init();
    CHECK(node_address() == 5, "address from straps: %d", node_address());
    boot(2);
    proto_msg_t r;
    proto_msg_t m = req(A, PROTO_PING, 3);
    int k = xfer(&m, &r);
    CHECK(k == 1 && r.type == PROTO_PONG && r.seq == 3 && r.u.pong.protocol_version == 2 &&
              r.u.pong.channels == 2 && r.u.pong.firmware_version == NODE_FW_VERSION,
          "Ping -> Pong");
    m = req(A + 1, PROTO_PING, 4);
    CHECK(xfer(&m, &r) == 0, "a Ping for another node gets no reply");
}

static void test_state_machine(void)
{
    boot(2);
    proto_msg_t r, m;
    int k;
    uint8_t s = 10;
    /* Disabled */
    m = req(A, PROTO_SET_DUTY, s);
    m.u.duty[0] = 1000;
    k = xfer(&m, &r);
    CHECK(nack(&r, k, s, PROTO_SET_DUTY, PROTO_NACK_NOT_ENABLED, 0), "SetDuty in Disabled");
    s++;
    m = req(A, PROTO_SET_CURRENT, s);
    k = xfer(&m, &r);
    CHECK(nack(&r, k, s, PROTO_SET_CURRENT, PROTO_NACK_UNSUPPORTED, PROTO_SET_CURRENT),
          "SetCurrent: no current loop");
    s++;
    m = req(A, PROTO_DISABLE, s);
    k = xfer(&m, &r);
    CHECK(ack(&r, k, s, PROTO_DISABLE), "Disable in Disabled");
    s++;
    m = req(A, PROTO_CONFIGURE, s);
    m.u.config.watchdog_ms = 30;
    m.u.config.ch[0].duty_limit = 16000;
    m.u.config.ch[1].duty_limit = 32767;
    m.u.config.ch[0].current_limit_ma = 2000;
    k = xfer(&m, &r);
    CHECK(ack(&r, k, s, PROTO_CONFIGURE) && cur_limit[0] == 2000 && cur_limit[1] == 0,
          "Configure in Disabled applies");
    s++;
    m = req(A, PROTO_GET_STATE, s);
    enc[0] = 1234;
    enc[1] = -99;
    cur[0] = 250;
    now_us = 777;
    unsigned latches_before = enc_latches;
    k = xfer(&m, &r);
    CHECK(state_is(&r, k, s, 0) && r.u.state.ch[0].encoder == 1234 &&
              r.u.state.ch[1].encoder == -99 && r.u.state.ch[0].current_ma == 250 &&
              r.u.state.timestamp_us == 777,
          "GetState in Disabled");
    /* both channels from one latch, whose instant is the State's timestamp */
    CHECK(enc_latches == latches_before + 1, "GetState latched the encoders %u times, not once",
          enc_latches - latches_before);
    /* Enabled */
    s++;
    m = req(A, PROTO_ENABLE, s);
    k = xfer(&m, &r);
    CHECK(ack(&r, k, s, PROTO_ENABLE) && node_state() == NODE_ENABLED && !bridge_on[0],
          "Enable: Enabled, duty 0");
    s++;
    m = req(A, PROTO_SET_DUTY, s);
    m.u.duty[0] = 32767;
    m.u.duty[1] = -16384;
    k = xfer(&m, &r);
    CHECK(state_is(&r, k, s, PROTO_ST_ENABLED | PROTO_ST_DUTY_LIMITED), "SetDuty clamped");
    /* 1000 steps: 16000 / 32767 * 1000 = 488.3, -16384 / 32767 * 1000 = -500.0 */
    CHECK(pwm[0] == 488 && pwm[1] == -500 && bridge_on[0] && bridge_on[1],
          "PWM 16000/32767 -> 488, -16384 -> -500: %d %d", pwm[0], pwm[1]);
    s++;
    m = req(A, PROTO_SET_DUTY, s);
    m.u.duty[0] = 100;
    m.u.duty[1] = 0;
    k = xfer(&m, &r);
    CHECK(state_is(&r, k, s, PROTO_ST_ENABLED) && pwm[0] == 3, "SetDuty within limits"); /* 3.05 */
    s++;
    m = req(A, PROTO_CONFIGURE, s);
    m.u.config.watchdog_ms = 30;
    k = xfer(&m, &r);
    CHECK(nack(&r, k, s, PROTO_CONFIGURE, PROTO_NACK_WRONG_STATE, 0), "Configure in Enabled");
    s++;
    m = req(A, PROTO_ENABLE, s);
    k = xfer(&m, &r);
    CHECK(ack(&r, k, s, PROTO_ENABLE) && pwm[0] == 3, "Enable in Enabled: stays, keeps duty");
    /* A constant duty: the counts are dithered so that their mean is the duty's exact share of
     * the 1000 counts, 1554 * 1000 / 32768 = 47.4243 (not the nearest count, 47): over 1000
     * SetDuty they sum to 47 424 (hand computation), each 47 or 48. */
    {
        long sum = 0;
        int lo = 1000, hi = -1000;
        for (int i = 0; i < 1000; i++) {
            s++;
            m = req(A, PROTO_SET_DUTY, s);
            m.u.duty[0] = 1554;
            m.u.duty[1] = 0;
            k = xfer(&m, &r);
            sum += pwm[0];
            lo = pwm[0] < lo ? pwm[0] : lo;
            hi = pwm[0] > hi ? pwm[0] : hi;
        }
        CHECK(state_is(&r, k, s, PROTO_ST_ENABLED) && sum >= 47423 && sum <= 47425 && lo == 47 &&
                  hi == 48,
              "duty 1554 x 1000: PWM counts sum to %ld (47 424 +- 1), each %d..%d (47..48)", sum,
              lo, hi);
    }
    /* EStop */
    s++;
    m = req(A, PROTO_ESTOP, s);
    k = xfer(&m, &r);
    CHECK(ack(&r, k, s, PROTO_ESTOP) && node_state() == NODE_FAULT && !bridge_on[0] &&
              pwm[0] == 0,
          "EStop: Fault, PWM off");
    s++;
    m = req(A, PROTO_SET_DUTY, s);
    k = xfer(&m, &r);
    CHECK(nack(&r, k, s, PROTO_SET_DUTY, PROTO_NACK_FAULT_LATCHED,
               PROTO_ST_FAULT | PROTO_ST_FAULT_ESTOP),
          "SetDuty in Fault");
    s++;
    m = req(A, PROTO_ENABLE, s);
    k = xfer(&m, &r);
    CHECK(nack(&r, k, s, PROTO_ENABLE, PROTO_NACK_FAULT_LATCHED,
               PROTO_ST_FAULT | PROTO_ST_FAULT_ESTOP),
          "Enable in Fault");
    s++;
    m = req(A, PROTO_CONFIGURE, s);
    m.u.config.watchdog_ms = 30;
    k = xfer(&m, &r);
    CHECK(nack(&r, k, s, PROTO_CONFIGURE, PROTO_NACK_WRONG_STATE, 0), "Configure in Fault");
    s++;
    m = req(A, PROTO_GET_STATE, s);
    k = xfer(&m, &r);
    CHECK(state_is(&r, k, s, PROTO_ST_FAULT | PROTO_ST_FAULT_ESTOP), "GetState in Fault");
    s++;
    m = req(A, PROTO_DISABLE, s);
    k = xfer(&m, &r);
    CHECK(ack(&r, k, s, PROTO_DISABLE) && node_state() == NODE_DISABLED, "Disable clears");
    s++;
    m = req(A, PROTO_ESTOP, s);
    k = xfer(&m, &r);
    CHECK(ack(&r, k, s, PROTO_ESTOP) && node_state() == NODE_FAULT, "EStop in Disabled");
    /* broadcasts: same action, no reply */
    m = req(PROTO_BROADCAST, PROTO_DISABLE, 1);
    k = xfer(&m, &r);
    CHECK(k == 0 && node_state() == NODE_DISABLED, "broadcast Disable");
    m = req(PROTO_BROADCAST, PROTO_ENABLE, 2);
    k = xfer(&m, &r);
    CHECK(k == 0 && node_state() == NODE_ENABLED, "broadcast Enable");
    m = req(PROTO_BROADCAST, PROTO_ESTOP, 3);
    k = xfer(&m, &r);
    CHECK(k == 0 && node_state() == NODE_FAULT, "broadcast EStop");
    /* driver fault at Enable */
    m = req(A, PROTO_DISABLE, 4);
    xfer(&m, &r);
    drv_fault = 1;
    m = req(A, PROTO_ENABLE, 5);
    k = xfer(&m, &r);
    CHECK(nack(&r, k, 5, PROTO_ENABLE, PROTO_NACK_FAULT_LATCHED,
               PROTO_ST_FAULT | PROTO_ST_FAULT_DRIVER),
          "Enable with the driver fault input asserted");
    drv_fault = 0;
}

static void test_watchdog(void)
{
    boot(2);
    proto_msg_t r, m;
    int k;
    m = req(A, PROTO_ENABLE, 1); /* default watchdog: 50 ms */
    xfer(&m, &r);
    m = req(A, PROTO_SET_DUTY, 2);
    m.u.duty[0] = 8000;
    xfer(&m, &r);
    for (int i = 0; i < 10; i++) { /* Ping / GetState do not feed it */
        tick(4);
        m = req(A, i % 2 ? PROTO_PING : PROTO_GET_STATE, (uint8_t)(3 + i));
        xfer(&m, &r);
    }
    tick(9); /* 49 ms */
    CHECK(node_state() == NODE_ENABLED && bridge_on[0], "no trip before the timeout");
    tick(1); /* 50 ms: the tick that lands on it may be the one just after the feed */
    tick(1); /* 51 ms */
    CHECK(node_state() == NODE_FAULT && !bridge_on[0] && pwm[0] == 0,
          "trip within 1 ms after the timeout, PWM off");
    m = req(A, PROTO_GET_STATE, 20);
    k = xfer(&m, &r);
    CHECK(state_is(&r, k, 20, PROTO_ST_FAULT | PROTO_ST_FAULT_WATCHDOG), "FAULT_WATCHDOG");
    m = req(A, PROTO_GET_STATS, 21);
    k = xfer(&m, &r);
    CHECK(k == 1 && r.type == PROTO_STATS && r.u.stats.watchdog_trips == 1, "wdt counter");
    tick(1000);
    CHECK(node_state() == NODE_FAULT, "latched");
    m = req(A, PROTO_DISABLE, 22);
    xfer(&m, &r);
    m = req(A, PROTO_ENABLE, 23);
    k = xfer(&m, &r);
    CHECK(ack(&r, k, 23, PROTO_ENABLE), "Disable + Enable re-arms");
    /* a fed watchdog does not trip */
    for (int i = 0; i < 200; i++) {
        tick(40);
        m = req(A, PROTO_SET_DUTY, (uint8_t)i);
        m.u.duty[0] = 100;
        xfer(&m, &r);
    }
    CHECK(node_state() == NODE_ENABLED, "fed every 40 ms: no trip");
    /* over-current from the HAL */
    node_overcurrent_isr(1);
    CHECK(node_state() == NODE_FAULT && !bridge_on[0], "over-current trip");
    m = req(A, PROTO_GET_STATE, 30);
    k = xfer(&m, &r);
    CHECK(state_is(&r, k, 30, PROTO_ST_FAULT | PROTO_ST_FAULT_OVERCURRENT), "FAULT_OVERCURRENT");
    /* driver fault while enabled */
    m = req(A, PROTO_DISABLE, 31);
    xfer(&m, &r);
    m = req(A, PROTO_ENABLE, 32);
    xfer(&m, &r);
    drv_fault = 1;
    tick(1);
    CHECK(node_state() == NODE_FAULT, "driver fault trip");
    drv_fault = 0;
}

static void test_errors(void)
{
    boot(2);
    proto_msg_t r, m;
    int k;
    /* a bad CRC: no reply, counted, RX_ERROR in the next State and only there */
    m = req(A, PROTO_PING, 1);
    uint8_t raw[PROTO_MAX_RAW], w[PROTO_MAX_WIRE + 1];
    uint8_t n = proto_encode_raw(&m, raw);
    raw[n - 1] ^= 0x40;
    w[0] = 0;
    uint8_t wn = proto_cobs_encode(raw, n, w + 1);
    w[1 + wn] = 0;
    feed(w, wn + 2);
    CHECK(replies(&r, 1) == 0, "bad CRC: no reply");
    /* garbage */
    uint8_t junk[300];
    for (int i = 0; i < 300; i++)
        junk[i] = (uint8_t)(i * 37 + 11);
    feed(junk, sizeof junk);
    CHECK(replies(&r, 1) == 0, "garbage: no reply");
    /* too long, too short */
    uint8_t longf[40];
    memset(longf, 0x55, sizeof longf);
    longf[1] = A; /* addressed to this node: counted (another node's would be skipped) */
    longf[39] = 0;
    const uint8_t flush = 0; /* ends whatever the garbage left open */
    feed(&flush, 1);
    feed(longf, sizeof longf);
    uint8_t shortf[] = {0x03, A, 0x01, 0x00};
    feed(shortf, sizeof shortf);
    /* a frame for this node with a broken CRC (garbage that does not start with this
     * node's address or the broadcast address is skipped, not counted) */
    m = req(A, PROTO_GET_STATE, 1);
    n = proto_encode(&m, w + 1);
    w[0] = 0;
    w[n - 2] ^= 0x10; /* a CRC byte (the last before the delimiter) */
    feed(w, n + 1);
    CHECK(replies(&r, 1) == 0, "bad CRC: no reply");
    m = req(A, PROTO_GET_STATE, 2);
    k = xfer(&m, &r);
    CHECK(state_is(&r, k, 2, PROTO_ST_RX_ERROR), "RX_ERROR reported");
    m = req(A, PROTO_GET_STATE, 3);
    k = xfer(&m, &r);
    CHECK(state_is(&r, k, 3, 0), "RX_ERROR cleared once reported");
    /* bad length / value / unknown command: Nack; reply types: dropped */
    m = req(A, PROTO_PING, 4);
    n = proto_write_body(&m, raw);
    raw[n++] = 0xAA; /* one payload byte too many */
    uint32_t c = proto_crc32c(raw, n);
    for (int i = 0; i < 4; i++)
        raw[n++] = (uint8_t)(c >> (8 * i));
    wn = proto_cobs_encode(raw, n, w + 1);
    w[1 + wn] = 0;
    feed(w, wn + 2);
    k = replies(&r, 1);
    CHECK(nack(&r, k, 4, PROTO_PING, PROTO_NACK_BAD_LENGTH, 0), "Ping with a payload");
    m = req(A, PROTO_CONFIGURE, 5);
    m.u.config.watchdog_ms = 0;
    n = proto_write_body(&m, raw); /* proto_encode refuses it: write it by hand */
    c = proto_crc32c(raw, n);
    for (int i = 0; i < 4; i++)
        raw[n++] = (uint8_t)(c >> (8 * i));
    wn = proto_cobs_encode(raw, n, w + 1);
    w[1 + wn] = 0;
    feed(w, wn + 2);
    k = replies(&r, 1);
    CHECK(nack(&r, k, 5, PROTO_CONFIGURE, PROTO_NACK_BAD_VALUE, 0), "watchdog_ms 0");
    raw[0] = A;
    raw[1] = 0x42;
    raw[2] = 6;
    c = proto_crc32c(raw, 3);
    for (int i = 0; i < 4; i++)
        raw[3 + i] = (uint8_t)(c >> (8 * i));
    wn = proto_cobs_encode(raw, 7, w + 1);
    w[1 + wn] = 0;
    feed(w, wn + 2);
    k = replies(&r, 1);
    CHECK(nack(&r, k, 6, 0x42, PROTO_NACK_UNSUPPORTED, 0x42), "unknown command code");
    raw[1] = 0x83; /* an Ack sent to a node */
    raw[3] = PROTO_PING;
    c = proto_crc32c(raw, 4);
    for (int i = 0; i < 4; i++)
        raw[4 + i] = (uint8_t)(c >> (8 * i));
    wn = proto_cobs_encode(raw, 8, w + 1);
    w[1 + wn] = 0;
    feed(w, wn + 2);
    CHECK(replies(&r, 1) == 0, "a reply type sent to a node: dropped");
    m = req(A, PROTO_GET_STATS, 7);
    k = xfer(&m, &r);
    CHECK(k == 1 && r.type == PROTO_STATS && r.u.stats.crc_errors >= 1 &&
              r.u.stats.framing_errors >= 2 && r.u.stats.rejected == 4,
          "Stats: crc %d framing %d rejected %d", r.u.stats.crc_errors, r.u.stats.framing_errors,
          r.u.stats.rejected);
}

/* The receive checks in their order (docs/protocol.md section 3), one candidate each,
 * decoded byte by byte as it comes: the count each lands in, exactly. */
static void stats_now(uint8_t seq, proto_msg_t *r)
{
    proto_msg_t m = req(A, PROTO_GET_STATS, seq);
    CHECK(xfer(&m, r) == 1 && r->type == PROTO_STATS, "GetStats %d answered", seq);
}

static void test_receive_checks(void)
{
    boot(2);
    proto_msg_t m, r;
    uint8_t w[80];
    const uint8_t flush = 0;
    /* Cobs: the last code byte claims one data byte more than the candidate holds */
    m = req(A, PROTO_GET_STATE, 1);
    int n = proto_encode(&m, w + 1);
    w[0] = 0;
    int last_code = 0;
    for (int j = 1; j < n; j += w[j]) /* code bytes of the encoded frame (w[n] = 0) */
        last_code = j;
    w[last_code]++;
    feed(w, n + 1);
    CHECK(replies(&r, 1) == 0, "COBS code past the end: no reply");
    stats_now(2, &r);
    CHECK(r.u.stats.framing_errors == 1 && r.u.stats.crc_errors == 0,
          "COBS error counted as framing: framing %d crc %d", r.u.stats.framing_errors,
          r.u.stats.crc_errors);
    /* Overflow: 33 encoded bytes (one block of 32 data, never a zero) addressed to A */
    uint8_t lng[35];
    lng[0] = 33;
    lng[1] = A;
    for (int i = 2; i < 34; i++)
        lng[i] = (uint8_t)(0x40 + i);
    lng[34] = 0;
    feed(&flush, 1);
    feed(lng, sizeof lng);
    /* TooShort: 6 raw bytes */
    const uint8_t shortf[] = {0x07, A, 0x01, 0x02, 0x03, 0x04, 0x05, 0x00};
    feed(shortf, sizeof shortf);
    stats_now(3, &r);
    CHECK(r.u.stats.framing_errors == 3 && r.u.stats.crc_errors == 0,
          "overflow and too short: framing %d crc %d", r.u.stats.framing_errors,
          r.u.stats.crc_errors);
    /* BadCrc on a frame of the right length, then a good one still decodes */
    m = req(A, PROTO_GET_STATE, 4);
    n = proto_encode(&m, w + 1);
    w[n - 3] ^= 0x04;
    if (w[n - 3] == 0)
        w[n - 3] = 0x04;
    feed(w, n + 1);
    m = req(A, PROTO_GET_STATE, 5);
    CHECK(xfer(&m, &r) == 1 && r.type == PROTO_STATE && r.seq == 5,
          "a good frame right after a bad one");
    stats_now(6, &r);
    CHECK(r.u.stats.framing_errors == 3 && r.u.stats.crc_errors == 1,
          "bad CRC counted: framing %d crc %d", r.u.stats.framing_errors, r.u.stats.crc_errors);
    /* an overflowing candidate for another node is skipped from its address: not counted */
    lng[1] = (uint8_t)(A + 1);
    feed(lng, sizeof lng);
    stats_now(7, &r);
    CHECK(r.u.stats.framing_errors == 3, "another node's overflow not counted: framing %d",
          r.u.stats.framing_errors);
}

static void test_one_channel(void)
{
    boot(1);
    proto_msg_t r, m;
    int k;
    m = req(A, PROTO_PING, 1);
    k = xfer(&m, &r);
    CHECK(k == 1 && r.u.pong.channels == 1, "one-channel Pong");
    m = req(A, PROTO_ENABLE, 2);
    xfer(&m, &r);
    m = req(A, PROTO_SET_DUTY, 3);
    m.u.duty[1] = 5;
    k = xfer(&m, &r);
    CHECK(nack(&r, k, 3, PROTO_SET_DUTY, PROTO_NACK_BAD_VALUE, 2), "duty1 != 0 on 1 channel");
    enc[1] = 555;
    m = req(A, PROTO_SET_DUTY, 4);
    m.u.duty[0] = 5;
    k = xfer(&m, &r);
    CHECK(state_is(&r, k, 4, PROTO_ST_ENABLED | PROTO_ST_RX_ERROR) && r.u.state.ch[1].encoder == 0,
          "unpopulated channel reports zeros");
    /* the unpopulated channel's counter missing: nothing to flag */
    enc_faults = 2;
    m = req(A, PROTO_GET_STATE, 5);
    k = xfer(&m, &r);
    CHECK(state_is(&r, k, 5, PROTO_ST_ENABLED), "no ENCODER_WARN for channel 1 of 1 (0x%04X)",
          r.u.state.status);
    enc_faults = 0;
}

/* A channel whose counter did not read back its configuration: every State says so. */
static void test_encoder_fault(void)
{
    boot(2);
    enc_faults = 2;
    proto_msg_t r, m;
    int k;
    for (uint8_t s = 1; s <= 3; s++) {
        m = req(A, PROTO_GET_STATE, s);
        k = xfer(&m, &r);
        CHECK(state_is(&r, k, s, PROTO_ST_ENCODER_WARN),
              "State %u: ENCODER_WARN while channel 1's counter is missing (0x%04X)", s,
              r.u.state.status);
    }
    enc_faults = 0;
    m = req(A, PROTO_GET_STATE, 4);
    k = xfer(&m, &r);
    CHECK(state_is(&r, k, 4, 0), "no ENCODER_WARN with both counters (0x%04X)",
          r.u.state.status);
}


/* Protocol version 2's group exchange: a SyncDuty broadcast, node 3 of the group. */
static void test_sync_duty(void)
{
    boot(2);
    ee[0] = 3; /* this node: address 3 */
    ee[1] = (uint8_t)~3;
    node_init();
    CHECK(node_address() == 3, "address 3: %d", node_address());
    proto_msg_t r[4], m;
    int k;
    m = req(PROTO_BROADCAST, PROTO_SYNC_DUTY, 20);
    m.u.sync.nodes = 3;
    m.u.sync.duty[2][0] = 16000;
    m.u.sync.duty[2][1] = -16384;
    /* Disabled: the Nack a SetDuty would get, in the slot */
    uint8_t w[PROTO_MAX_WIRE + 1];
    w[0] = 0;
    uint8_t n = proto_encode(&m, w + 1);
    CHECK(n == 21, "SyncDuty for 3 nodes: 21 bytes on the wire, %d", n);
    feed(w, n + 1);
    /* slot of position 2: (60 + 32 * 2) byte times of 5 us = 620 us, less the 3 us of
     * interrupt latency to the first byte: 617 us = 154 ticks of 4 us (154.25) */
    CHECK(node_rx_slot == 154, "slot armed at 154 ticks: %d", node_rx_slot);
    k = replies(r, 4);
    CHECK(k == 1 && r[0].type == PROTO_NACK && r[0].addr == 3 && r[0].seq == 20 &&
              r[0].u.nack.request == PROTO_SYNC_DUTY &&
              r[0].u.nack.code == PROTO_NACK_NOT_ENABLED,
          "SyncDuty while Disabled: Nack NotEnabled");
    proto_msg_t e = req(3, PROTO_ENABLE, 21);
    n = proto_encode(&e, w + 1);
    feed(w, n + 1);
    replies(r, 4);
    /* Enabled: entry 3 applies, one State with the command's seq */
    enc[0] = 1234;
    m.seq = 22;
    n = proto_encode(&m, w + 1);
    feed(w, n + 1);
    k = replies(r, 4);
    CHECK(k == 1 && r[0].type == PROTO_STATE && r[0].addr == 3 && r[0].seq == 22 &&
              r[0].u.state.ch[0].encoder == 1234 && pwm[0] == 488 && pwm[1] == -500,
          "SyncDuty: node 3 applies its entry (pwm %d %d) and answers once", pwm[0], pwm[1]);
    /* a group of 2: node 3 is not in it, keeps its duty, stays silent */
    m.u.sync.nodes = 2;
    m.u.sync.duty[2][0] = m.u.sync.duty[2][1] = 0;
    m.u.sync.duty[0][0] = 5;
    m.seq = 23;
    n = proto_encode(&m, w + 1);
    feed(w, n + 1);
    CHECK(replies(r, 4) == 0 && pwm[0] == 488, "not in the group: no action, no reply");
    /* a bad SyncDuty (unicast) is dropped without a reply */
    m.addr = 3;
    n = proto_encode(&m, w + 1);
    CHECK(n == 0, "a unicast SyncDuty does not encode");
    /* another node's unicast frame is skipped from its address byte: no reply, no count */
    proto_msg_t g = req(2, PROTO_GET_STATE, 24);
    n = proto_encode(&g, w + 1);
    w[n - 2] ^= 0x01; /* even with a broken CRC */
    feed(w, n + 1);
    CHECK(replies(r, 4) == 0, "another node's frame: no reply");
    g = req(3, PROTO_GET_STATS, 25);
    n = proto_encode(&g, w + 1);
    feed(w, n + 1);
    k = replies(r, 4);
    CHECK(k == 1 && r[0].type == PROTO_STATS && r[0].u.stats.crc_errors == 0 &&
              r[0].u.stats.rx_frames == 5, /* 4 SyncDuty/Enable, this GetStats */
          "another node's frames are not counted: rx %d crc %d", r[0].u.stats.rx_frames,
          r[0].u.stats.crc_errors);
    /* watchdog fed by the group command */
    m.addr = PROTO_BROADCAST;
    m.u.sync.nodes = 3;
    m.seq = 26;
    n = proto_encode(&m, w + 1);
    for (int i = 0; i < 10; i++) {
        tick(40);
        feed(w, n + 1);
        replies(r, 4);
    }
    CHECK(node_state() == NODE_ENABLED, "SyncDuty every 40 ms feeds the 50 ms watchdog");
    tick(60);
    CHECK(node_state() == NODE_FAULT, "without it the watchdog trips");
}

static void test_sustained(void)
{
    /* 5000 SetDuty in a row, each answered once, nothing lost */
    boot(2);
    proto_msg_t r, m;
    m = req(A, PROTO_ENABLE, 1);
    xfer(&m, &r);
    int good = 0;
    for (int i = 0; i < 5000; i++) {
        tick(1);
        m = req(A, PROTO_SET_DUTY, (uint8_t)i);
        m.u.duty[0] = (int16_t)(i - 2500);
        good += xfer(&m, &r) == 1 && r.type == PROTO_STATE && r.seq == (uint8_t)i &&
                r.u.state.status == PROTO_ST_ENABLED;
    }
    CHECK(good == 5000, "%d of 5000 SetDuty answered by an Enabled State", good);
    m = req(A, PROTO_GET_STATS, 2);
    xfer(&m, &r);
    CHECK(r.type == PROTO_STATS && r.u.stats.rejected == 0 && r.u.stats.crc_errors == 0,
          "no errors: rejected %d", r.u.stats.rejected);
}

int main(void)
{
    test_identity();
    test_state_machine();
    test_watchdog();
    test_errors();
    test_receive_checks();
    test_one_channel();
    test_encoder_fault();
    test_sync_duty();
    test_sustained();
    printf("test_node: %d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
