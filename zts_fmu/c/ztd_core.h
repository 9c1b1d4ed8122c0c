/* The fixed-step zero-time-delay shaper: a plain C99 core with no FMI types.
 *
 * It implements the rule every zts implementation shares (docs/ztd-discrete.md):
 *
 *   compression (paper eq. 11):  k = (T - t_acc) / T,  s_acc(x) = s(min(max(x / k, 0), T))
 *   shaping     (paper eq. 12):  S_n = sum_i A_i s_acc(n h - t_i)   (and its two derivatives)
 *
 * in two forms:
 *   - exact (optionally pose-scheduled, docs/ztd-scheduled.md: impulse times r_n t_i with
 *     r_n following a table r(sigma) at the previous output): a built-in rest-to-rest profile (quintic or trapezoid) evaluated at every
 *     impulse's exact time;
 *   - streaming (profile ZTD_PROFILE_EXTERNAL): the core drives an external planner's clock.
 *     It asks for the sample at planner time tau_m = m h / k (out.tau_request), keeps the
 *     samples in a fixed ring buffer and shapes them with per-impulse cubic Hermite weights.
 *
 * Usage from controller code (no heap, no FMI):
 *
 *   ztd_params p;  ztd_default_params(&p);  ... fill p ...
 *   static ztd_core core;                     // large: keep it static or in a pool
 *   char msg[ZTD_MESSAGE_SIZE];
 *   if (ztd_init(&core, &p, msg, sizeof msg) != ZTD_OK) { report(msg); }
 *   ztd_start(&core);                         // a move begins at this sample
 *   every cycle: ztd_step(&core, s_planner, s_dot_planner);  use core.out.s, ...
 *
 * Exact form: after ztd_start the outputs are S_0; the k-th ztd_step gives S_k.
 * Streaming form: after ztd_start the outputs are still the rest value and
 * out.tau_request = tau_L; the k-th ztd_step consumes sample k-1 and gives S_{k-1}.
 * With planner_latency L = 0 sample k-1 is the planner evaluated at the tau_request read
 * before the call; with L > 0 it is the answer to the tau_request read L calls earlier
 * (a Jacobi importer, L = 1), and the calls before the first answer take the planner at
 * rest (the first call's input, slope 0).
 *
 * Nothing here allocates, and ztd_step never fails: the parameters are checked once in
 * ztd_init, and a planner sample that a drive cannot take as it comes (not finite, out of
 * [s_0, 1], running backwards) is held or clamped, with out.sample saying which
 * (docs/ztd-discrete.md); the caller decides whether that is a warning or an error.
 */
#ifndef ZTD_CORE_H
#define ZTD_CORE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Most impulses a shaper may have (a product of three 3-impulse shapers has 27). */
#define ZTD_MAX_IMPULSES 32

/* Ring buffer length of the streaming form: m_N + 2 <= ZTD_MAX_BUFFER, m_N = floor(t_N / h),
 * so t_N may reach 4.09 s at h = 1 ms. */
#define ZTD_MAX_BUFFER 4096

/* Size of the message buffer ztd_init fills on an error, including the terminating NUL. */
#define ZTD_MESSAGE_SIZE 256

/* Largest planner latency [steps] (as zts_fmu.blocks.ztd.MAX_PLANNER_LATENCY). */
#define ZTD_MAX_LATENCY 1000000

/* Slack on the planner's samples before they count as out of range or backwards [1]. */
#define ZTD_SAMPLE_TOL 1e-9

/* Most knots of a pose schedule (as zts_fmu.blocks.scheduling.MAX_SCHEDULE). */
#define ZTD_MAX_SCHEDULE 64

/* Tolerance on sum A_i = 1 (as zts_fmu.shaping.shaper.AMPLITUDE_SUM_TOL). */
#define ZTD_AMPLITUDE_SUM_TOL 1e-12

/* The t_acc search of t_acc_mode = ZTD_T_ACC_AUTO, the same as zts_fmu.motion.limits.largest_t_acc
 * with its defaults (scan, tol, min_compressed_steps; min_samples of shaped_command_report;
 * LIMIT_RTOL), so that both find the same t_acc bit for bit (docs/ztd-discrete.md). */
#define ZTD_AUTO_SCAN 32          /* equal steps of t_acc over [0, T - 10 h] */
#define ZTD_AUTO_TOL 1e-4         /* bisection tolerance [s] */
#define ZTD_AUTO_MIN_STEPS 10     /* the compressed move keeps at least 10 steps */
#define ZTD_AUTO_MIN_SAMPLES 400  /* a candidate is checked on min(h, k T / 400) */
#define ZTD_LIMIT_RTOL 1e-6       /* a peak up to (1 + 1e-6) x its limit holds it */
#define ZTD_AUTO_MAX_SAMPLES 1e7  /* most samples one candidate may need (ztd_init's time) */

/* Negative amplitudes (negative-impulse shapers, the any-sign settle design) are taken only
 * with a proof made in ztd_init: with a built-in profile, a fixed shaper and a given t_acc,
 * every sample S_n, n = 0 .. n_done, of the shaped command at step h (what a drive receives)
 * is checked: S_n in [-tol, 1 + tol], S_n >= S_{n-1} - tol and dS/dt >= -tol (never
 * backwards), and L |dS/dt| <= v_path_max, L |d2S/dt2| <= a_path_max (both limits must be
 * given, each with ZTD_LIMIT_RTOL). The same check as zts_fmu.blocks.sign_proof. */
#define ZTD_SIGN_TOL 1e-9

typedef enum {
    ZTD_T_ACC_FIXED = 0, /* t_acc as given, 0 <= t_acc < move_duration */
    ZTD_T_ACC_AUTO = 1   /* the largest t_acc whose shaped command keeps the path limits */
} ztd_t_acc_mode;

typedef enum {
    ZTD_PROFILE_EXTERNAL = 0, /* streaming: samples of an external planner */
    ZTD_PROFILE_QUINTIC = 1,  /* s = 10u^3 - 15u^4 + 6u^5, u = tau / T */
    ZTD_PROFILE_TRAPEZOID = 2 /* ramps of ramp_fraction * T at both ends */
} ztd_profile;

typedef enum {
    ZTD_OK = 0,
    ZTD_ERR_STEP_SIZE,     /* step_size not finite or <= 0 */
    ZTD_ERR_N_IMPULSES,    /* n_impulses not in 1..ZTD_MAX_IMPULSES */
    ZTD_ERR_NONFINITE,     /* an amplitude or a time is not finite */
    ZTD_ERR_AMPLITUDE_SUM, /* amplitudes do not sum to 1 within ZTD_AMPLITUDE_SUM_TOL */
    ZTD_ERR_FIRST_TIME,    /* t_1 != 0 */
    ZTD_ERR_TIMES_ORDER,   /* times not strictly increasing */
    ZTD_ERR_PROFILE,       /* profile not 0, 1 or 2 */
    ZTD_ERR_DURATION,      /* move_duration not finite or <= 0 */
    ZTD_ERR_T_ACC,         /* t_acc not in (t_N, move_duration) */
    ZTD_ERR_RAMP,          /* ramp_fraction not in (0, 0.5] (trapezoid) */
    ZTD_ERR_BUFFER,        /* streaming buffer m_N + 2 exceeds ZTD_MAX_BUFFER */
    ZTD_ERR_LATENCY,       /* planner_latency not in 0..ZTD_MAX_LATENCY */
    ZTD_ERR_SCHEDULE,      /* a pose schedule that is malformed, or with the external profile */
    ZTD_ERR_LIMITS,        /* t_acc_mode or a path limit invalid, auto where it cannot apply,
                              or a move that breaks a path limit even at t_acc = 0 */
    ZTD_ERR_NEGATIVE       /* a negative amplitude without its proof: the external planner,
                              t_acc auto, a pose schedule or no path limits; or a shaped
                              command that runs backwards, leaves [0, 1] or breaks a limit */
} ztd_status;

/* What the streaming form found in the newest planner sample (out.sample). */
typedef enum {
    ZTD_SAMPLE_OK = 0,
    ZTD_SAMPLE_CLAMPED = 1,  /* outside [y_0 - tol, 1 + tol] or backwards by more than tol:
                                clamped to [y_prev, 1], slope 0 */
    ZTD_SAMPLE_NONFINITE = 2, /* s or ds/dtau not finite: the previous sample held, slope 0 */
    ZTD_SAMPLE_HELD = 3      /* clamped as 1, continuing a run of clamped samples that was
                                reported at its first sample (the planner catching up) */
} ztd_sample_status;

typedef struct {
    double step_size;     /* h > 0 [s] */
    double t_acc;         /* 0 <= t_acc < move_duration [s] (paper eq. 11 generalised: the
                             move ends at T - t_acc + t_N, delay max(0, t_N - t_acc));
                             ignored with t_acc_mode = ZTD_T_ACC_AUTO */
    double move_duration; /* T > 0 [s], duration of the unshaped move */
    double ramp_fraction; /* trapezoid ramp time / T, in (0, 0.5] */
    int profile;          /* a ztd_profile */
    int n_impulses;       /* 1..ZTD_MAX_IMPULSES */
    double A[ZTD_MAX_IMPULSES]; /* amplitudes, sum 1 */
    double t[ZTD_MAX_IMPULSES]; /* times [s], t[0] = 0, strictly increasing */
    int planner_latency;        /* streaming: steps from a request to its answer, >= 0 */
    /* Pose schedule (docs/ztd-scheduled.md; exact form only): impulse times r t_i with the
     * time scale r(sigma) linear between knots, read at the previous output S_{n-1}.
     * n_schedule = 0: the fixed shaper; else 2..ZTD_MAX_SCHEDULE knots rising from 0 to 1
     * with ratios > 0, and t_acc must exceed t_N max r (zero delay over the whole move). */
    int n_schedule;
    double schedule_s[ZTD_MAX_SCHEDULE]; /* knots sigma_j [1] */
    double schedule_r[ZTD_MAX_SCHEDULE]; /* time scale r_j > 0 at the knots [1] */
    /* t_acc "auto" (built-in profiles, fixed shaper): at ztd_init, the largest t_acc in
     * [0, T) whose shaped command keeps the path limits, path speed L |dS/dt| <= v_path_max
     * and acceleration L |d2S/dt2| <= a_path_max (0: not limited; at least one > 0).
     * A shaper with a negative amplitude needs both limits: ztd_init proves its shaped
     * command keeps them (ZTD_SIGN_TOL). */
    int t_acc_mode;     /* a ztd_t_acc_mode */
    double path_length; /* L > 0 [m], the path's length (auto) */
    double v_path_max;  /* path speed limit [m/s], >= 0 (auto) */
    double a_path_max;  /* path acceleration limit [m/s^2], >= 0 (auto) */
} ztd_params;

typedef struct {
    double s;           /* shaped normalised arc length S_n [1] */
    double s_dot;       /* dS/dt [1/s] */
    double s_ddot;      /* d2S/dt2 [1/s^2] */
    double tau_request; /* streaming: planner time [s] of the sample the next ztd_step needs */
    int done;           /* 1 once the started move has ended (S = s_end), else 0 */
    int sample;         /* streaming: a ztd_sample_status for the newest planner sample */
    double sample_value; /* streaming: the planner's s as it arrived (before any clamp) */
    double sample_ds;    /* streaming: the planner's ds/dtau as it arrived */
} ztd_output;

typedef struct {
    ztd_params p;
    double k;            /* time scale (T - t_acc) / T (paper eq. 11) */
    double inv_k;        /* 1 / k, the planner's speed override */
    int64_t n;           /* exact: index of the current output; streaming: next sample */
    int64_t n_done;      /* first output index at which the move is done */
    int moving;          /* a move was started */
    /* streaming form, fixed at ztd_init */
    int L;                          /* ring buffer length m_N + 2 */
    int m[ZTD_MAX_IMPULSES];        /* whole steps of each impulse's delay */
    double w[ZTD_MAX_IMPULSES][12]; /* Hermite weights: s, s', s'' rows on (y, h d) pairs */
    double y[ZTD_MAX_BUFFER];       /* planner samples s(tau_m) */
    double hd[ZTD_MAX_BUFFER];      /* h times the compressed slope (ds/dtau)(tau_m) / k */
    double y_rest;                  /* held output before a streaming move */
    double y_first;                 /* streaming: sample 0 of the running move (y_0) */
    int64_t clamp_first;            /* first and last sample of the latest clamped run */
    int64_t clamp_last;
    int64_t corrected_last;         /* latest sample clamped or held (not as it came) */
    int64_t hd_saved_n;             /* sample whose evaluation limited the slope before it */
    double hd_saved;                /* that slope as it was */
    ztd_output out;
    /* pose schedule (n_schedule > 0) */
    double r;     /* time scale r_n of the current output */
    double r_max; /* largest ratio of the schedule */
    double rho;   /* largest rise of r per step, h / (2 t_N) */
    int sched_j;  /* the schedule's piece found last (a search hint) */
    double kT_h;  /* k T / h, the done test's bound */
    double sched_g[ZTD_MAX_SCHEDULE]; /* dr/dsigma at each knot (the C1 schedule) */
    /* the t_acc in effect (p.t_acc, or the one the auto search found) and what it costs */
    double t_acc;           /* [s] */
    double delay;           /* max(0, t_N - t_acc) [s]: the end after the unshaped one
                               (a pose schedule: t_N max r for t_N, so 0) */
    int auto_evals;         /* auto: shaped commands the search evaluated (0 when fixed) */
    double peak_path_speed; /* auto: L max |dS/dt| of the shaped command at t_acc [m/s] */
    double peak_path_acc;   /* auto: L max |d2S/dt2| [m/s^2] */
} ztd_core;

/* Fill p with a valid default: the seed paper's SI shaper, h = 1 ms, quintic move of 1 s,
 * t_acc = 0.2 s (fixed), ramp_fraction 0.25, path_length 1 m, no path limits. */
void ztd_default_params(ztd_params *p);

/* Validate p and make c ready (at rest, S = 0). On an error c is not touched and msg (if
 * not NULL) receives one sentence naming the bad value, e.g. "t_acc = 1.5 s: it must
 * satisfy 0 <= t_acc < move_duration = 1 s ...". With t_acc_mode = ZTD_T_ACC_AUTO the
 * t_acc search runs here (ztd_auto_t_acc), once per parameter set. */
ztd_status ztd_init(ztd_core *c, const ztd_params *p, char *msg, size_t msg_size);

/* Back to rest before any move (S = s_rest, derivatives 0, done = 0). */
void ztd_reset(ztd_core *c, double s_rest);

/* Begin a move at the current sample (restarts a running one). */
void ztd_start(ztd_core *c);

/* Advance one step h. The inputs are used only by the streaming form. */
void ztd_step(ztd_core *c, double s_planner, double s_dot_planner);

/* sizeof(ztd_core) [bytes], for callers that place cores in their own memory pools. */
size_t ztd_core_sizeof(void);

/* Streaming form only: shape the current sample from the planner's answer at
 * out.tau_request without advancing (repeatable: a new answer replaces the old one). An
 * FMU uses it to evaluate its outputs when inputs are set; ztd_step then commits. */
void ztd_sample(ztd_core *c, double s_planner, double s_dot_planner);

/* The t_acc search of t_acc_mode = ZTD_T_ACC_AUTO on its own (p is validated as ztd_init
 * does, whatever its t_acc_mode): ZTD_OK with *t_acc, the number of shaped commands
 * evaluated and the peaks at *t_acc; else a message naming the bad value or the limit
 * that even t_acc = 0 breaks. Costs about ZTD_AUTO_SCAN + 10 shaped moves of
 * n_impulses profile evaluations per sample; never call it per step. */
ztd_status ztd_auto_t_acc(const ztd_params *p, double *t_acc, int *evals, double *peak_speed,
                          double *peak_acc, char *msg, size_t msg_size);

/* The built-in profile and its two derivatives at planner time tau [s] (clamped). */
void ztd_profile_eval(const ztd_params *p, double tau, double *s, double *s_dot, double *s_ddot);

#ifdef __cplusplus
}
#endif

#endif /* ZTD_CORE_H */
