/* The joint-map FMU: S -> pose on the path -> q(S) by closed-form IK (zts_fmu/c/ik_spherical.c),
 * outputs q_ref = q(S) - q(0) and v_ff = J(q)^-1 (dp/dS, w) dS/dt (feedthrough; the state is
 * the last solution, which keeps the branch and seeds the next pose). q(0) is the IK's own
 * solution at S = 0 from q_start (equal to it to rounding), so q_ref starts at exactly 0
 * and a plant about its start pose starts at rest. The same path map and
 * IK as the Python co-simulation (cosim.experiment.adapters.PathIk), held to it by the tests.
 * Outside [0, 1] S is clamped (the move is at rest there). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_model.h"

/* Position p and dp/dS of the path at S in [0, 1] (zts_fmu.motion.paths.Path.positions). */
static void path_at(double S, double p[3], double dp[3])
{
    const double ell = S * JM_LENGTH;
    int k = 0;
    while (k + 1 < JM_N_PIECES && JM_PATH[k + 1].start <= ell) {
        k++;
    }
    const jm_piece *pc = &JM_PATH[k];
    double l = ell - (JM_N_PIECES > 1 ? pc->start : 0.0);
    if (l < 0.0) l = 0.0;
    if (l > pc->length) l = pc->length;
    for (int i = 0; i < 3; i++) {
        if (pc->kind == JM_LINE) {
            p[i] = pc->a[i] + l * pc->u[i];
            dp[i] = JM_LENGTH * pc->u[i];
        } else {
            const double th = l / pc->r;
            p[i] = pc->c[i] + pc->r * (cos(th) * pc->e1[i] + sin(th) * pc->e2[i]);
            dp[i] = JM_LENGTH * (-sin(th) * pc->e1[i] + cos(th) * pc->e2[i]);
        }
    }
}

/* R(S) = Rot(w / |w|, |w| S) R0 (the path's slerp, by Rodrigues as PathIk computes it). */
static void rotation_at(double S, double R[9])
{
    const double wn = sqrt(JM_W[0] * JM_W[0] + JM_W[1] * JM_W[1] + JM_W[2] * JM_W[2]);
    const double th = wn * S;
    if (wn == 0.0 || th == 0.0) {
        memcpy(R, JM_R0, 9 * sizeof(double));
        return;
    }
    const double x = JM_W[0] / wn, y = JM_W[1] / wn, z = JM_W[2] / wn;
    const double K[9] = {0, -z, y, z, 0, -x, -y, x, 0};
    double KK[9], T[9];
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            KK[3 * r + c] = K[3 * r] * K[c] + K[3 * r + 1] * K[3 + c] + K[3 * r + 2] * K[6 + c];
        }
    }
    const double s = sin(th), v = 1.0 - cos(th);
    for (int i = 0; i < 9; i++) {
        T[i] = (i % 4 == 0 ? 1.0 : 0.0) + s * K[i] + v * KK[i];
    }
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            R[3 * r + c] = T[3 * r] * JM_R0[c] + T[3 * r + 1] * JM_R0[3 + c] + T[3 * r + 2] * JM_R0[6 + c];
        }
    }
}

static void outputs(ModelState *s)
{
    ModelVars *v = &s->v;
    ModelPrivate *m = &s->priv;
    double x = v->s_in;
    if (x < 0.0) x = 0.0;
    if (x > 1.0) x = 1.0;
    double p[3], dp[3], R[9], q[IK_NJ];
    path_at(x, p, dp);
    rotation_at(x, R);
    const int code = ik_sw_solve(&JM_ROBOT, p, R, m->have_q ? m->q : JM_Q_START, m->labels, q);
    if (code != IK_OK) { /* the exporter checked the path: this is a pose off it */
        m->error = code;
        m->error_s = x;
        return; /* the outputs keep the last solution's */
    }
    memcpy(m->q, q, sizeof q);
    m->have_q = 1;
    for (int j = 0; j < IK_NJ; j++) {
        v->q_ref[j] = q[j] - m->q_zero[j];
    }
    const double sd = v->s_dot_in;
    if (sd == 0.0) {
        for (int j = 0; j < IK_NJ; j++) {
            v->v_ff[j] = 0.0;
        }
        return;
    }
    double J[36], twist[6], qd[IK_NJ];
    ik_chain_jacobian(&JM_ROBOT.chain, q, J);
    for (int i = 0; i < 3; i++) {
        twist[i] = dp[i] * sd;
        twist[3 + i] = JM_W[i] * sd;
    }
    if (ik_solve6(J, twist, qd) != 0) {
        m->error = IK_WRIST_SINGULAR;
        m->error_s = x;
        return;
    }
    for (int j = 0; j < IK_NJ; j++) {
        v->v_ff[j] = qd[j];
    }
}

int model_initialize(ModelState *s, char *msg, size_t size)
{
    if (!(isfinite(s->v.step_size) && s->v.step_size > 0.0)) {
        snprintf(msg, size, "step_size = %g s: it must be finite and > 0", s->v.step_size);
        return -1;
    }
    memset(&s->priv, 0, sizeof s->priv);
    s->priv.labels[0] = s->priv.labels[1] = s->priv.labels[2] = 1.0;
    double p[3], dp[3], R[9];
    path_at(0.0, p, dp);
    rotation_at(0.0, R);
    const int code = ik_sw_solve(&JM_ROBOT, p, R, JM_Q_START, s->priv.labels, s->priv.q_zero);
    if (code != IK_OK) {
        snprintf(msg, size, "the path's start pose has no inverse kinematics (code %d)", code);
        return -1;
    }
    outputs(s);
    if (s->priv.error) {
        snprintf(msg, size, "the path's pose at S = %g has no inverse kinematics (code %d)",
                 s->priv.error_s, s->priv.error);
        return -1;
    }
    return 0;
}

double model_step_size(const ModelState *s)
{
    return s->v.step_size;
}

static void report(ModelState *s)
{
    static const char *why[] = {"", "out of reach", "at a shoulder singularity",
                                "at a wrist singularity"};
    if (s->priv.error) {
        s->step_status = FMU_STEP_ERROR;
        snprintf(s->step_message, sizeof s->step_message,
                 "the pose at S = %.17g is %s: the joint setpoints are held",
                 s->priv.error_s, why[s->priv.error & 3]);
        s->priv.error = 0;
    }
}

void model_do_step(ModelState *s)
{
    report(s); /* a pose that failed since the last step (its outputs were held) */
    outputs(s);
    report(s);
}

void model_update_outputs(ModelState *s)
{
    outputs(s);
}

int model_check_state(const ModelState *s, int initialised, ModelState *scratch, char *msg,
                      size_t size)
{
    if (!initialised) {
        return 0;
    }
    memset(scratch, 0, sizeof *scratch);
    scratch->v = s->v;
    if (model_initialize(scratch, msg, size) != 0) {
        return -1;
    }
    if (!isfinite(s->v.s_in) || !isfinite(s->v.s_dot_in)) {
        snprintf(msg, size, "state: inputs s = %g, s_dot = %g are not finite", s->v.s_in,
                 s->v.s_dot_in);
        return -1;
    }
    const ModelPrivate *m = &s->priv;
    if (memcmp(m->q_zero, scratch->priv.q_zero, sizeof m->q_zero) != 0) {
        snprintf(msg, size, "state: q(0) is not the start pose's inverse kinematics");
        return -1;
    }
    for (int i = 0; i < 3; i++) {
        if (m->labels[i] != 1.0 && m->labels[i] != -1.0) {
            snprintf(msg, size, "state: branch label %d = %g is not +-1", i, m->labels[i]);
            return -1;
        }
    }
    for (int j = 0; j < IK_NJ; j++) {
        if (!isfinite(m->q[j])) {
            snprintf(msg, size, "state: joint %d = %g is not finite", j + 1, m->q[j]);
            return -1;
        }
    }
    if (m->have_q != 0 && m->have_q != 1) {
        snprintf(msg, size, "state: have_q = %d is not 0 or 1", m->have_q);
        return -1;
    }
    return 0;
}
