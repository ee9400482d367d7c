/*
 * protocol.h - codec of the ANAT node protocol (docs/protocol.md), plain C99.
 *
 * raw frame:   addr:u8 type:u8 seq:u8 payload[N] crc32c:u32le   (CRC over all before it)
 * on the wire: COBS(raw frame) 0x00
 *
 * No AVR dependency: the same file builds into the firmware (avr-gcc) and into the
 * host tests (gcc). The only target-specific line is where the CRC table lives
 * (flash on the AVR, see protocol.c). No allocation, no recursion, bounded buffers.
 */
#ifndef ANAT_PROTOCOL_H
#define ANAT_PROTOCOL_H

#include <stdint.h>

#define PROTO_VERSION 2
#define PROTO_CHANNELS 2
#define PROTO_MAX_GROUP 6 /* nodes one SyncDuty addresses: 4 payload bytes each, at most 24 */
#define PROTO_GROUP_ENTRY (2 * PROTO_CHANNELS)
#define PROTO_HEADER_LEN 3
#define PROTO_CRC_LEN 4
#define PROTO_MAX_PAYLOAD 24
#define PROTO_MAX_RAW (PROTO_HEADER_LEN + PROTO_MAX_PAYLOAD + PROTO_CRC_LEN) /* 31 */
#define PROTO_MAX_ENCODED (PROTO_MAX_RAW + 1)                               /* 32 */
#define PROTO_MAX_WIRE (PROTO_MAX_ENCODED + 1)                              /* 33 */
#define PROTO_MIN_RAW (PROTO_HEADER_LEN + PROTO_CRC_LEN)
#define PROTO_DELIMITER 0x00
#define PROTO_BROADCAST 0xFF
#define PROTO_DUTY_FULL 32767
#define PROTO_WATCHDOG_MIN_MS 1
#define PROTO_WATCHDOG_MAX_MS 10000
#define PROTO_DEFAULT_WATCHDOG_MS 50

/* message type codes: host -> node 0x01..0x7F, node -> host with the top bit set */
enum {
    PROTO_PING = 0x01,
    PROTO_ENABLE = 0x02,
    PROTO_DISABLE = 0x03,
    PROTO_ESTOP = 0x04,
    PROTO_SET_DUTY = 0x05,
    PROTO_SET_CURRENT = 0x06,
    PROTO_GET_STATE = 0x07,
    PROTO_CONFIGURE = 0x08,
    PROTO_GET_STATS = 0x09,
    PROTO_SYNC_DUTY = 0x0A, /* version 2: broadcast only, every node answers in its slot */
    PROTO_PONG = 0x81,
    PROTO_STATE = 0x82,
    PROTO_ACK = 0x83,
    PROTO_NACK = 0x84,
    PROTO_STATS = 0x85,
};

/* status flags of a State reply */
#define PROTO_ST_ENABLED (1u << 0)
#define PROTO_ST_FAULT (1u << 1)
#define PROTO_ST_FAULT_WATCHDOG (1u << 2)
#define PROTO_ST_FAULT_ESTOP (1u << 3)
#define PROTO_ST_FAULT_OVERCURRENT (1u << 4)
#define PROTO_ST_FAULT_DRIVER (1u << 5)
#define PROTO_ST_DUTY_LIMITED (1u << 6)
#define PROTO_ST_ENCODER_WARN (1u << 7)
#define PROTO_ST_CURRENT_MODE (1u << 8)
#define PROTO_ST_RX_ERROR (1u << 9)
#define PROTO_ST_FAULT_CAUSES                                                                 \
    (PROTO_ST_FAULT_WATCHDOG | PROTO_ST_FAULT_ESTOP | PROTO_ST_FAULT_OVERCURRENT |            \
     PROTO_ST_FAULT_DRIVER)
#define PROTO_ST_RESERVED 0xFC00u

/* Nack codes */
enum {
    PROTO_NACK_BAD_LENGTH = 1,
    PROTO_NACK_BAD_VALUE = 2,
    PROTO_NACK_NOT_ENABLED = 3,
    PROTO_NACK_FAULT_LATCHED = 4,
    PROTO_NACK_WRONG_STATE = 5,
    PROTO_NACK_UNSUPPORTED = 6,
};

/* why a received frame was dropped (names as in docs/protocol.md / vectors.txt) */
typedef enum {
    PROTO_OK = 0,
    PROTO_ERR_COBS,
    PROTO_ERR_TOO_SHORT,
    PROTO_ERR_OVERFLOW,
    PROTO_ERR_BAD_CRC,
    PROTO_ERR_UNKNOWN_TYPE,
    PROTO_ERR_BAD_ADDRESS,
    PROTO_ERR_BAD_LENGTH,
    PROTO_ERR_BAD_VALUE,
    PROTO_ERR_COUNT
} proto_err_t;

typedef struct {
    uint16_t duty_limit;       /* 0..32767 */
    uint16_t current_limit_ma; /* 0..32767, 0 = no trip */
    uint32_t counts_per_rev;   /* 0 = no index check */
} proto_chan_cfg_t;

typedef struct {
    uint16_t watchdog_ms; /* 1..10000 */
    proto_chan_cfg_t ch[PROTO_CHANNELS];
} proto_config_t;

typedef struct {
    int32_t encoder;
    int16_t current_ma;
} proto_chan_state_t;

typedef struct {
    uint32_t timestamp_us;
    uint16_t status;
    proto_chan_state_t ch[PROTO_CHANNELS];
} proto_state_t;

typedef struct {
    uint16_t rx_frames, crc_errors, framing_errors, rejected, watchdog_trips;
} proto_stats_t;

typedef struct {
    uint8_t addr; /* destination of a command, source of a reply */
    uint8_t type; /* PROTO_* code */
    uint8_t seq;
    union {
        int16_t duty[PROTO_CHANNELS];       /* SetDuty */
        struct {
            uint8_t nodes; /* 1..PROTO_MAX_GROUP: the payload is 4 * nodes bytes */
            int16_t duty[PROTO_MAX_GROUP][PROTO_CHANNELS]; /* node a at [a - 1] */
        } sync;                             /* SyncDuty */
        int16_t current_ma[PROTO_CHANNELS]; /* SetCurrent */
        proto_config_t config;              /* Configure */
        struct {
            uint8_t protocol_version, channels;
            uint16_t firmware_version;
        } pong;
        proto_state_t state;
        uint8_t ack_request;
        struct {
            uint8_t request, code, arg;
        } nack;
        proto_stats_t stats;
    } u;
} proto_msg_t;

/* What a decode found out besides the verdict: enough for a node to answer a frame
 * whose CRC was good but whose content it refuses (header fields are valid from
 * PROTO_ERR_UNKNOWN_TYPE on). */
typedef struct {
    uint8_t addr, type, seq;
    uint8_t payload_len; /* received */
    uint8_t expected_len;
    uint8_t bad_offset; /* PROTO_ERR_BAD_VALUE: byte offset of the field in the payload */
} proto_info_t;

/* CRC-32C (Castagnoli, reflected 0x82F63B78, init and xorout 0xFFFFFFFF). */
uint32_t proto_crc32c(const uint8_t *p, uint8_t n);
/* One byte into a running register (start 0xFFFFFFFF, finish with ~). Running it over a
 * whole raw frame, CRC bytes included, leaves PROTO_CRC_RESIDUE when the CRC is right:
 * a receiver can check the CRC byte by byte as the frame arrives. */
#define PROTO_CRC_RESIDUE 0xB798B438UL
/* The table (table[i] = CRC register after shifting in byte i from 0), in flash on the
 * AVR. proto_crc32c_update is inline so that a receive interrupt can use it without a
 * call (a call makes avr-gcc save every call-clobbered register on entry). */
#if defined(__AVR__)
#include <avr/pgmspace.h>
extern const uint32_t proto_crc_table[256] PROGMEM;
#define PROTO_CRC_TABLE(i) pgm_read_dword(&proto_crc_table[(i)])
#else
extern const uint32_t proto_crc_table[256];
#define PROTO_CRC_TABLE(i) (proto_crc_table[(i)])
#endif
static inline __attribute__((always_inline)) uint32_t proto_crc32c_update(uint32_t reg, uint8_t b)
{
    return (reg >> 8) ^ PROTO_CRC_TABLE((uint8_t)(reg ^ b));
}

/* Payload length of a type, or -1 for an unknown code. */
int8_t proto_payload_len(uint8_t type);
/* The payload length of this message (a SyncDuty: 4 bytes a node). */
uint8_t proto_msg_payload_len(const proto_msg_t *m);
/* Is a payload of len bytes one the type can have (SyncDuty: 4 * n, n = 1..6)? */
uint8_t proto_payload_len_ok(uint8_t type, uint8_t len);
/* 1 if the type may be sent to the broadcast address (Enable, Disable, EStop). */
uint8_t proto_broadcast_allowed(uint8_t type);
/* 1 if status is self-consistent (no reserved bit, not Enabled+Fault, causes only with Fault). */
uint8_t proto_status_valid(uint16_t status);

/* COBS: encode n <= 253 raw bytes (no delimiter written); returns the encoded length (n + 1). */
uint8_t proto_cobs_encode(const uint8_t *raw, uint8_t n, uint8_t *out);
/* The same for n <= 253 (every frame of this protocol), in one backward pass. */
uint8_t proto_cobs_encode_short(const uint8_t *raw, uint8_t n, uint8_t *out);
/* COBS decode of one frame without its delimiter; returns the raw length, or -1 when the
 * structure is broken (zero byte, code past the end) or the output would exceed cap. */
int16_t proto_cobs_decode(const uint8_t *enc, uint8_t n, uint8_t *out, uint8_t cap);

/* Range checks of every field, same on encode and decode. Returns PROTO_OK, or
 * PROTO_ERR_BAD_VALUE with *bad_offset set. */
proto_err_t proto_validate(const proto_msg_t *m, uint8_t *bad_offset);

/* Raw frame (header + payload + CRC, no COBS) into out[PROTO_MAX_RAW]; returns its length,
 * 0 if the message is invalid (bad address for the type, value out of range, unknown type). */
uint8_t proto_encode_raw(const proto_msg_t *m, uint8_t *out);
/* State payload layout, field by field, for a sender that writes a State in pieces while
 * it goes out (payload = raw + PROTO_HEADER_LEN): t_us and status at 0..5, channel ch at
 * 6 + 6 ch (encoder i32, current i16). */
#define PROTO_STATE_HEAD_LEN 6
void proto_put_state_head(uint8_t *payload, uint32_t timestamp_us, uint16_t status);
void proto_put_state_channel(uint8_t *payload, uint8_t ch, int32_t encoder, int16_t current_ma);
/* Header + payload of m (no CRC, no checks) into out; returns its length. For a sender that
 * appends the CRC itself (proto_encode_raw = checks + this + CRC). */
uint8_t proto_write_body(const proto_msg_t *m, uint8_t *out);
/* Wire frame COBS(raw) 0x00 into out[PROTO_MAX_WIRE]; returns its length, 0 if invalid. */
uint8_t proto_encode(const proto_msg_t *m, uint8_t *out);

/* Decode a raw frame. Checks in this order: length >= 7, CRC, type, address, payload
 * length, field ranges. info may be NULL. */
proto_err_t proto_decode_raw(const uint8_t *raw, uint8_t n, proto_msg_t *m, proto_info_t *info);
/* proto_decode_raw without the length and CRC checks, for a receiver that checked them
 * already (n >= PROTO_MIN_RAW and the CRC is right); info must not be NULL. */
proto_err_t proto_parse_raw(const uint8_t *raw, uint8_t n, proto_msg_t *m, proto_info_t *info);
/* Decode one wire frame (COBS-encoded, with or without its trailing delimiter). */
proto_err_t proto_decode(const uint8_t *wire, uint16_t n, proto_msg_t *m, proto_info_t *info);

/* Incremental COBS encoder for a sender that writes its raw frame in pieces while the
 * encoded bytes already go out (e.g. the CRC last). It is the classic single-pass
 * encoder (each block's code byte is filled in when the block's ending zero is seen)
 * with its state kept between calls: proto_cobs_stream(s, raw, n, len, out) is told that
 * raw[0..n) of the len-byte frame are written (n only grows, up to len), encodes them
 * into out (room for len + 2 bytes) and returns how many bytes at the start of out are
 * final (everything before the code byte of the block still open). The call with
 * n == len closes the last block and appends the 0x00 delimiter: then all of
 * COBS(raw) 0x00 is final. len < 254 (no 0xFF blocks: our frames are <= 31 bytes).
 * No leading 0x00 (the sender adds it). */
typedef struct {
    uint8_t scan;    /* raw bytes encoded */
    uint8_t code_at; /* position in out of the open block's code byte */
    uint8_t k;       /* bytes written to out */
} proto_cobs_stream_t;
void proto_cobs_stream_init(proto_cobs_stream_t *s);
uint8_t proto_cobs_stream(proto_cobs_stream_t *s, const uint8_t *raw, uint8_t n, uint8_t len,
                          uint8_t *out);

/* Streaming receiver: bytes in, a frame candidate out at every delimiter. */
typedef struct {
    uint8_t buf[PROTO_MAX_ENCODED];
    uint8_t len;
    uint8_t overflow; /* more than PROTO_MAX_ENCODED bytes before the delimiter */
} proto_rx_t;

void proto_rx_init(proto_rx_t *rx);
/* Feed one byte. Returns 0 while a frame is incomplete (and for empty frames, i.e.
 * consecutive delimiters), 1 when a delimiter completed a candidate: then *err is its
 * verdict and m / info are filled as by proto_decode. */
uint8_t proto_rx_push(proto_rx_t *rx, uint8_t b, proto_msg_t *m, proto_info_t *info,
                      proto_err_t *err);

/* Name of an error kind as in vectors.txt ("BadCrc", ...), and of a message type ("Ping"). */
const char *proto_err_name(proto_err_t e);
const char *proto_type_name(uint8_t type);

#endif
