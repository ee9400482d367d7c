/*
 * anat_sim - runs the motor-node firmware on simulated ATmega16s (simavr, 16 MHz) and
 * closes the physical loop around them.
 *
 *   host  <-- pty -->  RS-485 bus  <-->  node 0 (addr A)   bridge 0 -> joint 0, bridge 1 -> joint 1
 *                                  <-->  node 1 (addr A+1) bridge 0 -> joint 2, ...
 *
 * Every 10 us of simulated time each joint's motor model (motor.c) reads its bridge's
 * duty from the Timer1 compare register (OCR1A / OCR1B over ICR1, with the COM bits,
 * DDR and the DIR / EN pins), advances, raises the quadrature edges it passed on the
 * encoder pins (spread in time, never two at once) and sets the current-sensor
 * voltage on the ADC input. Host bytes go onto the bus at the 2 Mbaud line rate; the
 * nodes' replies are forwarded frame by frame (up to each 0x00 delimiter) so two
 * nodes never interleave. Simulated time is paced to wall-clock (--speed).
 *
 * Two plants: "motor" (default) gives every joint its own DC motor and inertia (motor.c);
 * "anat" (--plant anat, 5 joints) is the ANAT arm of the Rust host crates through
 * anat_plant.h: the lift and four revolute joints coupled in one rigid-body model, driven
 * through the same DC motor and drive models as the Rust MCU emulator (anat mcu-sim),
 * stepped every 100 us with the duties the bridges show at that instant; the encoder
 * edges follow the plant's position interpolated within the step.
 *
 * The first line of stdout is "pty: /dev/pts/N". Diagnostics go to stderr. The pty
 * survives host reconnects: while no host has it open, node output is discarded.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <math.h>
#include <poll.h>
#include <pty.h>
#include <sched.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>
#include <sys/mman.h>

#include <avr_adc.h>
#include <avr_eeprom.h>
#include <avr_extint.h>
#include <avr_ioport.h>
#include <avr_spi.h>
#include <avr_timer.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_interrupts.h>
#include <sim_irq.h>

DEFINE_FIFO(uint16_t, uart_fifo); /* simavr's input FIFO accessors (avr_uart.h) */

#include "anat_plant.h"
#include "ls7366r.h"
#include "motor.h"
#include "protocol.h"

/* ATmega16 data-space addresses (I/O address + 0x20), from avr/iom16.h */
#define R_PINA 0x39
#define R_PORTB 0x38
#define R_DDRB 0x37
#define R_PORTC 0x35
#define R_DDRC 0x34
#define R_PORTD 0x32
#define R_DDRD 0x31
#define R_OCR1AL 0x4A
#define R_OCR1AH 0x4B
#define R_OCR1BL 0x48
#define R_OCR1BH 0x49
#define R_ICR1L 0x46
#define R_ICR1H 0x47
#define R_TCCR1A 0x4F
#define R_TCCR1B 0x4E
#define R_SPCR 0x2D
#define R_SPSR 0x2E
#define R_SPDR 0x2F

#define F_CPU 16000000u
#define PHYS_CYCLES 160u   /* 10 us physics step */
/* One byte on the wire. 8N1 at 2 Mbaud (protocol version 2) is 10 bits = 80 cycles, but
 * simavr 1.6's UART counts a parity bit it does not use: it takes in and shifts out one
 * byte per 11 bit times (88 cycles). The host -> node wire runs at the same rate, so
 * that a byte put on the wire is in RXC exactly one byte time later, as on the chip. */
#define BYTE_CYCLES 88u
#define CHUNK_CYCLES 400u /* 25 us between host I/O and pacing */
#define LINE_BYTE_CYCLES 80u /* a byte on the real line: 10 bits at 2 Mbaud */
#define MAX_NODES 8
#define MAX_JOINTS (2 * MAX_NODES)
#define WIRE_SIZE (1u << 16)
#define OUTQ_SIZE (1u << 16)
#define NODE_FRAME_MAX 1024
#define ENC_SETTLE_CYCLES 640u /* 40 us without an edge: the INT0/INT1 handler has run */
#define DE_LOG 64              /* driver-enable intervals remembered per node */
/* INT0/INT1 handler of hal_avr.c: its first pin read is 24 cycles after the vector (the
 * interrupt response and jump, 7 pushes, SREG, clearing r1; avr-objdump of the ELF) */
#define INT_READ_CYCLES 24u

enum { PLANT_MOTOR, PLANT_ANAT };

typedef struct joint {
    int present;
    motor_state_t st;
    int64_t quad_emitted; /* quadrature index currently on the pins */
    int64_t quad_target;
    uint8_t a_bit, b_bit; /* channel A on PORTD, channel B on PORTB */
    uint8_t pwm_reg_lo, pwm_reg_hi, com_shift, oc_bit, dir_bit, en_bit, adc_ch;
    double duty_applied;
    int en_applied;
    /* --plant anat: this joint's index in the plant, encoder counts per m or rad, and the
     * plant's position at the start and end of the current 100 us step */
    int gidx;
    double cpu, seg_q0, seg_q1, peak_v;
    uint64_t seg_start;
    /* encoder check: the firmware's count (read from its RAM) against the edges put on the
     * pins, i.e. against the plant's true position, whenever no edge is pending */
    int64_t quad_initial;
    uint64_t last_edge_cycle, last_a_cycle, a_edges, a_gap_min, enc_checks, enc_events;
    int64_t enc_diff, enc_diff_max;
    /* this channel's INT0/INT1: pending since (cycle), latencies from the A edge to the
     * handler's start, and edges put on the pins while it was still pending (a second A
     * edge is lost; a B edge makes the handler read the wrong direction) */
    int int_pending;
    uint64_t int_raised, int_entered, lat_n, lat_sum, lat_max, a_while_pending, b_while_pending;
    /* this channel's LS7366R counter (CS on PB4 for channel 0, PC2 for 1) and the check of
     * every State against the plant: the encoder's quadrature state index at its last
     * CLR CNTR, the last latches (LOAD OTR or RD CNTR: cycle, the plant's count then,
     * the speed then), and what the States showed */
    ls7366r_t ls;
    uint8_t cs_bit;
    uint16_t cs_port, cs_ddr;
    int64_t ls_clr_raw;
#define LATCH_LOG 8
    uint64_t latch_cycle[LATCH_LOG];
    int64_t latch_count[LATCH_LOG];
    double latch_speed[LATCH_LOG];
    unsigned latch_n;
    uint64_t st_checks, st_nolatch, st_top;
    uint64_t st_band[10]; /* --drive: States checked per tenth of V of speed */
    int64_t st_diff_max;
    double st_speed_max;
    /* --drive: the encoder follows an imposed trajectory (drive_v > 0) from drive_q0 */
    double drive_v, drive_q0;
    int ls_absent; /* --absent-counter: no counter on this channel (MISO floats) */
} joint_t;

typedef struct node {
    avr_t *avr;
    int index;
    int addr;
    joint_t j[2];
    avr_irq_t *irq_uart_in;
    avr_irq_t *irq_portd[8];
    avr_irq_t *irq_portb[8];
    avr_irq_t *irq_adc[2];
    uint32_t wire_rd; /* next byte of the shared host wire to deliver */
    uint8_t frame[NODE_FRAME_MAX];
    size_t frame_len;
    uint64_t bytes_out, bytes_de_low, resets;
    uint64_t de_stuck; /* RS-485 driver left on > 3 byte times after the node's last frame */
    int de_stuck_now;
    int frame_done; /* the last byte sent ended a frame (a delimiter after data) */
    uint64_t last_rx_cycle; /* last byte the wire delivered to it */
    /* the chip's receiver (uart_rx_read): when each byte in simavr's input FIFO is
     * complete on the line (bytes started, not yet handed to simavr), the original UDR
     * read handler, overruns */
    uint8_t rx_pend[8];
    uint64_t rx_pend_at[8];
    uint32_t rx_pend_rd, rx_pend_wr;
    avr_io_read_t udr_read;
    void *udr_param;
    avr_io_write_t ucsrb_write;
    void *ucsrb_param;
    avr_io_write_t tifr_write; /* simavr's TIFR write (tifr_write) */
    void *tifr_param;
    uint64_t overruns, overruns_behind;
    uint32_t ts_prev; /* the last State's timestamp and its latch cycle (state_check_byte) */
    uint64_t ts_latch, ts_n, ts_bad;
    double ts_err_max;
    int sent_data;
    uint64_t rng;
    /* reply timing: from the end of a request's delimiter to the node's first byte */
    uint64_t delim_end;     /* cycle the last delimiter from the host finished arriving */
    int awaiting_first;     /* no byte sent yet since that delimiter */
    uint64_t last_tx_cycle; /* cycle of the previous byte written to UDR */
    uint64_t replies;
    proto_rx_t wire_rx; /* decodes what the host sends, for the event log */
    uint64_t lat_max, lat_sum; /* cycles */
    uint64_t gap_max;          /* largest interval between two bytes of one burst, cycles */
    /* frame timing: from the request's delimiter to the end of the reply frame (its own
     * delimiter), and where the frame began (its first non-zero byte) */
    int in_frame, awaiting_end;
    uint64_t last_frame_end, untimed;
    uint64_t frame_start_max, frame_end_max, frames_timed, frame_start_sum, frame_end_sum;
    uint64_t line_free; /* the modelled transmit line is busy until this cycle */
    /* the ATmega16 USART transmitter, modelled here (usart_tx_*): simavr's own has no UDR
     * double buffer. uart is simavr's UART of this chip, tx_pump its transmit timer
     * (taken out of service), udr_free the cycle UDR empties into the shift register. */
    avr_uart_t *uart;
    uint64_t cpu_samples, cpu_busy; /* the core sampled every physics step: running? */
    int booted; /* the core has slept once: the firmware's start-up (~9 ms, the current
                 * sensors' calibration) is over; requests before are not timed */
    avr_cycle_timer_t tx_pump;
    uint64_t udr_free, tx_write_cycle;
    uint16_t enc_addr;  /* data address of the firmware's enc_count[2] (make ENCODER=int:
                         * the INT0/INT1 decoder, fed with edges on its pins); 0 = the
                         * LS7366R counters on the SPI */
    avr_spi_t *spi;      /* simavr's SPI of this chip; its 100 us byte timer is replaced */
    avr_cycle_timer_t spi_pump;
    uint8_t spi_mosi;
    proto_rx_t out_rx;   /* decodes what the node puts on the bus: its States are checked */
    uint64_t out_frame_start;
    int out_prev_zero;
    /* RS-485 driver enable (DE) intervals, in cycles, for the bus collision check */
    uint64_t de_on[DE_LOG], de_off[DE_LOG]; /* de_off = 0 while still on */
    unsigned de_n;                          /* intervals logged (ring index = de_n % DE_LOG) */
    /* group replies: from the end of a SyncDuty's delimiter (a group this node is in) to
     * the firmware closing its armed reply (hal_tx_state 3 -> 4: the State complete, all
     * of it handed to the transmitter), cycle-exact; the firmware's slot opens ~3 us
     * before the nominal (60 + 32 (p - 1)) byte times */
    uint64_t sync_delim_end; /* 0: no SyncDuty awaiting its reply's completion */
    uint8_t tx_state_seen;
    uint64_t ready_n, ready_sum, ready_min, ready_max, ready_late40;
} node_t;

static struct {
    node_t node[MAX_NODES];
    int n_nodes, n_joints;
    motor_params_t mp;
    uint8_t wire[WIRE_SIZE]; /* host -> bus bytes */
    /* the cycle from which each byte may go on the bus: every node's pump, on one grid of
     * BYTE_CYCLES from cycle 0, takes it at the same cycle, as every receiver on one line
     * gets the same bit at once (the nodes run one after the other to a chunk's end, and
     * one may have gone past a pump tick the others have still to come to) */
    uint64_t wire_at[WIRE_SIZE];
    uint32_t wire_wr;
    uint8_t outq[OUTQ_SIZE]; /* bus -> host bytes */
    size_t outq_len;
    int master;
    int connected;
    uint64_t dropped_out, host_bytes_in, host_bytes_out;
    FILE *trace;
    uint64_t trace_every, next_trace;
    FILE *events;
    int verbose;
    int plant_kind;
    AnatPlant *plant;
    uint64_t plant_steps;
    /* bus: two nodes' drivers enabled at once (a collision on a real RS-485 line) */
    uint64_t collisions, collisions_behind, de_checked_to, de_gap_min;
    int behind; /* the simulator is more than 1 ms behind the wall clock (bus_check) */
    uint32_t *pc_hist; /* ANAT_SIM_PCPROF=FILE: where the cores run (word address) */
    uint64_t pc_from, pc_to; /* ANAT_SIM_PCPROF_MS=A,B: only from A to B ms */
    /* ANAT_SIM_READYPROF=FILE: node 1's cycles per instruction address from a SyncDuty's
     * delimiter to its reply complete (where the time before the slot goes) */
    uint64_t *ready_prof;
    double collision_us;
} G;
static int G_prof_all; /* ANAT_SIM_PROF_ALL: ANAT_SIM_READYPROF counts every cycle of node 1 */

static volatile sig_atomic_t g_stop;
static void on_signal(int s) { (void)s; g_stop = 1; }

/* --lockstep FILE: the host runs on this simulator's clock (crates/anat-hw/src/lockstep.rs
 * documents the 64-byte file; the word indices match it). The simulator runs a chunk only when
 * it has read every byte the host wrote, the host has acknowledged every byte sent to it, and
 * the chunk starts before the host's hold. */
enum { LS_MAGIC, LS_SIM_NS, LS_HOLD_NS, LS_HOST_TX, LS_HOST_ACK, LS_SIM_TX, LS_SIM_RX,
       LS_HOST_STATE, LS_WORDS };
#define LS_MAGIC_WORD 0x3130534c54414e41ull /* "ANATLS01" little-endian */
static uint64_t *g_ls;
static uint64_t ls_get(int i) { return __atomic_load_n(&g_ls[i], __ATOMIC_ACQUIRE); }
static void ls_set(int i, uint64_t v) { __atomic_store_n(&g_ls[i], v, __ATOMIC_RELEASE); }

static void logf_(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("anat_sim: ", stderr);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
}

static void sim_logger(avr_t *avr, const int level, const char *format, va_list ap)
{
    (void)avr;
    if (level <= LOG_ERROR && G.verbose) {
        fputs("simavr: ", stderr);
        vfprintf(stderr, format, ap);
    }
}

/* xorshift64* + Box-Muller, deterministic per node */
static double rng_uniform(uint64_t *s)
{
    uint64_t x = *s;
    x ^= x >> 12;
    x ^= x << 25;
    x ^= x >> 27;
    *s = x;
    return ((x * 2685821657736338717ull) >> 11) * (1.0 / 9007199254740992.0);
}
static double rng_gauss(uint64_t *s)
{
    double u1 = rng_uniform(s), u2 = rng_uniform(s);
    if (u1 < 1e-300)
        u1 = 1e-300;
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

/* ------------------------------------------------------------------ the chip's receiver */
/* The chip has a received byte in UDR the moment its stop bit is in, and the next one as
 * soon as the firmware has read UDR, however late: a firmware that fell behind catches up
 * by reading back to back. simavr instead takes a byte into its 64-byte input FIFO when it
 * is handed over, raises RXC a byte time later, and clears RXC when the firmware reads
 * faster than one byte a byte time ("non-realistic speed"), so a firmware that fell
 * behind trailed by its backlog for the rest of the frame (and timed a reply slot from a
 * delimiter read that late). So a byte is handed to simavr when its stop bit ends on the
 * line (uart_rx_complete, LINE_BYTE_CYCLES after its start), with RXC raised at once,
 * and the read-speed throttle is off (uart_rx_read). A byte starting while three complete
 * bytes wait unread (two in UDR's FIFO, one in the shift register) is an overrun on the
 * chip (DOR, a byte lost): counted and reported, and the tests require none. */
static avr_cycle_count_t uart_rx_complete(avr_t *avr, avr_cycle_count_t when, void *param)
{
    node_t *n = param;
    (void)avr;
    (void)when;
    while (n->rx_pend_rd != n->rx_pend_wr && n->rx_pend_at[n->rx_pend_rd & 7] <= avr->cycle) {
        uint8_t b = n->rx_pend[n->rx_pend_rd++ & 7];
        avr_cycle_count_t cpb = n->uart->cycles_per_byte;
        n->uart->cycles_per_byte = 1; /* simavr's RXC: one cycle after it gets the byte */
        avr_raise_irq(n->irq_uart_in, b);
        n->uart->cycles_per_byte = cpb;
    }
    if (n->rx_pend_rd != n->rx_pend_wr)
        return n->rx_pend_at[n->rx_pend_rd & 7];
    return 0;
}

/* Byte b starts on the line at `when`: it is the firmware's once its stop bit is in. */
static void uart_rx_start(node_t *n, uint64_t when, uint8_t b)
{
    if (uart_fifo_get_read_size(&n->uart->input) >= 3) {
        if (G.behind)
            n->overruns_behind++;
        else
            n->overruns++;
        if (G.events)
            fprintf(G.events, "%.3f node %d receive overrun%s\n", (double)when * 1e6 / F_CPU,
                    n->addr, G.behind ? " (simulator behind the wall clock)" : "");
    }
    if (n->rx_pend_wr - n->rx_pend_rd < 8) {
        n->rx_pend[n->rx_pend_wr & 7] = b;
        n->rx_pend_at[n->rx_pend_wr++ & 7] = when + LINE_BYTE_CYCLES;
    }
    if (avr_cycle_timer_status(n->avr, uart_rx_complete, n) == 0)
        avr_cycle_timer_register(n->avr, n->rx_pend_at[n->rx_pend_rd & 7] - n->avr->cycle,
                                 uart_rx_complete, n);
}

static uint8_t uart_rx_read(struct avr_t *avr, avr_io_addr_t addr, void *param)
{
    node_t *n = param;
    n->uart->rx_cnt = 0; /* no read-speed throttle: the chip has none */
    return n->udr_read(avr, addr, n->udr_param);
}

/* On the chip an interrupt whose flag is set fires once its enable bit is written to one;
 * simavr 1.6 drops a UART interrupt raised while its enable bit was off and does not raise
 * it on the enable (a TXC set a few cycles before the firmware turns TXCIE on: the RS-485
 * driver was never released). Raised here, after simavr's own UCSRB write. */
static void uart_ucsrb_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    node_t *n = param;
    avr_uart_t *p = n->uart;
    int txcie = avr_regbit_get(avr, p->txc.enable), rxcie = avr_regbit_get(avr, p->rxc.enable);
    n->ucsrb_write(avr, addr, v, n->ucsrb_param);
    if (!txcie && avr_regbit_get(avr, p->txc.enable) && avr_regbit_get(avr, p->txc.raised))
        avr_raise_interrupt(avr, &p->txc);
    if (!rxcie && avr_regbit_get(avr, p->rxc.enable) && avr_regbit_get(avr, p->rxc.raised))
        avr_raise_interrupt(avr, &p->rxc);
}

/* TIFR holds the flags of all three timers. On the chip writing it clears exactly the flags
 * written as one; simavr 1.6 runs one handler per timer on the shared register, and a
 * handler run after another sees the flags as the value written, not as they were: a
 * timer interrupt pending while another's flag is cleared (Timer0's, at every delimiter
 * and slot) can be lost (the 2 kHz tick: a State's timestamp 500 us short). So every
 * timer vector's flag and pending state is kept across the write, but for the bits
 * written as one. */
#define TIMER_VECS (3 * (2 + AVR_TIMER_COMP_COUNT))
static void tifr_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    node_t *n = param;
    avr_int_vector_t *vec[TIMER_VECS];
    int nv = 0;
    for (avr_io_t *io = avr->io_port; io; io = io->next) {
        if (!io->kind || strcmp(io->kind, "timer") != 0)
            continue;
        avr_timer_t *t = (avr_timer_t *)io;
        avr_int_vector_t *cand[2 + AVR_TIMER_COMP_COUNT] = {&t->overflow, &t->icr};
        for (int c = 0; c < AVR_TIMER_COMP_COUNT; c++)
            cand[2 + c] = &t->comp[c].interrupt;
        for (int c = 0; c < 2 + AVR_TIMER_COMP_COUNT && nv < TIMER_VECS; c++)
            if (cand[c]->raised.reg == addr && cand[c]->vector)
                vec[nv++] = cand[c];
    }
    uint8_t raised[TIMER_VECS], pending[TIMER_VECS];
    for (int i = 0; i < nv; i++) {
        raised[i] = avr_regbit_get(avr, vec[i]->raised);
        pending[i] = vec[i]->pending;
    }
    n->tifr_write(avr, addr, v, n->tifr_param);
    for (int i = 0; i < nv; i++) {
        if (v & (vec[i]->raised.mask << vec[i]->raised.bit))
            continue; /* written as one: cleared, as on the chip */
        if (raised[i] && !avr_regbit_get(avr, vec[i]->raised))
            avr_regbit_set(avr, vec[i]->raised);
        if (pending[i] && !vec[i]->pending)
            avr_raise_interrupt(avr, vec[i]);
    }
}

/* Put uart_rx_read and uart_ucsrb_write in front of simavr's handlers (n->uart set). */
static void uart_rx_install(node_t *n)
{
    if (!n->uart)
        return;
    int a = AVR_DATA_TO_IO(n->uart->r_udr);
    n->udr_read = n->avr->io[a].r.c;
    n->udr_param = n->avr->io[a].r.param;
    n->avr->io[a].r.c = uart_rx_read;
    n->avr->io[a].r.param = n;
    int b = AVR_DATA_TO_IO(n->uart->r_ucsrb);
    n->ucsrb_write = n->avr->io[b].w.c;
    n->ucsrb_param = n->avr->io[b].w.param;
    n->avr->io[b].w.c = uart_ucsrb_write;
    n->avr->io[b].w.param = n;
    int f = AVR_DATA_TO_IO(0x58); /* TIFR */
    n->tifr_write = n->avr->io[f].w.c;
    n->tifr_param = n->avr->io[f].w.param;
    n->avr->io[f].w.c = tifr_write;
    n->avr->io[f].w.param = n;
}

/* ------------------------------------------------------------------ bus, host -> nodes */
static avr_cycle_count_t wire_pump(avr_t *avr, avr_cycle_count_t when, void *param)
{
    node_t *n = param;
    (void)avr;
    if (n->wire_rd != G.wire_wr && when >= G.wire_at[n->wire_rd & (WIRE_SIZE - 1)]) {
        uint8_t b = G.wire[n->wire_rd & (WIRE_SIZE - 1)];
        uart_rx_start(n, when, b);
        n->last_rx_cycle = when;
        n->wire_rd++;
        proto_msg_t m;
        proto_info_t info;
        proto_err_t e;
        int done = proto_rx_push(&n->wire_rx, b, &m, &info, &e);
        /* a good frame for this node (the ones it answers), for the reply timing */
        int mine = done && e == PROTO_OK && m.addr == n->addr;
        if (mine) {
            /* A frame's delimiter: it starts now; its stop bit ends (and simavr raises RXC)
             * BYTE_CYCLES later. Its reply is timed only if the node was idle: not sending,
             * no reply pending, no frame just before (a burst from a host that lagged). */
            uint64_t end = when + BYTE_CYCLES;
            int sending = (n->avr->data[R_PORTB] & (1 << 2)) != 0;
            int pending = n->awaiting_end && end - n->delim_end < 2000u * 16u;
            int burst = n->last_frame_end && end - n->last_frame_end < 500u * 16u;
            int clean = !sending && !pending && !burst && n->booted;
            n->last_frame_end = end;
            n->delim_end = end;
            n->awaiting_first = n->awaiting_end = clean;
            n->in_frame = 0;
            if (!clean)
                n->untimed++;
        }
        if (done && e == PROTO_OK && m.type == PROTO_SYNC_DUTY && m.addr == PROTO_BROADCAST &&
            n->addr <= m.u.sync.nodes && n->booted)
            n->sync_delim_end = when + BYTE_CYCLES;
        if (done && G.events) {
            double t_us = (double)(when + BYTE_CYCLES) * 1e6 / F_CPU;
            if (e == PROTO_OK)
                fprintf(G.events, "%.3f node %d rx %s addr %d seq %d\n", t_us, n->addr,
                        proto_type_name(m.type), m.addr, m.seq);
            else
                fprintf(G.events, "%.3f node %d rx bad %s\n", t_us, n->addr, proto_err_name(e));
        }
    }
    /* runs only while there is something to deliver: pty_service restarts it (a timer
     * every byte time on an idle line costs the simulation ~15 % of its time) */
    return n->wire_rd != G.wire_wr ? when + BYTE_CYCLES : 0;
}

/* New bytes on the wire from cycle `at`: (re)start each idle node's pump at the first
 * tick of the common grid from there. */
static void wire_kick(uint64_t at)
{
    uint64_t tick = (at / BYTE_CYCLES + 1) * BYTE_CYCLES; /* after every node's present */
    for (int i = 0; i < G.n_nodes; i++) {
        node_t *n = &G.node[i];
        if (avr_cycle_timer_status(n->avr, wire_pump, n) == 0)
            avr_cycle_timer_register(n->avr, tick > n->avr->cycle ? tick - n->avr->cycle : 1,
                                     wire_pump, n);
    }
}

/* ------------------------------------------------------------------ bus, nodes -> host */
static void outq_push(const uint8_t *p, size_t n)
{
    if (!G.connected) {
        G.dropped_out += n;
        return;
    }
    if (G.outq_len + n > OUTQ_SIZE) {
        G.dropped_out += n;
        return;
    }
    memcpy(G.outq + G.outq_len, p, n);
    G.outq_len += n;
}

/* ------------------------------------------------------------------ USART transmitter
 * The chip's transmitter is double buffered: a byte written to UDR moves into the shift
 * register as soon as that is free, and UDRE is set again then, so the firmware refills
 * UDR while the previous byte is still shifting out and the bytes go back to back; TXC
 * is set when the shift register empties with UDR empty. simavr 1.6 raises UDRE only
 * when both are empty, on a timer of its own (11 bit times a byte), so a reply stretched
 * by the interrupt latency of every byte (28 bytes in ~190 us instead of 140 us at
 * 2 Mbaud). That is the simulator's, not the chip's: here simavr's transmit timer is kept
 * out of service and UDRE and TXC are raised from the modelled line instead (line_free,
 * 10 bits = 80 cycles a byte). simavr still clears UDRE on a UDR write, masks the flags
 * on UCSRA writes (TXC is cleared by writing a one) and runs the interrupt vectors. */
#define TX_PUMP_PARKED (1ull << 62) /* cycles: never, in any run */

static avr_uart_t *find_uart(avr_t *avr)
{
    for (avr_io_t *io = avr->io_port; io; io = io->next)
        if (io->kind && strcmp(io->kind, "uart") == 0)
            return (avr_uart_t *)io; /* avr_io_t is the first member */
    return NULL;
}

/* UDR has moved into the shift register: UDRE set (the interrupt, when UDRIE is on). */
static avr_cycle_count_t usart_tx_udre(avr_t *avr, avr_cycle_count_t when, void *param)
{
    node_t *n = param;
    (void)when;
    avr_raise_interrupt(avr, &n->uart->udrc);
    return 0;
}

/* The shift register is done: TXC, unless a later byte keeps the line busy. */
static avr_cycle_count_t usart_tx_done(avr_t *avr, avr_cycle_count_t when, void *param)
{
    node_t *n = param;
    if (when >= n->line_free)
        avr_raise_interrupt(avr, &n->uart->txc);
    return 0;
}

/* Park simavr's transmit timer (registered by the UDR write that called uart_out_hook,
 * after it): a timer of it that is pending is never started again by simavr. Found once
 * in the timer list, as the one for this UART due one simavr byte after that write. */
static avr_cycle_count_t usart_tx_park(avr_t *avr, avr_cycle_count_t when, void *param)
{
    node_t *n = param;
    (void)when;
    if (!n->tx_pump) {
        for (avr_cycle_timer_slot_p t = avr->cycle_timers.timer; t; t = t->next)
            if (t->param == n->uart && t->when == n->tx_write_cycle + n->uart->cycles_per_byte)
                n->tx_pump = t->timer;
    }
    if (n->tx_pump) {
        avr_cycle_timer_cancel(avr, n->tx_pump, n->uart);
        avr_cycle_timer_register(avr, TX_PUMP_PARKED, n->tx_pump, n->uart);
    } else {
        logf_("node %d: simavr's UART transmit timer not found\n", n->index);
        exit(1);
    }
    return 0;
}

/* A byte written to UDR at `now`: it starts when the line is free. */
static void usart_tx_write(node_t *n, uint64_t now, uint64_t start)
{
    avr_t *avr = n->avr;
    n->tx_write_cycle = now;
    if (!n->tx_pump || avr_cycle_timer_status(avr, n->tx_pump, n->uart) == 0)
        avr_cycle_timer_register(avr, 1, usart_tx_park, n);
    n->udr_free = start;
    /* at once if the shift register was idle (next cycle: after this write) */
    avr_cycle_timer_register(avr, start > now ? start - now : 1, usart_tx_udre, n);
    avr_cycle_timer_register(avr, start + LINE_BYTE_CYCLES - now, usart_tx_done, n);
}

static void state_check_byte(node_t *n, uint8_t b, uint64_t now);

static void uart_out_hook(avr_irq_t *irq, uint32_t value, void *param)
{
    node_t *n = param;
    (void)irq;
    uint8_t b = (uint8_t)value;
    uint64_t now = n->avr->cycle;
    n->bytes_out++;
    /* The reply timing is measured on a model of the node's transmit line: 8N1 at
     * 2 Mbaud is 10 bits = 80 cycles per byte, and a byte handed to the UART starts when
     * the line is free (the chip's UDR buffer). simavr's own UART paces its bytes
     * differently (11 bit times, no UDR buffer, sometimes two in flight), so its write
     * times are not line times. */
    uint64_t start = now > n->line_free ? now : n->line_free;
    uint64_t idle = start > n->line_free ? start - n->line_free : 0;
    n->line_free = start + LINE_BYTE_CYCLES;
    usart_tx_write(n, now, start);
    if (n->awaiting_first && start >= n->delim_end) {
        uint64_t lat = start - n->delim_end;
        n->awaiting_first = 0;
        n->replies++;
        n->lat_sum += lat;
        if (lat > n->lat_max)
            n->lat_max = lat;
    } else if (n->in_frame && n->awaiting_end && idle > n->gap_max) {
        n->gap_max = idle; /* the line idled inside a reply frame */
    }
    n->last_tx_cycle = now;
    n->frame_done = b == 0x00 && n->sent_data;
    n->sent_data = b != 0x00;
    if (n->awaiting_end) {
        if (b != 0x00 && !n->in_frame && start >= n->delim_end) {
            n->in_frame = 1;
            n->frame_start_sum += start - n->delim_end;
            if (start - n->delim_end > n->frame_start_max)
                n->frame_start_max = start - n->delim_end;
        } else if (b == 0x00 && n->in_frame) {
            uint64_t end = n->line_free - n->delim_end; /* the delimiter's stop bit */
            n->in_frame = 0;
            n->awaiting_end = 0;
            n->frames_timed++;
            n->frame_end_sum += end;
            if (end > n->frame_end_max)
                n->frame_end_max = end;
        }
    }
    /* RS-485: a byte sent with the driver disabled never reaches the bus */
    if (!(n->avr->data[R_PORTB] & (1 << 2)) || !(n->avr->data[R_DDRB] & (1 << 2))) {
        n->bytes_de_low++;
        return;
    }
    state_check_byte(n, b, start);
    if (n->frame_len < NODE_FRAME_MAX)
        n->frame[n->frame_len++] = b;
    if (b == 0x00 || n->frame_len == NODE_FRAME_MAX) {
        outq_push(n->frame, n->frame_len);
        n->frame_len = 0;
    }
}

/* ------------------------------------------------------------------ joints */
static const uint8_t quad_ab[4] = {0x0, 0x1, 0x3, 0x2}; /* bit0 = A, bit1 = B: 00 10 11 01 */

static void quad_put(node_t *n, joint_t *j, int64_t idx, int force)
{
    uint8_t now = quad_ab[idx & 3];
    uint8_t was = quad_ab[j->quad_emitted & 3];
    uint64_t t = n->avr->cycle;
    /* the handler reads PIND / PINB ~24 cycles after it is entered (hal_avr.c, 7 pushes) */
    int unread = j->int_pending || (j->lat_n && t - j->int_entered < INT_READ_CYCLES);
    if (!force && unread) {
        if ((now ^ was) & 1)
            j->a_while_pending++;
        if ((now ^ was) & 2)
            j->b_while_pending++;
    }
    if (force || ((now ^ was) & 1)) {
        avr_raise_irq(n->irq_portd[j->a_bit], now & 1);
        if (!force) {
            if (j->a_edges && t - j->last_a_cycle < j->a_gap_min)
                j->a_gap_min = t - j->last_a_cycle;
            j->a_edges++;
            j->last_a_cycle = t;
        }
    }
    if (force || ((now ^ was) & 2))
        avr_raise_irq(n->irq_portb[j->b_bit], (now >> 1) & 1);
    j->quad_emitted = idx;
    j->last_edge_cycle = t;
}

/* floor(x / 2) */
static int64_t floor_half(int64_t x) { return x >= 0 ? x / 2 : -((1 - x) / 2); }

/* The firmware counts +-1 at every edge of channel A (x2 decoding; INT0/INT1 on any
 * change): the quadrature index idx has had floor((idx + 1) / 2) A edges, up to a
 * constant. */
static int64_t quad_counts(int64_t idx) { return floor_half(idx + 1); }

/* --plant anat: the quadrature index at joint position q, chosen so that the firmware's
 * count is floor(q * counts_per_unit) + a constant, the count the Rust emulator reports
 * (anat_hw::drive::Drive::counts): A edges at whole counts, B edges half-way between. */
static int64_t anat_quad(const joint_t *j, double q)
{
    double x = floor(2.0 * q * j->cpu);
    if (!(x > -4e18 && x < 4e18))
        x = 0.0;
    return (int64_t)x - 1;
}

/* The firmware's count of channel k, read from its RAM (enc_count[2] of hal_avr.c),
 * against the A edges put on its pins since it booted: whenever no edge is pending and
 * the last one is ENC_SETTLE_CYCLES old (its interrupt has run). A difference that
 * changes is a miscount: an edge the interrupt missed or decoded the wrong way. */
static void enc_check(node_t *n, joint_t *j, int k, uint64_t when)
{
    if (!n->enc_addr || j->quad_emitted != j->quad_target ||
        when - j->last_edge_cycle < ENC_SETTLE_CYCLES)
        return;
    const uint8_t *d = n->avr->data + n->enc_addr + 4 * k;
    int32_t fw = (int32_t)((uint32_t)d[0] | (uint32_t)d[1] << 8 | (uint32_t)d[2] << 16 |
                           (uint32_t)d[3] << 24);
    int64_t want = quad_counts(j->quad_emitted) - quad_counts(j->quad_initial);
    int64_t diff = (int64_t)fw - want;
    j->enc_checks++;
    if (diff != j->enc_diff) {
        j->enc_events++;
        j->enc_diff = diff;
    }
    if (llabs(diff) > j->enc_diff_max)
        j->enc_diff_max = llabs(diff);
}

typedef struct {
    node_t *n;
    joint_t *j;
} edge_ctx_t;
static edge_ctx_t g_edge_ctx[MAX_NODES][2];

static avr_cycle_count_t edge_pump(avr_t *avr, avr_cycle_count_t when, void *param)
{
    edge_ctx_t *c = param;
    (void)avr;
    joint_t *j = c->j;
    int64_t d = j->quad_target - j->quad_emitted;
    if (d == 0)
        return 0;
    quad_put(c->n, j, j->quad_emitted + (d > 0 ? 1 : -1), 0);
    d = j->quad_target - j->quad_emitted;
    if (d == 0)
        return 0;
    /* spread the remaining edges over the next physics step, >= 1 us apart */
    uint64_t gap = PHYS_CYCLES / (uint64_t)(d > 0 ? d : -d);
    if (gap < 16)
        gap = 16;
    return when + gap;
}

static double read_duty(node_t *n, joint_t *j, int *enabled)
{
    uint8_t *d = n->avr->data;
    uint16_t top = (uint16_t)(d[R_ICR1L] | (d[R_ICR1H] << 8));
    uint16_t ocr = (uint16_t)(d[j->pwm_reg_lo] | (d[j->pwm_reg_hi] << 8));
    uint8_t com = (d[R_TCCR1A] >> j->com_shift) & 3;
    uint8_t running = d[R_TCCR1B] & 7;
    double duty;
    if (!(d[R_DDRD] & (1 << j->oc_bit)))
        duty = 0.0; /* PWM pin is an input: gate drive pulled low */
    else if (com == 2 && running && top > 0)
        duty = ocr >= top ? 1.0 : (double)ocr / top;
    else if (com == 3 && running && top > 0)
        duty = ocr >= top ? 0.0 : 1.0 - (double)ocr / top;
    else
        duty = (d[R_PORTD] & (1 << j->oc_bit)) ? 1.0 : 0.0;
    int dir = (d[R_DDRC] & (1 << j->dir_bit)) && (d[R_PORTC] & (1 << j->dir_bit));
    *enabled = (d[R_DDRC] & (1 << j->en_bit)) && (d[R_PORTC] & (1 << j->en_bit));
    return dir ? -duty : duty;
}


/* ------------------------------------------------------------------ --drive */
/* A driven joint's encoder follows an imposed velocity sweep instead of the plant, from
 * DRIVE_T0 on (the firmware has booted and cleared its counters by then): 0 -> +V in
 * DRIVE_TR, +V for DRIVE_TH, +V -> -V in 2 DRIVE_TR, -V for DRIVE_TH, -V -> 0 in DRIVE_TR
 * (linear ramps), repeated every DRIVE_PERIOD. Every speed from 0 to V is passed, V held;
 * the position stays within 0.6 V (m or rad) of where it started. */
#define DRIVE_T0 0.05
#define DRIVE_TR 0.4
#define DRIVE_TH 0.2
#define DRIVE_PERIOD (4 * DRIVE_TR + 2 * DRIVE_TH)

/* velocity knots of one period, in units of V */
static const double drive_kt[6] = {0, DRIVE_TR, DRIVE_TR + DRIVE_TH, 3 * DRIVE_TR + DRIVE_TH,
                                   3 * DRIVE_TR + 2 * DRIVE_TH, DRIVE_PERIOD};
static const double drive_kv[6] = {0, 1, 1, -1, -1, 0};

/* position (units of V x s: the displacement over a whole period is 0) and velocity
 * (units of V) at t seconds into a period: the exact integral of the piecewise-linear
 * velocity */
static void drive_profile(double t, double *pos, double *vel)
{
    double p = 0.0;
    for (int i = 0; i < 5; i++) {
        double t0 = drive_kt[i], t1 = drive_kt[i + 1], v0 = drive_kv[i], v1 = drive_kv[i + 1];
        if (t >= t1) {
            p += 0.5 * (v0 + v1) * (t1 - t0);
            continue;
        }
        double u = t - t0, a = (v1 - v0) / (t1 - t0);
        *pos = p + v0 * u + 0.5 * a * u * u;
        *vel = v0 + a * u;
        return;
    }
    *pos = p;
    *vel = 0.0;
}

static void drive_at(const joint_t *j, uint64_t cycle, double *q, double *v)
{
    double t = (double)cycle / F_CPU - DRIVE_T0;
    if (t <= 0) {
        *q = j->drive_q0;
        *v = 0.0;
        return;
    }
    double pos, vel;
    drive_profile(fmod(t, DRIVE_PERIOD), &pos, &vel);
    *q = j->drive_q0 + j->drive_v * pos;
    *v = j->drive_v * vel;
}

/* The joint's position and speed at `cycle` of its node: the imposed trajectory; or the
 * ANAT plant's position interpolated within its 100 us step; or the motor model's state
 * of its last 10 us step. */
static void joint_at(const joint_t *j, uint64_t cycle, double *q, double *v)
{
    if (j->drive_v > 0) {
        drive_at(j, cycle, q, v);
    } else if (G.plant_kind == PLANT_ANAT) {
        double f = cycle > j->seg_start ? (double)(cycle - j->seg_start) / CHUNK_CYCLES : 0.0;
        f = f > 1.0 ? 1.0 : f;
        *q = j->seg_q0 + f * (j->seg_q1 - j->seg_q0);
        *v = j->st.qd;
    } else {
        *q = j->st.q;
        *v = j->st.qd;
    }
}

/* ------------------------------------------------------------------ LS7366R counters */
/* The encoder on the counter's A/B inputs: quadrature state index floor(q x cpu), i.e.
 * cpu / 4 lines per unit, so that x4 counting gives the counts per unit the host decodes
 * (anat_hw::drive: 1000 lines on the lift motor, 100 on the others; the motor plant's
 * 25 600 counts per joint turn, 64 lines x 4 x 100). */
static int64_t ls_raw(const joint_t *j, uint64_t cycle)
{
    double q, v;
    joint_at(j, cycle, &q, &v);
    double x = floor(q * j->cpu);
    return x > -4e18 && x < 4e18 ? (int64_t)x : 0;
}

static int cs_low(const node_t *n, const joint_t *j)
{
    const uint8_t *d = n->avr->data;
    return (d[j->cs_ddr] & (1 << j->cs_bit)) && !(d[j->cs_port] & (1 << j->cs_bit));
}

/* A CS pin changed (PORT or DDR write): SS/ of that counter (the board's pull-up keeps it
 * high while the pin is an input). */
static void cs_hook(avr_irq_t *irq, uint32_t value, void *param)
{
    edge_ctx_t *c = param;
    (void)irq;
    (void)value;
    ls7366r_select(&c->j->ls, cs_low(c->n, c->j) && !c->j->ls_absent);
}

/* The SPI byte is complete (8 SCK periods after the SPDR write): every selected counter
 * takes MOSI and gives its MISO byte (both selected: what they drive together is not
 * defined on the board; modelled as their AND); SPIF and the received byte follow. */
static avr_cycle_count_t spi_done(avr_t *avr, avr_cycle_count_t when, void *param)
{
    node_t *n = param;
    (void)avr;
    uint8_t miso = 0xFF; /* nobody selected: the line floats (read as ones) */
    for (int k = 0; k < 2; k++) {
        joint_t *j = &n->j[k];
        ls7366r_select(&j->ls, cs_low(n, j) && !j->ls_absent);
        if (j->ls.selected)
            miso &= ls7366r_miso(&j->ls);
    }
    for (int k = 0; k < 2; k++) {
        joint_t *j = &n->j[k];
        if (!j->ls.selected)
            continue;
        int64_t raw = ls_raw(j, when);
        uint8_t ir = j->ls.nbyte == 0 ? n->spi_mosi : 0;
        if (ls7366r_byte(&j->ls, n->spi_mosi, raw) != 0 && j->ls.unmodelled <= 3)
            logf_("node %d counter %d (joint %d): LS7366R %s; ignored%s\n", n->index, k,
                  2 * n->index + k, j->ls.diag, j->ls.unmodelled == 3 ? " (no more reports)" : "");
        if (ir == 0x20) /* CLR CNTR: the count is 0 here */
            j->ls_clr_raw = raw;
        if (j->ls.latched) {
            unsigned i = j->latch_n++ % LATCH_LOG;
            double q, v;
            joint_at(j, when, &q, &v);
            j->latch_cycle[i] = when;
            j->latch_count[i] = raw - j->ls_clr_raw; /* the plant's count, x4, from CLR */
            j->latch_speed[i] = fabs(v);
        }
    }
    avr_raise_irq(n->spi->io.irq + SPI_IRQ_INPUT, miso);
    return 0;
}

/* SPDR written. simavr 1.6 completes every SPI byte 100 us later whatever the clock
 * ("should be speed dependent"): its timer is cancelled (found in the timer list by its
 * parameter, the SPI) and the byte completes after 8 SCK periods of SPCR / SPSR instead. */
static void spi_write_hook(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    node_t *n = param;
    (void)addr;
    if (!(avr->data[R_SPCR] & (1 << 6)) || !(avr->data[R_SPCR] & (1 << 4)))
        return; /* SPI off, or a slave: nothing of this board */
    if (!n->spi_pump)
        for (avr_cycle_timer_slot_p t = avr->cycle_timers.timer; t; t = t->next)
            if (t->param == n->spi && t->timer != spi_done)
                n->spi_pump = t->timer;
    if (!n->spi_pump) {
        logf_("node %d: simavr's SPI timer not found\n", n->index);
        exit(1);
    }
    avr_cycle_timer_cancel(avr, n->spi_pump, n->spi);
    static const unsigned div[4] = {4, 16, 64, 128};
    unsigned d = div[avr->data[R_SPCR] & 3];
    if (avr->data[R_SPSR] & 1)
        d /= 2; /* SPI2X */
    n->spi_mosi = v;
    avr_cycle_timer_register(avr, 8u * d, spi_done, n);
}

/* Every byte the node puts on the bus: its State frames are decoded, and each channel's
 * count compared with the plant's count at the counter's latch for that State (the last
 * LOAD OTR before the frame began). */
static void state_check_byte(node_t *n, uint8_t b, uint64_t now)
{
    if (b != 0x00 && n->out_prev_zero)
        n->out_frame_start = now;
    n->out_prev_zero = b == 0x00;
    proto_msg_t m;
    proto_info_t info;
    proto_err_t e;
    if (n->enc_addr || !proto_rx_push(&n->out_rx, b, &m, &info, &e) || e != PROTO_OK ||
        m.type != PROTO_STATE || m.addr != n->addr)
        return;
    for (int k = 0; k < 2; k++) {
        joint_t *j = &n->j[k];
        if (!j->present)
            continue;
        int found = -1;
        for (unsigned a = 0; a < LATCH_LOG && a < j->latch_n; a++) {
            unsigned i = (j->latch_n - 1 - a) % LATCH_LOG;
            if (j->latch_cycle[i] < n->out_frame_start) {
                found = (int)i;
                break;
            }
        }
        if (found < 0 || n->out_frame_start - j->latch_cycle[found] > 2u * F_CPU / 1000u) {
            j->st_nolatch++; /* no latch within 2 ms before the State */
            continue;
        }
        /* wrap-safe: the State's i32 against the plant's count mod 2^32 */
        int64_t diff = (int32_t)((uint32_t)m.u.state.ch[k].encoder -
                                 (uint32_t)j->latch_count[found]);
        j->st_checks++;
        if (llabs(diff) > j->st_diff_max)
            j->st_diff_max = llabs(diff);
        double v = j->latch_speed[found];
        if (v > j->st_speed_max)
            j->st_speed_max = v;
        if (j->drive_v > 0 && v >= 0.99 * j->drive_v)
            j->st_top++;
        if (j->drive_v > 0) {
            int b = (int)(10.0 * v / j->drive_v);
            j->st_band[b < 0 ? 0 : b > 9 ? 9 : b]++;
        }
        if (k == 0) {
            /* the timestamp is the latch instant on the node's clock: each step between
             * two States equals the step between their latches, to the 4 us tick */
            uint64_t at = j->latch_cycle[found];
            if (n->ts_n && at > n->ts_latch) {
                double d = (double)(uint32_t)(m.u.state.timestamp_us - n->ts_prev) -
                           (double)(at - n->ts_latch) * 1e6 / F_CPU;
                if (fabs(d) > n->ts_err_max)
                    n->ts_err_max = fabs(d);
                if (fabs(d) > 8.0) {
                    n->ts_bad++;
                    if (G.events)
                        fprintf(G.events, "%.3f node %d State timestamp step %.1f us off\n",
                                (double)at * 1e6 / F_CPU, n->addr, d);
                }
                if (G.events && fabs(d) > 50)
                    fprintf(G.events, "%.3f node %d timestamp step off by %.1f us (ts %u prev %u)\n", (double)at * 1e6 / F_CPU, n->addr, d, m.u.state.timestamp_us, n->ts_prev);
            }
            n->ts_prev = m.u.state.timestamp_us;
            n->ts_latch = at;
            n->ts_n++;
        }
    }
}

static avr_cycle_count_t physics_step(avr_t *avr, avr_cycle_count_t when, void *param)
{
    node_t *n = param;
    (void)avr;
    const double dt = (double)PHYS_CYCLES / F_CPU;
    n->cpu_samples++;
    if (n->avr->state == cpu_Sleeping)
        n->booted = 1;
    if (n->avr->state == cpu_Running) {
        n->cpu_busy++;
        if (G.pc_hist && when >= G.pc_from && when < G.pc_to)
            G.pc_hist[n->avr->pc >> 1]++;
    }
    int de = (n->avr->data[R_PORTB] & (1 << 2)) && (n->avr->data[R_DDRB] & (1 << 2));
    /* DE still on 3 byte times after the node's last frame, while it is not flooded with
     * input (a flood of garbage saturates its CPU, and the release waits its turn) */
    if (de && n->frame_done && when - n->last_tx_cycle > 3 * BYTE_CYCLES + 64 &&
        when - n->last_rx_cycle > 3 * BYTE_CYCLES) {
        if (!n->de_stuck_now) {
            n->de_stuck_now = 1;
            n->de_stuck++;
        }
    } else if (!de) {
        n->de_stuck_now = 0;
        n->frame_done = 0; /* released after the frame, as it should be */
    }
    for (int k = 0; k < 2; k++) {
        joint_t *j = &n->j[k];
        if (!j->present)
            continue;
        int en;
        double duty = read_duty(n, j, &en);
        if (G.events && en != j->en_applied)
            fprintf(G.events, "%.3f node %d bridge %d en %d\n", (double)when * 1e6 / F_CPU,
                    n->addr, k, en);
        j->duty_applied = duty;
        j->en_applied = en;
        if (G.plant_kind != PLANT_ANAT)
            motor_step(&G.mp, &j->st, duty, en, dt);
        if (j->drive_v > 0 || G.plant_kind == PLANT_ANAT) {
            /* the imposed trajectory, or the plant stepped at the start of this 100 us
             * (anat_step): its position in between, its current (in j->st.i) held */
            double q, v;
            joint_at(j, when, &q, &v);
            j->quad_target = anat_quad(j, q);
            if (j->drive_v > 0 && fabs(v) > j->peak_v)
                j->peak_v = fabs(v);
        } else {
            j->quad_target = motor_quad_index(&G.mp, &j->st);
        }
        avr_raise_irq(n->irq_adc[k], motor_sense_mv(&G.mp, &j->st, rng_gauss(&n->rng)));
        enc_check(n, j, k, when);
        /* edges on the INT0/INT1 decoder's pins (make ENCODER=int) only: the LS7366R
         * counters take the position directly (ls_raw) */
        if (n->enc_addr && j->quad_target != j->quad_emitted &&
            avr_cycle_timer_status(n->avr, edge_pump, &g_edge_ctx[n->index][k]) == 0)
            avr_cycle_timer_register(n->avr, 1, edge_pump, &g_edge_ctx[n->index][k]);
    }
    return when + PHYS_CYCLES;
}

/* INT0 / INT1 (vectors 1, 2): the simulator raises "pending" when the pin change latches
 * the flag and drops it when the handler is entered. */
static void int_hook(avr_irq_t *irq, uint32_t value, void *param)
{
    joint_t *j = param;
    (void)irq;
    node_t *n = NULL;
    for (int i = 0; i < G.n_nodes && !n; i++)
        if (j == &G.node[i].j[0] || j == &G.node[i].j[1])
            n = &G.node[i];
    if (!n)
        return;
    if (value && !j->int_pending) {
        j->int_pending = 1;
        j->int_raised = n->avr->cycle;
    } else if (!value && j->int_pending) {
        uint64_t lat = n->avr->cycle - j->int_raised;
        j->int_pending = 0;
        j->int_entered = n->avr->cycle;
        j->lat_n++;
        j->lat_sum += lat;
        if (lat > j->lat_max)
            j->lat_max = lat;
    }
}

/* ------------------------------------------------------------------ RS-485 driver enable */
static void de_hook(avr_irq_t *irq, uint32_t value, void *param)
{
    node_t *n = param;
    (void)irq;
    unsigned last = (n->de_n + DE_LOG - 1) % DE_LOG;
    int on = n->de_n && n->de_off[last] == 0;
    if (G.events && (value != 0) != on)
        fprintf(G.events, "%.3f node %d de %d\n", (double)n->avr->cycle * 1e6 / F_CPU, n->addr,
                value != 0);
    if (value && !on) {
        unsigned i = n->de_n % DE_LOG;
        n->de_on[i] = n->avr->cycle;
        n->de_off[i] = 0;
        n->de_n++;
    } else if (!value && on) {
        n->de_off[last] = n->avr->cycle ? n->avr->cycle : 1;
    }
}

/* After a chunk (every node has run to `now`): a driver enabled while another node's was
 * still on is a collision on a real bus (this simulator forwards both frames whole, one
 * after the other). Each is counted once, by the driver that came on second; the gap
 * between one node's release and the next node's enable is kept too. `behind`: the
 * simulator is more than 1 ms behind the wall clock (this machine stalled it), so the
 * host's timeouts ran out meanwhile and its requests arrive in a burst: such collisions
 * are counted apart. */
static void bus_check(uint64_t now, int behind)
{
    for (int a = 0; a < G.n_nodes; a++) {
        node_t *na = &G.node[a];
        unsigned first = na->de_n > DE_LOG ? na->de_n - DE_LOG : 0;
        for (unsigned ia = first; ia < na->de_n; ia++) {
            uint64_t on_a = na->de_on[ia % DE_LOG];
            if (on_a < G.de_checked_to || on_a >= now)
                continue;
            for (int b = 0; b < G.n_nodes; b++) {
                node_t *nb = &G.node[b];
                if (b == a)
                    continue;
                unsigned fb = nb->de_n > DE_LOG ? nb->de_n - DE_LOG : 0;
                for (unsigned ib = fb; ib < nb->de_n; ib++) {
                    uint64_t on_b = nb->de_on[ib % DE_LOG], off_b = nb->de_off[ib % DE_LOG];
                    if (on_b > on_a || (on_b == on_a && b > a))
                        continue;
                    if (off_b == 0 || off_b > on_a) {
                        uint64_t off_a = na->de_off[ia % DE_LOG];
                        uint64_t end = off_b == 0 ? now : off_b;
                        if (off_a && off_a < end)
                            end = off_a;
                        if (behind)
                            G.collisions_behind++;
                        else
                            G.collisions++;
                        G.collision_us += (double)(end - on_a) * 1e6 / F_CPU;
                        if (G.events)
                            fprintf(G.events, "%.3f bus collision: node %d driver on while node "
                                    "%d's%s\n", (double)on_a * 1e6 / F_CPU, na->addr, nb->addr,
                                    behind ? " (simulator behind the wall clock)" : "");
                    } else if (on_a - off_b < G.de_gap_min) {
                        G.de_gap_min = on_a - off_b;
                    }
                }
            }
        }
    }
    G.de_checked_to = now;
}

/* ------------------------------------------------------------------ the ANAT plant */
/* At the start of each chunk (CHUNK_CYCLES = the plant period): every bridge's duty and
 * enable as its node shows them now, one plant step, the new positions (interpolated by
 * physics_step over the chunk) and currents (for the ADCs). */
static int anat_step(uint64_t start)
{
    for (int i = 0; i < G.n_nodes; i++)
        for (int k = 0; k < 2; k++) {
            joint_t *j = &G.node[i].j[k];
            if (!j->present)
                continue;
            int en;
            double duty = read_duty(&G.node[i], j, &en);
            anat_plant_set_bridge(G.plant, (uint32_t)j->gidx, duty, en);
        }
    char err[200];
    if (anat_plant_step(G.plant, err, sizeof err) != 0) {
        logf_("the ANAT plant failed at %.4f s: %s\n", (double)start / F_CPU, err);
        return -1;
    }
    G.plant_steps++;
    for (int i = 0; i < G.n_nodes; i++)
        for (int k = 0; k < 2; k++) {
            joint_t *j = &G.node[i].j[k];
            if (!j->present)
                continue;
            uint32_t g = (uint32_t)j->gidx;
            j->seg_q0 = j->seg_q1;
            j->seg_q1 = anat_plant_q(G.plant, g);
            j->seg_start = start;
            j->st.q = j->seg_q1;
            j->st.qd = anat_plant_v(G.plant, g);
            j->st.i = anat_plant_current(G.plant, g);
            j->st.v = anat_plant_voltage(G.plant, g);
            if (j->drive_v <= 0 && fabs(j->st.qd) > j->peak_v)
                j->peak_v = fabs(j->st.qd);
        }
    return 0;
}

/* The firmware's hal_tx_state changed (checked after every instruction): an armed reply
 * closed (3 -> 4) is complete; so is one whose slot came first (3 -> 5, counted by the
 * firmware as hal_slot_misses) once it is closed (5 -> 0). Its time from the SyncDuty's
 * delimiter is kept. */
static void tx_state_change(node_t *n, uint8_t now)
{
    uint8_t was = n->tx_state_seen;
    if (n->sync_delim_end && n->avr->cycle >= n->sync_delim_end &&
        ((was == 3 && now == 4) || (was == 5 && now == 0))) {
        uint64_t d = n->avr->cycle - n->sync_delim_end;
        n->ready_n++;
        n->ready_sum += d;
        if (d < n->ready_min)
            n->ready_min = d;
        if (d > n->ready_max)
            n->ready_max = d;
        /* less than 40 us before the slot opens (~3 us before the nominal slot) */
        uint64_t slot = (uint64_t)(300 + 160 * (n->addr - 1) - 3) * (F_CPU / 1000000u);
        if (d + 40u * (F_CPU / 1000000u) > slot)
            n->ready_late40++;
        if (G.events)
            fprintf(G.events, "%.3f node %d reply complete %.3f us after the SyncDuty's "
                    "delimiter\n", (double)n->avr->cycle * 1e6 / F_CPU, n->addr,
                    (double)d * 1e6 / F_CPU);
        n->sync_delim_end = 0;
    }
    n->tx_state_seen = now;
}

/* ------------------------------------------------------------------ setup */
/* Data address of the firmware's variable `name` (0: not in the ELF). */
/* The firmware's symbol `name`, also as link-time optimisation renames a file-local one
 * ("enc_count.lto_priv.13"). */
static int symbol_is(const char *sym, const char *name)
{
    size_t k = strlen(name);
    return strncmp(sym, name, k) == 0 && (sym[k] == 0 || strncmp(sym + k, ".lto_priv.", 10) == 0);
}

static uint16_t ram_symbol(const char *elf_path, const char *name)
{
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf_path, &fw) != 0)
        return 0;
    for (uint32_t i = 0; i < fw.symbolcount; i++)
        if (fw.symbol && fw.symbol[i] && symbol_is(fw.symbol[i]->symbol, name)) {
            uint32_t a = fw.symbol[i]->addr;
            return (uint16_t)(a >= 0x800000u ? a - 0x800000u : a);
        }
    return 0;
}

/* The firmware's count of group replies dropped because they were not ready at their
 * slot (hal_slot_misses, a uint16_t; 0 without the symbol). */
static unsigned slot_misses(const node_t *n, uint16_t addr)
{
    return addr ? (unsigned)(n->avr->data[addr] | n->avr->data[addr + 1] << 8) : 0u;
}

static int node_setup(node_t *n, int index, int addr, const char *elf_path, int joints_here)
{
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf_path, &fw) != 0) {
        logf_("cannot read firmware %s\n", elf_path);
        return -1;
    }
    for (uint32_t i = 0; i < fw.symbolcount; i++)
        if (fw.symbol && fw.symbol[i] && symbol_is(fw.symbol[i]->symbol, "enc_count")) {
            uint32_t a = fw.symbol[i]->addr;
            n->enc_addr = (uint16_t)(a >= 0x800000u ? a - 0x800000u : a);
        }
    n->avr = avr_make_mcu_by_name("atmega16");
    if (!n->avr) {
        logf_("simavr has no atmega16 core\n");
        return -1;
    }
    avr_init(n->avr);
    n->avr->frequency = F_CPU;
    n->avr->log = LOG_ERROR;
    avr_load_firmware(n->avr, &fw);
    n->avr->frequency = F_CPU;
    n->avr->vcc = n->avr->avcc = n->avr->aref = 5000; /* 5 V supply, ADC reference AVCC */
    n->index = index;
    n->addr = addr;
    proto_rx_init(&n->wire_rx);
    n->rng = 0x9E3779B97F4A7C15ull ^ (uint64_t)(index + 1) * 0xD1B54A32D192ED03ull;

    /* node identity in EEPROM (src/node.h): address, ~address, channels, ~channels */
    uint8_t ee[4] = {(uint8_t)addr, (uint8_t)~addr, (uint8_t)joints_here, (uint8_t)~joints_here};
    avr_eeprom_desc_t desc = {.ee = ee, .offset = 0, .size = 4};
    avr_ioctl(n->avr, AVR_IOCTL_EEPROM_SET, &desc);

    /* simavr polls INT0/INT1 every cycle while their pin is low ("strict" low-level
     * emulation), whatever the ISC mode: with the encoders' channel A low half of the
     * time that costs 10x in speed. The firmware uses any-edge mode: turn it off. */
    avr_extint_set_strict_lvl_trig(n->avr, 0, 0);
    avr_extint_set_strict_lvl_trig(n->avr, 1, 0);

    uint32_t flags = 0; /* no stdio echo, no usleep on polled UCSRA */
    avr_ioctl(n->avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    n->irq_uart_in = avr_io_getirq(n->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(n->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            uart_out_hook, n);
    for (int b = 0; b < 8; b++)
    {
        n->irq_portd[b] = avr_io_getirq(n->avr, AVR_IOCTL_IOPORT_GETIRQ('D'), b);
        n->irq_portb[b] = avr_io_getirq(n->avr, AVR_IOCTL_IOPORT_GETIRQ('B'), b);
    }
    avr_irq_register_notify(n->irq_portb[2], de_hook, n);
    n->irq_adc[0] = avr_io_getirq(n->avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0);
    n->irq_adc[1] = avr_io_getirq(n->avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC1);

    for (int k = 0; k < 2; k++) {
        joint_t *j = &n->j[k];
        memset(j, 0, sizeof *j);
        j->present = k < joints_here;
        j->a_bit = k ? 3 : 2;
        j->b_bit = k ? 1 : 0;
        j->pwm_reg_lo = k ? R_OCR1BL : R_OCR1AL;
        j->pwm_reg_hi = k ? R_OCR1BH : R_OCR1AH;
        j->com_shift = k ? 4 : 6; /* COM1B1:0 at bits 5:4, COM1A1:0 at bits 7:6 */
        j->oc_bit = k ? 4 : 5;
        j->dir_bit = k ? 1 : 0;
        j->en_bit = k ? 7 : 6;
        j->adc_ch = (uint8_t)k;
        j->gidx = 2 * index + k;
        j->a_gap_min = UINT64_MAX;
        avr_irq_register_notify(avr_get_interrupt_irq(n->avr, (uint8_t)(1 + k)), int_hook, j);
        g_edge_ctx[index][k].n = n;
        g_edge_ctx[index][k].j = j;
        /* the counts per unit the host decodes; --plant anat sets the plant's */
        j->cpu = 2.0 * G.mp.lines * G.mp.gear / (2.0 * M_PI);
        j->cs_bit = k ? 2 : 4; /* PC2, PB4 */
        j->cs_port = k ? R_PORTC : R_PORTB;
        j->cs_ddr = k ? R_DDRC : R_DDRB;
        avr_irq_register_notify(avr_io_getirq(n->avr, AVR_IOCTL_IOPORT_GETIRQ(k ? 'C' : 'B'),
                                              j->cs_bit),
                                cs_hook, &g_edge_ctx[index][k]);
        quad_put(n, j, 0, 1);
        avr_raise_irq(n->irq_adc[k], motor_sense_mv(&G.mp, &j->st, 0.0));
    }
    /* address straps left open: the pull-ups read 1 = no jumper */
    n->avr->sleep = NULL;
    n->uart = find_uart(n->avr);
    uart_rx_install(n);
    if (!n->uart) {
        logf_("node %d: simavr has no UART on this chip\n", index);
        return -1;
    }
    for (avr_io_t *io = n->avr->io_port; io; io = io->next)
        if (io->kind && strcmp(io->kind, "spi") == 0)
            n->spi = (avr_spi_t *)io; /* avr_io_t is the first member */
    if (!n->spi) {
        logf_("node %d: simavr has no SPI on this chip\n", index);
        return -1;
    }
    avr_register_io_write(n->avr, R_SPDR, spi_write_hook, n);
    proto_rx_init(&n->out_rx);
    n->out_prev_zero = 1;
    avr_cycle_timer_register(n->avr, PHYS_CYCLES, physics_step, n);
    avr_cycle_timer_register(n->avr, BYTE_CYCLES, wire_pump, n);
    return 0;
}

static void sleep_noop(avr_t *avr, avr_cycle_count_t howLong)
{
    (void)avr;
    (void)howLong;
}

/* ------------------------------------------------------------------ host pty */
static int pty_open(char *name, size_t name_len)
{
    int m, s;
    if (openpty(&m, &s, NULL, NULL, NULL) < 0)
        return -1;
    struct termios t;
    if (tcgetattr(s, &t) == 0) {
        cfmakeraw(&t);
        cfsetispeed(&t, B1000000);
        cfsetospeed(&t, B1000000);
        tcsetattr(s, TCSANOW, &t);
    }
    if (ttyname_r(s, name, name_len) != 0)
        snprintf(name, name_len, "?");
    close(s); /* the host opens it by name; closing ours lets us see when it goes away */
    fcntl(m, F_SETFL, fcntl(m, F_GETFL) | O_NONBLOCK);
    return m;
}

/* Read what the host sent, write what the nodes said; returns 1 if the host is there. */
static void pty_service(void)
{
    struct pollfd p = {.fd = G.master, .events = POLLIN | (G.outq_len ? POLLOUT : 0)};
    if (poll(&p, 1, 0) < 0)
        return;
    if (p.revents & (POLLHUP | POLLERR | POLLNVAL)) {
        if (G.connected) {
            if (G.verbose)
                logf_("host closed the pty\n");
            G.connected = 0;
            G.dropped_out += G.outq_len;
            G.outq_len = 0;
        }
        return;
    }
    if (!G.connected) {
        if (G.verbose)
            logf_("host opened the pty\n");
        G.connected = 1;
    }
    if (p.revents & POLLIN) {
        uint8_t buf[4096];
        for (;;) {
            /* never let the bus backlog exceed what the line could carry in ~50 ms */
            uint32_t backlog = G.wire_wr - G.node[0].wire_rd;
            for (int i = 1; i < G.n_nodes; i++) {
                uint32_t b = G.wire_wr - G.node[i].wire_rd;
                if (b > backlog)
                    backlog = b;
            }
            if (backlog > 5000)
                break;
            ssize_t r = read(G.master, buf, sizeof buf);
            if (r <= 0)
                break;
            uint64_t at = 0; /* the furthest any node has run */
            for (int i = 0; i < G.n_nodes; i++)
                if (G.node[i].avr->cycle > at)
                    at = G.node[i].avr->cycle;
            for (ssize_t i = 0; i < r; i++) {
                G.wire_at[G.wire_wr & (WIRE_SIZE - 1)] = at;
                G.wire[(G.wire_wr++) & (WIRE_SIZE - 1)] = buf[i];
            }
            wire_kick(at);
            G.host_bytes_in += (uint64_t)r;
        }
    }
    if (G.outq_len) {
        ssize_t w = write(G.master, G.outq, G.outq_len);
        if (w > 0) {
            memmove(G.outq, G.outq + w, G.outq_len - (size_t)w);
            G.outq_len -= (size_t)w;
            G.host_bytes_out += (uint64_t)w;
        }
    }
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void write_trace(double t)
{
    fprintf(G.trace, "%.6f", t);
    for (int i = 0; i < G.n_nodes; i++)
        for (int k = 0; k < 2; k++) {
            joint_t *j = &G.node[i].j[k];
            if (!j->present)
                continue;
            fprintf(G.trace, ",%.7f,%.6f,%.4f,%.4f,%.4f,%d", j->st.q, j->st.qd, j->st.i,
                    j->st.v, j->duty_applied, j->en_applied);
        }
    fputc('\n', G.trace);
}

static void usage(FILE *f)
{
    fprintf(f,
            "usage: anat_sim [options] [firmware.elf]\n"
            "  --elf PATH        firmware ELF (default build/anat_node.elf)\n"
            "  --addr N          address of the first node (default 1); node k gets N+k\n"
            "  --joints J        joints to simulate, 1..%d (default 2); two per node\n"
            "  --plant P         motor (default): every joint its own DC motor and inertia;\n"
            "                    anat: the 5-joint ANAT arm (needs --joints 5) of the Rust crates\n"
            "                    (anat_hw::plant, as `anat mcu-sim`), at rest at its rest posture\n"
            "  --preset NAME     --plant anat: simulator preset, realistic (default) or ideal\n"
            "  --seed N          --plant anat: seed of the plant's torque noise (default 1)\n"
            "  --duration S      stop after S simulated seconds (default 0 = run until killed)\n"
            "  --speed X         simulated seconds per wall-clock second (default 1; 0 = flat out)\n"
            "  --lockstep FILE   no wall clock: make FILE, a clock the host shares (`anat run\n"
            "                    --lockstep FILE`); simulated time advances only while the host\n"
            "                    waits, so a loaded machine cannot make replies late (--speed\n"
            "                    is ignored)\n"
            "  --trace FILE      CSV of every joint's state every --trace-ms ms of simulated time\n"
            "  --trace-ms MS     trace period (default 1)\n"
            "  --events FILE     log of timed events (host frames as each node gets them, bridge\n"
            "                    enable changes), times in simulated microseconds\n"
            "  --rt              run at SCHED_FIFO priority 81 when permitted (else a warning):\n"
            "                    keeps real time against a host at SCHED_FIFO on a loaded machine\n"
            "  --drive J:V       joint J (from 1): its encoder follows a velocity sweep up to V\n"
            "                    (m/s or rad/s; \"limit\": the model's, --plant anat) instead\n"
            "                    of the plant (repeatable)\n"
            "  --absent-counter J  no LS7366R on joint J's channel (from 1): MISO floats\n"
            "  --verbose         log host (dis)connects and simavr errors on stderr\n",
            MAX_JOINTS);
}

int main(int argc, char **argv)
{
    const char *elf = "build/anat_node.elf";
    const char *trace_path = NULL, *events_path = NULL, *lockstep_path = NULL;
    int addr0 = 1;
    double duration = 0.0, speed = 1.0, trace_ms = 1.0;
    const char *plant_name = "motor", *preset_name = "realistic";
    unsigned long long seed = 1;
    int rt = 0;
    G.n_joints = 2;
    /* --drive JOINT:VELOCITY (joints counted from 1; VELOCITY > 0 or "limit") */
    int n_drive = 0, drive_joint[MAX_JOINTS];
    double drive_vel[MAX_JOINTS];
    int n_absent = 0, absent_joint[MAX_JOINTS]; /* --absent-counter JOINT (from 1) */
    static const struct option opts[] = {
        {"elf", required_argument, 0, 'e'},      {"addr", required_argument, 0, 'a'},
        {"joints", required_argument, 0, 'j'},   {"duration", required_argument, 0, 'd'},
        {"speed", required_argument, 0, 's'},    {"trace", required_argument, 0, 't'},
        {"trace-ms", required_argument, 0, 'T'}, {"verbose", no_argument, 0, 'v'},
        {"events", required_argument, 0, 'E'},   {"plant", required_argument, 0, 'P'},
        {"preset", required_argument, 0, 'R'},   {"seed", required_argument, 0, 'S'},
        {"rt", no_argument, 0, 'r'},             {"drive", required_argument, 0, 'D'},
        {"absent-counter", required_argument, 0, 'A'}, {"lockstep", required_argument, 0, 'L'},
        {"help", no_argument, 0, 'h'},           {0, 0, 0, 0}};
    int c;
    while ((c = getopt_long(argc, argv, "e:a:j:d:s:t:T:vh", opts, NULL)) != -1) {
        switch (c) {
        case 'e': elf = optarg; break;
        case 'a': addr0 = atoi(optarg); break;
        case 'j': G.n_joints = atoi(optarg); break;
        case 'd': duration = atof(optarg); break;
        case 's': speed = atof(optarg); break;
        case 'L': lockstep_path = optarg; break;
        case 't': trace_path = optarg; break;
        case 'T': trace_ms = atof(optarg); break;
        case 'v': G.verbose = 1; break;
        case 'E': events_path = optarg; break;
        case 'P': plant_name = optarg; break;
        case 'r': rt = 1; break;
        case 'A': {
            char *end;
            long jn = strtol(optarg, &end, 10);
            if (end == optarg || *end || jn < 1 || jn > MAX_JOINTS || n_absent == MAX_JOINTS) {
                logf_("--absent-counter %s: expected a joint counted from 1 (1..%d)\n", optarg,
                      MAX_JOINTS);
                return 2;
            }
            absent_joint[n_absent++] = (int)jn;
            break;
        }
        case 'D': {
            char *end;
            long jn = strtol(optarg, &end, 10);
            if (end == optarg || *end != ':' || jn < 1 || jn > MAX_JOINTS) {
                logf_("--drive %s: expected JOINT:VELOCITY, JOINT counted from 1 (1..%d)\n",
                      optarg, MAX_JOINTS);
                return 2;
            }
            const char *vs = end + 1;
            double v = -1.0; /* "limit": the model's, once the plant exists */
            if (strcmp(vs, "limit") != 0) {
                errno = 0;
                v = strtod(vs, &end);
                if (errno || end == vs || *end || !(v > 0) || !isfinite(v)) {
                    logf_("--drive %s: VELOCITY %s is not a positive number (m/s or rad/s) "
                          "nor \"limit\"\n",
                          optarg, vs);
                    return 2;
                }
            }
            if (n_drive == MAX_JOINTS) {
                logf_("--drive %s: more than %d of them\n", optarg, MAX_JOINTS);
                return 2;
            }
            drive_joint[n_drive] = (int)jn;
            drive_vel[n_drive++] = v;
            break;
        }
        case 'R': preset_name = optarg; break;
        case 'S': {
            char *end;
            errno = 0;
            seed = strtoull(optarg, &end, 0);
            if (errno || end == optarg || *end) {
                logf_("--seed %s is not a number\n", optarg);
                return 2;
            }
            break;
        }
        case 'h': usage(stdout); return 0;
        default: usage(stderr); return 2;
        }
    }
    if (optind < argc)
        elf = argv[optind];
    if (G.n_joints < 1 || G.n_joints > MAX_JOINTS || addr0 < 0 || speed < 0 || trace_ms <= 0) {
        usage(stderr);
        return 2;
    }
    if (strcmp(plant_name, "motor") == 0) {
        G.plant_kind = PLANT_MOTOR;
    } else if (strcmp(plant_name, "anat") == 0) {
        G.plant_kind = PLANT_ANAT;
    } else {
        logf_("--plant %s: unknown plant (motor or anat)\n", plant_name);
        return 2;
    }
    uint32_t preset;
    if (strcmp(preset_name, "realistic") == 0) {
        preset = ANAT_PLANT_REALISTIC;
    } else if (strcmp(preset_name, "ideal") == 0) {
        preset = ANAT_PLANT_IDEAL;
    } else {
        logf_("--preset %s: unknown preset (realistic or ideal)\n", preset_name);
        return 2;
    }
    if (G.plant_kind == PLANT_ANAT) {
        if (G.n_joints != (int)ANAT_PLANT_JOINTS) {
            logf_("--plant anat is the %u-joint ANAT arm (3 nodes: 2 + 2 + 1 channels, as "
                  "`anat run --nodes 3` expects): use --joints %u, not %d\n",
                  ANAT_PLANT_JOINTS, ANAT_PLANT_JOINTS, G.n_joints);
            return 2;
        }
        char err[200];
        G.plant = anat_plant_new(ANAT_PLANT_JOINTS, preset, (uint64_t)seed,
                                 (double)CHUNK_CYCLES / F_CPU, err, sizeof err);
        if (!G.plant) {
            logf_("the ANAT plant: %s\n", err);
            return 2;
        }
    }
    for (int d = 0; d < n_absent; d++)
        if (absent_joint[d] > G.n_joints) {
            logf_("--absent-counter %d: joint %d (counted from 1) of %d joints\n",
                  absent_joint[d], absent_joint[d], G.n_joints);
            return 2;
        }
    for (int d = 0; d < n_drive; d++) {
        if (drive_joint[d] > G.n_joints) {
            logf_("--drive %d:...: joint %d (counted from 1) of %d joints\n", drive_joint[d],
                  drive_joint[d], G.n_joints);
            return 2;
        }
        if (drive_vel[d] < 0) {
            if (!G.plant) {
                logf_("--drive %d:limit: the motor plant has no velocity limit (give one in "
                      "rad/s, or --plant anat)\n",
                      drive_joint[d]);
                return 2;
            }
            drive_vel[d] = anat_plant_velocity_limit(G.plant, (uint32_t)(drive_joint[d] - 1));
        }
    }
    G.n_nodes = (G.n_joints + 1) / 2;
    if (addr0 + G.n_nodes - 1 > 255) {
        logf_("addresses %d..%d do not fit in a byte\n", addr0, addr0 + G.n_nodes - 1);
        return 2;
    }
    motor_default_params(&G.mp);
    avr_global_logger_set(sim_logger);

    for (int i = 0; i < G.n_nodes; i++) {
        int here = G.n_joints - 2 * i >= 2 ? 2 : 1;
        if (node_setup(&G.node[i], i, addr0 + i, elf, here) != 0)
            return 1;
        G.node[i].avr->sleep = sleep_noop;
        for (int k = 0; k < 2 && G.plant; k++) {
            joint_t *j = &G.node[i].j[k];
            if (!j->present)
                continue;
            j->cpu = anat_plant_counts_per_unit(G.plant, (uint32_t)j->gidx);
            j->seg_q0 = j->seg_q1 = j->st.q = anat_plant_q(G.plant, (uint32_t)j->gidx);
            j->quad_target = anat_quad(j, j->st.q);
            quad_put(&G.node[i], j, j->quad_target, 1);
        }
        for (int k = 0; k < 2; k++) {
            joint_t *j = &G.node[i].j[k];
            for (int d = 0; d < n_drive; d++)
                if (drive_joint[d] - 1 == 2 * i + k && j->present) {
                    j->drive_v = drive_vel[d];
                    j->drive_q0 = j->st.q;
                }
            for (int d = 0; d < n_absent; d++)
                j->ls_absent |= absent_joint[d] - 1 == 2 * i + k;
            if (j->drive_v > 0) {
                j->quad_target = anat_quad(j, j->drive_q0);
                quad_put(&G.node[i], j, j->quad_target, 1);
            }
            j->quad_initial = j->quad_emitted;
            /* the counter powers up at 0 wherever the encoder is */
            ls7366r_reset(&j->ls, ls_raw(j, 0));
            j->ls_clr_raw = ls_raw(j, 0);
        }
        if (i == 0 && G.verbose)
            logf_("%s: %s\n", elf,
                  G.node[i].enc_addr ? "the INT0/INT1 decoder (enc_count): edges on its pins"
                                     : "LS7366R counters on the SPI (no enc_count)");
    }
    G.de_gap_min = UINT64_MAX;
    const uint16_t slot_miss_addr = ram_symbol(elf, "hal_slot_misses");
    const uint16_t tx_state_addr = ram_symbol(elf, "hal_tx_state");
    for (int i = 0; i < G.n_nodes; i++)
        G.node[i].ready_min = UINT64_MAX;
    unsigned slot_miss_seen[MAX_NODES] = {0};
    if (lockstep_path) {
        int fd = open(lockstep_path, O_RDWR | O_CREAT | O_TRUNC, 0600);
        if (fd < 0 || ftruncate(fd, LS_WORDS * 8) != 0) {
            logf_("--lockstep %s: %s\n", lockstep_path, strerror(errno));
            return 1;
        }
        void *m = mmap(NULL, LS_WORDS * 8, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
        close(fd);
        if (m == MAP_FAILED) {
            logf_("--lockstep %s: mmap: %s\n", lockstep_path, strerror(errno));
            return 1;
        }
        g_ls = m;
        for (int i = 1; i < LS_WORDS; i++)
            ls_set(i, 0);
        ls_set(LS_MAGIC, LS_MAGIC_WORD); /* last: the rest is set */
    }
    char name[128];
    G.master = pty_open(name, sizeof name);
    if (G.master < 0) {
        logf_("openpty: %s\n", strerror(errno));
        return 1;
    }
    printf("pty: %s\n", name);
    fflush(stdout);
    if (trace_path) {
        G.trace = fopen(trace_path, "w");
        if (!G.trace) {
            logf_("cannot write %s\n", trace_path);
            return 1;
        }
        fprintf(G.trace, "t");
        for (int j = 0; j < G.n_joints; j++)
            fprintf(G.trace, ",q%d,qd%d,i%d,v%d,duty%d,en%d", j, j, j, j, j, j);
        fputc('\n', G.trace);
        G.trace_every = (uint64_t)llround(trace_ms * 1e-3 * F_CPU);
        G.next_trace = 0;
    }
    if (events_path) {
        G.events = fopen(events_path, "w");
        if (!G.events) {
            logf_("cannot write %s\n", events_path);
            return 1;
        }
    }
    if (rt) {
        struct sched_param sp = {.sched_priority = 81};
        if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0)
            logf_("--rt: SCHED_FIFO refused (%s); going on without\n", strerror(errno));
    }
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    signal(SIGPIPE, SIG_IGN);
    if (G.verbose)
        logf_("%d node(s), %d joint(s), addresses %d..%d, joint inertia %.3f kg m^2\n",
              G.n_nodes, G.n_joints, addr0, addr0 + G.n_nodes - 1, motor_joint_inertia(&G.mp));

    if (getenv("ANAT_SIM_PCPROF"))
        G.pc_hist = calloc(0x2000, sizeof *G.pc_hist); /* 8 K words of flash */
    G.pc_to = UINT64_MAX;
    if (getenv("ANAT_SIM_READYPROF"))
        G.ready_prof = calloc(0x2000, sizeof *G.ready_prof);
    G_prof_all = getenv("ANAT_SIM_PROF_ALL") != 0;
    if (getenv("ANAT_SIM_PCPROF_MS")) {
        double a = 0, b = 0;
        if (sscanf(getenv("ANAT_SIM_PCPROF_MS"), "%lf,%lf", &a, &b) == 2) {
            G.pc_from = (uint64_t)(a * 1e-3 * F_CPU);
            G.pc_to = (uint64_t)(b * 1e-3 * F_CPU);
        }
    }
    uint64_t cycle_end = duration > 0 ? (uint64_t)llround(duration * F_CPU) : UINT64_MAX;
    uint64_t target = 0;
    double t0 = now_s();
    double max_lag = 0.0;
    uint64_t lag_chunks = 0; /* chunks that ended more than 1 ms behind the wall clock */
    int exit_code = 0;
    uint64_t ls_waits = 0; /* lockstep: chunks that waited for the host */
    while (!g_stop && target < cycle_end) {
        if (g_ls) {
            /* Cycles of 62.5 ns: the chunk's start on the shared clock. */
            uint64_t t_ns = target * 125 / 2;
            for (unsigned spins = 0;; spins++) {
                pty_service();
                ls_set(LS_SIM_RX, G.host_bytes_in);
                uint64_t ack = ls_get(LS_HOST_ACK); /* then the hold: stored in that order */
                uint64_t hold = ls_get(LS_HOLD_NS);
                uint64_t htx = ls_get(LS_HOST_TX);
                int acked = ack == UINT64_MAX || (G.outq_len == 0 && ack >= G.host_bytes_out);
                if ((G.host_bytes_in >= htx && acked && t_ns < hold) || g_stop)
                    break;
                if (spins == 0)
                    ls_waits++;
                if (spins > 2000)
                    sched_yield();
            }
            if (g_stop)
                break;
        }
        double chunk_t0 = G.events ? now_s() : 0.0;
        if (G.plant && anat_step(target) != 0) {
            exit_code = 1;
            break;
        }
        double plant_t1 = G.events ? now_s() : 0.0;
        target += CHUNK_CYCLES;
        for (int i = 0; i < G.n_nodes; i++) {
            node_t *n = &G.node[i];
            while (n->avr->cycle < target) {
                uint64_t c0 = n->avr->cycle;
                uint32_t pc0 = n->avr->pc;
                int st = avr_run(n->avr);
                if (G.ready_prof && i == 0 && (n->sync_delim_end || G_prof_all))
                    G.ready_prof[(pc0 >> 1) & 0x1FFF] += n->avr->cycle - c0;
                if (tx_state_addr && n->avr->data[tx_state_addr] != n->tx_state_seen)
                    tx_state_change(n, n->avr->data[tx_state_addr]);
                if (st == cpu_Done || st == cpu_Crashed) {
                    logf_("node %d %s at cycle %llu (pc 0x%04x): resetting it\n", i,
                          st == cpu_Done ? "stopped" : "crashed", (unsigned long long)n->avr->cycle,
                          (unsigned)n->avr->pc);
                    avr_reset(n->avr);
                    n->rx_pend_rd = n->rx_pend_wr; /* the reset empties the receiver */
                    n->resets++;
                    n->booted = 0;
                    /* avr_reset drops every cycle timer, the simulator's too */
                    avr_cycle_timer_register(n->avr, PHYS_CYCLES, physics_step, n);
                    avr_cycle_timer_register(n->avr, BYTE_CYCLES - n->avr->cycle % BYTE_CYCLES,
                                             wire_pump, n); /* on the common grid */
                    n->frame_len = 0;
                    for (int k = 0; k < 2; k++) {
                        quad_put(n, &n->j[k], n->j[k].quad_emitted, 1);
                        n->j[k].quad_initial = n->j[k].quad_emitted; /* its count is 0 again */
                        n->j[k].enc_diff = 0;
                    }
                }
            }
        }
        G.behind = !g_ls && speed > 0 && now_s() - t0 - (double)target / F_CPU / speed > 1e-3;
        bus_check(target, G.behind);
        while (G.trace && G.next_trace <= target) {
            write_trace((double)G.next_trace / F_CPU);
            G.next_trace += G.trace_every;
        }
        pty_service();
        if (g_ls) {
            ls_set(LS_SIM_TX, G.host_bytes_out); /* before the time: see lockstep.rs */
            ls_set(LS_SIM_NS, target * 125 / 2);
        }
        for (int i = 0; G.events && i < G.n_nodes; i++) {
            unsigned m = slot_misses(&G.node[i], slot_miss_addr);
            if (m != slot_miss_seen[i])
                fprintf(G.events, "%.3f node %d slot miss (%u in all): its reply was not ready "
                        "at its slot, not sent\n", (double)target * 1e6 / F_CPU, G.node[i].addr, m);
            slot_miss_seen[i] = m;
        }
        if (G.events) {
            static double acc_all, acc_plant;
            static unsigned acc_n;
            acc_all += now_s() - chunk_t0;
            acc_plant += plant_t1 - chunk_t0;
            if (++acc_n == 100) { /* 10 ms of simulated time */
                fprintf(G.events, "%.3f last 10 ms: %.3f ms of wall time computing, %.3f of it the plant\n",
                        (double)target * 1e6 / F_CPU, acc_all * 1e3, acc_plant * 1e3);
                acc_all = acc_plant = 0.0;
                acc_n = 0;
            }
            double took = now_s() - chunk_t0;
            if (took > 0.5e-3)
                fprintf(G.events, "%.3f chunk took %.3f ms of wall time\n",
                        (double)target * 1e6 / F_CPU, took * 1e3);
        }
        if (speed > 0 && !g_ls) {
            double sim_t = (double)target / F_CPU / speed;
            double wall = now_s() - t0;
            double ahead = sim_t - wall;
            if (ahead > 0) {
                struct timespec ts = {.tv_sec = (time_t)ahead,
                                      .tv_nsec = (long)((ahead - (time_t)ahead) * 1e9)};
                double slept_t0 = G.events ? now_s() : 0.0;
                if (G.connected) {
                    struct pollfd p = {.fd = G.master, .events = POLLIN};
                    ppoll(&p, 1, &ts, NULL); /* wake early if the host writes */
                } else {
                    nanosleep(&ts, NULL);
                }
                if (G.events && now_s() - slept_t0 > ahead + 0.5e-3)
                    fprintf(G.events, "%.3f slept %.3f ms for %.3f\n",
                            (double)target * 1e6 / F_CPU, (now_s() - slept_t0) * 1e3, ahead * 1e3);
            } else {
                if (-ahead > max_lag)
                    max_lag = -ahead;
                if (-ahead > 1e-3) {
                    lag_chunks++;
                    if (G.events)
                        fprintf(G.events, "%.3f behind the wall clock by %.3f ms\n",
                                (double)target * 1e6 / F_CPU, -ahead * 1e3);
                }
            }
        }
    }
    pty_service();
    double wall = now_s() - t0;
    double simt = (double)G.node[0].avr->cycle / F_CPU;
    logf_("simulated %.3f s in %.3f s wall (%.2fx real time), max lag %.1f ms (more than 1 ms "
          "behind for %.1f ms of simulated time), host in %llu B, out %llu B, dropped %llu B\n",
          simt, wall, wall > 0 ? simt / wall : 0.0, max_lag * 1e3,
          (double)lag_chunks * CHUNK_CYCLES * 1e3 / F_CPU,
          (unsigned long long)G.host_bytes_in, (unsigned long long)G.host_bytes_out,
          (unsigned long long)G.dropped_out);
    if (g_ls)
        logf_("lockstep: the host's clock was this simulator's; %llu of %llu chunks of %.0f us "
              "waited for the host\n",
              (unsigned long long)ls_waits, (unsigned long long)(target / CHUNK_CYCLES),
              (double)CHUNK_CYCLES * 1e6 / F_CPU);
    if (G.ready_prof) {
        FILE *f = fopen(getenv("ANAT_SIM_READYPROF"), "w");
        for (uint32_t a = 0; f && a < 0x2000; a++)
            if (G.ready_prof[a])
                fprintf(f, "%x %llu\n", (unsigned)a * 2, (unsigned long long)G.ready_prof[a]);
        if (f)
            fclose(f);
    }
    if (G.pc_hist) {
        FILE *f = fopen(getenv("ANAT_SIM_PCPROF"), "w");
        for (uint32_t a = 0; f && a < 0x2000; a++)
            if (G.pc_hist[a])
                fprintf(f, "%x %u\n", (unsigned)a * 2, (unsigned)G.pc_hist[a]);
        if (f)
            fclose(f);
    }
    for (int i = 0; i < G.n_nodes; i++) {
        node_t *n = &G.node[i];
        if (n->replies)
            logf_("node %d (addr %d): %llu replies, first byte %.1f us after the request's "
                  "delimiter (mean), %.1f us (max); line idle inside a frame %.1f us (max) "
                  "(%llu requests not timed: node busy or burst)\n",
                  i, n->addr, (unsigned long long)n->replies,
                  (double)n->lat_sum / n->replies * 1e6 / F_CPU, (double)n->lat_max * 1e6 / F_CPU,
                  (double)n->gap_max * 1e6 / F_CPU, (unsigned long long)n->untimed);
        if (n->cpu_samples)
            logf_("node %d (addr %d): CPU busy %.1f %% of the time (not sleeping)\n", i, n->addr,
                  100.0 * (double)n->cpu_busy / (double)n->cpu_samples);
        if (n->frames_timed)
            logf_("node %d (addr %d): reply frame starts %.1f us (mean), %.1f us (max), ends "
                  "%.1f us (mean), %.1f us (max) after the request's delimiter\n",
                  i, n->addr, (double)n->frame_start_sum / n->frames_timed * 1e6 / F_CPU,
                  (double)n->frame_start_max * 1e6 / F_CPU,
                  (double)n->frame_end_sum / n->frames_timed * 1e6 / F_CPU,
                  (double)n->frame_end_max * 1e6 / F_CPU);
        {
            /* stack high-water mark: the firmware paints the free RAM with 0xC5 at reset;
             * the stack (from RAMEND down) ends where a long run of paint begins */
            const int ramend = 0x45F;
            int a = ramend, run = 0, low = ramend + 1;
            for (; a >= 0x60; a--) {
                if (n->avr->data[a] == 0xC5) {
                    if (++run == 64) { /* longer than any untouched local array */
                        low = a + 64;
                        break;
                    }
                } else {
                    run = 0;
                }
            }
            if (a >= 0x60)
                logf_("node %d (addr %d): stack high-water mark %d bytes\n", i, n->addr,
                      ramend + 1 - low);
        }
        if (n->ts_n)
            logf_("node %d (addr %d): State timestamps: largest difference between a step of "
                  "the timestamp and the step of the latch instants %.1f us over %llu States "
                  "(%llu more than 8 us off)\n",
                  i, n->addr, n->ts_err_max, (unsigned long long)n->ts_n,
                  (unsigned long long)n->ts_bad);
        logf_("node %d (addr %d): %llu receive overrun(s) (a byte starting while three "
              "complete ones wait unread: lost on the chip), %llu more while the simulator was "
              "behind the wall clock by > 1 ms\n",
              i, n->addr, (unsigned long long)n->overruns, (unsigned long long)n->overruns_behind);
        if (slot_miss_addr)
            logf_("node %d (addr %d): %u group repl%s armed but not complete at the node's slot "
                  "(not sent)\n",
                  i, n->addr, slot_misses(n, slot_miss_addr),
                  slot_misses(n, slot_miss_addr) == 1 ? "y" : "ies");
        if (n->ready_n)
            logf_("node %d (addr %d): group reply complete %.1f us (min), %.1f us (mean), "
                  "%.1f us (max) after the SyncDuty's delimiter, %llu of %llu less than 40 us "
                  "before its slot at %d us\n",
                  i, n->addr, (double)n->ready_min * 1e6 / F_CPU,
                  (double)n->ready_sum / (double)n->ready_n * 1e6 / F_CPU,
                  (double)n->ready_max * 1e6 / F_CPU, (unsigned long long)n->ready_late40,
                  (unsigned long long)n->ready_n, 300 + 160 * (n->addr - 1) - 3);
        if (n->bytes_de_low || n->resets || n->de_stuck)
            logf_("node %d: %llu byte(s) sent with DE low, %llu time(s) DE held after the "
                  "frame, %llu reset(s)\n",
                  i, (unsigned long long)n->bytes_de_low, (unsigned long long)n->de_stuck,
                  (unsigned long long)n->resets);
    }
    for (int i = 0; i < G.n_nodes; i++)
        for (int k = 0; k < 2; k++) {
            joint_t *j = &G.node[i].j[k];
            if (!j->present)
                continue;
            const char *unit = G.plant && j->gidx == 0 ? "m/s" : "rad/s";
            if (!G.node[i].enc_addr) {
                logf_("joint %d (node %d channel %d): LS7366R: %llu States checked against the "
                      "plant's count at their LOAD OTR instant: max |difference| %lld; speed "
                      "at a latch up to %.4f %s (%llu States at >= 99 %% of the --drive "
                      "%.4f); %llu States without a latch; %u instruction(s) not modelled\n",
                      2 * i + k, i, k, (unsigned long long)j->st_checks,
                      (long long)j->st_diff_max, j->st_speed_max, unit,
                      (unsigned long long)j->st_top, j->drive_v,
                      (unsigned long long)j->st_nolatch, j->ls.unmodelled);
                if (j->drive_v > 0) {
                    char bands[200];
                    int o = 0;
                    for (int b = 0; b < 10; b++)
                        o += snprintf(bands + o, sizeof bands - (size_t)o, " %llu",
                                      (unsigned long long)j->st_band[b]);
                    logf_("joint %d: States checked per tenth of the --drive speed (0..V):%s\n",
                          2 * i + k, bands);
                }
                continue;
            }
            logf_("joint %d (node %d channel %d): encoder: %llu checks of the firmware's count "
                  "against the edges on its pins (the plant's position): max |difference| %lld, "
                  "miscounts %llu; %llu A edges, closest %.1f us apart\n",
                  2 * i + k, i, k, (unsigned long long)j->enc_checks, (long long)j->enc_diff_max,
                  (unsigned long long)j->enc_events, (unsigned long long)j->a_edges,
                  j->a_edges > 1 ? (double)j->a_gap_min * 1e6 / F_CPU : 0.0);
            if (j->lat_n)
                logf_("joint %d: INT%d latency from the A edge to its handler %.2f us (mean), "
                      "%.2f us (max); before it read the pins: %llu A edge(s) (lost), %llu B "
                      "edge(s) (read as the wrong direction: 2 counts each)\n",
                      2 * i + k, k, (double)j->lat_sum / j->lat_n * 1e6 / F_CPU,
                      (double)j->lat_max * 1e6 / F_CPU, (unsigned long long)j->a_while_pending,
                      (unsigned long long)j->b_while_pending);
            if (j->peak_v > 0 && (G.plant || j->drive_v > 0))
                logf_("joint %d: peak speed %.4f %s = %.0f A edges/s: A edges %.1f us apart, "
                      "B edges %.1f us after them\n",
                      2 * i + k, j->peak_v, unit, j->peak_v * j->cpu,
                      1e6 / (j->peak_v * j->cpu), 0.5e6 / (j->peak_v * j->cpu));
        }
    if (G.n_nodes > 1)
        logf_("bus: %llu driver enable(s) while another node's driver was on (collisions on a "
              "real RS-485 line), %llu more while the simulator was behind the wall clock by "
              "> 1 ms (%.1f us in all); closest hand-over between two nodes' drivers %.1f us\n",
              (unsigned long long)G.collisions, (unsigned long long)G.collisions_behind,
              G.collision_us,
              G.de_gap_min == UINT64_MAX ? 0.0 : (double)G.de_gap_min * 1e6 / F_CPU);
    if (G.plant) {
        logf_("plant anat: %llu steps of %.0f us (%.3f s)\n", (unsigned long long)G.plant_steps,
              (double)CHUNK_CYCLES * 1e6 / F_CPU, anat_plant_time(G.plant));
        anat_plant_free(G.plant);
    }
    if (G.trace)
        fclose(G.trace);
    if (G.events)
        fclose(G.events);
    return exit_code;
}
