/* The Sec. 6 arm in C driven by the avservo controller through the C API (include/avservo.h):
 * the arm (3) integrated by RK4 at 0.1 ms with the torque held, a camera (1)-(2) exposing at
 * CAM_RATE and delivering each frame CAM_LATENCY later, the controller at 1 kHz.
 *
 *   loop CONFIG [LOG] [DURATION_S]
 *
 * CONFIG: a config file (TOML or JSON; examples/c/sec6.toml); its vision.rate and vision.latency
 * must be this camera's (the supervisor counts missed frames at vision.rate). LOG: every tick's
 * inputs and torque as hex floats (exact), for tests/test_c_abi.py. Exit status 0 on success. */
#include <avservo.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sec6_arm.h"

#define RK4_NS 100000LL       /* RK4 step: 0.1 ms */
#define TICK_NS 1000000LL     /* controller period: 1 ms (sampling.controller_rate = 1000) */
#define CAM_RATE 125.0        /* exposures e_j = round(j 1e9 / CAM_RATE) ns */
#define CAM_LATENCY_NS 4000000LL
#define QUEUE 64              /* frames in flight (latency / camera period, rounded up, is 1 here) */

typedef struct {
    long long t_exposure, t_delivery; /* ns */
    double y_c[2];
} Frame;

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s CONFIG [LOG] [DURATION_S]\n", argv[0]);
        return 2;
    }
    if (avservo_abi_version() != AVSERVO_ABI_VERSION) {
        fprintf(stderr, "loop: header ABI %d, library ABI %u\n", AVSERVO_ABI_VERSION, avservo_abi_version());
        return 1;
    }
    char err[AVSERVO_MESSAGE_CAPACITY];
    AvservoController *ctrl = NULL;
    if (avservo_create_from_file(argv[1], &ctrl, err, sizeof err) != AVSERVO_OK) {
        fprintf(stderr, "loop: %s\n", err);
        return 1;
    }
    FILE *log = argc > 2 ? fopen(argv[2], "w") : NULL;
    if (argc > 2 && !log) {
        perror(argv[2]);
        return 1;
    }
    double duration = argc > 3 ? atof(argv[3]) : 5.0;
    long long t_end = llround(duration * 1e9);

    Sec6 arm;
    double q0[2] = SEC6_Q0;
    sec6_init(&arm, q0);
    double x[4] = {q0[0], q0[1], 0.0, 0.0};
    if (log) {
        fprintf(log, "# loop.c rk4_dt %a tick %a cam_rate %a cam_latency %a\n", RK4_NS / 1e9, TICK_NS / 1e9, CAM_RATE, CAM_LATENCY_NS / 1e9);
        fprintf(log, "# a %a %a %a %a %a\n", arm.a[0], arm.a[1], arm.a[2], arm.a[3], arm.a[4]);
        fprintf(log, "# t q1 q2 qdot1 qdot2 has_frame y_c1 y_c2 t_exposure tau1 tau2 status\n");
    }
    Frame queue[QUEUE];
    int head = 0, len = 0;
    long long j = 0, next_exp = 0;
    double tau[2] = {0.0, 0.0};
    int n_events = 0, worst = AVSERVO_OK;
    for (long long t = 0; t <= t_end; t += RK4_NS) {
        /* 1. exposure, on the RK4 grid */
        if (t >= next_exp) {
            if (len == QUEUE) {
                fprintf(stderr, "loop: frame queue full\n");
                return 1;
            }
            Frame *f = &queue[(head + len++) % QUEUE];
            f->t_exposure = t;
            f->t_delivery = t + CAM_LATENCY_NS;
            sec6_image(&arm, x, f->y_c);
            next_exp = llround(++j * 1e9 / CAM_RATE);
        }
        /* 2. deliveries and 3. the tick: the newest frame delivered since the previous tick */
        if (t % TICK_NS == 0) {
            const Frame *newest = NULL;
            while (len > 0 && queue[head].t_delivery <= t) {
                newest = &queue[head];
                head = (head + 1) % QUEUE;
                len--;
            }
            double ts = (double)(t / TICK_NS) * 1e-3; /* the tick's time [s], exactly k 1e-3 */
            double te = newest ? newest->t_exposure / 1e9 : NAN;
            int s = avservo_step(ctrl, ts, x, x + 2, newest ? newest->y_c : NULL, te, tau);
            if (s < 0) {
                fprintf(stderr, "loop: step at t = %g s: %s\n", ts, avservo_message(ctrl));
                return 1;
            }
            if (s > worst) worst = s;
            if (log) {
                fprintf(log, "%a %a %a %a %a %d %a %a %a %a %a %d\n", ts, x[0], x[1], x[2], x[3], newest != NULL,
                        newest ? newest->y_c[0] : 0.0, newest ? newest->y_c[1] : 0.0, te, tau[0], tau[1], s);
            }
        }
        if (t < t_end) sec6_rk4(&arm, x, tau, RK4_NS / 1e9);
    }
    n_events = (int)avservo_event_count(ctrl);
    double st[AVSERVO_STATE_LEN];
    if (avservo_state(ctrl, st, AVSERVO_STATE_LEN) != AVSERVO_OK) {
        fprintf(stderr, "loop: %s\n", avservo_message(ctrl));
        return 1;
    }
    /* e_c = y_c - y_cd at the end, with y_cd from the controller's state */
    double y_c[2];
    sec6_image(&arm, x, y_c);
    int iy = 0;
    while (strcmp(avservo_state_name(iy), "y_cd[0]") != 0) iy++;
    printf("loop: %.3f s, q = [%.6f %.6f] rad, e_c = [%.3f %.3f] px, events %d, worst status %d, safe_stopped %d\n", duration, x[0], x[1],
           y_c[0] - st[iy], y_c[1] - st[iy + 1], n_events, worst, avservo_safe_stopped(ctrl));
    if (log) fclose(log);
    avservo_destroy(ctrl);
    return 0;
}
