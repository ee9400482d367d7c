/*
 * test_protocol - the C codec (src/protocol.c) against the shared byte-level vectors
 * (crates/anat-protocol/tests/data/vectors.txt, format in docs/protocol.md section 9).
 *
 * Valid vectors: the message built from the named fields encodes to exactly raw= and
 * frame=; frame= decodes (one-shot and byte-by-byte through the streaming receiver)
 * back to the same message. Invalid vectors: a fresh receiver drops the frame with
 * exactly the stated error. Plus: the CRC check value, and every single-bit flip of
 * every valid frame is rejected.
 */
#include "protocol.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int passed, failed;

#define CHECK(cond, ...)                                                                      \
    do {                                                                                      \
        if (cond)                                                                             \
            passed++;                                                                         \
        else {                                                                                \
            failed++;                                                                         \
            printf("FAIL %s:%d: ", __FILE__, __LINE__);                                       \
            printf(__VA_ARGS__);                                                              \
            printf("\n");                                                                     \
        }                                                                                     \
    } while (0)

static int unhex(const char *s, uint8_t *out, int cap)
{
    int n = (int)strlen(s);
    if (n % 2 || n / 2 > cap)
        return -1;
    for (int i = 0; i < n / 2; i++) {
        unsigned v;
        if (sscanf(s + 2 * i, "%2x", &v) != 1)
            return -1;
        out[i] = (uint8_t)v;
    }
    return n / 2;
}

static void hex(const uint8_t *p, int n, char *out)
{
    for (int i = 0; i < n; i++)
        sprintf(out + 2 * i, "%02X", p[i]);
    out[2 * n] = 0;
}

static int type_from_name(const char *s)
{
    for (int t = 0; t < 256; t++) {
        const char *n = proto_type_name((uint8_t)t);
        if (n && strcmp(n, s) == 0)
            return t;
    }
    return -1;
}

static int err_from_name(const char *s)
{
    for (int e = 0; e < PROTO_ERR_COUNT; e++)
        if (strcmp(proto_err_name((proto_err_t)e), s) == 0)
            return e;
    return -1;
}

/* Sets field `key` of m; returns 0 if the key does not belong to m's type. */
static int set_field(proto_msg_t *m, const char *key, const char *val)
{
    long long v = strtoll(val, NULL, 0);
    switch (m->type) {
    case PROTO_SYNC_DUTY: {
        int a = 0, c = 0;
        if (sscanf(key, "node%d_duty%d", &a, &c) != 2 || a < 1 || a > PROTO_MAX_GROUP || c < 0 ||
            c >= PROTO_CHANNELS)
            return 0;
        m->u.sync.duty[a - 1][c] = (int16_t)v;
        if (m->u.sync.nodes < a)
            m->u.sync.nodes = (uint8_t)a;
        return 1;
    }
    case PROTO_SET_DUTY:
        if (!strcmp(key, "duty0")) m->u.duty[0] = (int16_t)v;
        else if (!strcmp(key, "duty1")) m->u.duty[1] = (int16_t)v;
        else return 0;
        return 1;
    case PROTO_SET_CURRENT:
        if (!strcmp(key, "cur0")) m->u.current_ma[0] = (int16_t)v;
        else if (!strcmp(key, "cur1")) m->u.current_ma[1] = (int16_t)v;
        else return 0;
        return 1;
    case PROTO_CONFIGURE: {
        proto_config_t *c = &m->u.config;
        if (!strcmp(key, "watchdog_ms")) c->watchdog_ms = (uint16_t)v;
        else if (!strcmp(key, "duty_limit0")) c->ch[0].duty_limit = (uint16_t)v;
        else if (!strcmp(key, "current_limit0")) c->ch[0].current_limit_ma = (uint16_t)v;
        else if (!strcmp(key, "cpr0")) c->ch[0].counts_per_rev = (uint32_t)v;
        else if (!strcmp(key, "duty_limit1")) c->ch[1].duty_limit = (uint16_t)v;
        else if (!strcmp(key, "current_limit1")) c->ch[1].current_limit_ma = (uint16_t)v;
        else if (!strcmp(key, "cpr1")) c->ch[1].counts_per_rev = (uint32_t)v;
        else return 0;
        return 1;
    }
    case PROTO_PONG:
        if (!strcmp(key, "protocol")) m->u.pong.protocol_version = (uint8_t)v;
        else if (!strcmp(key, "channels")) m->u.pong.channels = (uint8_t)v;
        else if (!strcmp(key, "fw")) m->u.pong.firmware_version = (uint16_t)v;
        else return 0;
        return 1;
    case PROTO_STATE: {
        proto_state_t *s = &m->u.state;
        if (!strcmp(key, "t_us")) s->timestamp_us = (uint32_t)v;
        else if (!strcmp(key, "status")) s->status = (uint16_t)v;
        else if (!strcmp(key, "enc0")) s->ch[0].encoder = (int32_t)v;
        else if (!strcmp(key, "cur0")) s->ch[0].current_ma = (int16_t)v;
        else if (!strcmp(key, "enc1")) s->ch[1].encoder = (int32_t)v;
        else if (!strcmp(key, "cur1")) s->ch[1].current_ma = (int16_t)v;
        else return 0;
        return 1;
    }
    case PROTO_ACK:
        if (!strcmp(key, "request")) m->u.ack_request = (uint8_t)v;
        else return 0;
        return 1;
    case PROTO_NACK:
        if (!strcmp(key, "request")) m->u.nack.request = (uint8_t)v;
        else if (!strcmp(key, "code")) m->u.nack.code = (uint8_t)v;
        else if (!strcmp(key, "arg")) m->u.nack.arg = (uint8_t)v;
        else return 0;
        return 1;
    case PROTO_STATS: {
        proto_stats_t *s = &m->u.stats;
        if (!strcmp(key, "rx")) s->rx_frames = (uint16_t)v;
        else if (!strcmp(key, "crc")) s->crc_errors = (uint16_t)v;
        else if (!strcmp(key, "framing")) s->framing_errors = (uint16_t)v;
        else if (!strcmp(key, "rejected")) s->rejected = (uint16_t)v;
        else if (!strcmp(key, "wdt")) s->watchdog_trips = (uint16_t)v;
        else return 0;
        return 1;
    }
    default:
        return 0;
    }
}

/* Two messages are equal if they encode to the same raw bytes (the encoding is a
 * bijection on valid messages of a fixed-length type) and have the same header. */
static int msg_equal(const proto_msg_t *a, const proto_msg_t *b)
{
    uint8_t ra[PROTO_MAX_RAW], rb[PROTO_MAX_RAW];
    uint8_t na = proto_encode_raw(a, ra), nb = proto_encode_raw(b, rb);
    return a->addr == b->addr && a->type == b->type && a->seq == b->seq && na && na == nb &&
           memcmp(ra, rb, na) == 0;
}

static proto_err_t stream_decode(const uint8_t *wire, int n, proto_msg_t *m, int *verdicts)
{
    proto_rx_t rx;
    proto_rx_init(&rx);
    proto_err_t err = PROTO_OK, e;
    proto_info_t info;
    *verdicts = 0;
    for (int i = 0; i < n; i++)
        if (proto_rx_push(&rx, wire[i], m, &info, &e)) {
            err = e;
            (*verdicts)++;
        }
    return err;
}

static int bitflips_rejected(const uint8_t *frame, int n, const char *name)
{
    int bad = 0;
    for (int i = 0; i < n - 1; i++) /* not the delimiter */
        for (int bit = 0; bit < 8; bit++) {
            uint8_t f[PROTO_MAX_WIRE + 8];
            memcpy(f, frame, (size_t)n);
            f[i] ^= (uint8_t)(1u << bit);
            proto_msg_t m;
            if (proto_decode(f, (uint16_t)n, &m, NULL) == PROTO_OK) {
                printf("  %s: flip of bit %d of byte %d decodes\n", name, bit, i);
                bad++;
            }
        }
    return bad == 0;
}

int main(int argc, char **argv)
{
    const char *path = argc > 1 ? argv[1] : "../crates/anat-protocol/tests/data/vectors.txt";
    FILE *f = fopen(path, "r");
    if (!f) {
        printf("cannot open %s\n", path);
        printf("0 passed, 1 failed\n");
        return 1;
    }
    CHECK(proto_crc32c((const uint8_t *)"123456789", 9) == 0xE3069283UL, "CRC-32C check value");
    {
        /* the residue a byte-wise receiver checks: CRC register over data || crc_le */
        const uint8_t d[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9', 0x83, 0x92, 0x06, 0xE3};
        uint32_t reg = 0xFFFFFFFFUL;
        for (unsigned i = 0; i < sizeof d; i++)
            reg = proto_crc32c_update(reg, d[i]);
        CHECK(reg == PROTO_CRC_RESIDUE, "CRC residue 0x%08lX", (unsigned long)reg);
    }

    char line[1024];
    int n_valid = 0, n_invalid = 0, lineno = 0;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        line[strcspn(line, "\r\n")] = 0;
        if (line[0] == '#' || line[0] == 0)
            continue;
        char *tok[64];
        int nt = 0;
        for (char *t = strtok(line, " \t"); t && nt < 64; t = strtok(NULL, " \t"))
            tok[nt++] = t;
        if (nt < 5) {
            CHECK(0, "line %d: too few fields", lineno);
            continue;
        }
        const char *name = tok[0];
        uint8_t frame[128], raw[128];
        int frame_n = -1, raw_n = -1;
        const char *error = NULL;
        proto_msg_t want;
        memset(&want, 0, sizeof want);
        int is_invalid = strcmp(tok[1], "INVALID") == 0;
        if (!is_invalid) {
            int t = type_from_name(tok[1]);
            if (t < 0) {
                CHECK(0, "%s: unknown type %s", name, tok[1]);
                continue;
            }
            want.type = (uint8_t)t;
            want.addr = (uint8_t)strtol(tok[2], NULL, 0);
            want.seq = (uint8_t)strtol(tok[3], NULL, 0);
        }
        int fields_ok = 1;
        for (int i = 4; i < nt; i++) {
            char *eq = strchr(tok[i], '=');
            if (!eq) {
                fields_ok = 0;
                continue;
            }
            *eq = 0;
            const char *k = tok[i], *v = eq + 1;
            if (!strcmp(k, "raw"))
                raw_n = unhex(v, raw, sizeof raw);
            else if (!strcmp(k, "frame"))
                frame_n = unhex(v, frame, sizeof frame);
            else if (!strcmp(k, "error"))
                error = v;
            else if (is_invalid || !set_field(&want, k, v))
                fields_ok = 0;
        }
        CHECK(fields_ok && frame_n > 0, "%s: malformed vector line %d", name, lineno);
        if (!fields_ok || frame_n <= 0)
            continue;

        if (is_invalid) {
            n_invalid++;
            int want_err = error ? err_from_name(error) : -1;
            CHECK(want_err > 0, "%s: unknown error kind %s", name, error ? error : "(none)");
            proto_msg_t m;
            proto_err_t e = proto_decode(frame, (uint16_t)frame_n, &m, NULL);
            CHECK((int)e == want_err, "%s: decode gives %s, want %s", name, proto_err_name(e),
                  error);
            int verdicts;
            e = stream_decode(frame, frame_n, &m, &verdicts);
            CHECK(verdicts == 1 && (int)e == want_err,
                  "%s: streaming receiver gives %s (%d verdicts), want %s", name,
                  proto_err_name(e), verdicts, error);
            continue;
        }

        n_valid++;
        CHECK(raw_n > 0, "%s: no raw=", name);
        uint8_t got[PROTO_MAX_WIRE + 8];
        char gh[256], wh[256];
        uint8_t gn = proto_encode_raw(&want, got);
        hex(got, gn, gh);
        hex(raw, raw_n > 0 ? raw_n : 0, wh);
        CHECK(gn == raw_n && memcmp(got, raw, gn) == 0, "%s: raw %s, want %s", name, gh, wh);
        gn = proto_encode(&want, got);
        hex(got, gn, gh);
        hex(frame, frame_n, wh);
        CHECK(gn == frame_n && memcmp(got, frame, gn) == 0, "%s: frame %s, want %s", name, gh,
              wh);
        CHECK(gn == proto_msg_payload_len(&want) + PROTO_HEADER_LEN + PROTO_CRC_LEN + 2,
              "%s: wire length %d", name, gn);

        proto_msg_t m;
        memset(&m, 0xA5, sizeof m);
        proto_err_t e = proto_decode(frame, (uint16_t)frame_n, &m, NULL);
        CHECK(e == PROTO_OK && msg_equal(&m, &want), "%s: decode gives %s", name,
              proto_err_name(e));
        memset(&m, 0x5A, sizeof m);
        e = proto_decode_raw(raw, (uint8_t)raw_n, &m, NULL);
        CHECK(e == PROTO_OK && msg_equal(&m, &want), "%s: decode_raw gives %s", name,
              proto_err_name(e));
        int verdicts;
        memset(&m, 0x33, sizeof m);
        /* garbage and idle fill before the frame must not matter */
        uint8_t noisy[PROTO_MAX_WIRE + 16] = {0x13, 0x37, 0x00, 0x00, 0xAA, 0x00};
        memcpy(noisy + 6, frame, (size_t)frame_n);
        proto_rx_t rx;
        proto_rx_init(&rx);
        int ok_frames = 0;
        proto_err_t last = PROTO_ERR_COUNT;
        for (int i = 0; i < 6 + frame_n; i++) {
            proto_info_t info;
            if (proto_rx_push(&rx, noisy[i], &m, &info, &e))
                last = e, ok_frames += e == PROTO_OK;
        }
        CHECK(ok_frames == 1 && last == PROTO_OK && msg_equal(&m, &want),
              "%s: streaming receiver after garbage", name);
        e = stream_decode(frame, frame_n, &m, &verdicts);
        CHECK(verdicts == 1 && e == PROTO_OK, "%s: streaming receiver", name);
        CHECK(bitflips_rejected(frame, frame_n, name), "%s: a single-bit flip decodes", name);
        /* the incremental encoder: raw written in two pieces split anywhere gives the same
         * wire bytes, and what it declares final never changes afterwards */
        for (int split = 0; split <= raw_n; split++) {
            proto_cobs_stream_t cs;
            proto_cobs_stream_init(&cs);
            uint8_t out[PROTO_MAX_WIRE + 4], snap[PROTO_MAX_WIRE + 4];
            uint8_t r1 = proto_cobs_stream(&cs, raw, (uint8_t)split, (uint8_t)raw_n, out);
            memcpy(snap, out, r1);
            uint8_t r2 = proto_cobs_stream(&cs, raw, (uint8_t)raw_n, (uint8_t)raw_n, out);
            int ok = r2 == frame_n && memcmp(out, frame, (size_t)frame_n) == 0 && r1 <= r2 &&
                     memcmp(out, snap, r1) == 0;
            if (!ok) {
                CHECK(0, "%s: incremental COBS split at %d", name, split);
                break;
            }
        }
        {
            /* the backward encoder (a reply encoded whole) against the vector's wire bytes */
            uint8_t out[PROTO_MAX_WIRE + 4];
            uint8_t k = proto_cobs_encode_short(raw, (uint8_t)raw_n, out);
            out[k++] = PROTO_DELIMITER;
            CHECK(k == frame_n && memcmp(out, frame, k) == 0, "%s: backward COBS encoder", name);
        }
        passed++;
    }
    fclose(f);
    {
        /* backward against forward COBS on every length up to 253, zeros 1 in 4, runs of
         * zeros and none at all (one block of 253 bytes: code 0xFE) */
        uint32_t x = 12345u;
        int bad = 0;
        for (int n = 0; n <= 253 && !bad; n++)
            for (int rep = 0; rep < 20 && !bad; rep++) {
                uint8_t raw[253], a[260], b[260];
                for (int i = 0; i < n; i++) {
                    x = x * 1664525u + 1013904223u;
                    uint8_t v = (uint8_t)(x >> 24);
                    raw[i] = rep == 0 ? (uint8_t)(v | 1) : rep == 1 ? 0 : ((x >> 8) & 3) ? v : 0;
                }
                uint8_t ka = proto_cobs_encode(raw, (uint8_t)n, a);
                uint8_t kb = proto_cobs_encode_short(raw, (uint8_t)n, b);
                bad = ka != kb || memcmp(a, b, ka) != 0;
                if (bad)
                    CHECK(0, "backward COBS differs from forward at n = %d, rep %d", n, rep);
            }
        if (!bad)
            passed++;
    }
    CHECK(n_valid > 0 && n_invalid > 0, "vectors file has %d valid and %d invalid vectors", n_valid,
          n_invalid);
    printf("test_protocol: %d valid and %d invalid vectors from %s\n", n_valid, n_invalid, path);
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
