/*
 * simlink.h - host side of the simulated bus for the tests: starts build/anat_sim, opens
 * its pty like a serial port, sends frames and collects replies with the C codec.
 */
#ifndef ANAT_SIMLINK_H
#define ANAT_SIMLINK_H

#include "protocol.h"

#include <stdint.h>
#include <sys/types.h>

typedef struct {
    pid_t pid;
    int fd;                /* the pty, raw, non-blocking */
    char pty[256];
    char stderr_path[256]; /* the simulator's diagnostics */
    proto_rx_t rx;
    unsigned rx_errors;    /* reply candidates that did not decode */
} sim_t;

/* Start the simulator with extra arguments (NULL-terminated) and open its pty.
 * Returns 0 on success. */
int sim_start(sim_t *s, const char *sim_path, const char *elf, const char *const *args);
/* SIGTERM, wait; returns the exit status (or -1). Leaves stderr in s->stderr_path. */
int sim_stop(sim_t *s);
int sim_open_port(sim_t *s);
void sim_close_port(sim_t *s);
int sim_write(sim_t *s, const uint8_t *p, int n);
/* Encode m and send 0x00 + frame. */
int sim_send_msg(sim_t *s, const proto_msg_t *m);
/* Wait up to timeout_ms for one decoded reply; 1 = got one, 0 = timeout. */
int sim_recv(sim_t *s, proto_msg_t *m, int timeout_ms);
/* Discard whatever arrives for ms milliseconds; returns the number of good frames seen. */
int sim_drain(sim_t *s, int ms);

double mono_s(void);
void sleep_s(double s);

/* The vector file (docs/protocol.md section 9): name, frame bytes, INVALID error kind. */
typedef struct {
    char name[64];
    int invalid;
    char error[24];
    uint8_t frame[96];
    int frame_len;
} vector_t;

/* Returns the number of vectors read (at most cap), -1 if the file cannot be read. */
int load_vectors(const char *path, vector_t *v, int cap);
const vector_t *find_vector(const vector_t *v, int n, const char *name);

#endif
