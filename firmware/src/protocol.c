/* protocol.c - see protocol.h. Byte layouts follow docs/protocol.md; all fields little-endian. */
#include "protocol.h"

#include <stddef.h>

/* ---------------------------------------------------------------- CRC-32C */
/* The 1 KiB table is computed by the preprocessor (C8(i) = eight shift/xor steps of i).
 * It lives in flash on the AVR (whose RAM is 1 KiB in all), read with pgm_read_dword;
 * on a host it is a plain const array. ~20 cycles per byte on the AVR. */
#define T4(i) C8(i), C8(i + 1), C8(i + 2), C8(i + 3)
#define T16(i) T4(i), T4(i + 4), T4(i + 8), T4(i + 12)
#define T64(i) T16(i), T16(i + 16), T16(i + 32), T16(i + 48)
#define P 0x82F63B78UL
#define S(c) (((c) & 1) ? (((c) >> 1) ^ P) : ((c) >> 1))
#define C8(i) ((uint32_t)S(S(S(S(S(S(S(S((uint32_t)(i))))))))))
#if defined(__AVR__)
const uint32_t proto_crc_table[256] PROGMEM = {T64(0), T64(64), T64(128), T64(192)};
#else
const uint32_t proto_crc_table[256] = {T64(0), T64(64), T64(128), T64(192)};
#endif
#undef S
#undef P

uint32_t proto_crc32c(const uint8_t *p, uint8_t n)
{
    uint32_t reg = 0xFFFFFFFFUL;
    while (n--)
        reg = proto_crc32c_update(reg, *p++);
    return ~reg;
}

/* ---------------------------------------------------------------- types */
int8_t proto_payload_len(uint8_t type)
{
    switch (type) {
    case PROTO_PING:
    case PROTO_ENABLE:
    case PROTO_DISABLE:
    case PROTO_ESTOP:
    case PROTO_GET_STATE:
    case PROTO_GET_STATS:
        return 0;
    case PROTO_SET_DUTY:
    case PROTO_SET_CURRENT:
        return 4;
    case PROTO_SYNC_DUTY:
        return PROTO_GROUP_ENTRY; /* per node; see proto_payload_len_ok */
    case PROTO_CONFIGURE:
        return 2 + PROTO_CHANNELS * 8;
    case PROTO_PONG:
        return 4;
    case PROTO_STATE:
        return 6 + PROTO_CHANNELS * 6;
    case PROTO_ACK:
        return 1;
    case PROTO_NACK:
        return 3;
    case PROTO_STATS:
        return 10;
    default:
        return -1;
    }
}

uint8_t proto_payload_len_ok(uint8_t type, uint8_t len)
{
    if (type == PROTO_SYNC_DUTY)
        return len % PROTO_GROUP_ENTRY == 0 && len >= PROTO_GROUP_ENTRY &&
               len <= PROTO_MAX_GROUP * PROTO_GROUP_ENTRY;
    return (int8_t)len == proto_payload_len(type);
}

uint8_t proto_msg_payload_len(const proto_msg_t *m)
{
    if (m->type == PROTO_SYNC_DUTY)
        return (uint8_t)(m->u.sync.nodes * PROTO_GROUP_ENTRY);
    return (uint8_t)proto_payload_len(m->type);
}

uint8_t proto_broadcast_allowed(uint8_t type)
{
    return type == PROTO_ENABLE || type == PROTO_DISABLE || type == PROTO_ESTOP ||
           type == PROTO_SYNC_DUTY;
}

static uint8_t is_command(uint8_t type) { return (type & 0x80) == 0; }

uint8_t proto_status_valid(uint16_t b)
{
    uint8_t fault = (b & PROTO_ST_FAULT) != 0;
    return (b & PROTO_ST_RESERVED) == 0 && !(fault && (b & PROTO_ST_ENABLED)) &&
           (fault || (b & PROTO_ST_FAULT_CAUSES) == 0);
}

static uint8_t address_ok(uint8_t addr, uint8_t type)
{
    if (addr == 0)
        return 0;
    if (addr == PROTO_BROADCAST)
        return proto_broadcast_allowed(type);
    return type != PROTO_SYNC_DUTY; /* a SyncDuty goes to every node or none */
}

/* ---------------------------------------------------------------- COBS */
/* One pass from the end: a zero's code is the distance to the next zero (or past the
 * end), known once everything after it has been seen. No block reaches 254 bytes for
 * n <= 253, so there is no 0xFF code. ~12 cycles a byte on the AVR, where the forward
 * encoder below needs ~20 (its open block's code sits behind a third pointer). */
uint8_t proto_cobs_encode_short(const uint8_t *raw, uint8_t n, uint8_t *out)
{
    const uint8_t *s = raw + n;
    uint8_t *d = out + n + 1;
    uint8_t dist = 1;
    while (s != raw) {
        uint8_t b = *--s;
        if (b) {
            *--d = b;
            dist++;
        } else {
            *--d = dist;
            dist = 1;
        }
    }
    *--d = dist;
    return (uint8_t)(n + 1);
}

uint8_t proto_cobs_encode(const uint8_t *raw, uint8_t n, uint8_t *out)
{
    uint8_t code_at = 0, w = 1, code = 1;
    for (uint8_t i = 0; i < n; i++) {
        uint8_t b = raw[i];
        if (b == 0) {
            out[code_at] = code;
            code_at = w++;
            code = 1;
        } else {
            out[w++] = b;
            if (++code == 0xFF) {
                out[code_at] = code;
                code_at = w++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return w;
}

int16_t proto_cobs_decode(const uint8_t *enc, uint8_t n, uint8_t *out, uint8_t cap)
{
    uint8_t r = 0, w = 0;
    while (r < n) {
        uint8_t code = enc[r];
        if (code == 0)
            return -1;
        uint16_t end = (uint16_t)r + code;
        if (end > n)
            return -1;
        for (uint8_t i = (uint8_t)(r + 1); i < end; i++) {
            if (enc[i] == 0 || w >= cap)
                return -1;
            out[w++] = enc[i];
        }
        r = (uint8_t)end;
        if (code != 0xFF && r < n) {
            if (w >= cap)
                return -1;
            out[w++] = 0;
        }
    }
    return w;
}

/* ---------------------------------------------------------------- little-endian helpers */
static void put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}
static void put32(uint8_t *p, uint32_t v)
{
    put16(p, (uint16_t)v);
    put16(p + 2, (uint16_t)(v >> 16));
}
static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }
static uint32_t get32(const uint8_t *p) { return get16(p) | ((uint32_t)get16(p + 2) << 16); }

void proto_put_state_head(uint8_t *payload, uint32_t timestamp_us, uint16_t status)
{
    put32(payload, timestamp_us);
    put16(payload + 4, status);
}

void proto_put_state_channel(uint8_t *payload, uint8_t ch, int32_t encoder, int16_t current_ma)
{
    put32(payload + 6 + 6 * ch, (uint32_t)encoder);
    put16(payload + 10 + 6 * ch, (uint16_t)current_ma);
}

/* ---------------------------------------------------------------- validation */
proto_err_t proto_validate(const proto_msg_t *m, uint8_t *bad_offset)
{
    uint8_t off = 0;
    switch (m->type) {
    case PROTO_SET_DUTY:
    case PROTO_SET_CURRENT:
        for (uint8_t i = 0; i < PROTO_CHANNELS; i++)
            if (m->u.duty[i] == INT16_MIN) {
                off = (uint8_t)(2 * i);
                goto bad;
            }
        break;
    case PROTO_SYNC_DUTY:
        if (m->u.sync.nodes == 0 || m->u.sync.nodes > PROTO_MAX_GROUP)
            goto bad; /* offset 0 */
        for (uint8_t a = 0; a < m->u.sync.nodes; a++)
            for (uint8_t i = 0; i < PROTO_CHANNELS; i++)
                if (m->u.sync.duty[a][i] == INT16_MIN) {
                    off = (uint8_t)(PROTO_GROUP_ENTRY * a + 2 * i);
                    goto bad;
                }
        break;
    case PROTO_CONFIGURE:
        if (m->u.config.watchdog_ms < PROTO_WATCHDOG_MIN_MS ||
            m->u.config.watchdog_ms > PROTO_WATCHDOG_MAX_MS)
            goto bad; /* offset 0 */
        for (uint8_t i = 0; i < PROTO_CHANNELS; i++) {
            off = (uint8_t)(2 + 8 * i);
            if (m->u.config.ch[i].duty_limit > PROTO_DUTY_FULL)
                goto bad;
            off = (uint8_t)(off + 2);
            if (m->u.config.ch[i].current_limit_ma > PROTO_DUTY_FULL)
                goto bad;
        }
        break;
    case PROTO_PONG:
        if (m->u.pong.protocol_version == 0)
            goto bad;
        off = 1;
        if (m->u.pong.channels == 0 || m->u.pong.channels > PROTO_CHANNELS)
            goto bad;
        break;
    case PROTO_STATE:
        off = 4;
        if (!proto_status_valid(m->u.state.status))
            goto bad;
        break;
    case PROTO_ACK:
        if (proto_payload_len(m->u.ack_request) < 0 || !is_command(m->u.ack_request))
            goto bad;
        break;
    case PROTO_NACK:
        off = 1;
        if (m->u.nack.code < PROTO_NACK_BAD_LENGTH || m->u.nack.code > PROTO_NACK_UNSUPPORTED)
            goto bad;
        break;
    default:
        break;
    }
    return PROTO_OK;
bad:
    if (bad_offset)
        *bad_offset = off;
    return PROTO_ERR_BAD_VALUE;
}

/* ---------------------------------------------------------------- encode */
static uint8_t write_payload(const proto_msg_t *m, uint8_t *p)
{
    switch (m->type) {
    case PROTO_SET_DUTY:
    case PROTO_SET_CURRENT:
        put16(p, (uint16_t)m->u.duty[0]);
        put16(p + 2, (uint16_t)m->u.duty[1]);
        return 4;
    case PROTO_SYNC_DUTY:
        for (uint8_t a = 0; a < m->u.sync.nodes; a++)
            for (uint8_t i = 0; i < PROTO_CHANNELS; i++)
                put16(p + PROTO_GROUP_ENTRY * a + 2 * i, (uint16_t)m->u.sync.duty[a][i]);
        return (uint8_t)(PROTO_GROUP_ENTRY * m->u.sync.nodes);
    case PROTO_CONFIGURE:
        put16(p, m->u.config.watchdog_ms);
        for (uint8_t i = 0; i < PROTO_CHANNELS; i++) {
            uint8_t *q = p + 2 + 8 * i;
            put16(q, m->u.config.ch[i].duty_limit);
            put16(q + 2, m->u.config.ch[i].current_limit_ma);
            put32(q + 4, m->u.config.ch[i].counts_per_rev);
        }
        return 2 + 8 * PROTO_CHANNELS;
    case PROTO_PONG:
        p[0] = m->u.pong.protocol_version;
        p[1] = m->u.pong.channels;
        put16(p + 2, m->u.pong.firmware_version);
        return 4;
    case PROTO_STATE:
        proto_put_state_head(p, m->u.state.timestamp_us, m->u.state.status);
        for (uint8_t i = 0; i < PROTO_CHANNELS; i++)
            proto_put_state_channel(p, i, m->u.state.ch[i].encoder, m->u.state.ch[i].current_ma);
        return 6 + 6 * PROTO_CHANNELS;
    case PROTO_ACK:
        p[0] = m->u.ack_request;
        return 1;
    case PROTO_NACK:
        p[0] = m->u.nack.request;
        p[1] = m->u.nack.code;
        p[2] = m->u.nack.arg;
        return 3;
    case PROTO_STATS:
        put16(p, m->u.stats.rx_frames);
        put16(p + 2, m->u.stats.crc_errors);
        put16(p + 4, m->u.stats.framing_errors);
        put16(p + 6, m->u.stats.rejected);
        put16(p + 8, m->u.stats.watchdog_trips);
        return 10;
    default:
        return 0;
    }
}

uint8_t proto_write_body(const proto_msg_t *m, uint8_t *out)
{
    out[0] = m->addr;
    out[1] = m->type;
    out[2] = m->seq;
    return (uint8_t)(PROTO_HEADER_LEN + write_payload(m, out + PROTO_HEADER_LEN));
}

uint8_t proto_encode_raw(const proto_msg_t *m, uint8_t *out)
{
    if (proto_payload_len(m->type) < 0 || !address_ok(m->addr, m->type) ||
        proto_validate(m, NULL) != PROTO_OK)
        return 0;
    uint8_t n = proto_write_body(m, out);
    put32(out + n, proto_crc32c(out, n));
    return (uint8_t)(n + PROTO_CRC_LEN);
}

uint8_t proto_encode(const proto_msg_t *m, uint8_t *out)
{
    uint8_t raw[PROTO_MAX_RAW];
    uint8_t n = proto_encode_raw(m, raw);
    if (n == 0)
        return 0;
    uint8_t w = proto_cobs_encode(raw, n, out);
    out[w] = PROTO_DELIMITER;
    return (uint8_t)(w + 1);
}

/* ---------------------------------------------------------------- decode */
static void read_payload(proto_msg_t *m, const uint8_t *p, uint8_t len)
{
    switch (m->type) {
    case PROTO_SYNC_DUTY:
        m->u.sync.nodes = (uint8_t)(len / PROTO_GROUP_ENTRY);
        for (uint8_t a = 0; a < PROTO_MAX_GROUP; a++)
            for (uint8_t i = 0; i < PROTO_CHANNELS; i++)
                m->u.sync.duty[a][i] =
                    a < m->u.sync.nodes ? (int16_t)get16(p + PROTO_GROUP_ENTRY * a + 2 * i) : 0;
        break;
    case PROTO_SET_DUTY:
    case PROTO_SET_CURRENT:
        m->u.duty[0] = (int16_t)get16(p);
        m->u.duty[1] = (int16_t)get16(p + 2);
        break;
    case PROTO_CONFIGURE:
        m->u.config.watchdog_ms = get16(p);
        for (uint8_t i = 0; i < PROTO_CHANNELS; i++) {
            const uint8_t *q = p + 2 + 8 * i;
            m->u.config.ch[i].duty_limit = get16(q);
            m->u.config.ch[i].current_limit_ma = get16(q + 2);
            m->u.config.ch[i].counts_per_rev = get32(q + 4);
        }
        break;
    case PROTO_PONG:
        m->u.pong.protocol_version = p[0];
        m->u.pong.channels = p[1];
        m->u.pong.firmware_version = get16(p + 2);
        break;
    case PROTO_STATE:
        m->u.state.timestamp_us = get32(p);
        m->u.state.status = get16(p + 4);
        for (uint8_t i = 0; i < PROTO_CHANNELS; i++) {
            m->u.state.ch[i].encoder = (int32_t)get32(p + 6 + 6 * i);
            m->u.state.ch[i].current_ma = (int16_t)get16(p + 10 + 6 * i);
        }
        break;
    case PROTO_ACK:
        m->u.ack_request = p[0];
        break;
    case PROTO_NACK:
        m->u.nack.request = p[0];
        m->u.nack.code = p[1];
        m->u.nack.arg = p[2];
        break;
    case PROTO_STATS:
        m->u.stats.rx_frames = get16(p);
        m->u.stats.crc_errors = get16(p + 2);
        m->u.stats.framing_errors = get16(p + 4);
        m->u.stats.rejected = get16(p + 6);
        m->u.stats.watchdog_trips = get16(p + 8);
        break;
    default:
        break;
    }
}

proto_err_t proto_parse_raw(const uint8_t *raw, uint8_t n, proto_msg_t *m, proto_info_t *info)
{
    uint8_t body = (uint8_t)(n - PROTO_CRC_LEN);
    info->expected_len = info->bad_offset = 0;
    info->addr = raw[0];
    info->type = raw[1];
    info->seq = raw[2];
    info->payload_len = (uint8_t)(body - PROTO_HEADER_LEN);
    int8_t want = proto_payload_len(raw[1]);
    if (want < 0)
        return PROTO_ERR_UNKNOWN_TYPE;
    info->expected_len = (uint8_t)want;
    if (!address_ok(raw[0], raw[1]))
        return PROTO_ERR_BAD_ADDRESS;
    if (!proto_payload_len_ok(raw[1], info->payload_len)) {
        if (raw[1] == PROTO_SYNC_DUTY) { /* the nearest whole group */
            uint8_t g = (uint8_t)(info->payload_len / PROTO_GROUP_ENTRY);
            g = g < 1 ? 1 : g > PROTO_MAX_GROUP ? PROTO_MAX_GROUP : g;
            info->expected_len = (uint8_t)(g * PROTO_GROUP_ENTRY);
        }
        return PROTO_ERR_BAD_LENGTH;
    }
    m->addr = raw[0];
    m->type = raw[1];
    m->seq = raw[2];
    read_payload(m, raw + PROTO_HEADER_LEN, info->payload_len);
    return proto_validate(m, &info->bad_offset);
}

proto_err_t proto_decode_raw(const uint8_t *raw, uint8_t n, proto_msg_t *m, proto_info_t *info)
{
    proto_info_t dummy;
    if (!info)
        info = &dummy;
    info->addr = info->type = info->seq = 0;
    info->payload_len = info->expected_len = info->bad_offset = 0;
    if (n < PROTO_MIN_RAW)
        return PROTO_ERR_TOO_SHORT;
    uint8_t body = (uint8_t)(n - PROTO_CRC_LEN);
    if (get32(raw + body) != proto_crc32c(raw, body))
        return PROTO_ERR_BAD_CRC;
    return proto_parse_raw(raw, n, m, info);
}

proto_err_t proto_decode(const uint8_t *wire, uint16_t n, proto_msg_t *m, proto_info_t *info)
{
    if (n > 0 && wire[n - 1] == PROTO_DELIMITER)
        n--;
    if (n > PROTO_MAX_ENCODED) {
        if (info) {
            info->addr = info->type = info->seq = 0;
            info->payload_len = info->expected_len = info->bad_offset = 0;
        }
        return PROTO_ERR_OVERFLOW;
    }
    uint8_t raw[PROTO_MAX_RAW];
    int16_t r = proto_cobs_decode(wire, (uint8_t)n, raw, sizeof raw);
    if (r < 0) {
        if (info) {
            info->addr = info->type = info->seq = 0;
            info->payload_len = info->expected_len = info->bad_offset = 0;
        }
        return PROTO_ERR_COBS;
    }
    return proto_decode_raw(raw, (uint8_t)r, m, info);
}

/* ---------------------------------------------------------------- incremental COBS encoder */
void proto_cobs_stream_init(proto_cobs_stream_t *s)
{
    s->scan = 0;
    s->code_at = 0;
    s->k = 1; /* out[0] is the first code byte, filled in later */
}

uint8_t proto_cobs_stream(proto_cobs_stream_t *s, const uint8_t *raw, uint8_t n, uint8_t len,
                          uint8_t *out)
{
    if (s->scan > len)
        return s->k; /* the frame is complete */
    if (s->scan == 0 && n == len) { /* all of it at once (a reply armed for its slot) */
        uint8_t k = proto_cobs_encode_short(raw, len, out);
        out[k++] = PROTO_DELIMITER;
        s->scan = (uint8_t)(len + 1);
        s->k = k;
        return k;
    }
    /* pointers rather than indices: this runs on the reply's critical path */
    const uint8_t *src = raw + s->scan, *end = raw + n;
    uint8_t *dst = out + s->k, *code = out + s->code_at;
    while (src < end) {
        uint8_t b = *src++;
        if (b) {
            *dst++ = b;
        } else {
            *code = (uint8_t)(dst - code); /* the block ends here */
            code = dst++;
        }
    }
    uint8_t ready = (uint8_t)(code - out);
    if (n == len) { /* close the last block, then the delimiter */
        *code = (uint8_t)(dst - code);
        *dst++ = PROTO_DELIMITER;
        ready = (uint8_t)(dst - out);
        s->scan = (uint8_t)(len + 1);
    } else {
        s->scan = n;
    }
    s->code_at = (uint8_t)(code - out);
    s->k = (uint8_t)(dst - out);
    return ready;
}

/* ---------------------------------------------------------------- streaming receiver */
void proto_rx_init(proto_rx_t *rx)
{
    rx->len = 0;
    rx->overflow = 0;
}

uint8_t proto_rx_push(proto_rx_t *rx, uint8_t b, proto_msg_t *m, proto_info_t *info,
                      proto_err_t *err)
{
    if (b != PROTO_DELIMITER) {
        if (rx->len < PROTO_MAX_ENCODED)
            rx->buf[rx->len++] = b;
        else
            rx->overflow = 1;
        return 0;
    }
    if (rx->overflow) {
        rx->len = 0;
        rx->overflow = 0;
        if (info) {
            info->addr = info->type = info->seq = 0;
            info->payload_len = info->expected_len = info->bad_offset = 0;
        }
        *err = PROTO_ERR_OVERFLOW;
        return 1;
    }
    if (rx->len == 0)
        return 0; /* idle fill between frames, not an error */
    *err = proto_decode(rx->buf, rx->len, m, info);
    rx->len = 0;
    return 1;
}

/* ---------------------------------------------------------------- names */
const char *proto_err_name(proto_err_t e)
{
    switch (e) {
    case PROTO_OK: return "Ok";
    case PROTO_ERR_COBS: return "Cobs";
    case PROTO_ERR_TOO_SHORT: return "TooShort";
    case PROTO_ERR_OVERFLOW: return "Overflow";
    case PROTO_ERR_BAD_CRC: return "BadCrc";
    case PROTO_ERR_UNKNOWN_TYPE: return "UnknownType";
    case PROTO_ERR_BAD_ADDRESS: return "BadAddress";
    case PROTO_ERR_BAD_LENGTH: return "BadLength";
    case PROTO_ERR_BAD_VALUE: return "BadValue";
    default: return "?";
    }
}

const char *proto_type_name(uint8_t type)
{
    switch (type) {
    case PROTO_PING: return "Ping";
    case PROTO_ENABLE: return "Enable";
    case PROTO_DISABLE: return "Disable";
    case PROTO_ESTOP: return "EStop";
    case PROTO_SET_DUTY: return "SetDuty";
    case PROTO_SET_CURRENT: return "SetCurrent";
    case PROTO_GET_STATE: return "GetState";
    case PROTO_CONFIGURE: return "Configure";
    case PROTO_GET_STATS: return "GetStats";
    case PROTO_SYNC_DUTY: return "SyncDuty";
    case PROTO_PONG: return "Pong";
    case PROTO_STATE: return "State";
    case PROTO_ACK: return "Ack";
    case PROTO_NACK: return "Nack";
    case PROTO_STATS: return "Stats";
    default: return NULL;
    }
}
