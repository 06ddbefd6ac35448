/* The Sec. 6 arm and camera in C, for the examples and the benchmark: the arm (3) with
 * M, C, g of Sec. 6 (Kelly 1996), integrated by RK4 with the torque held, and the camera (1)-(2).
 * Values as in the "paper" and "default" presets (avservo.preset("default").arm / .camera). */
#ifndef AVSERVO_SEC6_ARM_H
#define AVSERVO_SEC6_ARM_H

#include <math.h>

static const double SEC6_M1 = 23.902, SEC6_M2 = 3.88, SEC6_L1 = 0.45, SEC6_L2 = 0.55;
static const double SEC6_LC1 = 0.091, SEC6_LC2 = 0.048, SEC6_I1 = 1.266, SEC6_I2 = 0.093, SEC6_G = 9.8;
static const double SEC6_F = 0.008, SEC6_Z = -0.632, SEC6_ALPHA1 = 72727.0, SEC6_ALPHA2 = 72727.0, SEC6_PHI = 1.0;
/* initial q [rad] (-pi/20, pi/2) and the desired image point at t = 0 [px] */
#define SEC6_Q0 {-M_PI / 20.0, M_PI / 2.0}
static const double SEC6_Y_CD0[2] = {400.3, 355.7};

typedef struct {
    double a[5];     /* a1..a5 of Sec. 6 */
    double kp[2][2]; /* K_p (2) */
    double y_c0[2];  /* camera offset (1): the arm starts on the desired image point */
} Sec6;

/* y = k(q), (46)-(47) */
static inline void sec6_kinematics(const double q[2], double y[2]) {
    y[0] = SEC6_L1 * cos(q[0]) + SEC6_L2 * cos(q[0] + q[1]);
    y[1] = SEC6_L1 * sin(q[0]) + SEC6_L2 * sin(q[0] + q[1]);
}

/* y_c = K_p k(q) + y_c0, (1) */
static inline void sec6_image(const Sec6 *s, const double q[2], double y_c[2]) {
    double y[2];
    sec6_kinematics(q, y);
    for (int i = 0; i < 2; i++) y_c[i] = s->kp[i][0] * y[0] + s->kp[i][1] * y[1] + s->y_c0[i];
}

static inline void sec6_init(Sec6 *s, const double q0[2]) {
    s->a[0] = SEC6_I1 + SEC6_M1 * SEC6_LC1 * SEC6_LC1 + SEC6_I2 + SEC6_M2 * SEC6_LC2 * SEC6_LC2 + SEC6_M2 * SEC6_L1 * SEC6_L1;
    s->a[1] = SEC6_M2 * SEC6_L1 * SEC6_LC2;
    s->a[2] = SEC6_I2 + SEC6_M2 * SEC6_LC2 * SEC6_LC2;
    s->a[3] = SEC6_G * (SEC6_M1 * SEC6_LC1 + SEC6_M2 * SEC6_L1);
    s->a[4] = SEC6_G * SEC6_M2 * SEC6_LC2;
    /* K_p = (f / Z) diag(-alpha_1, alpha_2) R(phi), R = [[cos, sin], [-sin, cos]] (2) */
    double c = cos(SEC6_PHI), sn = sin(SEC6_PHI), k = SEC6_F / SEC6_Z;
    s->kp[0][0] = -k * SEC6_ALPHA1 * c;
    s->kp[0][1] = -k * SEC6_ALPHA1 * sn;
    s->kp[1][0] = -k * SEC6_ALPHA2 * sn;
    s->kp[1][1] = k * SEC6_ALPHA2 * c;
    s->y_c0[0] = s->y_c0[1] = 0.0;
    double y[2];
    sec6_image(s, q0, y);
    for (int i = 0; i < 2; i++) s->y_c0[i] = SEC6_Y_CD0[i] - y[i];
}

/* dx/dt of x = [q, qdot]: qddot = M(q)^-1 (tau - C(q, qdot) qdot - g(q)), (3) */
static inline void sec6_rhs(const Sec6 *s, const double x[4], const double tau[2], double dx[4]) {
    const double *a = s->a;
    double c2 = cos(x[1]), s2 = sin(x[1]);
    double m11 = a[0] + 2.0 * a[1] * c2, m12 = a[2] + a[1] * c2, m22 = a[2];
    double h = a[1] * s2;
    double cq1 = -h * x[3] * x[2] - h * (x[2] + x[3]) * x[3];
    double cq2 = h * x[2] * x[2];
    double g1 = a[3] * sin(x[0]) + a[4] * sin(x[0] + x[1]), g2 = a[4] * sin(x[0] + x[1]);
    double r1 = tau[0] - cq1 - g1, r2 = tau[1] - cq2 - g2;
    double det = m11 * m22 - m12 * m12;
    dx[0] = x[2];
    dx[1] = x[3];
    dx[2] = (m22 * r1 - m12 * r2) / det;
    dx[3] = (m11 * r2 - m12 * r1) / det;
}

/* one classical RK4 step of length h with tau held */
static inline void sec6_rk4(const Sec6 *s, double x[4], const double tau[2], double h) {
    double k1[4], k2[4], k3[4], k4[4], xt[4];
    sec6_rhs(s, x, tau, k1);
    for (int i = 0; i < 4; i++) xt[i] = x[i] + 0.5 * h * k1[i];
    sec6_rhs(s, xt, tau, k2);
    for (int i = 0; i < 4; i++) xt[i] = x[i] + 0.5 * h * k2[i];
    sec6_rhs(s, xt, tau, k3);
    for (int i = 0; i < 4; i++) xt[i] = x[i] + h * k3[i];
    sec6_rhs(s, xt, tau, k4);
    for (int i = 0; i < 4; i++) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

#endif
