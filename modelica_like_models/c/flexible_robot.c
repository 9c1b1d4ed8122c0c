/* The 6-axis flexible-joint robot's step in C (flexible_robot.h says what it computes).
 *
 * Spatial vectors are (linear; angular) 6-vectors at the world origin in world axes, as
 * pinocchio's world-frame ABA and RNEA use them: the articulated inertia of a body adds
 * to its parent's without a change of frame. Motion cross (v1, w1) x (v2, w2) =
 * (w1 x v2 + v1 x w2, w1 x w2); force cross (v, w) x* (f, n) = (w x f, w x n + v x f). */
#include "flexible_robot.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static void cross3(const double a[3], const double b[3], double out[3])
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void mat3_vec(const double A[9], const double v[3], double out[3])
{
    for (int r = 0; r < 3; r++) {
        out[r] = A[3 * r] * v[0] + A[3 * r + 1] * v[1] + A[3 * r + 2] * v[2];
    }
}

static void mat3_mul(const double A[9], const double B[9], double C[9])
{
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            C[3 * r + c] = A[3 * r] * B[c] + A[3 * r + 1] * B[3 + c] + A[3 * r + 2] * B[6 + c];
        }
    }
}

/* Rot(e, q) row major (Rodrigues; exact for an axis along x, y or z). */
static void rot_axis(const double e[3], double q, double R[9])
{
    const double c = cos(q), s = sin(q), v = 1.0 - c;
    const double x = e[0], y = e[1], z = e[2];
    R[0] = c + x * x * v;     R[1] = x * y * v - z * s; R[2] = x * z * v + y * s;
    R[3] = y * x * v + z * s; R[4] = c + y * y * v;     R[5] = y * z * v - x * s;
    R[6] = z * x * v - y * s; R[7] = z * y * v + x * s; R[8] = c + z * z * v;
}

/* The chain at q: each joint's world axis a, origin o, rotation R; the frame's placement. */
typedef struct {
    double a[FR_NJ][3], o[FR_NJ][3], R[FR_NJ][9];
} chain_pose;

static void chain_at(const fr_model *m, const double q[FR_NJ], chain_pose *cp)
{
    double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, p[3] = {0, 0, 0};
    for (int i = 0; i < FR_NJ; i++) {
        double d[3], RP[9], Rq[9];
        mat3_vec(R, m->t[i], d);
        for (int k = 0; k < 3; k++) {
            p[k] += d[k];
        }
        mat3_mul(R, m->P[i], RP);
        rot_axis(m->e[i], q[i], Rq);
        mat3_mul(RP, Rq, R);
        memcpy(cp->R[i], R, sizeof R);
        memcpy(cp->o[i], p, sizeof p);
        mat3_vec(R, m->e[i], cp->a[i]);
    }
}

/* The body's spatial inertia in world axes at the world origin, 6 x 6 row major, from its
 * mass m, world centre of mass c and world rotational inertia Iw about it:
 * [[m 1, -m [c]x], [m [c]x, Iw - m [c]x [c]x]]. */
static void body_inertia(const fr_model *m, int i, const chain_pose *cp, double Y[36],
                         double cw[3], double Iw[9])
{
    double RI[9], Rt[9], d[3];
    mat3_vec(cp->R[i], m->com[i], d);
    for (int k = 0; k < 3; k++) {
        cw[k] = cp->o[i][k] + d[k];
    }
    mat3_mul(cp->R[i], m->Ic[i], RI);
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            Rt[3 * r + c] = cp->R[i][3 * c + r];
        }
    }
    mat3_mul(RI, Rt, Iw);
    const double ms = m->mass[i], x = cw[0], y = cw[1], z = cw[2];
    const double cx[9] = {0, -z, y, z, 0, -x, -y, x, 0};
    const double cc = x * x + y * y + z * z;
    memset(Y, 0, 36 * sizeof(double));
    for (int r = 0; r < 3; r++) {
        Y[6 * r + r] = ms;
        for (int c = 0; c < 3; c++) {
            Y[6 * r + 3 + c] = -ms * cx[3 * r + c];
            Y[6 * (3 + r) + c] = ms * cx[3 * r + c];
            Y[6 * (3 + r) + 3 + c] = Iw[3 * r + c] - ms * cw[r] * cw[c];
        }
        Y[6 * (3 + r) + 3 + r] += ms * cc;
    }
}

/* The body's momentum Y v = (m (v + w x c), c x f + Iw w) for v = (v, w). */
static void momentum(double ms, const double cw[3], const double Iw[9], const double v[6],
                     double h[6])
{
    double wc[3], cf[3], Iww[3];
    cross3(v + 3, cw, wc);
    for (int k = 0; k < 3; k++) {
        h[k] = ms * (v[k] + wc[k]);
    }
    cross3(cw, h, cf);
    mat3_vec(Iw, v + 3, Iww);
    for (int k = 0; k < 3; k++) {
        h[3 + k] = cf[k] + Iww[k];
    }
}

static void motion_cross(const double a[6], const double b[6], double out[6])
{
    double t1[3], t2[3];
    cross3(a + 3, b, t1);
    cross3(a, b + 3, t2);
    for (int k = 0; k < 3; k++) {
        out[k] = t1[k] + t2[k];
    }
    cross3(a + 3, b + 3, out + 3);
}

static void force_cross(const double v[6], const double f[6], double out[6])
{
    double t1[3], t2[3];
    cross3(v + 3, f, out);
    cross3(v + 3, f + 3, t1);
    cross3(v, f, t2);
    for (int k = 0; k < 3; k++) {
        out[3 + k] = t1[k] + t2[k];
    }
}

static double dot6(const double a[6], const double b[6])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5];
}

void fr_aba(const fr_model *m, const double q[FR_NJ], const double v[FR_NJ],
            const double tau[FR_NJ], double qdd[FR_NJ])
{
    chain_pose cp;
    double S[FR_NJ][6], c[FR_NJ][6], Ia[FR_NJ][36], pA[FR_NJ][6], U[FR_NJ][6];
    double Dinv[FR_NJ], u[FR_NJ];
    double vel[6] = {0, 0, 0, 0, 0, 0};
    chain_at(m, q, &cp);
    for (int i = 0; i < FR_NJ; i++) {
        double cw[3], Iw[9], Sv[6], h[6];
        cross3(cp.o[i], cp.a[i], S[i]); /* joint twist at the world origin: (o x a, a) */
        memcpy(S[i] + 3, cp.a[i], 3 * sizeof(double));
        for (int k = 0; k < 6; k++) {
            Sv[k] = S[i][k] * v[i];
            vel[k] += Sv[k];
        }
        motion_cross(vel, Sv, c[i]);
        body_inertia(m, i, &cp, Ia[i], cw, Iw);
        momentum(m->mass[i], cw, Iw, vel, h);
        force_cross(vel, h, pA[i]);
    }
    for (int i = FR_NJ - 1; i >= 0; i--) {
        double *I = Ia[i];
        for (int r = 0; r < 6; r++) {
            U[i][r] = I[6 * r] * S[i][0] + I[6 * r + 1] * S[i][1] + I[6 * r + 2] * S[i][2] +
                      I[6 * r + 3] * S[i][3] + I[6 * r + 4] * S[i][4] + I[6 * r + 5] * S[i][5];
        }
        Dinv[i] = 1.0 / dot6(S[i], U[i]);
        u[i] = tau[i] - dot6(S[i], pA[i]);
        if (i == 0) {
            break;
        }
        double *Ip = Ia[i - 1], *pp = pA[i - 1];
        const double ud = u[i] * Dinv[i];
        for (int r = 0; r < 6; r++) {
            const double Ur = U[i][r] * Dinv[i];
            double Ic_r = 0.0;
            for (int k = 0; k < 6; k++) {
                const double Irk = I[6 * r + k] - Ur * U[i][k];
                Ip[6 * r + k] += Irk;
                Ic_r += Irk * c[i][k];
            }
            pp[r] += pA[i][r] + Ic_r + U[i][r] * ud;
        }
    }
    double acc[6] = {-m->gravity[0], -m->gravity[1], -m->gravity[2], 0, 0, 0};
    for (int i = 0; i < FR_NJ; i++) {
        for (int k = 0; k < 6; k++) {
            acc[k] += c[i][k];
        }
        qdd[i] = (u[i] - dot6(U[i], acc)) * Dinv[i];
        for (int k = 0; k < 6; k++) {
            acc[k] += S[i][k] * qdd[i];
        }
    }
}

void fr_rnea(const fr_model *m, const double q[FR_NJ], const double v[FR_NJ],
             const double a[FR_NJ], double tau[FR_NJ])
{
    chain_pose cp;
    double S[FR_NJ][6], f[FR_NJ][6];
    double vel[6] = {0, 0, 0, 0, 0, 0};
    double acc[6] = {-m->gravity[0], -m->gravity[1], -m->gravity[2], 0, 0, 0};
    chain_at(m, q, &cp);
    for (int i = 0; i < FR_NJ; i++) {
        double cw[3], Iw[9], Y[36], Sv[6], cr[6], h[6], ha[6], fb[6];
        cross3(cp.o[i], cp.a[i], S[i]);
        memcpy(S[i] + 3, cp.a[i], 3 * sizeof(double));
        for (int k = 0; k < 6; k++) {
            Sv[k] = S[i][k] * v[i];
            vel[k] += Sv[k];
        }
        motion_cross(vel, Sv, cr);
        for (int k = 0; k < 6; k++) {
            acc[k] += S[i][k] * a[i] + cr[k];
        }
        body_inertia(m, i, &cp, Y, cw, Iw);
        momentum(m->mass[i], cw, Iw, acc, ha);
        momentum(m->mass[i], cw, Iw, vel, h);
        force_cross(vel, h, fb);
        for (int k = 0; k < 6; k++) {
            f[i][k] = ha[k] + fb[k];
        }
    }
    for (int i = FR_NJ - 1; i >= 0; i--) {
        tau[i] = dot6(S[i], f[i]);
        if (i > 0) {
            for (int k = 0; k < 6; k++) {
                f[i - 1][k] += f[i][k];
            }
        }
    }
}

void fr_rnea_rows(const fr_model *m, const double *q, const double *v, const double *a, long n,
                  double *tau)
{
    for (long r = 0; r < n; r++) {
        fr_rnea(m, q + FR_NJ * r, v + FR_NJ * r, a + FR_NJ * r, tau + FR_NJ * r);
    }
}

/* Eigen's rotation-matrix-to-quaternion (as pinocchio's SE3ToXYZQUAT), (x, y, z, w). */
static void quaternion_of(const double R[9], double qout[4])
{
    const double tr = R[0] + R[4] + R[8];
    if (tr > 0.0) {
        double t = sqrt(tr + 1.0);
        qout[3] = 0.5 * t;
        t = 0.5 / t;
        qout[0] = (R[7] - R[5]) * t;
        qout[1] = (R[2] - R[6]) * t;
        qout[2] = (R[3] - R[1]) * t;
        return;
    }
    int i = 0;
    if (R[4] > R[0]) {
        i = 1;
    }
    if (R[8] > R[4 * i]) {
        i = 2;
    }
    const int j = (i + 1) % 3, k = (j + 1) % 3;
    double t = sqrt(R[4 * i] - R[4 * j] - R[4 * k] + 1.0);
    qout[i] = 0.5 * t;
    t = 0.5 / t;
    qout[3] = (R[3 * k + j] - R[3 * j + k]) * t;
    qout[j] = (R[3 * j + i] + R[3 * i + j]) * t;
    qout[k] = (R[3 * k + i] + R[3 * i + k]) * t;
}

static void frame_of(const fr_model *m, const chain_pose *cp, double p[3], double R[9])
{
    double d[3];
    mat3_vec(cp->R[FR_NJ - 1], m->tf, d);
    for (int k = 0; k < 3; k++) {
        p[k] = cp->o[FR_NJ - 1][k] + d[k];
    }
    mat3_mul(cp->R[FR_NJ - 1], m->Pf, R);
}

void fr_frame_pose(const fr_model *m, const double q[FR_NJ], double pose[7])
{
    chain_pose cp;
    double R[9];
    chain_at(m, q, &cp);
    frame_of(m, &cp, pose, R);
    quaternion_of(R, pose + 3);
}

void fr_frame_positions(const fr_model *m, const double *q, long n, double *out)
{
    for (long r = 0; r < n; r++) {
        chain_pose cp;
        double R[9];
        chain_at(m, q + FR_NJ * r, &cp);
        frame_of(m, &cp, out + 3 * r, R);
    }
}

size_t fr_robot_sizeof(void)
{
    return sizeof(fr_robot);
}

int fr_init(fr_robot *r, const fr_params *p, char *msg, size_t size)
{
    memset(r, 0, sizeof *r);
    if (!(isfinite(p->h) && p->h > 0.0)) {
        snprintf(msg, size, "step h = %g s: it must be finite and > 0", p->h);
        return FR_BAD_PARAMETER;
    }
    if (p->substeps < 1) {
        snprintf(msg, size, "substeps = %d: it must be >= 1", p->substeps);
        return FR_BAD_PARAMETER;
    }
    for (int i = 0; i < FR_NJ; i++) {
        if (!(p->K[i] > 0.0 && p->B[i] > 0.0 && isfinite(p->K[i]) && isfinite(p->B[i]))) {
            snprintf(msg, size, "joint %d: K = %g, B = %g: both must be finite and > 0", i + 1,
                     p->K[i], p->B[i]);
            return FR_BAD_PARAMETER;
        }
        const double n = dot3(p->m.e[i], p->m.e[i]);
        if (fabs(n - 1.0) > 1e-12) {
            snprintf(msg, size, "joint %d: the axis has length^2 %g, not 1", i + 1, n);
            return FR_BAD_PARAMETER;
        }
    }
    if (p->torque_ff != FR_TORQUE_FF_INVERSE_DYNAMICS && p->torque_ff != FR_TORQUE_FF_GRAVITY) {
        snprintf(msg, size, "torque_ff = %d: it must be 0 (inverse dynamics) or 1 (gravity)",
                 p->torque_ff);
        return FR_BAD_PARAMETER;
    }
    r->p = *p;
    return FR_OK;
}

void fr_reset(fr_robot *r, const double q[FR_NJ])
{
    const double zero[FR_NJ] = {0};
    double g[FR_NJ];
    fr_rnea(&r->p.m, q, zero, zero, g);
    memset(r->x, 0, sizeof r->x);
    memset(r->c, 0, sizeof r->c);
    for (int i = 0; i < FR_NJ; i++) {
        r->x[i] = q[i];
        r->x[2 * FR_NJ + i] = q[i] + g[i] / r->p.K[i];
    }
    r->have_held = 0;
    fr_frame_pose(&r->p.m, r->x, r->pose);
}

/* Once per step (inputs are held): static deflection and torque feedforward. */
static void hold_inputs(fr_robot *r, const double q_r[FR_NJ], const double qd_r[FR_NJ],
                        const double qdd_r[FR_NJ])
{
    const fr_params *p = &r->p;
    if (r->have_held && memcmp(r->held, q_r, sizeof(double) * FR_NJ) == 0 &&
        memcmp(r->held + FR_NJ, qd_r, sizeof(double) * FR_NJ) == 0 &&
        memcmp(r->held + 2 * FR_NJ, qdd_r, sizeof(double) * FR_NJ) == 0) {
        return; /* the same reference as the last step (at rest): c holds its terms */
    }
    memcpy(r->held, q_r, sizeof(double) * FR_NJ);
    memcpy(r->held + FR_NJ, qd_r, sizeof(double) * FR_NJ);
    memcpy(r->held + 2 * FR_NJ, qdd_r, sizeof(double) * FR_NJ);
    r->have_held = 1;
    const double zero[FR_NJ] = {0};
    double g[FR_NJ], tau_ff[FR_NJ];
    fr_rnea(&p->m, q_r, zero, zero, g);
    if (p->torque_ff == FR_TORQUE_FF_INVERSE_DYNAMICS) {
        fr_rnea(&p->m, q_r, qd_r, qdd_r, tau_ff);
        for (int i = 0; i < FR_NJ; i++) {
            tau_ff[i] += p->B[i] * qdd_r[i];
        }
    } else {
        memcpy(tau_ff, g, sizeof g);
    }
    for (int i = 0; i < FR_NJ; i++) {
        const double theta_d = g[i] / p->K[i] + q_r[i]; /* the spring's static deflection */
        double e = p->kp[i] * theta_d;                   /* setpoint part of e_w */
        if (p->velocity_ff) {
            e += qd_r[i];
        }
        r->c[3 * FR_NJ + i] = (p->kv[i] * e + tau_ff[i]) / p->B[i];
        r->c[4 * FR_NJ + i] = e;
    }
}

static void rhs(const fr_robot *r, const double x[FR_NX], double k[FR_NX])
{
    const fr_params *p = &r->p;
    const double *q = x, *qd = x + FR_NJ, *th = x + 2 * FR_NJ, *thd = x + 3 * FR_NJ;
    const double *xi = x + 4 * FR_NJ;
    double tau[FR_NJ];
    for (int i = 0; i < FR_NJ; i++) {
        k[i] = qd[i];
        k[2 * FR_NJ + i] = thd[i];
        tau[i] = p->K[i] * (th[i] - q[i]) + p->D[i] * (thd[i] - qd[i]);
        k[3 * FR_NJ + i] = p->a_th[i] * th[i] + p->a_thd[i] * thd[i] + p->a_q[i] * q[i] +
                           p->a_qd[i] * qd[i] + p->a_xi[i] * xi[i] + r->c[3 * FR_NJ + i];
        k[4 * FR_NJ + i] = -p->kp[i] * th[i] - thd[i] + r->c[4 * FR_NJ + i];
    }
    fr_aba(&p->m, q, qd, tau, k + FR_NJ);
}

int fr_step(fr_robot *r, const double q_ref[FR_NJ], const double v_ff[FR_NJ],
            const double a_ff[FR_NJ])
{
    hold_inputs(r, q_ref, v_ff, a_ff);
    const double dt = r->p.h / r->p.substeps;
    const double half = 0.5 * dt, sixth = dt / 6.0;
    double *x = r->x;
    for (int sub = 0; sub < r->p.substeps; sub++) {
        double k1[FR_NX], k2[FR_NX], k3[FR_NX], k4[FR_NX], xs[FR_NX];
        rhs(r, x, k1);
        for (int i = 0; i < FR_NX; i++) {
            xs[i] = k1[i] * half + x[i];
        }
        rhs(r, xs, k2);
        for (int i = 0; i < FR_NX; i++) {
            xs[i] = k2[i] * half + x[i];
        }
        rhs(r, xs, k3);
        for (int i = 0; i < FR_NX; i++) {
            xs[i] = k3[i] * dt + x[i];
        }
        rhs(r, xs, k4);
        for (int i = 0; i < FR_NX; i++) { /* classical RK4, summed as the Python model does */
            x[i] += ((k1[i] + 2.0 * (k2[i] + k3[i])) + k4[i]) * sixth;
        }
    }
    double ss = 0.0;
    for (int i = 0; i < FR_NX; i++) {
        ss += x[i] * x[i];
    }
    if (!isfinite(ss)) {
        return FR_NOT_FINITE;
    }
    fr_frame_pose(&r->p.m, x, r->pose);
    return FR_OK;
}
