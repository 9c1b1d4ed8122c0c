/* The fixed-step zero-time-delay shaper core (rule: docs/ztd-discrete.md). */
#include "ztd_core.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Relative slack when an impulse time or the move end falls on a step (rule text: 1e-9). */
#define ZTD_GRID_TOL 1e-9

size_t ztd_core_sizeof(void)
{
    return sizeof(ztd_core);
}

void ztd_default_params(ztd_params *p)
{
    memset(p, 0, sizeof *p);
    p->step_size = 1e-3;
    p->t_acc = 0.2;
    p->move_duration = 1.0;
    p->ramp_fraction = 0.25;
    p->profile = ZTD_PROFILE_QUINTIC;
    p->t_acc_mode = ZTD_T_ACC_FIXED;
    p->path_length = 1.0;
    /* The seed paper's SI shaper (section IV-B), A_3 re-solved to 0.2562 so the sum is 1. */
    p->n_impulses = 3;
    p->A[0] = 0.3369;
    p->A[1] = 0.4069;
    p->A[2] = 0.2562;
    p->t[0] = 0.0;
    p->t[1] = 0.0891;
    p->t[2] = 0.1766;
}

static void set_msg(char *msg, size_t size, const char *text)
{
    if (msg != NULL && size > 0) {
        snprintf(msg, size, "%s", text);
    }
}

/* The shortest of %.15g..%.17g that reads back as v, so messages show 0.6, not 0.59999... */
static const char *num(char *buf, double v)
{
    int prec;
    for (prec = 15; prec < 17; prec++) {
        snprintf(buf, 32, "%.*g", prec, v);
        if (strtod(buf, NULL) == v) {
            return buf;
        }
    }
    snprintf(buf, 32, "%.17g", v);
    return buf;
}

static double schedule_max(const ztd_params *p)
{
    double m = p->schedule_r[0];
    int j;
    for (j = 1; j < p->n_schedule; j++) {
        if (p->schedule_r[j] > m) {
            m = p->schedule_r[j];
        }
    }
    return m;
}

/* The pose schedule (after the impulses and the duration were found valid). */
static ztd_status validate_schedule(const ztd_params *p, char *msg, size_t size)
{
    char buf[ZTD_MESSAGE_SIZE], n1[32], n2[32], n3[32];
    const int K = p->n_schedule, n = p->n_impulses;
    int j;
    double tmax;
    if (K < 2 || K > ZTD_MAX_SCHEDULE) {
        snprintf(buf, sizeof buf, "n_schedule = %d: it must be 0 (fixed) or in 2..%d", K,
                 ZTD_MAX_SCHEDULE);
        set_msg(msg, size, buf);
        return ZTD_ERR_SCHEDULE;
    }
    if (p->profile == ZTD_PROFILE_EXTERNAL) {
        set_msg(msg, size, "a pose schedule needs the exact form (profile 1 or 2), not the "
                           "external planner");
        return ZTD_ERR_SCHEDULE;
    }
    for (j = 0; j < K; j++) {
        const double sj = p->schedule_s[j], rj = p->schedule_r[j];
        if (!(isfinite(sj) && isfinite(rj) && rj > 0.0) ||
            (j == 0 && sj != 0.0) || (j == K - 1 && sj != 1.0) ||
            (j > 0 && !(sj > p->schedule_s[j - 1]))) {
            snprintf(buf, sizeof buf,
                     "schedule knot %d: sigma = %s, r = %s: knots must rise strictly from 0 "
                     "to 1 with finite ratios > 0", j + 1, num(n1, sj), num(n2, rj));
            set_msg(msg, size, buf);
            return ZTD_ERR_SCHEDULE;
        }
    }
    tmax = p->t[n - 1] * schedule_max(p);
    if (!(p->t_acc > tmax && p->t_acc < p->move_duration)) {
        snprintf(buf, sizeof buf,
                 "t_acc = %s s: it must lie strictly between t_N max r = %s s (the largest t_n "
                 "along the move) and move_duration = %s s",
                 num(n1, p->t_acc), num(n2, tmax), num(n3, p->move_duration));
        set_msg(msg, size, buf);
        return ZTD_ERR_T_ACC;
    }
    return ZTD_OK;
}

/* The parameters of t_acc_mode = ZTD_T_ACC_AUTO (after the impulses and the profile). */
static ztd_status validate_auto(const ztd_params *p, char *msg, size_t size)
{
    char buf[ZTD_MESSAGE_SIZE], n1[32], n2[32];
    if (p->profile == ZTD_PROFILE_EXTERNAL) {
        set_msg(msg, size, "t_acc_mode = 1 (auto) needs a built-in profile (1 or 2): an "
                           "external planner's profile is not known when the move starts; "
                           "find t_acc where the segment is planned and give it (mode 0)");
        return ZTD_ERR_LIMITS;
    }
    if (p->n_schedule != 0) {
        set_msg(msg, size, "t_acc_mode = 1 (auto) is for the fixed shaper: a pose schedule "
                           "needs t_acc > t_N max r, given with t_acc_mode = 0");
        return ZTD_ERR_LIMITS;
    }
    if (!(isfinite(p->path_length) && p->path_length > 0.0)) {
        snprintf(buf, sizeof buf, "path_length = %s m: it must be finite and > 0",
                 num(n1, p->path_length));
        set_msg(msg, size, buf);
        return ZTD_ERR_LIMITS;
    }
    if (!(isfinite(p->v_path_max) && p->v_path_max >= 0.0) ||
        !(isfinite(p->a_path_max) && p->a_path_max >= 0.0)) {
        snprintf(buf, sizeof buf,
                 "v_path_max = %s m/s, a_path_max = %s m/s^2: each must be finite and >= 0 "
                 "(0: not limited)", num(n1, p->v_path_max), num(n2, p->a_path_max));
        set_msg(msg, size, buf);
        return ZTD_ERR_LIMITS;
    }
    if (p->v_path_max == 0.0 && p->a_path_max == 0.0) {
        set_msg(msg, size, "t_acc_mode = 1 (auto) needs a path limit: v_path_max and "
                           "a_path_max are both 0 (not limited)");
        return ZTD_ERR_LIMITS;
    }
    if (!(p->move_duration - ZTD_AUTO_MIN_STEPS * p->step_size > 0.0)) {
        snprintf(buf, sizeof buf,
                 "move_duration = %s s leaves no room for %d steps of step_size = %s s after "
                 "compression (t_acc_mode = 1)", num(n1, p->move_duration), ZTD_AUTO_MIN_STEPS,
                 num(n2, p->step_size));
        set_msg(msg, size, buf);
        return ZTD_ERR_LIMITS;
    }
    {
        /* a candidate checks n_done + 1 samples at h_e = min(h, k T / 400), k T >= 10 h:
         * at most (T + t_N) / h + 400 + 40 t_N / h; bound it so ztd_init stays short */
        const double tn = p->t[p->n_impulses - 1], h = p->step_size;
        const double most = (p->move_duration + tn) / h + (double)ZTD_AUTO_MIN_SAMPLES +
                            (double)ZTD_AUTO_MIN_SAMPLES / ZTD_AUTO_MIN_STEPS * tn / h;
        if (!(most <= ZTD_AUTO_MAX_SAMPLES)) {
            snprintf(buf, sizeof buf,
                     "t_acc_mode = 1 (auto): a candidate may need %s samples of step_size = "
                     "%s s, more than the search's 1e7; give t_acc (mode 0) or a larger step",
                     num(n1, floor(most)), num(n2, h));
            set_msg(msg, size, buf);
            return ZTD_ERR_LIMITS;
        }
    }
    return ZTD_OK;
}

/* The most negative amplitude (index), or -1 where every amplitude is >= 0. */
static int most_negative(const ztd_params *p)
{
    int i, worst = -1;
    for (i = 0; i < p->n_impulses; i++) {
        if (p->A[i] < 0.0 && (worst < 0 || p->A[i] < p->A[worst])) {
            worst = i;
        }
    }
    return worst;
}

static int count_negative(const ztd_params *p)
{
    int i, count = 0;
    for (i = 0; i < p->n_impulses; i++) {
        count += p->A[i] < 0.0;
    }
    return count;
}

/* "impulse 3 (A_3 = -0.5 at t_3 = 0.07 s, the largest of 2 negative)": who is refused. */
static void name_negative(const ztd_params *p, char *out, size_t size)
{
    char n1[32], n2[32];
    const int i = most_negative(p), count = count_negative(p);
    snprintf(out, size, "impulse %d (A_%d = %s at t_%d = %s s; %d negative)",
             i + 1, i + 1, num(n1, p->A[i]), i + 1, num(n2, p->t[i]), count);
}

/* A negative amplitude is taken only where ztd_init can prove the shaped command. */
static ztd_status validate_negative(const ztd_params *p, char *msg, size_t size)
{
    char buf[2 * ZTD_MESSAGE_SIZE], who[160];
    const char *why = NULL;
    if (most_negative(p) < 0) {
        return ZTD_OK;
    }
    if (p->profile == ZTD_PROFILE_EXTERNAL) {
        why = "needs a built-in profile (1 or 2): an external planner's profile is unknown "
              "at init, so nothing proves it monotone and within the limits";
    } else if (p->n_schedule != 0) {
        why = "needs the fixed shaper (n_schedule = 0): no proof for a pose schedule";
    } else if (p->t_acc_mode == ZTD_T_ACC_AUTO) {
        why = "needs a given t_acc (t_acc_mode = 0): auto is for positive shapers";
    } else if (!(isfinite(p->path_length) && p->path_length > 0.0 && isfinite(p->v_path_max) &&
                 p->v_path_max > 0.0 && isfinite(p->a_path_max) && p->a_path_max > 0.0)) {
        why = "needs path_length, v_path_max and a_path_max > 0 for its proof at init";
    }
    if (why == NULL) {
        return ZTD_OK;
    }
    name_negative(p, who, sizeof who);
    snprintf(buf, sizeof buf, "%s is refused: a negative impulse %s", who, why);
    set_msg(msg, size, buf);
    return ZTD_ERR_NEGATIVE;
}

/* Validation collects one sentence naming the first bad value. */
static ztd_status validate(const ztd_params *p, char *msg, size_t size)
{
    char buf[ZTD_MESSAGE_SIZE], n1[32], n2[32], n3[32];
    int i, n = p->n_impulses;
    double sum = 0.0, comp = 0.0;

    if (!(isfinite(p->step_size) && p->step_size > 0.0)) {
        snprintf(buf, sizeof buf, "step_size = %s s: it must be finite and > 0",
                 num(n1, p->step_size));
        set_msg(msg, size, buf);
        return ZTD_ERR_STEP_SIZE;
    }
    if (n < 1 || n > ZTD_MAX_IMPULSES) {
        snprintf(buf, sizeof buf, "n_impulses = %d: it must be in 1..%d", n, ZTD_MAX_IMPULSES);
        set_msg(msg, size, buf);
        return ZTD_ERR_N_IMPULSES;
    }
    for (i = 0; i < n; i++) {
        if (!isfinite(p->A[i]) || !isfinite(p->t[i])) {
            snprintf(buf, sizeof buf, "impulse %d: A_%d = %s, t_%d = %s s: both must be finite",
                     i + 1, i + 1, num(n1, p->A[i]), i + 1, num(n2, p->t[i]));
            set_msg(msg, size, buf);
            return ZTD_ERR_NONFINITE;
        }
        /* Neumaier summation: the 1e-12 test must not be spoiled by rounding of the sum. */
        {
            double tsum = sum + p->A[i];
            if (fabs(sum) >= fabs(p->A[i])) {
                comp += (sum - tsum) + p->A[i];
            } else {
                comp += (p->A[i] - tsum) + sum;
            }
            sum = tsum;
        }
    }
    sum += comp;
    if (fabs(sum - 1.0) > ZTD_AMPLITUDE_SUM_TOL) {
        snprintf(buf, sizeof buf,
                 "amplitudes A_1..A_%d sum to %s, not 1 (within %g): a shaper must have unity gain",
                 n, num(n1, sum), ZTD_AMPLITUDE_SUM_TOL);
        set_msg(msg, size, buf);
        return ZTD_ERR_AMPLITUDE_SUM;
    }
    if (p->t[0] != 0.0) {
        snprintf(buf, sizeof buf, "first impulse time t_1 = %s s: it must be 0",
                 num(n1, p->t[0]));
        set_msg(msg, size, buf);
        return ZTD_ERR_FIRST_TIME;
    }
    for (i = 1; i < n; i++) {
        if (!(p->t[i] > p->t[i - 1])) {
            snprintf(buf, sizeof buf,
                     "impulse times must increase strictly: t_%d = %s s is not after t_%d = %s s",
                     i + 1, num(n1, p->t[i]), i, num(n2, p->t[i - 1]));
            set_msg(msg, size, buf);
            return ZTD_ERR_TIMES_ORDER;
        }
    }
    if (p->profile != ZTD_PROFILE_EXTERNAL && p->profile != ZTD_PROFILE_QUINTIC &&
        p->profile != ZTD_PROFILE_TRAPEZOID) {
        snprintf(buf, sizeof buf,
                 "profile = %d: it must be 0 (external planner), 1 (quintic) or 2 (trapezoid)",
                 p->profile);
        set_msg(msg, size, buf);
        return ZTD_ERR_PROFILE;
    }
    if (!(isfinite(p->move_duration) && p->move_duration > 0.0)) {
        snprintf(buf, sizeof buf, "move_duration = %s s: it must be finite and > 0",
                 num(n1, p->move_duration));
        set_msg(msg, size, buf);
        return ZTD_ERR_DURATION;
    }
    {
        ztd_status nst = validate_negative(p, msg, size);
        if (nst != ZTD_OK) {
            return nst;
        }
    }
    if (p->n_schedule != 0) {
        ztd_status sst = validate_schedule(p, msg, size);
        if (sst != ZTD_OK) {
            return sst;
        }
    }
    if (p->t_acc_mode != ZTD_T_ACC_FIXED && p->t_acc_mode != ZTD_T_ACC_AUTO) {
        snprintf(buf, sizeof buf, "t_acc_mode = %d: it must be 0 (t_acc as given) or 1 (auto)",
                 p->t_acc_mode);
        set_msg(msg, size, buf);
        return ZTD_ERR_LIMITS;
    }
    if (p->t_acc_mode == ZTD_T_ACC_AUTO) {
        ztd_status lst = validate_auto(p, msg, size);
        if (lst != ZTD_OK) {
            return lst;
        }
    } else if (p->n_schedule == 0 && !(p->t_acc >= 0.0 && p->t_acc < p->move_duration)) {
        /* paper eq. 11 generalised to minimal delay: 0 <= t_acc < T keeps 0 < k <= 1; the
         * move ends at T - t_acc + t_N, a delay of max(0, t_N - t_acc) */
        snprintf(buf, sizeof buf,
                 "t_acc = %s s: it must satisfy 0 <= t_acc < move_duration = %s s (zero "
                 "delay needs t_acc >= t_%d = %s s)",
                 num(n1, p->t_acc), num(n2, p->move_duration), n, num(n3, p->t[n - 1]));
        set_msg(msg, size, buf);
        return ZTD_ERR_T_ACC;
    }
    if (p->profile == ZTD_PROFILE_TRAPEZOID &&
        !(p->ramp_fraction > 0.0 && p->ramp_fraction <= 0.5)) {
        snprintf(buf, sizeof buf, "ramp_fraction = %s: it must be in (0, 0.5]",
                 num(n1, p->ramp_fraction));
        set_msg(msg, size, buf);
        return ZTD_ERR_RAMP;
    }
    /* step indices are int64_t: keep the move's step count far from overflow */
    if ((p->move_duration + p->t[n - 1]) / p->step_size > 1e15) {
        snprintf(buf, sizeof buf,
                 "step_size = %s s is too small: the move would take more than 1e15 steps",
                 num(n1, p->step_size));
        set_msg(msg, size, buf);
        return ZTD_ERR_STEP_SIZE;
    }
    if (p->planner_latency < 0 || p->planner_latency > ZTD_MAX_LATENCY) {
        snprintf(buf, sizeof buf, "planner_latency = %d steps: it must be in 0..%d",
                 p->planner_latency, ZTD_MAX_LATENCY);
        set_msg(msg, size, buf);
        return ZTD_ERR_LATENCY;
    }
    if (p->profile == ZTD_PROFILE_EXTERNAL) {
        double mn = floor(p->t[n - 1] / p->step_size + ZTD_GRID_TOL);
        if (mn + 2.0 > (double)ZTD_MAX_BUFFER) {
            snprintf(buf, sizeof buf,
                     "t_%d / step_size = %s steps: the streaming buffer holds at most %d "
                     "(raise step_size or shorten the shaper)",
                     n, num(n1, p->t[n - 1] / p->step_size), ZTD_MAX_BUFFER - 2);
            set_msg(msg, size, buf);
            return ZTD_ERR_BUFFER;
        }
    }
    set_msg(msg, size, "");
    return ZTD_OK;
}

void ztd_profile_eval(const ztd_params *p, double tau, double *s, double *s_dot, double *s_ddot)
{
    const double T = p->move_duration;
    if (tau <= 0.0) {
        *s = 0.0;
        *s_dot = 0.0;
        *s_ddot = 0.0;
        return;
    }
    if (tau >= T) {
        *s = 1.0;
        *s_dot = 0.0;
        *s_ddot = 0.0;
        return;
    }
    if (p->profile == ZTD_PROFILE_TRAPEZOID) {
        const double r = p->ramp_fraction;
        const double ta = r * T;
        const double v = 1.0 / (T * (1.0 - r));
        const double a = v / ta;
        if (tau < ta) {
            *s = 0.5 * a * tau * tau;
            *s_dot = a * tau;
            *s_ddot = a;
        } else if (tau <= T - ta) { /* the cruise owns both knots' inner side */
            *s = 0.5 * a * ta * ta + v * (tau - ta);
            *s_dot = v;
            *s_ddot = 0.0;
        } else {
            const double rem = T - tau;
            *s = 1.0 - 0.5 * a * rem * rem;
            *s_dot = a * rem;
            *s_ddot = -a;
        }
        return;
    }
    {
        /* quintic rest-to-rest; written in the same operation order as the Python
         * profile so that the two agree to the last bit, not just to rounding */
        const double u = tau / T;
        const double u2 = u * u;
        *s = u2 * u * (10.0 - 15.0 * u + 6.0 * u2);
        *s_dot = 30.0 * u2 * (1.0 - 2.0 * u + u2) / T;
        *s_ddot = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2) / (T * T);
    }
}

/* Cubic Hermite basis on [0, 1] and its first two derivatives at u (rule text), applied
 * to (y_j, h d_j, y_j+1, h d_j+1); the derivative rows are scaled by 1/h and 1/h^2. */
static void hermite_weights(double u, double h, double *w)
{
    const double u2 = u * u, u3 = u2 * u;
    /* value p(u) */
    w[0] = 2.0 * u3 - 3.0 * u2 + 1.0;
    w[1] = u3 - 2.0 * u2 + u;
    w[2] = -2.0 * u3 + 3.0 * u2;
    w[3] = u3 - u2;
    /* slope p'(u) / h */
    w[4] = (6.0 * u2 - 6.0 * u) / h;
    w[5] = (3.0 * u2 - 4.0 * u + 1.0) / h;
    w[6] = (-6.0 * u2 + 6.0 * u) / h;
    w[7] = (3.0 * u2 - 2.0 * u) / h;
    /* curvature p''(u) / h^2 */
    w[8] = (12.0 * u - 6.0) / (h * h);
    w[9] = (6.0 * u - 4.0) / (h * h);
    w[10] = (-12.0 * u + 6.0) / (h * h);
    w[11] = (6.0 * u - 2.0) / (h * h);
}

/* The knot slopes of the C1 schedule (zts_fmu.blocks.scheduling._knot_slopes, the same
 * operations): Fritsch and Carlson's monotone slopes inside, the end pieces' own at the ends. */
static void schedule_slopes(const ztd_params *p, double *m)
{
    const double *sk = p->schedule_s, *rk = p->schedule_r;
    const int K = p->n_schedule;
    int j;
    m[0] = (rk[1] - rk[0]) / (sk[1] - sk[0]);
    for (j = 1; j + 1 < K; j++) {
        const double h0 = sk[j] - sk[j - 1], h1 = sk[j + 1] - sk[j];
        const double d0 = (rk[j] - rk[j - 1]) / (sk[j] - sk[j - 1]);
        const double d1 = (rk[j + 1] - rk[j]) / (sk[j + 1] - sk[j]);
        if (d0 * d1 <= 0.0) {
            m[j] = 0.0;
        } else {
            const double w1 = 2.0 * h1 + h0, w2 = h1 + 2.0 * h0;
            m[j] = (w1 + w2) / (w1 / d0 + w2 / d1);
        }
    }
    m[K - 1] = (rk[K - 1] - rk[K - 2]) / (sk[K - 1] - sk[K - 2]);
}

/* r(sigma), dr/dsigma and d2r/dsigma2: the monotone cubic Hermite interpolant of the knots
 * (slopes c->sched_g[j] at the knots, made once at ztd_init), constant outside (0, 1); in
 * the operation order of zts_fmu.blocks.scheduling.TimeSchedule.at2. The search starts at
 * the piece found last (*hint): S moves little from step to step, and the piece with
 * s_j <= sigma < s_j+1 is unique, so the answer is that of a scan from 0. */
static void schedule_at(const ztd_core *c, double sig, int *hint, double *r, double *g,
                        double *g2)
{
    const ztd_params *p = &c->p;
    const double *sk = p->schedule_s, *rk = p->schedule_r;
    const int K = p->n_schedule;
    int j = *hint;
    double hj, d, m0, m1, c2, c3, x;
    if (sig <= sk[0]) {
        *r = rk[0];
        *g = 0.0;
        *g2 = 0.0;
        return;
    }
    if (sig >= sk[K - 1]) {
        *r = rk[K - 1];
        *g = 0.0;
        *g2 = 0.0;
        return;
    }
    if (j < 0 || j > K - 2) {
        j = 0;
    }
    while (j > 0 && sk[j] > sig) {
        j--;
    }
    while (sk[j + 1] <= sig) {
        j++;
    }
    *hint = j;
    hj = sk[j + 1] - sk[j];
    d = (rk[j + 1] - rk[j]) / hj;
    m0 = c->sched_g[j];
    m1 = c->sched_g[j + 1];
    c2 = (3.0 * d - 2.0 * m0 - m1) / hj;
    c3 = (m0 + m1 - 2.0 * d) / (hj * hj);
    x = sig - sk[j];
    *r = rk[j] + x * (m0 + x * (c2 + x * c3));
    *g = m0 + x * (2.0 * c2 + 3.0 * c3 * x);
    *g2 = 2.0 * c2 + 6.0 * c3 * x;
}

/* docs/ztd-scheduled.md: the schedule read at the previous output S_{n-1} (c->out), the
 * delay scale rising by at most rho a step; written in the Python block's operation order
 * (zts_fmu.blocks.scheduling) so that the two agree to rounding. */

/* The unshaped profile at tau: at rest before 0 and after T, ztd_profile_eval between. */
static void profile_clamped(const ztd_params *p, double tau, double T, double *s, double *sd,
                            double *sdd)
{
    if (tau <= 0.0) {
        *s = 0.0;
        *sd = 0.0;
        *sdd = 0.0;
    } else if (tau >= T) {
        *s = 1.0;
        *sd = 0.0;
        *sdd = 0.0;
    } else {
        ztd_profile_eval(p, tau, s, sd, sdd);
    }
}

/* Peaks of the shaped command at t_acc (paper eq. 11-12, exact rule) on the grid
 * h_e = min(h, k T / ZTD_AUTO_MIN_SAMPLES), samples 0 .. n_done: path speed L max |S'| and
 * acceleration L max |S''|. The same samples, in the same operation order, as
 * zts_fmu.motion.limits.shaped_command_report, so both take the same decisions. */
static void shaped_peaks(const ztd_params *p, double t_acc, double *v, double *a)
{
    const double T = p->move_duration, h = p->step_size, tn = p->t[p->n_impulses - 1];
    const double k = (T - t_acc) / T; /* paper eq. 11 */
    const double kk = k * k;
    const double fine = k * T / (double)ZTD_AUTO_MIN_SAMPLES;
    const double he = k > 0.0 && fine < h ? fine : h;
    const double last = ceil((k * T + tn) / he - ZTD_GRID_TOL);
    const int64_t n_done = last > 0.0 ? (int64_t)last : 0;
    double pv = 0.0, pa = 0.0;
    int64_t n;
    int i;
    for (n = 0; n <= n_done; n++) {
        double sd = 0.0, sdd = 0.0;
        for (i = 0; i < p->n_impulses; i++) {
            const double tau = ((double)n * he - p->t[i]) / k;
            double si, sdi, sddi;
            profile_clamped(p, tau, T, &si, &sdi, &sddi);
            sd += p->A[i] * sdi / k;
            sdd += p->A[i] * sddi / kk;
        }
        if (fabs(sd) > pv) {
            pv = fabs(sd);
        }
        if (fabs(sdd) > pa) {
            pa = fabs(sdd);
        }
    }
    *v = p->path_length * pv;
    *a = p->path_length * pa;
}

/* Whether peaks keep the set path limits (a limit 0 is not set). */
static int peaks_ok(const ztd_params *p, double v, double a)
{
    const double bound = 1.0 + ZTD_LIMIT_RTOL;
    return (p->v_path_max == 0.0 || v / p->v_path_max <= bound) &&
           (p->a_path_max == 0.0 || a / p->a_path_max <= bound);
}

/* The search of zts_fmu.motion.limits.largest_t_acc: scan ZTD_AUTO_SCAN equal steps of t_acc
 * from 0 to T - ZTD_AUTO_MIN_STEPS h, stop at the first that breaks a limit, bisect inside
 * that cell to ZTD_AUTO_TOL: the end of the feasible interval that starts at t_acc = 0.
 * p is valid and t_acc = 0 holds the limits (the caller checked: *v_out, *a_out hold its
 * peaks, one evaluation). */
static double search_t_acc(const ztd_params *p, int *evals, double *v_out, double *a_out)
{
    const double hi_bound = p->move_duration - ZTD_AUTO_MIN_STEPS * p->step_size;
    double lo = 0.0, hi = 0.0, v, a;
    int i, have_hi = 0;
    *evals = 1;
    for (i = 1; i <= ZTD_AUTO_SCAN; i++) {
        const double t = hi_bound * (double)i / (double)ZTD_AUTO_SCAN;
        shaped_peaks(p, t, &v, &a);
        *evals += 1;
        if (!peaks_ok(p, v, a)) {
            hi = t;
            have_hi = 1;
            break;
        }
        lo = t;
        *v_out = v;
        *a_out = a;
    }
    while (have_hi && hi - lo > ZTD_AUTO_TOL) {
        const double mid = 0.5 * (lo + hi);
        shaped_peaks(p, mid, &v, &a);
        *evals += 1;
        if (peaks_ok(p, v, a)) {
            lo = mid;
            *v_out = v;
            *a_out = a;
        } else {
            hi = mid;
        }
    }
    return lo;
}

/* The proof a negative-impulse shaper needs (ZTD_SIGN_TOL in ztd_core.h): every sample of
 * the shaped command at step h, n = 0 .. n_done, exact rule, fixed shaper; the same samples
 * and operation order as fixed_outputs. ZTD_OK, or ZTD_ERR_NEGATIVE with the impulse, the
 * limit, the value and its time. */
static ztd_status prove_signs(const ztd_params *p, double t_acc, char *msg, size_t size)
{
    const double T = p->move_duration, h = p->step_size, tn = p->t[p->n_impulses - 1];
    const double k = (T - t_acc) / T, L = p->path_length; /* paper eq. 11 */
    const double bound = 1.0 + ZTD_LIMIT_RTOL;
    const int64_t n_done = (int64_t)ceil((k * T + tn) / h - ZTD_GRID_TOL);
    double prev = 0.0;
    int64_t n;
    int i;
    for (n = 0; n <= n_done; n++) {
        char buf[2 * ZTD_MESSAGE_SIZE], who[160], n1[32], n2[32], n3[32];
        const char *what = NULL;
        double s = 0.0, sd = 0.0, sdd = 0.0, value = 0.0, limit = 0.0;
        for (i = 0; i < p->n_impulses; i++) {
            const double tau = ((double)n * h - p->t[i]) / k;
            double si, sdi, sddi;
            profile_clamped(p, tau, T, &si, &sdi, &sddi);
            s += p->A[i] * si;
            sd += p->A[i] * sdi / k;
            sdd += p->A[i] * sddi / (k * k);
        }
        if (!(s >= -ZTD_SIGN_TOL && s <= 1.0 + ZTD_SIGN_TOL)) {
            what = "leaves [0, 1]: S";
            value = s;
            limit = s < 0.0 ? 0.0 : 1.0;
        } else if (n > 0 && s < prev - ZTD_SIGN_TOL) {
            what = "runs backwards: S - S_prev";
            value = s - prev;
        } else if (sd < -ZTD_SIGN_TOL) {
            what = "runs backwards: dS/dt";
            value = sd;
        } else if (L * fabs(sd) / p->v_path_max > bound) {
            what = "breaks the path speed limit: L |dS/dt|";
            value = L * fabs(sd);
            limit = p->v_path_max;
        } else if (L * fabs(sdd) / p->a_path_max > bound) {
            what = "breaks the path acceleration limit: L |d2S/dt2|";
            value = L * fabs(sdd);
            limit = p->a_path_max;
        }
        prev = s;
        if (what != NULL) {
            name_negative(p, who, sizeof who);
            snprintf(buf, sizeof buf, "%s is refused: the shaped command %s = %s at t = %s s "
                     "(limit %s)", who, what, num(n1, value), num(n2, (double)n * h),
                     num(n3, limit));
            set_msg(msg, size, buf);
            return ZTD_ERR_NEGATIVE;
        }
    }
    return ZTD_OK;
}

ztd_status ztd_auto_t_acc(const ztd_params *p, double *t_acc, int *evals, double *peak_speed,
                          double *peak_acc, char *msg, size_t msg_size)
{
    ztd_params q = *p;
    ztd_status st;
    double v, a;
    q.t_acc_mode = ZTD_T_ACC_AUTO;
    st = validate(&q, msg, msg_size);
    if (st != ZTD_OK) {
        return st;
    }
    shaped_peaks(&q, 0.0, &v, &a);
    if (!peaks_ok(&q, v, a)) {
        char buf[ZTD_MESSAGE_SIZE], n1[32], n2[32], n3[32], n4[32], n5[32];
        snprintf(buf, sizeof buf,
                 "t_acc_mode = 1 (auto): even conventional shaping (t_acc = 0, delay %s s) "
                 "breaks a path limit: peak path speed %s m/s (v_path_max = %s), acceleration "
                 "%s m/s^2 (a_path_max = %s); plan a slower move",
                 num(n1, q.t[q.n_impulses - 1]), num(n2, v), num(n3, q.v_path_max), num(n4, a),
                 num(n5, q.a_path_max));
        set_msg(msg, msg_size, buf);
        return ZTD_ERR_LIMITS;
    }
    *peak_speed = v;
    *peak_acc = a;
    *t_acc = search_t_acc(&q, evals, peak_speed, peak_acc);
    return ZTD_OK;
}

static void scheduled_outputs(ztd_core *c)
{
    const ztd_params *p = &c->p;
    const double T = p->move_duration, k = c->k, kk = k * k, h = p->step_size;
    const double tn = p->t[p->n_impulses - 1];
    double r, g, g2, rd, rdd, s = 0.0, sd = 0.0, sdd = 0.0;
    int i;
    if (c->n == 0) {
        c->sched_j = 0;
        schedule_at(c, 0.0, &c->sched_j, &r, &g, &g2); /* sigma_0 = s_acc(0) = 0 (built-in) */
        rd = 0.0;
        rdd = 0.0;
    } else {
        double r_star;
        const double cap = c->r + c->rho;
        schedule_at(c, c->out.s, &c->sched_j, &r_star, &g, &g2);
        if (r_star > cap) {
            r = cap;
            rd = c->rho / h;
            rdd = 0.0;
        } else {
            r = r_star;
            rd = g * c->out.s_dot;
            rdd = g * c->out.s_ddot + g2 * c->out.s_dot * c->out.s_dot;
        }
    }
    for (i = 0; i < p->n_impulses; i++) {
        const double ti = p->t[i];
        const double tau = ((double)c->n * h - ti * r) / k;
        const double ci = 1.0 - ti * rd;
        double si, sdi, sddi;
        profile_clamped(p, tau, T, &si, &sdi, &sddi);
        s += p->A[i] * si;
        sd += p->A[i] * (sdi / k) * ci;
        sdd += p->A[i] * ((sddi / kk) * ci * ci - (sdi / k) * ti * rdd);
    }
    c->r = r;
    c->out.s = s;
    c->out.s_dot = sd;
    c->out.s_ddot = sdd;
    c->out.done = (double)c->n - tn * r / h >= c->kT_h - ZTD_GRID_TOL;
    if (c->out.done && c->n_done < 0) {
        c->n_done = c->n;
    }
}

static void fixed_outputs(ztd_core *c)
{
    const ztd_params *p = &c->p;
    const double T = p->move_duration, k = c->k, h = p->step_size;
    double s = 0.0, sd = 0.0, sdd = 0.0;
    int i;
    for (i = 0; i < p->n_impulses; i++) {
        /* paper eq. 12 with eq. 11: each impulse reads the compressed profile at n h - t_i */
        const double x = (double)c->n * h - p->t[i];
        const double tau = x / k;
        double si, sdi, sddi;
        profile_clamped(p, tau, T, &si, &sdi, &sddi);
        s += p->A[i] * si;
        sd += p->A[i] * sdi / k;
        sdd += p->A[i] * sddi / (k * k);
    }
    c->out.s = s;
    c->out.s_dot = sd;
    c->out.s_ddot = sdd;
    c->out.done = c->n >= c->n_done;
}

static void exact_outputs(ztd_core *c)
{
    if (c->p.n_schedule != 0) {
        scheduled_outputs(c);
    } else {
        fixed_outputs(c);
    }
}

ztd_status ztd_init(ztd_core *c, const ztd_params *p, char *msg, size_t msg_size)
{
    ztd_status st = validate(p, msg, msg_size);
    int i, mmax = 0, evals = 0;
    double tn, t_acc = p->t_acc, peak_v = 0.0, peak_a = 0.0;
    if (st != ZTD_OK) {
        return st;
    }
    if (p->t_acc_mode == ZTD_T_ACC_AUTO) { /* once per parameter set, never per step */
        st = ztd_auto_t_acc(p, &t_acc, &evals, &peak_v, &peak_a, msg, msg_size);
        if (st != ZTD_OK) {
            return st;
        }
    }
    if (most_negative(p) >= 0) { /* validate_negative made sure the proof applies */
        st = prove_signs(p, t_acc, msg, msg_size);
        if (st != ZTD_OK) {
            return st;
        }
    }
    c->p = *p;
    tn = p->t[p->n_impulses - 1];
    c->t_acc = t_acc;
    {
        /* max(0, t_N - t_acc); a pose schedule's longest impulse time is t_N max r, which
         * validate_schedule keeps below t_acc: zero delay */
        const double longest = p->n_schedule != 0 ? tn * schedule_max(p) : tn;
        c->delay = longest > t_acc ? longest - t_acc : 0.0;
    }
    c->auto_evals = evals;
    c->peak_path_speed = peak_v;
    c->peak_path_acc = peak_a;
    c->k = (p->move_duration - t_acc) / p->move_duration; /* paper eq. 11 */
    c->inv_k = 1.0 / c->k;
    for (i = 0; i < p->n_impulses; i++) {
        /* validate() bounded t_i / h (by the buffer for the streaming form, by 1e15 steps
         * otherwise), but only the streaming form needs it to fit an int */
        const double r = p->profile == ZTD_PROFILE_EXTERNAL ? p->t[i] / p->step_size : 0.0;
        const double rr = floor(r + 0.5);
        double f;
        int m;
        if (fabs(r - rr) < ZTD_GRID_TOL) {
            m = (int)rr;
            f = 0.0;
        } else {
            m = (int)floor(r);
            f = r - (double)m;
        }
        c->m[i] = m;
        if (m > mmax) {
            mmax = m;
        }
        /* Always the interval [j, j + 1], j = n - m_i - 1, at u = 1 - f_i: for f_i = 0 that is
         * the sample itself (u = 1) with a causal, one-sided curvature. */
        hermite_weights(1.0 - f, p->step_size, c->w[i]);
    }
    c->L = mmax + 2;
    if (p->profile == ZTD_PROFILE_EXTERNAL) {
        c->n_done = (int64_t)ceil((c->k * p->move_duration + tn) / p->step_size + 1.0 - ZTD_GRID_TOL);
    } else {
        c->n_done = (int64_t)ceil((c->k * p->move_duration + tn) / p->step_size - ZTD_GRID_TOL);
    }
    c->r = 1.0;
    c->r_max = 1.0;
    c->rho = 0.0;
    if (p->n_schedule != 0) {
        c->r_max = schedule_max(p);
        c->r = p->schedule_r[0];
        c->rho = p->step_size / (2.0 * tn);
        c->kT_h = c->k * p->move_duration / p->step_size;
        schedule_slopes(p, c->sched_g);
        c->n_done = -1; /* found while stepping: the end depends on the delay reached */
    }
    ztd_reset(c, 0.0);
    return ZTD_OK;
}

void ztd_reset(ztd_core *c, double s_rest)
{
    c->moving = 0;
    c->n = 0;
    c->y_rest = s_rest;
    c->out.s = s_rest;
    c->out.s_dot = 0.0;
    c->out.s_ddot = 0.0;
    c->out.tau_request = 0.0;
    c->out.done = 0;
    c->out.sample = ZTD_SAMPLE_OK;
    c->clamp_first = -2;
    c->clamp_last = -2;
    c->corrected_last = -2;
    c->hd_saved_n = -2;
    c->hd_saved = 0.0;
    c->out.sample_value = s_rest;
    c->out.sample_ds = 0.0;
}

/* The planner time announced at sample n: tau_{n+L}, clamped to T. */
static double tau_announce(const ztd_core *c)
{
    const double tau = (double)(c->n + c->p.planner_latency) * c->p.step_size * c->inv_k;
    return tau < c->p.move_duration ? tau : c->p.move_duration;
}

void ztd_start(ztd_core *c)
{
    c->moving = 1;
    c->n = 0;
    if (c->p.n_schedule != 0) {
        c->n_done = -1;
    }
    c->out.done = 0;
    c->clamp_first = -2;
    c->clamp_last = -2;
    c->corrected_last = -2;
    c->hd_saved_n = -2;
    if (c->p.profile == ZTD_PROFILE_EXTERNAL) {
        /* the held output stays until sample 0 arrives; the planner starts at tau = 0 */
        c->y_rest = c->out.s;
        c->out.tau_request = tau_announce(c);
    } else {
        exact_outputs(c);
    }
}

/* Streaming rule: store sample n (the planner at tau_n) and shape S_n; n is not advanced,
 * so a repeated call at the same n with new values only overwrites its own slot. */
static void stream_eval(ztd_core *c, double y_in, double dtau_in)
{
    const ztd_params *p = &c->p;
    const double T = p->move_duration;
    const int L = c->L;
    const int64_t n = c->n;
    const double tau_n = (double)n * p->step_size * c->inv_k;
    double s = 0.0, sd = 0.0, sdd = 0.0;
    int slot, i;
    int status = ZTD_SAMPLE_OK;
    int corrected;

    if (c->hd_saved_n == n) {
        /* sample n is evaluated again: undo what its last evaluation did to sample n - 1 */
        c->hd[(int)((n - 1) % L)] = c->hd_saved;
        c->hd_saved_n = -2;
    }
    c->out.sample_value = y_in;
    c->out.sample_ds = dtau_in;
    if (n < p->planner_latency) {
        /* no answer has arrived yet: the planner at rest at y_0 */
        if (n > 0) {
            y_in = c->y_first;
        }
        dtau_in = 0.0;
    } else if (!isfinite(y_in) || !isfinite(dtau_in)) {
        /* hold the previous sample (at n = 0 the held rest value) */
        status = ZTD_SAMPLE_NONFINITE;
        y_in = n == 0 ? c->y_rest : c->y[(int)((n - 1) % L)];
        dtau_in = 0.0;
    } else if (n == 0) {
        if (y_in < -ZTD_SAMPLE_TOL || y_in > 1.0 + ZTD_SAMPLE_TOL) {
            status = ZTD_SAMPLE_CLAMPED;
            y_in = y_in < 0.0 ? 0.0 : 1.0;
            dtau_in = 0.0;
        }
    } else {
        const double prev = c->y[(int)((n - 1) % L)];
        if (y_in < c->y_first - ZTD_SAMPLE_TOL || y_in > 1.0 + ZTD_SAMPLE_TOL ||
            y_in < prev - ZTD_SAMPLE_TOL) {
            /* keep S monotonic and inside [0, 1]: the planner stands at the clamped value */
            status = ZTD_SAMPLE_CLAMPED;
            y_in = y_in < prev ? prev : (y_in > 1.0 ? 1.0 : y_in);
            dtau_in = 0.0;
        }
    }
    /* a run of clamped samples is reported once, at its first sample; re-evaluating the
     * same sample (ztd_sample, then ztd_step) gives the same answer */
    if (status == ZTD_SAMPLE_CLAMPED) {
        if (c->clamp_last != n) {
            if (c->clamp_last != n - 1) {
                c->clamp_first = n;
            }
            c->clamp_last = n;
        }
        if (c->clamp_first != n) {
            status = ZTD_SAMPLE_HELD;
        }
    } else if (c->clamp_last == n) {
        c->clamp_last = -2; /* the new answer for sample n needs no clamp */
    }
    c->out.sample = status;
    corrected = status != ZTD_SAMPLE_OK;

    if (n == 0) {
        /* samples before the start are the planner at rest: y_m = y_0, d_m = 0 */
        for (i = 0; i < L; i++) {
            c->y[i] = y_in;
            c->hd[i] = 0.0;
        }
        c->y_first = y_in;
    }
    slot = (int)(n % L);
    c->y[slot] = y_in;
    /* h times the compressed slope; the planner is at rest once tau reaches T */
    c->hd[slot] = p->step_size * ((tau_n >= T ? 0.0 : dtau_in) * c->inv_k);
    if (n > 0) {
        /* around a corrected sample (slope 0) limit the neighbours' slopes to 3 times the
         * rise of their interval (Fritsch-Carlson), so that the Hermite pieces stay
         * monotonic; a planner that needs no correction is not touched */
        const int prev = (int)((n - 1) % L);
        const double bound = 3.0 * (c->y[slot] - c->y[prev]);
        if (corrected) {
            c->hd_saved = c->hd[prev];
            c->hd_saved_n = n;
            if (c->hd[prev] > bound) {
                c->hd[prev] = bound;
            }
            c->corrected_last = n;
        } else {
            if (c->corrected_last == n) {
                c->corrected_last = -2;
            }
            if (c->corrected_last == n - 1 && c->hd[slot] > bound) {
                c->hd[slot] = bound;
            }
        }
    } else {
        c->corrected_last = corrected ? 0 : -2;
    }

    for (i = 0; i < p->n_impulses; i++) {
        const int64_t j = n - c->m[i] - 1;
        /* j >= n - m_N - 1 > -L, so j + L is a valid non-negative slot index */
        const int s0 = (int)((j + L) % L);
        const int s1 = s0 + 1 == L ? 0 : s0 + 1;
        const double *w = c->w[i];
        const double y0 = c->y[s0], d0 = c->hd[s0], y1 = c->y[s1], d1 = c->hd[s1];
        const double a = p->A[i];
        s += a * (w[0] * y0 + w[1] * d0 + w[2] * y1 + w[3] * d1);
        sd += a * (w[4] * y0 + w[5] * d0 + w[6] * y1 + w[7] * d1);
        sdd += a * (w[8] * y0 + w[9] * d0 + w[10] * y1 + w[11] * d1);
    }
    c->out.s = s;
    c->out.s_dot = sd;
    c->out.s_ddot = sdd;
    c->out.done = n >= c->n_done;
}

void ztd_sample(ztd_core *c, double s_planner, double s_dot_planner)
{
    if (c->moving && c->p.profile == ZTD_PROFILE_EXTERNAL) {
        stream_eval(c, s_planner, s_dot_planner);
    }
}

void ztd_step(ztd_core *c, double s_planner, double s_dot_planner)
{
    if (!c->moving) {
        return; /* at rest: outputs hold */
    }
    if (c->p.profile == ZTD_PROFILE_EXTERNAL) {
        stream_eval(c, s_planner, s_dot_planner);
        c->n += 1;
        c->out.tau_request = tau_announce(c); /* planner clock at 1/k, L steps ahead */
    } else {
        c->n += 1;
        exact_outputs(c);
    }
}
