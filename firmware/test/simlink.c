/* simlink.c - see simlink.h */
#include "simlink.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

double mono_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

void sleep_s(double s)
{
    if (s <= 0)
        return;
    struct timespec ts = {(time_t)s, (long)((s - (time_t)s) * 1e9)};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}

int sim_open_port(sim_t *s)
{
    s->fd = open(s->pty, O_RDWR | O_NOCTTY | O_NONBLOCK);
    if (s->fd < 0)
        return -1;
    struct termios t;
    if (tcgetattr(s->fd, &t) == 0) {
        cfmakeraw(&t);
        cfsetispeed(&t, B1000000);
        cfsetospeed(&t, B1000000);
        tcsetattr(s->fd, TCSANOW, &t);
    }
    proto_rx_init(&s->rx);
    return 0;
}

void sim_close_port(sim_t *s)
{
    if (s->fd >= 0)
        close(s->fd);
    s->fd = -1;
}

int sim_start(sim_t *s, const char *sim_path, const char *elf, const char *const *args)
{
    memset(s, 0, sizeof *s);
    s->fd = -1;
    snprintf(s->stderr_path, sizeof s->stderr_path, "/tmp/anat_sim_stderr.%d.%ld", getpid(),
             (long)(mono_s() * 1e6));
    int out[2];
    if (pipe(out) != 0)
        return -1;
    const char *argv[32];
    int n = 0;
    argv[n++] = sim_path;
    argv[n++] = "--elf";
    argv[n++] = elf;
    for (int i = 0; args && args[i] && n < 30; i++)
        argv[n++] = args[i];
    argv[n] = NULL;
    pid_t pid = fork();
    if (pid < 0)
        return -1;
    if (pid == 0) {
        dup2(out[1], 1);
        int e = open(s->stderr_path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (e >= 0)
            dup2(e, 2);
        close(out[0]);
        execv(sim_path, (char *const *)argv);
        _exit(127);
    }
    close(out[1]);
    s->pid = pid;
    /* first line: "pty: /dev/pts/N" */
    char line[200];
    int len = 0;
    double t0 = mono_s();
    while (len < (int)sizeof line - 1 && mono_s() - t0 < 10.0) {
        struct pollfd p = {out[0], POLLIN, 0};
        if (poll(&p, 1, 100) <= 0)
            continue;
        char c;
        if (read(out[0], &c, 1) != 1)
            break;
        if (c == '\n')
            break;
        line[len++] = c;
    }
    line[len] = 0;
    close(out[0]); /* the simulator writes nothing else on stdout */
    if (strncmp(line, "pty: ", 5) != 0) {
        fprintf(stderr, "simlink: simulator said \"%s\"\n", line);
        sim_stop(s);
        return -1;
    }
    snprintf(s->pty, sizeof s->pty, "%s", line + 5);
    return sim_open_port(s);
}

int sim_stop(sim_t *s)
{
    sim_close_port(s);
    if (s->pid <= 0)
        return -1;
    kill(s->pid, SIGTERM);
    int st = 0;
    waitpid(s->pid, &st, 0);
    s->pid = 0;
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

int sim_write(sim_t *s, const uint8_t *p, int n)
{
    int done = 0;
    double t0 = mono_s();
    while (done < n && mono_s() - t0 < 2.0) {
        ssize_t w = write(s->fd, p + done, (size_t)(n - done));
        if (w > 0)
            done += (int)w;
        else
            sleep_s(0.0005);
    }
    return done == n ? 0 : -1;
}

int sim_send_msg(sim_t *s, const proto_msg_t *m)
{
    uint8_t wire[1 + PROTO_MAX_WIRE];
    wire[0] = 0;
    uint8_t n = proto_encode(m, wire + 1);
    if (!n)
        return -1;
    return sim_write(s, wire, n + 1);
}

int sim_recv(sim_t *s, proto_msg_t *m, int timeout_ms)
{
    double end = mono_s() + timeout_ms * 1e-3;
    for (;;) {
        uint8_t b;
        ssize_t r;
        while ((r = read(s->fd, &b, 1)) == 1) {
            proto_err_t e;
            proto_info_t info;
            if (proto_rx_push(&s->rx, b, m, &info, &e)) {
                if (e == PROTO_OK)
                    return 1;
                s->rx_errors++;
            }
        }
        double left = end - mono_s();
        if (left <= 0)
            return 0;
        struct pollfd p = {s->fd, POLLIN, 0};
        int ms = (int)(left * 1e3) + 1;
        poll(&p, 1, ms > 50 ? 50 : ms);
    }
}

int sim_drain(sim_t *s, int ms)
{
    proto_msg_t m;
    int n = 0;
    double end = mono_s() + ms * 1e-3;
    while (mono_s() < end)
        n += sim_recv(s, &m, (int)((end - mono_s()) * 1e3) + 1);
    return n;
}

static int unhex(const char *h, uint8_t *out, int cap)
{
    int n = (int)strlen(h);
    if (n % 2 || n / 2 > cap)
        return -1;
    for (int i = 0; i < n / 2; i++) {
        unsigned v;
        if (sscanf(h + 2 * i, "%2x", &v) != 1)
            return -1;
        out[i] = (uint8_t)v;
    }
    return n / 2;
}

int load_vectors(const char *path, vector_t *v, int cap)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return -1;
    char line[1024];
    int n = 0;
    while (n < cap && fgets(line, sizeof line, f)) {
        if (line[0] == '#' || line[0] == '\n' || line[0] == '\r' || line[0] == 0)
            continue;
        vector_t *x = &v[n];
        memset(x, 0, sizeof *x);
        int k = 0;
        for (char *t = strtok(line, " \t\r\n"); t; t = strtok(NULL, " \t\r\n"), k++) {
            if (k == 0)
                snprintf(x->name, sizeof x->name, "%s", t);
            else if (k == 1)
                x->invalid = strcmp(t, "INVALID") == 0;
            else if (!strncmp(t, "frame=", 6))
                x->frame_len = unhex(t + 6, x->frame, sizeof x->frame);
            else if (!strncmp(t, "error=", 6))
                snprintf(x->error, sizeof x->error, "%s", t + 6);
        }
        if (x->frame_len > 0)
            n++;
    }
    fclose(f);
    return n;
}

const vector_t *find_vector(const vector_t *v, int n, const char *name)
{
    for (int i = 0; i < n; i++)
        if (!strcmp(v[i].name, name))
            return &v[i];
    return NULL;
}
