/* The time of one avservo_step from C over 10^6 calls at 1 kHz, every supervisor path exercised:
 * 10 episodes of 100 s on the Sec. 6 arm (examples/c/sec6_arm.h, RK4 at 0.1 ms, untimed), a
 * camera at 125 Hz with 4 ms latency; per episode: 5 frames lost at 30 s (held), a non-finite
 * encoder reading every 10 s (held), the camera dark from 90 s (safe stop after 10 frames), then
 * avservo_reset. Each call is timed alone (clock_gettime, CLOCK_MONOTONIC).
 *
 *   step_latency CONFIG [INPUTS] [--rt]
 *
 * Prints one line per path: "path n p50 p99 p99.9 max over20us" (ns); INPUTS: every call's
 * arguments and torque (8 + 2 doubles per call) for the same run from Python (bench/c_step.py).
 * --rt: mlockall, pin to the last CPU, SCHED_FIFO 80 (each reported if refused). */
#define _GNU_SOURCE
#include <avservo.h>
#include <math.h>
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>
#include <unistd.h>

#include "../../examples/c/sec6_arm.h"

#define N_CALLS 1000000
#define EPISODE 100000 /* ticks */

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static int cmp_u32(const void *a, const void *b) {
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return (x > y) - (x < y);
}

/* percentiles of d[0..n) (sorted in place), "over20us" counted outside call 0 of the run */
static void report(const char *name, uint32_t *d, size_t n, size_t over) {
    if (n == 0) return;
    qsort(d, n, sizeof *d, cmp_u32);
    printf("%s %zu %u %u %u %u %zu\n", name, n, d[n / 2], d[(size_t)(n * 0.99)], d[(size_t)(n * 0.999)], d[n - 1], over);
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s CONFIG [INPUTS] [--rt]\n", argv[0]);
        return 2;
    }
    const char *inputs = argc > 2 && strcmp(argv[2], "--rt") != 0 ? argv[2] : NULL;
    int rt = argc > 2 && strcmp(argv[argc - 1], "--rt") == 0;
    if (rt) {
        if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) perror("rt: mlockall refused");
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(sysconf(_SC_NPROCESSORS_ONLN) - 1, &set);
        if (sched_setaffinity(0, sizeof set, &set) != 0) perror("rt: sched_setaffinity refused");
        struct sched_param sp = {.sched_priority = 80};
        if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) perror("rt: SCHED_FIFO refused");
        else fprintf(stderr, "rt: SCHED_FIFO 80 granted\n");
    }
    char err[AVSERVO_MESSAGE_CAPACITY];
    AvservoController *c = NULL;
    if (avservo_create_from_file(argv[1], &c, err, sizeof err) != AVSERVO_OK) {
        fprintf(stderr, "step_latency: %s\n", err);
        return 1;
    }
    uint32_t *d = malloc(N_CALLS * sizeof *d);
    int8_t *status = malloc(N_CALLS);
    double *rec = inputs ? malloc((size_t)N_CALLS * 10 * sizeof(double)) : NULL;
    if (!d || !status || (inputs && !rec)) return 1;
    memset(d, 0, N_CALLS * sizeof *d);
    memset(status, 0, N_CALLS);
    /* the timer's own cost */
    int64_t t_min = INT64_MAX;
    for (int i = 0; i < 100000; i++) {
        int64_t a = now_ns(), b = now_ns();
        if (b - a < t_min) t_min = b - a;
    }
    Sec6 arm;
    double q0[2] = SEC6_Q0;
    sec6_init(&arm, q0);
    double x[4], tau[2] = {0, 0}, pend[2] = {0, 0}, fresh[2];
    int has_pend = 0;
    long long pend_delivery = 0;
    size_t over = 0;
    for (long k = 0; k < N_CALLS; k++) {
        long e = k % EPISODE; /* tick in the episode [ms] */
        if (e == 0) {
            avservo_reset(c);
            x[0] = q0[0], x[1] = q0[1], x[2] = x[3] = 0.0;
            tau[0] = tau[1] = 0.0;
            has_pend = 0;
        }
        /* camera: exposure every 8 ms, delivered 4 ms later; lost on [30 s, 30.04 s) and from 90 s */
        if (e % 8 == 0) {
            int lost = (e >= 30000 && e < 30040) || e >= 90000;
            if (!lost) {
                sec6_image(&arm, x, pend);
                has_pend = 1;
                pend_delivery = e + 4;
            }
        }
        const double *y = NULL;
        double te = NAN;
        if (has_pend && pend_delivery <= e) {
            fresh[0] = pend[0], fresh[1] = pend[1];
            y = fresh;
            te = (e - 4) * 1e-3;
            has_pend = 0;
        }
        double qm[2] = {x[0], x[1]};
        if (e % 10000 == 5000) qm[1] = NAN; /* an encoder glitch */
        double t = e * 1e-3;
        int64_t a = now_ns();
        int s = avservo_step(c, t, qm, x + 2, y, te, tau);
        int64_t b = now_ns();
        if (s < 0) {
            fprintf(stderr, "step_latency: %s\n", avservo_message(c));
            return 1;
        }
        d[k] = (uint32_t)(b - a);
        status[k] = (int8_t)s;
        if (k > 0 && b - a > 20000) over++;
        if (rec) {
            double *r = rec + 10 * k;
            r[0] = t, r[1] = qm[0], r[2] = qm[1], r[3] = x[2], r[4] = x[3], r[5] = y != NULL;
            r[6] = y ? y[0] : 0.0, r[7] = y ? y[1] : 0.0, r[8] = tau[0], r[9] = tau[1];
        }
        for (int i = 0; i < 10; i++) sec6_rk4(&arm, x, tau, 1e-4);
    }
    printf("timer_min_ns %lld\n", (long long)t_min);
    printf("first_call_ns %u\n", d[0]);
    /* per path: OK, HELD, SAFE_STOP (WAITING: the 4 ms before the first frame of an episode) */
    uint32_t *sub = malloc(N_CALLS * sizeof *sub);
    const char *names[] = {"ok", "held", "waiting", "safe_stop"};
    for (int p = 0; p < 4; p++) {
        size_t n = 0, o = 0;
        for (long k = 0; k < N_CALLS; k++)
            if (status[k] == p) {
                sub[n++] = d[k];
                if (k > 0 && d[k] > 20000) o++;
            }
        report(names[p], sub, n, o);
    }
    report("all", d, N_CALLS, over);
    if (rec) {
        FILE *f = fopen(inputs, "wb");
        if (!f || fwrite(rec, sizeof(double), (size_t)N_CALLS * 10, f) != (size_t)N_CALLS * 10 || fclose(f) != 0) {
            perror(inputs);
            return 1;
        }
    }
    avservo_destroy(c);
    return 0;
}
