/* The zero-time-delay shaper FMU over the C core (variables: zts_fmu/fmu/shaper.py).
 *
 * A move starts at the communication point t_n0 where start is true and was false at the
 * previous one; before the first step start counts as false, so start = true at t = 0
 * (its default) starts the move at t = 0. A rising edge while a move is still running is
 * ignored with a warning (a drive does not jump back to the start of a path mid-move).
 * The output at t_n0 + j h is S_j:
 *   built-in profile (1, 2): the exact rule; outputs depend on the state only (S_0 is the
 *     rest value 0, so the edge at t_n0 changes nothing there);
 *   external planner (0): the streaming rule as the clock-driven block does it. At each
 *     t_n the importer reads tau_request (state only), evaluates the planner there and sets
 *     s_planner, s_dot_planner; s, s_dot, s_ddot and done then follow from that sample at
 *     the same t_n (direct feedthrough), and doStep commits it. With planner_latency L the
 *     sample consumed at t_n0 + j h is the answer to the tau_request of L steps before.
 *     A planner sample that is not finite is an error; one outside [s_0 - 1e-9, 1 + 1e-9]
 *     or running backwards by more than 1e-9 is clamped, with a warning.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_model.h"

static void copy_outputs(ModelState *s)
{
    const ztd_output *o = &s->priv.core.out;
    s->v.s = o->s;
    s->v.s_dot = o->s_dot;
    s->v.s_ddot = o->s_ddot;
    s->v.tau_request = o->tau_request;
    s->v.done = o->done;
    s->v.t_acc_used = s->priv.core.t_acc;
    s->v.delay = s->priv.core.delay;
}

/* Amplitudes whose sum is off by at most this are divided by their sum, with a warning
 * (AMPLITUDE_NORMALISE_TOL in zts_fmu/fmu/shaper.py): four-digit hand-typed amplitudes
 * are off by far less; a larger gap is a wrong value, refused with the sum found. */
#define SHAPER_NORMALISE_TOL 1e-3

/* Shortest %.15g..%.17g text that reads back as v. */
static void num(char *buf, size_t size, double v);

/* Sum of the first n amplitudes if they are all finite and n is in range; else NAN. */
static double amplitude_sum(const ModelVars *v)
{
    double sum = 0.0;
    int i;
    if (v->n_impulses < 1 || v->n_impulses > ZTD_MAX_IMPULSES) {
        return NAN;
    }
    for (i = 0; i < v->n_impulses; i++) {
        if (!isfinite(v->A[i])) {
            return NAN;
        }
        sum += v->A[i];
    }
    return sum;
}

int model_initialize(ModelState *s, char *msg, size_t size)
{
    ModelVars *v = &s->v;
    ztd_params p;
    double sum = amplitude_sum(v);
    int i, normalise = 0;
    if (isfinite(sum) && fabs(sum - 1.0) > ZTD_AMPLITUDE_SUM_TOL) {
        char a[32];
        num(a, sizeof a, sum);
        if (fabs(sum - 1.0) > SHAPER_NORMALISE_TOL) {
            snprintf(msg, size,
                     "amplitudes A_1..A_%d sum to %s, not 1: correct them (a sum within %g "
                     "of 1 is normalised), or divide each by %s",
                     v->n_impulses, a, SHAPER_NORMALISE_TOL, a);
            return -1;
        }
        normalise = 1;
        s->step_status = FMU_STEP_WARNING;
        snprintf(s->step_message, sizeof s->step_message,
                 "amplitudes A_1..A_%d sum to %s, not 1: each is divided by the sum "
                 "(tolerance %g)", v->n_impulses, a, SHAPER_NORMALISE_TOL);
    }
    memset(&p, 0, sizeof p);
    p.step_size = v->step_size;
    p.t_acc = v->t_acc;
    p.move_duration = v->move_duration;
    p.ramp_fraction = v->ramp_fraction;
    p.profile = v->profile;
    p.n_impulses = v->n_impulses;
    p.planner_latency = v->planner_latency;
    for (i = 0; i < ZTD_MAX_IMPULSES; i++) {
        p.A[i] = normalise && i < v->n_impulses ? v->A[i] / sum : v->A[i];
        p.t[i] = v->t[i];
    }
    p.n_schedule = v->n_schedule; /* the pose schedule (docs/ztd-scheduled.md) */
    for (i = 0; i < ZTD_MAX_SCHEDULE; i++) {
        p.schedule_s[i] = v->schedule_s[i];
        p.schedule_r[i] = v->schedule_r[i];
    }
    p.t_acc_mode = v->t_acc_mode; /* t_acc "auto": the search runs in ztd_init */
    p.path_length = v->path_length;
    p.v_path_max = v->v_path_max;
    p.a_path_max = v->a_path_max;
    if (ztd_init(&s->priv.core, &p, msg, size) != ZTD_OK) {
        return -1;
    }
    /* at rest: the built-in profiles start at 0, an external planner where it stands now */
    ztd_reset(&s->priv.core, p.profile == ZTD_PROFILE_EXTERNAL ? v->s_planner : 0.0);
    s->priv.prev_start = 0;
    s->priv.edge_taken = 0;
    s->priv.edge_ignored = 0;
    model_update_outputs(s);
    return 0;
}

double model_step_size(const ModelState *s)
{
    return s->priv.core.p.step_size;
}

void model_update_outputs(ModelState *s)
{
    ztd_core *c = &s->priv.core;
    if (s->v.start && !s->priv.prev_start && !s->priv.edge_taken && !s->priv.edge_ignored) {
        if (c->moving && !c->out.done) {
            s->priv.edge_ignored = 1; /* reported by the next doStep */
        } else {
            ztd_start(c);
            s->priv.edge_taken = 1;
        }
    }
    /* With planner_latency L >= 1 the input held over a step is the answer already
     * consumed; the answer for this sample arrives when the importer sets s_planner (a
     * Jacobi importer reads outputs before that, and gets the committed sample). */
    if (c->p.planner_latency == 0 || s->inputs_set) {
        ztd_sample(c, s->v.s_planner, s->v.s_dot_planner); /* streaming form only */
    }
    copy_outputs(s);
}

/* The shortest of %.15g..%.17g that reads back as v (as the core's messages). */
static void num(char *buf, size_t size, double v)
{
    int prec;
    for (prec = 15; prec <= 17; prec++) {
        snprintf(buf, size, "%.*g", prec, v);
        if (prec == 17 || strtod(buf, NULL) == v) {
            return;
        }
    }
}

static void report(ModelState *s, int status, const char *text)
{
    char t[32];
    if (status <= s->step_status) {
        return; /* keep the first, most severe message of the step */
    }
    num(t, sizeof t, s->t0 + (double)s->n * s->priv.core.p.step_size);
    s->step_status = status;
    snprintf(s->step_message, sizeof s->step_message, "t = %s s (step %lld): %s", t,
             (long long)s->n, text);
}

/* After ztd_step: what the sample just consumed (index n) looked like. */
static void check_step(ModelState *s, int64_t n)
{
    const ztd_core *c = &s->priv.core;
    char text[FMU_MESSAGE_SIZE], a[32], b[32];
    if (c->moving && c->p.profile == ZTD_PROFILE_EXTERNAL) {
        if (c->out.sample == ZTD_SAMPLE_NONFINITE) {
            num(a, sizeof a, c->out.sample_value);
            num(b, sizeof b, c->out.sample_ds);
            snprintf(text, sizeof text,
                     "s_planner = %s, s_dot_planner = %s: the planner's answer must be finite",
                     a, b);
            report(s, FMU_STEP_ERROR, text);
        } else if (c->out.sample == ZTD_SAMPLE_CLAMPED) {
            num(a, sizeof a, c->out.sample_value);
            num(b, sizeof b, c->y[(int)(n % c->L)]);
            snprintf(text, sizeof text,
                     "s_planner = %s is outside [s_0 - 1e-9, 1 + 1e-9] or runs backwards by "
                     "more than 1e-9; clamped to %s",
                     a, b);
            report(s, FMU_STEP_WARNING, text);
        }
    }
    if (s->priv.edge_ignored) {
        snprintf(text, sizeof text,
                 "start rose again while the move is still running: the edge is ignored");
        report(s, FMU_STEP_WARNING, text);
    }
}

void model_do_step(ModelState *s)
{
    const int64_t n = s->priv.core.n;
    model_update_outputs(s); /* the edge and the sample of t_n, from the held inputs */
    s->priv.prev_start = s->v.start != 0;
    s->priv.edge_taken = 0;
    ztd_step(&s->priv.core, s->v.s_planner, s->v.s_dot_planner);
    check_step(s, n);
    s->priv.edge_ignored = 0;
    copy_outputs(s); /* streaming: s is refreshed from the next sample when it is read */
}

static int flag(int v)
{
    return v == 0 || v == 1;
}

static int sample_index(int64_t k, int64_t n)
{
    return k == -2 || (k >= 0 && k <= n);
}

/* The first field of c that ztd_init derives from the parameters (or copies from them)
 * and that differs from r, the core initialised anew from the same parameters; NULL if
 * none. The running fields are checked apart. */
static const char *derived_mismatch(const ztd_core *c, const ztd_core *r)
{
    int i, j;
#define ZTD_SAME(f)            \
    if (!(c->f == r->f)) {     \
        return #f;             \
    }
    ZTD_SAME(p.step_size) ZTD_SAME(p.t_acc) ZTD_SAME(p.move_duration)
    ZTD_SAME(p.ramp_fraction) ZTD_SAME(p.profile) ZTD_SAME(p.n_impulses)
    ZTD_SAME(p.planner_latency) ZTD_SAME(p.t_acc_mode) ZTD_SAME(p.path_length)
    ZTD_SAME(p.v_path_max) ZTD_SAME(p.a_path_max) ZTD_SAME(p.n_schedule)
    ZTD_SAME(k) ZTD_SAME(inv_k) ZTD_SAME(L) ZTD_SAME(t_acc) ZTD_SAME(delay)
    ZTD_SAME(auto_evals) ZTD_SAME(peak_path_speed) ZTD_SAME(peak_path_acc)
    ZTD_SAME(r_max) ZTD_SAME(rho)
    for (i = 0; i < ZTD_MAX_IMPULSES; i++) {
        ZTD_SAME(p.A[i]) ZTD_SAME(p.t[i]) ZTD_SAME(m[i])
        for (j = 0; j < 12; j++) {
            ZTD_SAME(w[i][j])
        }
    }
    for (i = 0; i < ZTD_MAX_SCHEDULE; i++) {
        ZTD_SAME(p.schedule_s[i]) ZTD_SAME(p.schedule_r[i])
    }
    if (c->p.n_schedule != 0) { /* set by ztd_init only for a schedule */
        ZTD_SAME(kT_h)
        for (i = 0; i < c->p.n_schedule; i++) {
            ZTD_SAME(sched_g[i])
        }
    } else {
        ZTD_SAME(n_done) /* a schedule finds its done step while stepping */
    }
#undef ZTD_SAME
    return NULL;
}

/* The extremes of the Hermite piece between samples (y0, hd0) and (y1, hd1) on [0, 1]
 * (hd: the slope scaled to the sample spacing, as the core stores it). */
static void piece_range(double y0, double d0, double y1, double d1, double *lo, double *hi)
{
    /* p'(u) = a u^2 + b u + c */
    const double a = 6.0 * (y0 - y1) + 3.0 * d0 + 3.0 * d1;
    const double b = -6.0 * (y0 - y1) - 4.0 * d0 - 2.0 * d1;
    const double c = d0;
    double roots[2];
    int n = 0, i;
    *lo = y0 < y1 ? y0 : y1;
    *hi = y0 < y1 ? y1 : y0;
    if (fabs(a) > 1e-300) {
        const double disc = b * b - 4.0 * a * c;
        if (disc >= 0.0) {
            roots[n++] = (-b + sqrt(disc)) / (2.0 * a);
            roots[n++] = (-b - sqrt(disc)) / (2.0 * a);
        }
    } else if (fabs(b) > 1e-300) {
        roots[n++] = -c / b;
    }
    for (i = 0; i < n; i++) {
        const double u = roots[i];
        if (u > 0.0 && u < 1.0) {
            const double u2 = u * u, u3 = u2 * u;
            const double p = (2 * u3 - 3 * u2 + 1) * y0 + (u3 - 2 * u2 + u) * d0 +
                             (-2 * u3 + 3 * u2) * y1 + (u3 - u2) * d1;
            *lo = p < *lo ? p : *lo;
            *hi = p > *hi ? p : *hi;
        }
    }
}

/* The content of a running state within the model's range: the planner samples in
 * [s_0 - 1e-9, 1 + 1e-9] with s_0 the move's first sample, every Hermite piece between
 * them too, and the output s inside what the shaper can make of them (a positive shaper
 * stays inside; impulses of any sign widen the range by their negative sum). */
static int check_ranges(const ModelState *s, char *msg, size_t size)
{
    const ztd_core *c = &s->priv.core;
    const double tol = ZTD_SAMPLE_TOL;
    double neg = 0.0, lo = 0.0 - tol, hi = 1.0 + tol, widen;
    int64_t m, first;
    int i;
    for (i = 0; i < c->p.n_impulses; i++) {
        neg += c->p.A[i] < 0.0 ? -c->p.A[i] : 0.0;
    }
    if (c->p.profile == ZTD_PROFILE_EXTERNAL && c->moving && c->n > 0) {
        if (!(c->y_first >= -tol && c->y_first <= 1.0 + tol)) {
            snprintf(msg, size, "first planner sample s_0 = %.17g is outside [-1e-9, 1 + 1e-9] "
                     "(field y_first)", c->y_first);
            return -1;
        }
        lo = c->y_first - tol;
        first = c->n - c->L + 1 > 0 ? c->n - c->L + 1 : 0;
        for (m = first; m < c->n; m++) {
            const int k = (int)(m % c->L);
            double plo, phi;
            if (!(c->y[k] >= lo && c->y[k] <= hi)) {
                snprintf(msg, size, "planner sample %lld, s = %.17g, is outside [s_0 - 1e-9, "
                         "1 + 1e-9] = [%.17g, %.17g] (field y[%d])", (long long)m, c->y[k],
                         lo, hi, k);
                return -1;
            }
            if (m == first) {
                continue;
            }
            piece_range(c->y[(int)((m - 1) % c->L)], c->hd[(int)((m - 1) % c->L)], c->y[k],
                        c->hd[k], &plo, &phi);
            if (!(plo >= lo - tol && phi <= hi + tol)) {
                snprintf(msg, size, "the planner's slopes at samples %lld and %lld take s to "
                         "[%.17g, %.17g], outside [s_0 - 1e-9, 1 + 1e-9] (field hd[%d])",
                         (long long)(m - 1), (long long)m, plo, phi, k);
                return -1;
            }
        }
    } else if (c->p.profile == ZTD_PROFILE_EXTERNAL && !c->moving) {
        lo = (c->y_rest < 0.0 ? c->y_rest : 0.0) - tol; /* at rest where the planner held it */
        hi = (c->y_rest > 1.0 ? c->y_rest : 1.0) + tol;
    }
    widen = neg * (hi - lo);
    if (!(c->out.s >= lo - widen && c->out.s <= hi + widen && s->v.s >= lo - widen &&
          s->v.s <= hi + widen)) {
        snprintf(msg, size, "output s = %.17g (held %.17g) is outside the range the shaper "
                 "makes, [%.17g, %.17g] (field s)", s->v.s, c->out.s, lo - widen, hi + widen);
        return -1;
    }
    return 0;
}

int model_check_state(const ModelState *s, int initialised, ModelState *scratch, char *msg,
                      size_t size)
{
    const ztd_core *c = &s->priv.core, *r = &scratch->priv.core;
    char why[FMU_MESSAGE_SIZE];
    const char *bad;
    int i;
    if (!initialised) {
        return 0; /* the parameters are checked when initialisation ends */
    }
    memset(scratch, 0, sizeof *scratch);
    scratch->v = s->v;
    if (model_initialize(scratch, why, sizeof why) != 0) {
        snprintf(msg, size, "its parameters are invalid: %s", why);
        return -1;
    }
    /* what ztd_init derives from the parameters must be what they give now; the first
     * field that differs is named */
    bad = derived_mismatch(c, r);
    if (bad != NULL) {
        snprintf(msg, size, "the shaper's derived state does not match its parameters "
                 "(field %s)", bad);
        return -1;
    }
    /* the pose schedule's running fields (docs/ztd-scheduled.md) */
    if (c->p.n_schedule != 0) {
        double lo = c->p.schedule_r[0], hi = c->p.schedule_r[0];
        for (i = 1; i < c->p.n_schedule; i++) {
            lo = c->p.schedule_r[i] < lo ? c->p.schedule_r[i] : lo;
            hi = c->p.schedule_r[i] > hi ? c->p.schedule_r[i] : hi;
        }
        if (!(isfinite(c->r) && c->r >= lo * (1.0 - 1e-12) && c->r <= hi * (1.0 + 1e-12))) {
            snprintf(msg, size, "schedule time scale r = %.17g is outside the schedule's "
                     "ratios [%.17g, %.17g]", c->r, lo, hi);
            return -1;
        }
        if (c->sched_j < 0 || c->sched_j > c->p.n_schedule - 2) {
            snprintf(msg, size, "schedule piece sched_j = %d is not in 0..%d", c->sched_j,
                     c->p.n_schedule - 2);
            return -1;
        }
        if (!(c->n_done == -1 || (c->n_done >= 0 && c->n_done <= c->n))) {
            snprintf(msg, size, "scheduled done step n_done = %lld is neither -1 (not yet) nor "
                     "a step reached (0..%lld)", (long long)c->n_done, (long long)c->n);
            return -1;
        }
    } else if (c->r != 1.0) {
        snprintf(msg, size, "time scale r = %.17g of the fixed shaper is not 1", c->r);
        return -1;
    }
    if (s->v.t_acc_used != c->t_acc || s->v.delay != c->delay) {
        snprintf(msg, size, "output t_acc_used = %.17g s or delay = %.17g s is not the "
                 "shaper's (%.17g s, %.17g s)", s->v.t_acc_used, s->v.delay, c->t_acc,
                 c->delay);
        return -1;
    }
    /* the running fields: flags, indices into the ring buffer, finite samples */
    if (!flag(c->moving) || !flag(c->out.done) || c->out.sample < ZTD_SAMPLE_OK ||
        c->out.sample > ZTD_SAMPLE_HELD || !flag(s->priv.prev_start) ||
        !flag(s->priv.edge_taken) || !flag(s->priv.edge_ignored)) {
        snprintf(msg, size, "a flag of the shaper is out of range (field moving, done, "
                 "sample, prev_start, edge_taken or edge_ignored)");
        return -1;
    }
    if (c->n < 0 || (double)c->n > 1e15 || !sample_index(c->clamp_first, c->n) ||
        !sample_index(c->clamp_last, c->n) || !sample_index(c->corrected_last, c->n) ||
        !sample_index(c->hd_saved_n, c->n)) {
        snprintf(msg, size, "sample index n = %lld (or a clamp index) is out of range",
                 (long long)c->n);
        return -1;
    }
    for (i = 0; i < c->L; i++) {
        if (!isfinite(c->y[i]) || !isfinite(c->hd[i])) {
            snprintf(msg, size, "planner sample %d in the buffer is not finite (field y[%d] "
                     "or hd[%d])", i, i, i);
            return -1;
        }
    }
    if (!isfinite(c->y_rest) || !isfinite(c->y_first) || !isfinite(c->hd_saved) ||
        !isfinite(c->out.s) || !isfinite(c->out.s_dot) || !isfinite(c->out.s_ddot) ||
        !isfinite(c->out.tau_request) || !isfinite(s->v.s) || !isfinite(s->v.s_dot) ||
        !isfinite(s->v.s_ddot) || !isfinite(s->v.tau_request)) {
        snprintf(msg, size, "an output or a held value of the shaper is not finite (field "
                 "s, s_dot, s_ddot, tau_request, y_rest, y_first or hd_saved)");
        return -1;
    }
    return check_ranges(s, msg, size);
}
