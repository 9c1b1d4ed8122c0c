/* Closed-form IK of a spherical-wrist 6R arm (ik_spherical.h), line by line the float path
 * of zts_fmu/motion/spherical_wrist.py (_shoulder, _elbow, _wrist, _arm, _problem). */
#include "ik_spherical.h"

#include <float.h>
#include <math.h>
#include <string.h>

static const double TWO_PI = 6.283185307179586;

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross3(const double *a, const double *b, double *out)
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* Rot(a, th) v with c = cos th, s = sin th (Rodrigues). */
static void rodrigues(const double *a, const double *v, double c, double s, double *out)
{
    double axv[3];
    cross3(a, v, axv);
    const double av = dot3(a, v) * (1.0 - c);
    for (int i = 0; i < 3; i++) {
        out[i] = v[i] * c + axv[i] * s + a[i] * av;
    }
}

static double clamp_acos(double x)
{
    return acos(x < -1.0 ? -1.0 : (x > 1.0 ? 1.0 : x));
}

static double safe_div(double a, double b)
{
    return a / (b != 0.0 ? b : 1e-300);
}

static double pos(double x)
{
    return x > 0.0 ? x : 0.0;
}

/* One candidate: the labels' q and why it is no solution (IK_OK: it is one). T holds the
 * pose's 21 dot products: rows v, g6, gr (7 each). */
static int candidate(const ik_constants *K, const double T[21], double s1, double s3, double sw,
                     double q[IK_NJ])
{
    const double *V = T, *G6 = T + 7, *GR = T + 14;
    /* shoulder: A cos q1 + B sin q1 = C */
    const double va1 = V[0];
    const double A1 = V[3] - va1 * K->a1e[2], B1 = V[6];
    const double C1 = K->c0n - va1 * K->a1e[2];
    const double rho1 = hypot(A1, B1);
    const double q1 = atan2(B1, A1) + s1 * clamp_acos(safe_div(C1, rho1));
    const double c = cos(q1), s = sin(q1);
    const double D1 = K->o12[0] + va1 * K->a1e[0] + c * (V[1] - va1 * K->a1e[0]) + s * V[4];
    const double D2 = K->o12[1] + va1 * K->a1e[1] + c * (V[2] - va1 * K->a1e[1]) + s * V[5];
    double y6[3], yr[3];
    for (int j = 0; j < 3; j++) { /* Rot(a1, -q1) g in the basis (e1, e2, n) */
        const double ae = K->a1e[j];
        y6[j] = G6[0] * ae + c * (G6[1 + j] - G6[0] * ae) + s * G6[4 + j];
        yr[j] = GR[0] * ae + c * (GR[1 + j] - GR[0] * ae) + s * GR[4 + j];
    }
    /* elbow: the planar two-link arm normal to a2 */
    const double C3 = 0.5 * (D1 * D1 + D2 * D2 - K->uu - K->ww);
    const double r3 = fabs(C3 / K->rho3);
    const double psi = K->phi3 + s3 * clamp_acos(C3 / K->rho3);
    const double cp = cos(psi), sp = sin(psi);
    const double x1 = K->u[0] + K->w[0] * cp - K->w[1] * sp;
    const double x2 = K->u[1] + K->w[0] * sp + K->w[1] * cp;
    const double q2 = atan2(x1 * D2 - x2 * D1, x1 * D1 + x2 * D2);
    const double q23 = q2 + psi;
    const double c23 = cos(q23), s23 = sin(q23);
    const double t[3] = {y6[0] * c23 + y6[1] * s23, -y6[0] * s23 + y6[1] * c23, y6[2]};
    const double f[3] = {yr[0] * c23 + yr[1] * s23, -yr[0] * s23 + yr[1] * c23, yr[2]};
    /* wrist: Paden-Kahan subproblem 2 on axes 4 and 5, then subproblem 1 on axis 6 */
    const double ta4 = dot3(t, K->A4), ta5 = dot3(t, K->A5), tk = dot3(t, K->K);
    const double cos45 = K->cos45;
    const double alpha = (cos45 * K->a56 - ta4) / K->den45;
    const double beta = (cos45 * ta4 - K->a56) / K->den45;
    const double g2 = (1.0 - alpha * alpha - beta * beta - 2.0 * alpha * beta * cos45) / K->kk;
    const double gamma = sw * sqrt(pos(g2));
    const double za4 = alpha + beta * cos45;
    const double q5 = atan2(alpha * K->k1 + gamma * K->k2,
                            alpha * K->a46 + beta * K->a56 + gamma * K->k6 -
                                K->a56 * (alpha * cos45 + beta));
    const double q4 = atan2(beta * tk + gamma * (cos45 * ta4 - ta5),
                            alpha * ta4 + beta * ta5 + gamma * tk - za4 * ta4);
    const double lever = sqrt(pos(1.0 - za4 * za4));
    double b1[3], back[3];
    rodrigues(K->A4, f, cos(q4), -sin(q4), b1);
    rodrigues(K->A5, b1, cos(q5), -sin(q5), back);
    const double q6 = atan2(dot3(back, K->ref6x), dot3(back, K->ref6));
    q[0] = q1;
    q[1] = q2;
    q[2] = K->s3 * psi;
    q[3] = q4;
    q[4] = q5;
    q[5] = q6;
    /* _problem */
    if (fabs(C1) - rho1 > IK_REACH_RTOL * K->scale || r3 > 1.0 + IK_REACH_RTOL ||
        g2 < -IK_REACH_RTOL) {
        return IK_OUT_OF_REACH;
    }
    if (rho1 < IK_SINGULAR_TOL * K->scale) {
        return IK_SHOULDER_SINGULAR;
    }
    return lever < IK_SINGULAR_TOL ? IK_WRIST_SINGULAR : IK_OK;
}

static double nearest_turn(double x, double x0)
{
    return x + TWO_PI * nearbyint((x0 - x) / TWO_PI); /* half to even, as Python's round */
}

static void pose_terms(const ik_constants *K, const double p[3], const double R[9],
                       double T[21])
{
    double X[3][3]; /* rows: R d', R a6', R r' (the columns of R PV) */
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            X[j][i] = R[3 * i] * K->pose_vectors[j] + R[3 * i + 1] * K->pose_vectors[3 + j] +
                      R[3 * i + 2] * K->pose_vectors[6 + j];
        }
    }
    for (int i = 0; i < 3; i++) {
        X[0][i] = p[i] - K->o1[i] - X[0][i];
    }
    for (int r = 0; r < 3; r++) {
        for (int j = 0; j < 7; j++) {
            T[7 * r + j] = X[r][0] * K->M[j] + X[r][1] * K->M[7 + j] + X[r][2] * K->M[14 + j];
        }
    }
}

int ik_sw_solve(const ik_robot *r, const double p[3], const double R[9],
                const double seed[IK_NJ], double labels[3], double q[IK_NJ])
{
    static const double L[8][3] = {{1, 1, 1},   {1, 1, -1},  {1, -1, 1},  {1, -1, -1},
                                   {-1, 1, 1},  {-1, 1, -1}, {-1, -1, 1}, {-1, -1, -1}};
    double T[21], cand[IK_NJ];
    pose_terms(&r->k, p, R, T);
    if (candidate(&r->k, T, labels[0], labels[1], labels[2], cand) == IK_OK) {
        int near = 1;
        for (int i = 0; i < IK_NJ; i++) {
            cand[i] = nearest_turn(cand[i], seed[i]);
            if (fabs(cand[i] - seed[i]) > IK_JUMP_RAD) {
                near = 0;
                break;
            }
        }
        if (near) {
            memcpy(q, cand, sizeof cand);
            return IK_OK;
        }
    }
    /* every branch: the one nearest the seed */
    double best[IK_NJ], best_dist = INFINITY;
    int best_k = -1, best_code = IK_OUT_OF_REACH;
    for (int k = 0; k < 8; k++) {
        const int code = candidate(&r->k, T, L[k][0], L[k][1], L[k][2], cand);
        if (code == IK_OUT_OF_REACH) {
            continue;
        }
        double dist = 0.0;
        for (int i = 0; i < IK_NJ; i++) {
            cand[i] = nearest_turn(cand[i], seed[i]);
            dist += (cand[i] - seed[i]) * (cand[i] - seed[i]);
        }
        if (dist < best_dist) {
            best_dist = dist;
            best_k = k;
            best_code = code;
            memcpy(best, cand, sizeof cand);
        }
    }
    if (best_k < 0 || best_code != IK_OK) {
        return best_code;
    }
    memcpy(labels, L[best_k], 3 * sizeof(double));
    memcpy(q, best, sizeof best);
    return IK_OK;
}

static void mat3_mul(const double *A, const double *B, double *C)
{
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            C[3 * r + c] = A[3 * r] * B[c] + A[3 * r + 1] * B[3 + c] + A[3 * r + 2] * B[6 + c];
        }
    }
}

static void mat3_vec(const double *A, const double *v, double *out)
{
    for (int r = 0; r < 3; r++) {
        out[r] = A[3 * r] * v[0] + A[3 * r + 1] * v[1] + A[3 * r + 2] * v[2];
    }
}

/* The joints' world axes a and origins o at q, and the last joint's rotation Rn. */
static void chain_frames(const ik_chain *c, const double q[IK_NJ], double a[IK_NJ][3],
                         double o[IK_NJ][3], double Rn[9], double pn[3])
{
    double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, p[3] = {0, 0, 0};
    for (int i = 0; i < IK_NJ; i++) {
        double d[3], RP[9], Rq[9];
        mat3_vec(R, c->t[i], d);
        for (int k = 0; k < 3; k++) {
            p[k] += d[k];
        }
        const double *e = c->e[i];
        const double cq = cos(q[i]), sq = sin(q[i]), v = 1.0 - cq;
        Rq[0] = cq + e[0] * e[0] * v;
        Rq[1] = e[0] * e[1] * v - e[2] * sq;
        Rq[2] = e[0] * e[2] * v + e[1] * sq;
        Rq[3] = e[1] * e[0] * v + e[2] * sq;
        Rq[4] = cq + e[1] * e[1] * v;
        Rq[5] = e[1] * e[2] * v - e[0] * sq;
        Rq[6] = e[2] * e[0] * v - e[1] * sq;
        Rq[7] = e[2] * e[1] * v + e[0] * sq;
        Rq[8] = cq + e[2] * e[2] * v;
        mat3_mul(R, c->P[i], RP);
        mat3_mul(RP, Rq, R);
        mat3_vec(R, e, a[i]);
        memcpy(o[i], p, sizeof p);
    }
    memcpy(Rn, R, sizeof R);
    memcpy(pn, p, sizeof p);
}

void ik_chain_pose(const ik_chain *c, const double q[IK_NJ], double p[3], double R[9])
{
    double a[IK_NJ][3], o[IK_NJ][3], Rn[9], pn[3], d[3];
    chain_frames(c, q, a, o, Rn, pn);
    mat3_vec(Rn, c->tf, d);
    for (int k = 0; k < 3; k++) {
        p[k] = pn[k] + d[k];
    }
    mat3_mul(Rn, c->Pf, R);
}

void ik_chain_jacobian(const ik_chain *c, const double q[IK_NJ], double J[36])
{
    double a[IK_NJ][3], o[IK_NJ][3], Rn[9], pn[3], d[3], p[3];
    chain_frames(c, q, a, o, Rn, pn);
    mat3_vec(Rn, c->tf, d);
    for (int k = 0; k < 3; k++) {
        p[k] = pn[k] + d[k];
    }
    for (int i = 0; i < IK_NJ; i++) {
        double lever[3], col[3];
        for (int k = 0; k < 3; k++) {
            lever[k] = p[k] - o[i][k];
        }
        cross3(a[i], lever, col);
        for (int k = 0; k < 3; k++) {
            J[6 * k + i] = col[k];
            J[6 * (3 + k) + i] = a[i][k];
        }
    }
}

int ik_solve6(double A[36], double b[6], double x[6])
{
    for (int col = 0; col < 6; col++) {
        int piv = col;
        for (int r = col + 1; r < 6; r++) {
            if (fabs(A[6 * r + col]) > fabs(A[6 * piv + col])) {
                piv = r;
            }
        }
        if (fabs(A[6 * piv + col]) < DBL_MIN) {
            return -1;
        }
        if (piv != col) {
            for (int k = 0; k < 6; k++) {
                const double tmp = A[6 * col + k];
                A[6 * col + k] = A[6 * piv + k];
                A[6 * piv + k] = tmp;
            }
            const double tb = b[col];
            b[col] = b[piv];
            b[piv] = tb;
        }
        for (int r = col + 1; r < 6; r++) {
            const double f = A[6 * r + col] / A[6 * col + col];
            for (int k = col; k < 6; k++) {
                A[6 * r + k] -= f * A[6 * col + k];
            }
            b[r] -= f * b[col];
        }
    }
    for (int r = 5; r >= 0; r--) {
        double sum = b[r];
        for (int k = r + 1; k < 6; k++) {
            sum -= A[6 * r + k] * x[k];
        }
        x[r] = sum / A[6 * r + r];
    }
    return 0;
}
